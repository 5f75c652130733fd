//! Gradient-free evaluation of the SDF network in plain f32, for the hot loops that need no
//! parameter gradient: sphere tracing, minimal-SDF search, mesh extraction and renders. It holds
//! a copy of the effective weights (weight normalisation folded in), evaluates points in
//! parallel chunks with the `gemm` crate's f32 product, and gives ∇ₓf by one reverse pass:
//!   g_L = W_L[:, 0]ᵀ,  g_u = g ⊙ σ(β u) (softplus′),  g_in = g_u W_lᵀ,
//! split at skip layers ([h, γ(x)]/√2) and pulled back through the encoding
//! (∂ sin(2ᵏxᵢ)/∂xᵢ = 2ᵏ cos(2ᵏxᵢ), ∂ cos(2ᵏxᵢ)/∂xᵢ = −2ᵏ sin(2ᵏxᵢ)), or through the hash grid's
//! trilinear weights ([`super::hashgrid::PlainGrid`]).
//! Tests check it against the burn forward of [`super::sdf::SdfNetwork`], for both encodings.

use burn::module::Module;
use glam::DVec3;
use rayon::prelude::*;

use super::encoding::encoding_width;
use super::hashgrid::PlainGrid;
use super::sdf::SdfNetwork;

/// Most points per parallel work item (larger ones gain nothing in the matrix product).
const CHUNK: usize = 512;
/// Fewest points per work item a batch is split into for the threads.
const MIN_CHUNK: usize = 32;

/// One layer: W (d_in × d_out, row-major) and b.
#[derive(Clone, Debug)]
struct PlainLayer {
    w: Vec<f32>,
    b: Vec<f32>,
    d_in: usize,
    d_out: usize,
}

/// What an evaluation returns, one entry per point.
#[derive(Clone, Debug, Default)]
pub struct SdfEvaluation {
    pub sdf: Vec<f32>,
    /// N × |z|, row-major.
    pub feature: Vec<f32>,
    /// ∇ₓf, when asked for.
    pub gradient: Vec<[f32; 3]>,
}

/// A frozen copy of an SDF network.
#[derive(Clone, Debug)]
pub struct SdfInference {
    layers: Vec<PlainLayer>,
    skip_in: Vec<usize>,
    octaves: usize,
    /// The hash grid, which replaces γ(x) by [x, φ(x)].
    grid: Option<PlainGrid>,
    beta: f32,
}

/// C (m × n) = A (m × k) B (k × n), all row-major; `b_transposed` reads B as the transpose of a
/// row-major n × k matrix.
fn matmul(a: &[f32], b: &[f32], c: &mut [f32], m: usize, k: usize, n: usize, b_transposed: bool) {
    assert!(a.len() >= m * k && b.len() >= k * n && c.len() >= m * n);
    let (rsb, csb) = if b_transposed {
        (1, k as isize)
    } else {
        (n as isize, 1)
    };
    // SAFETY: the asserts above bound every index gemm reads or writes for these strides.
    unsafe {
        gemm::gemm(
            m,
            n,
            k,
            c.as_mut_ptr(),
            1,
            n as isize,
            false,
            a.as_ptr(),
            1,
            k as isize,
            b.as_ptr(),
            csb,
            rsb,
            0.0,
            1.0,
            false,
            false,
            false,
            gemm::Parallelism::None,
        );
    }
}

/// e^x for x ≤ 0 (clamped at −80; NaN stays NaN), branch-free so that loops over it
/// vectorise: x = n ln 2 + r with n = round(x / ln 2) (by adding and subtracting 1.5 · 2²³,
/// whose float bits then hold n) and |r| ≤ ln 2 / 2, e^r by its Taylor polynomial of degree 6
/// (relative error < 2e-7), 2ⁿ put into the exponent bits.
#[inline(always)]
fn exp_non_positive(x: f32) -> f32 {
    const SHIFTER: f32 = 12_582_912.0; // 1.5 · 2²³
                                       // Not `x.max(-80.0)`: `f32::max` returns the non-NaN operand, which would turn a NaN weight
                                       // into a finite SDF (and a corrupted model into a plausible surface).
    let x = if x < -80.0 { -80.0 } else { x };
    let shifted = x * std::f32::consts::LOG2_E + SHIFTER;
    let n = shifted - SHIFTER;
    let n_int = shifted.to_bits() as i32 - SHIFTER.to_bits() as i32;
    let r = x - n * std::f32::consts::LN_2;
    let p = 1.0
        + r * (1.0
            + r * (0.5
                + r * (1.0 / 6.0 + r * (1.0 / 24.0 + r * (1.0 / 120.0 + r * (1.0 / 720.0))))));
    p * f32::from_bits(((n_int + 127) as u32) << 23)
}

