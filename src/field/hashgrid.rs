//! The multiresolution hash-grid encoding of Instant-NGP (Müller et al. 2022), the field of
//! NeuS2, Neuralangelo and instant-nsr, as a burn module with its spatial Jacobian written out.
//!
//! Level l (of L) has N_l = ⌊N_min · b^l⌋ cells per axis over [−r, r]³ and a table of
//! T_l = min(T, (N_l + 1)³) entries × F features: indexed densely,
//! i = p₀ + (N_l + 1)(p₁ + (N_l + 1) p₂), when the corners fit, else by the spatial hash
//!   h(p) = (p₀ π₀ ⊕ p₁ π₁ ⊕ p₂ π₂) mod T,  π = (1, 2654435761, 805459861).
//! A point x maps to u = N_l (x + r)/(2r) (clamped to the cube), its cell's lower corner
//! p = ⌊u⌋ (at most N_l − 1) and fraction d = u − p ∈ [0, 1]³; the level's feature is the
//! trilinear interpolation of the 8 corner entries θ_c, c = (c₀, c₁, c₂) ∈ {0, 1}³:
//!   φ_l(x) = Σ_c w_c(d) θ_c,  w_c(d) = Π_i (c_i d_i + (1 − c_i)(1 − d_i)),
//! and its derivative, linear in the entries (so d(∇ₓf)/dθ comes out of burn's first-order
//! autodiff through the table lookups):
//!   ∂φ_l/∂x_j = Σ_c ∂w_c/∂d_j · θ_c · N_l/(2r),  ∂w_c/∂d_j = (2c_j − 1) Π_{i≠j} (c_i d_i + (1 − c_i)(1 − d_i))
//! (0 outside the cube, where u is clamped). Progressive activation (Neuralangelo): levels
//! l ≥ the active count get weights 0 — no features, no derivatives and so no gradients; the
//! count is an integer parameter of the module, so checkpoints keep it.
//! Lookups are burn's `select` on the table (its backward is burn's scatter-add).

use burn::module::{Module, Param, ParamId};
use burn::tensor::{DType, Device, Element, Int, Tensor, TensorData};
use rand::SeedableRng;
use rand_distr::{Distribution, Uniform};

use crate::config::HashGridConfig;

/// π of the spatial hash.
const PRIMES: [u32; 3] = [1, 2_654_435_761, 805_459_861];

/// Levels, resolutions and table sizes of a grid.
#[derive(Clone, Debug)]
pub struct GridLayout {
    /// F.
    pub features: usize,
    /// N_l.
    pub resolutions: Vec<usize>,
    /// T_l.
    pub table_sizes: Vec<usize>,
    /// First row of each level's table in the stacked table.
    pub offsets: Vec<usize>,
    /// Whether each level is indexed densely ((N_l + 1)³ ≤ T); hashed tables have T = 2^k
    /// rows, so `mod T` is a mask.
    pub dense: Vec<bool>,
    /// r: the grid spans [−r, r]³.
    pub radius: f64,
}

/// Where a point falls in one level: the table rows of its cell's 8 corners (c = 4c₀ + 2c₁ +
/// c₂), its fraction d in the cell, the cell's lower corner p, and ∂d_i/∂x_i (N_l/(2r) inside
/// the cube, 0 where x_i was clamped).
#[derive(Clone, Copy, Debug)]
pub struct Cell {
    pub rows: [usize; 8],
    pub fraction: [f64; 3],
    pub corner: [f64; 3],
    pub slope: [f64; 3],
}

impl GridLayout {
    /// The layout of `config` over [−radius, radius]³.
    pub fn new(config: &HashGridConfig, radius: f64) -> Self {
        let table_sizes = config.table_sizes();
        let offsets = table_sizes
            .iter()
            .scan(0, |start, &t| {
                let offset = *start;
                *start += t;
                Some(offset)
            })
            .collect();
        let resolutions = config.resolutions();
        let dense = resolutions
            .iter()
            .zip(&table_sizes)
            .map(|(&n, &t)| (n + 1).checked_pow(3) == Some(t))
            .collect();
        GridLayout {
            features: config.features,
            resolutions,
            table_sizes,
            offsets,
            dense,
            radius,
        }
    }

    /// L.
    pub fn levels(&self) -> usize {
        self.resolutions.len()
    }

    /// Rows of the stacked table, Σ_l T_l.
    pub fn rows(&self) -> usize {
        self.table_sizes.iter().sum()
    }

    /// Width of the encoding, L · F.
    pub fn width(&self) -> usize {
        self.levels() * self.features
    }

    /// The row of corner p of level l: dense when (N_l + 1)³ entries fit, else hashed.
    #[inline]
    fn row(&self, l: usize, p: [usize; 3]) -> usize {
        let index = if self.dense[l] {
            let n = self.resolutions[l] + 1;
            p[0] + n * (p[1] + n * p[2])
        } else {
            let h = (0..3).fold(0u32, |h, i| h ^ (p[i] as u32).wrapping_mul(PRIMES[i]));
            h as usize & (self.table_sizes[l] - 1)
        };
        self.offsets[l] + index
    }

    /// The cell of x at level l.
    #[inline]
    pub fn cell(&self, l: usize, x: [f64; 3]) -> Cell {
        let n = self.resolutions[l];
        let extent = 2.0 * self.radius;
        let mut corner = [0usize; 3];
        let mut cell = Cell {
            rows: [0; 8],
            fraction: [0.0; 3],
            corner: [0.0; 3],
            slope: [0.0; 3],
        };
        for i in 0..3 {
            let t = (x[i] + self.radius) / extent;
            let inside = (0.0..=1.0).contains(&t);
            let u = t.clamp(0.0, 1.0) * n as f64;
            // NaN coordinates land in cell 0 (`as` saturates); their fraction stays NaN.
            corner[i] = (u.floor() as usize).min(n - 1);
            cell.corner[i] = corner[i] as f64;
            cell.fraction[i] = u - cell.corner[i];
            cell.slope[i] = if inside { n as f64 / extent } else { 0.0 };
        }
        for (c, row) in cell.rows.iter_mut().enumerate() {
            let p = [
                corner[0] + (c >> 2 & 1),
                corner[1] + (c >> 1 & 1),
                corner[2] + (c & 1),
            ];
            *row = self.row(l, p);
        }
        cell
    }
}

/// The trilinear weights w_c(d) of the module doc and their derivatives ∂w_c/∂d_j.
#[inline]
pub fn trilinear(d: [f64; 3]) -> ([f64; 8], [[f64; 8]; 3]) {
    let mut w = [0.0; 8];
    let mut dw = [[0.0; 8]; 3];
    for c in 0..8 {
        let bits = [c >> 2 & 1, c >> 1 & 1, c & 1];
        let factor: [f64; 3] =
            std::array::from_fn(|i| if bits[i] == 1 { d[i] } else { 1.0 - d[i] });
        let sign: [f64; 3] = std::array::from_fn(|i| if bits[i] == 1 { 1.0 } else { -1.0 });
        w[c] = factor[0] * factor[1] * factor[2];
        dw[0][c] = sign[0] * factor[1] * factor[2];
        dw[1][c] = factor[0] * sign[1] * factor[2];
        dw[2][c] = factor[0] * factor[1] * sign[2];
    }
    (w, dw)
}

/// The trilinear weights' second derivatives ∂²w_c/∂d_j∂d_m: for j ≠ m the product of the two
/// signs (2c_j − 1)(2c_m − 1) and the third factor; 0 for j = m.
#[inline]
pub fn trilinear_second(d: [f64; 3]) -> [[[f64; 8]; 3]; 3] {
    let mut h = [[[0.0; 8]; 3]; 3];
    for j in 0..3 {
        for m in (0..3).filter(|&m| m != j) {
            let k = 3 - j - m;
            for (c, h) in h[j][m].iter_mut().enumerate() {
                // c = 4c₀ + 2c₁ + c₂.
                let bit = |i: usize| c >> (2 - i) & 1 == 1;
                let sign = |i: usize| if bit(i) { 1.0 } else { -1.0 };
                *h = sign(j) * sign(m) * if bit(k) { d[k] } else { 1.0 - d[k] };
            }
        }
    }
    h
}

/// The grid's features of N points (N × L·F, level-major) and, when asked, their derivatives
/// by x₀, x₁, x₂ (each N × L·F).
pub struct GridEncoding {
    pub features: Tensor<2>,
    pub jacobian: Option<[Tensor<2>; 3]>,
}

/// The hash grid: the stacked tables of all levels and the active level count.
#[derive(Module, Debug)]
pub struct HashGrid {
    table: Param<Tensor<2>>,
    active: Param<Tensor<1, Int>>,
    #[module(skip)]
    layout: GridLayout,
}

impl HashGrid {
    /// Tables ~ U(−a, a) (seeded), `config.start_levels` active, over [−radius, radius]³.
    pub fn new(config: &HashGridConfig, radius: f64, seed: u64, device: &Device) -> Self {
        let layout = GridLayout::new(config, radius);
        let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
        let a = config.init_range;
        let uniform = Uniform::new_inclusive(-a, a).expect("a > 0 (validated)");
        let values: Vec<f64> = (0..layout.rows() * layout.features)
            .map(|_| uniform.sample(&mut rng))
            .collect();
        let table = Tensor::<2>::from_data(
            TensorData::new(values, [layout.rows(), layout.features]),
            device,
        );
        HashGrid {
            table: Param::from_tensor(table),
            active: Param::initialized(ParamId::new(), Self::count(config.start_levels, device)),
            layout,
        }
    }