/// ln(1 + e) for e ∈ [0, 1] as 2 atanh(s), s = e/(2 + e) ≤ 1/3: 2(s + s³/3 + … + s¹⁵/15)
/// (relative error < 1e-8).
#[inline(always)]
fn ln_1p_unit(e: f32) -> f32 {
    let s = e / (2.0 + e);
    let q = s * s;
    let series = 1.0
        + q * (1.0 / 3.0
            + q * (1.0 / 5.0
                + q * (1.0 / 7.0
                    + q * (1.0 / 9.0 + q * (1.0 / 11.0 + q * (1.0 / 13.0 + q * (1.0 / 15.0)))))));
    2.0 * s * series
}

/// softplus_β(u) = max(u, 0) + ln(1 + e^{−β|u|})/β, with max(u, 0) = (u + |u|)/2 (exact, and
/// NaN in → NaN out, unlike `f32::max`).
#[inline(always)]
fn softplus(u: f32, beta: f32) -> f32 {
    0.5 * (u + u.abs()) + ln_1p_unit(exp_non_positive(-beta * u.abs())) / beta
}

/// σ(βu) = 1/(1 + e^{−βu}), the derivative of softplus_β (e^{−β|u|} keeps the exponential ≤ 1).
#[inline(always)]
fn softplus_derivative(u: f32, beta: f32) -> f32 {
    let s = 1.0 / (1.0 + exp_non_positive(-beta * u.abs()));
    // u ≥ 0: s; u < 0: 1 − s (selected without a branch).
    let negative = f32::from(u8::from(u < 0.0));
    s + negative * (1.0 - 2.0 * s)
}