    fn count(levels: usize, device: &Device) -> Tensor<1, Int> {
        Tensor::<1, Int>::from_data(TensorData::new(vec![levels as i64], [1]), device)
    }

    pub fn layout(&self) -> &GridLayout {
        &self.layout
    }

    /// The stacked tables (Σ_l T_l × F).
    pub fn table(&self) -> &Param<Tensor<2>> {
        &self.table
    }

    /// Levels switched on (the first ones, coarse to fine).
    pub fn active_levels(&self) -> usize {
        self.active.val().into_scalar::<i64>().max(0) as usize
    }

    /// The cell size of the coarsest level, 2r/N₀.
    pub fn coarsest_cell(&self) -> f64 {
        2.0 * self.layout.radius / self.layout.resolutions[0] as f64
    }

    /// The cell size of the finest active level, 2r/N_{a−1} (of the coarsest with none active).
    pub fn finest_active_cell(&self) -> f64 {
        let l = self.active_levels().clamp(1, self.layout.levels()) - 1;
        2.0 * self.layout.radius / self.layout.resolutions[l] as f64
    }

    /// The grid with the first `levels` levels switched on (the parameter keeps its id).
    pub fn with_active_levels(mut self, levels: usize) -> Self {
        let device = self.table.val().device();
        let id = self.active.id;
        self.active =
            Param::initialized(id, Self::count(levels.min(self.layout.levels()), &device));
        self
    }

    /// φ(x) for N × 3 points (and its Jacobian with `jacobian`), differentiable in the table and
    /// in x. The corner rows and the weights — w_c(d) and, with `jacobian`, (∂w_c/∂d_j)(N_l/2r)
    /// — are computed here from x's values, the inactive levels' weights 0; the features are
    /// one gather of the table and one weighted sum over the corners for all K = 1 or 4 weight
    /// sets. When x is tracked (the surface points x̂(θ) of IDR's sample network), the weights
    /// carry their derivatives by x to first order, W = W(x₀) + Σ_m (∂W/∂x_m)(x₀)(x_m − x₀,m)
    /// with x − x₀ = 0 in value (x, clamped to ±[`MAX_COORDINATE`], minus its detached copy): autodiff needs only first
    /// derivatives at the point, which these are — ∂w_c/∂x_m for the features, and for the
    /// Jacobian's weights (∂²w_c/∂d_j∂d_m)(N_l/2r)², which is 0 for j = m (w is linear in each
    /// d_j). An untracked x (the Eikonal points; the mask points unless poses are refined)
    /// skips that term.
    pub fn encode(&self, x: Tensor<2>, jacobian: bool) -> GridEncoding {
        // The weights are written in the device's float type (no conversion pass).
        match x.dtype() {
            DType::F32 => self.encode_as::<f32>(x, jacobian),
            _ => self.encode_as::<f64>(x, jacobian),
        }
    }

    fn encode_as<E: Element>(&self, x: Tensor<2>, jacobian: bool) -> GridEncoding {
        let [n, _] = x.dims();
        let device = x.device();
        let layout = &self.layout;
        let (levels, features) = (layout.levels(), layout.features);
        let active = self.active_levels().min(levels);
        let sets = if jacobian { 4 } else { 1 };
        let tracked = x.is_tracked();
        let points: Vec<f64> = x
            .clone()
            .into_data()
            .convert::<f64>()
            .try_to_vec()
            .expect("float tensor");
        // W (N × L × K × 8): set 0 the weights w_c, set 1 + j those of ∂φ/∂x_j.
        let size = n * levels * sets * 8;
        let mut rows = Vec::with_capacity(n * levels * 8);
        let mut weights = vec![E::from_elem(0.0); size];
        let mut by_x: [Vec<E>; 3] = std::array::from_fn(|_| {
            if tracked {
                vec![E::from_elem(0.0); size]
            } else {
                Vec::new()
            }
        });
        for (i, p) in points.chunks(3).enumerate() {
            for l in 0..levels {
                let cell = layout.cell(l, [p[0], p[1], p[2]]);
                rows.extend(cell.rows.iter().map(|&r| r as i64));
                if l >= active {
                    continue;
                }
                let base = (i * levels + l) * sets * 8;
                let (w, dw) = trilinear(cell.fraction);
                let s = cell.slope;
                for (to, w) in weights[base..base + 8].iter_mut().zip(w) {
                    *to = E::from_elem(w);
                }
                if jacobian {
                    for j in 0..3 {
                        let set = base + (1 + j) * 8;
                        for c in 0..8 {
                            weights[set + c] = E::from_elem(dw[j][c] * s[j]);
                        }
                    }
                }
                if tracked {
                    let second = jacobian.then(|| trilinear_second(cell.fraction));
                    for (m, by) in by_x.iter_mut().enumerate() {
                        for c in 0..8 {
                            by[base + c] = E::from_elem(dw[m][c] * s[m]);
                        }
                        if let Some(second) = &second {
                            for j in 0..3 {
                                let set = base + (1 + j) * 8;
                                for c in 0..8 {
                                    by[set + c] = E::from_elem(second[j][m][c] * s[j] * s[m]);
                                }
                            }
                        }
                    }
                }
            }
        }
        let shape = [n, levels, sets, 8, 1];
        let mut w = Tensor::<5>::from_data(TensorData::new(weights, shape), &device);
        if tracked {
            // x − x₀ of the clamped x: 0 in value for an infinite coordinate too (∞ − ∞ would be
            // NaN), with the gradient of x inside the bound; beyond it the slope is 0 anyway.
            let bounded = x.clone().clamp(-MAX_COORDINATE, MAX_COORDINATE);
            let offset = bounded.clone().sub(bounded.detach());
            for (m, by) in by_x.into_iter().enumerate() {
                let by = Tensor::<5>::from_data(TensorData::new(by, shape), &device);
                let along = offset.clone().narrow(1, m, 1).reshape([n, 1, 1, 1, 1]);
                w = w.add(by.mul(along));
            }
        }
        let entries = self
            .table
            .val()
            .select(
                0,
                Tensor::<1, Int>::from_data(TensorData::new(rows, [n * levels * 8]), &device),
            )
            .reshape([n, levels, 1, 8, features]);
        let out = w
            .mul(entries)
            .sum_dim(3)
            .reshape([n, levels, sets, features]);
        let set = |k: usize| out.clone().narrow(2, k, 1).reshape([n, levels * features]);
        GridEncoding {
            features: set(0),
            jacobian: jacobian.then(|| std::array::from_fn(|j| set(1 + j))),
        }
    }
}

/// The bound |x_m| ≤ this of the tracked points' first-order term in [`HashGrid::encode`]: far
/// outside any bounding cube (whose slope is 0), finite in f32.
const MAX_COORDINATE: f64 = 1e30;

/// A frozen f32 copy of a grid for the gradient-free evaluations.
#[derive(Clone, Debug)]
pub struct PlainGrid {
    layout: GridLayout,
    table: Vec<f32>,
    active: usize,
}

impl PlainGrid {
    pub fn from_grid(grid: &HashGrid) -> Self {
        let table = grid
            .table
            .val()
            .into_data()
            .convert::<f32>()
            .try_to_vec()
            .expect("float tensor");
        PlainGrid {
            layout: grid.layout.clone(),
            table,
            active: grid.active_levels(),
        }
    }

    /// L · F.
    pub fn width(&self) -> usize {
        self.layout.width()
    }

    /// φ(x) into `out` (L · F values; inactive levels 0).
    pub fn encode(&self, x: [f64; 3], out: &mut [f32]) {
        let f = self.layout.features;
        out.fill(0.0);
        for l in 0..self.active.min(self.layout.levels()) {
            let cell = self.layout.cell(l, x);
            let (w, _) = trilinear(cell.fraction);
            for (c, &row) in cell.rows.iter().enumerate() {
                let entry = &self.table[row * f..(row + 1) * f];
                for (o, e) in out[l * f..(l + 1) * f].iter_mut().zip(entry) {
                    *o += w[c] as f32 * e;
                }
            }
        }
    }

    /// Σ_k g_k ∂φ_k/∂x (3 values) for the gradient g (L · F values) of a scalar by φ(x).
    pub fn pull_back(&self, x: [f64; 3], g: &[f32]) -> [f32; 3] {
        let f = self.layout.features;
        let mut grad = [0f32; 3];
        for l in 0..self.active.min(self.layout.levels()) {
            let cell = self.layout.cell(l, x);
            let (_, dw) = trilinear(cell.fraction);
            for (c, &row) in cell.rows.iter().enumerate() {
                let entry = &self.table[row * f..(row + 1) * f];
                let along: f32 = entry
                    .iter()
                    .zip(&g[l * f..(l + 1) * f])
                    .map(|(e, g)| e * g)
                    .sum();
                for j in 0..3 {
                    grad[j] += (dw[j][c] * cell.slope[j]) as f32 * along;
                }
            }
        }
        grad
    }
}