/// u ← softplus_β(u), and d ← softplus′_β(u) when `d` is not empty.
#[inline(always)]
fn activate_generic(u: &mut [f32], d: &mut [f32], beta: f32) {
    if d.is_empty() {
        u.iter_mut().for_each(|v| *v = softplus(*v, beta));
    } else {
        for (v, dv) in u.iter_mut().zip(d.iter_mut()) {
            *dv = softplus_derivative(*v, beta);
            *v = softplus(*v, beta);
        }
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
fn activate_avx512(u: &mut [f32], d: &mut [f32], beta: f32) {
    activate_generic(u, d, beta)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn activate_avx2(u: &mut [f32], d: &mut [f32], beta: f32) {
    activate_generic(u, d, beta)
}

/// [`activate_generic`] compiled for the widest vector unit the CPU has (the element-wise
/// activation costs as much as the matrix products at SSE width).
fn activate(u: &mut [f32], d: &mut [f32], beta: f32) {
    #[cfg(target_arch = "x86_64")]
    {
        if is_x86_feature_detected!("avx512f") {
            // SAFETY: the CPU has AVX-512F.
            return unsafe { activate_avx512(u, d, beta) };
        }
        if is_x86_feature_detected!("avx2") && is_x86_feature_detected!("fma") {
            // SAFETY: the CPU has AVX2 and FMA.
            return unsafe { activate_avx2(u, d, beta) };
        }
    }
    activate_generic(u, d, beta)
}

/// Points per work item for a batch of `n`: about four items per thread, within
/// [`MIN_CHUNK`, `CHUNK`], so that the small batches of sphere tracing's last iterations still
/// use every thread.
fn chunk_size(n: usize) -> usize {
    n.div_ceil(4 * rayon::current_num_threads())
        .clamp(MIN_CHUNK, CHUNK)
}

impl SdfInference {
    /// Copies the effective weights of `net`.
    pub fn from_network(net: &SdfNetwork) -> Self {
        // Off the autodiff graph: the effective weights' ops (weight normalisation) on tracked
        // parameters would stay in burn's autodiff graph with no backward ever consuming them,
        // and its clean-up after every backward walks all such nodes (a training run's steps
        // slowed 3.5x over 2300 steps before this).
        let net = net.valid();
        let layers = net
            .layers()
            .iter()
            .map(|layer| {
                let (w, b) = layer.effective_values();
                let [d_in, d_out] = layer.dims();
                PlainLayer {
                    w: w.into_iter().map(|v| v as f32).collect(),
                    b: b.into_iter().map(|v| v as f32).collect(),
                    d_in,
                    d_out,
                }
            })
            .collect();
        SdfInference {
            layers,
            skip_in: net.skip_in().to_vec(),
            octaves: net.octaves(),
            grid: net.hashgrid().map(PlainGrid::from_grid),
            beta: net.beta() as f32,
        }
    }

    /// Width of the first layer's input: γ(x)'s, or [x, φ(x)]'s.
    fn encoding_width(&self) -> usize {
        match &self.grid {
            None => encoding_width(self.octaves),
            Some(grid) => 3 + grid.width(),
        }
    }

    /// Size of the feature vector z.
    pub fn feature_size(&self) -> usize {
        self.layers.last().map_or(0, |l| l.d_out - 1)
    }

    /// f at each point.
    pub fn sdf(&self, points: &[DVec3]) -> Vec<f64> {
        self.evaluate(points, false, false)
            .sdf
            .into_iter()
            .map(f64::from)
            .collect()
    }

    /// f (and z, ∇ₓf when asked) at each point, in parallel chunks.
    pub fn evaluate(&self, points: &[DVec3], feature: bool, gradient: bool) -> SdfEvaluation {
        let parts: Vec<SdfEvaluation> = points
            .par_chunks(chunk_size(points.len()))
            .map(|chunk| self.evaluate_chunk(chunk, feature, gradient))
            .collect();
        let mut all = SdfEvaluation::default();
        for p in parts {
            all.sdf.extend(p.sdf);
            all.feature.extend(p.feature);
            all.gradient.extend(p.gradient);
        }
        all
    }

    fn evaluate_chunk(
        &self,
        points: &[DVec3],
        want_feature: bool,
        want_gradient: bool,
    ) -> SdfEvaluation {
        let n = points.len();
        let d_enc = self.encoding_width();
        let mut enc = vec![0f32; n * d_enc];
        for (p, row) in points.iter().zip(enc.chunks_mut(d_enc)) {
            let x = [p.x as f32, p.y as f32, p.z as f32];
            row[..3].copy_from_slice(&x);
            if let Some(grid) = &self.grid {
                grid.encode(p.to_array(), &mut row[3..]);
                continue;
            }
            for k in 0..self.octaves {
                let f = (1u32 << k) as f32;
                for i in 0..3 {
                    let (s, c) = (f * x[i]).sin_cos();
                    row[3 + 6 * k + i] = s;
                    row[6 + 6 * k + i] = c;
                }
            }
        }
        let skip_scale = std::f32::consts::FRAC_1_SQRT_2;
        let last = self.layers.len() - 1;
        let mut h = enc.clone();
        let mut width = d_enc;
        // softplus′ of each hidden layer, and the width of its input before the skip concat.
        let mut derivatives: Vec<Vec<f32>> = Vec::new();
        let mut widths_before_skip: Vec<usize> = Vec::new();
        for (l, layer) in self.layers.iter().enumerate() {
            widths_before_skip.push(width);
            if self.skip_in.contains(&l) {
                let mut cat = Vec::with_capacity(n * (width + d_enc));
                for r in 0..n {
                    cat.extend(h[r * width..(r + 1) * width].iter().map(|v| v * skip_scale));
                    cat.extend(
                        enc[r * d_enc..(r + 1) * d_enc]
                            .iter()
                            .map(|v| v * skip_scale),
                    );
                }
                h = cat;
                width += d_enc;
            }
            debug_assert_eq!(width, layer.d_in);
            if l == last && !want_feature {
                // Only f: one column of the output layer.
                h = h
                    .chunks(layer.d_in)
                    .map(|row| {
                        row.iter()
                            .enumerate()
                            .map(|(i, v)| v * layer.w[i * layer.d_out])
                            .sum::<f32>()
                            + layer.b[0]
                    })
                    .collect();
                width = 1;
                break;
            }
            let mut u = vec![0f32; n * layer.d_out];
            matmul(&h, &layer.w, &mut u, n, layer.d_in, layer.d_out, false);
            for row in u.chunks_mut(layer.d_out) {
                row.iter_mut().zip(&layer.b).for_each(|(v, b)| *v += b);
            }
            if l < last {
                let mut d = if want_gradient {
                    vec![0f32; u.len()]
                } else {
                    Vec::new()
                };
                activate(&mut u, &mut d, self.beta);
                if want_gradient {
                    derivatives.push(d);
                }
            }
            h = u;
            width = layer.d_out;
        }
        let out_width = width;
        let sdf = (0..n).map(|r| h[r * out_width]).collect();
        let feature = if want_feature {
            (0..n)
                .flat_map(|r| h[r * out_width + 1..(r + 1) * out_width].iter().copied())
                .collect()
        } else {
            Vec::new()
        };
        let gradient = if want_gradient {
            self.backward(points, &derivatives, &widths_before_skip, n, d_enc)
        } else {
            Vec::new()
        };
        SdfEvaluation {
            sdf,
            feature,
            gradient,
        }
    }

    /// ∇ₓf by the reverse pass of the module doc.
    fn backward(
        &self,
        points: &[DVec3],
        derivatives: &[Vec<f32>],
        widths_before_skip: &[usize],
        n: usize,
        d_enc: usize,
    ) -> Vec<[f32; 3]> {
        let skip_scale = std::f32::consts::FRAC_1_SQRT_2;
        let last = self.layers.len() - 1;
        let out = &self.layers[last];
        // ∂f/∂(input of the last layer) = column 0 of W_L.
        let column: Vec<f32> = (0..out.d_in).map(|i| out.w[i * out.d_out]).collect();
        let mut g: Vec<f32> = (0..n).flat_map(|_| column.iter().copied()).collect();
        let mut g_enc = vec![0f32; n * d_enc];
        for l in (0..=last).rev() {
            let layer = &self.layers[l];
            if l < last {
                // g is ∂f/∂(output of layer l): through softplus′, then Wᵀ.
                g.iter_mut().zip(&derivatives[l]).for_each(|(v, d)| *v *= d);
                let mut g_in = vec![0f32; n * layer.d_in];
                matmul(&g, &layer.w, &mut g_in, n, layer.d_out, layer.d_in, true);
                g = g_in;
            }
            if self.skip_in.contains(&l) {
                let before = widths_before_skip[l];
                let mut g_h = vec![0f32; n * before];
                for r in 0..n {
                    let row = &g[r * layer.d_in..(r + 1) * layer.d_in];
                    g_h[r * before..(r + 1) * before]
                        .iter_mut()
                        .zip(&row[..before])
                        .for_each(|(a, v)| *a = v * skip_scale);
                    g_enc[r * d_enc..(r + 1) * d_enc]
                        .iter_mut()
                        .zip(&row[before..])
                        .for_each(|(a, v)| *a += v * skip_scale);
                }
                g = g_h;
            }
        }
        // g is now ∂f/∂γ(x) from the first layer's input; add the skip contributions.
        g.iter_mut().zip(&g_enc).for_each(|(a, b)| *a += b);
        points
            .iter()
            .zip(g.chunks(d_enc))
            .map(|(p, row)| {
                let x = [p.x as f32, p.y as f32, p.z as f32];
                let mut grad = [row[0], row[1], row[2]];
                if let Some(grid) = &self.grid {
                    let along = grid.pull_back(p.to_array(), &row[3..]);
                    return std::array::from_fn(|i| grad[i] + along[i]);
                }
                for k in 0..self.octaves {
                    let f = (1u32 << k) as f32;
                    for i in 0..3 {
                        let (s, c) = (f * x[i]).sin_cos();
                        grad[i] += row[3 + 6 * k + i] * f * c - row[6 + 6 * k + i] * f * s;
                    }
                }
                grad
            })
            .collect()
    }
}
