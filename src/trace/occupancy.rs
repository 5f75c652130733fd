//! Empty-space skipping (instant-ngp, NeuS2, nerfacc, adapted to sphere tracing): an occupancy
//! grid of R³ cubic cells over the cube [−r, r]³ around the bounding sphere (cell size
//! h = 2r/R), each cell marked as possibly holding the surface or certainly not, and a walk of a
//! ray through the grid (3D DDA, Amanatides & Woo 1987) that yields the ray's occupied
//! t-intervals. Plain data in, plain data out: f at the cell centres comes from the caller.
//!
//! A cell with centre c is occupied when
//!     |f(c)| ≤ τ = (√3/2) · h · L + m,
//! L ≥ 1 a Lipschitz bound of f and m ≥ 0 a margin. If |∇f| ≤ L, a surface point x (f(x) = 0)
//! in the cell lies within half the cell diagonal, (√3/2) h, of c, so |f(c)| = |f(c) − f(x)| ≤
//! L (√3/2) h ≤ τ: no cell holding surface is ever empty. The margin is for what L does not
//! bound: an SDF network is only approximately 1-Lipschitz (the Eikonal term keeps |∇f| near 1
//! on average, not everywhere) — with the margin the test stays conservative wherever
//! |∇f| ≤ L + m / ((√3/2) h) around the cell (with the defaults R = 32, r = 1, L = 1.5,
//! m = 0.1: |∇f| ≤ 3.3) — and the network moves between two refreshes of the grid: training
//! checks every f it evaluates against the grid's build ([`OccupancyGrid::drifted`]) and stops
//! using a grid once f is seen to have moved by more than m (src/train/occupancy.rs).
//! Inside an empty cell, |f| > m wherever f is L-Lipschitz.
//!
//! The grid also keeps f at the cell centres (its own SDF estimate), which is what rays that
//! cross no occupied cell get as their minimal-f point ([`OccupancyGrid::minimum_along`]), and
//! cells can be ruled out a priori (`allowed`, e.g. outside the masks' visual hull).

use glam::DVec3;

use crate::config::RayTracerConfig;

/// The occupancy grid over [−r, r]³, cells indexed x fastest, then y, then z.
#[derive(Clone, Debug)]
pub struct OccupancyGrid {
    resolution: usize,
    radius: f64,
    /// τ: the largest |f(centre)| of an occupied cell.
    threshold: f64,
    /// L and m of the test.
    lipschitz: f64,
    margin: f64,
    /// f at each cell's centre.
    values: Vec<f32>,
    occupied: Vec<bool>,
    /// Whether the empty cells were ruled out without f (a visual hull's grid,
    /// [`OccupancyGrid::only_allowed`]), so that no drift of f can invalidate them.
    fixed: bool,
}

/// One cell a ray crosses: its index and the ray's t-interval inside it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CellCrossing {
    pub cell: usize,
    pub t_in: f64,
    pub t_out: f64,
}

/// What makes a grid useless: no cell occupied, or every one.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Degenerate {
    Empty,
    Full,
}

/// The centres of the R³ cells over [−r, r]³, in the grid's order.
pub fn cell_centres(radius: f64, resolution: usize) -> Vec<DVec3> {
    (0..resolution.pow(3))
        .map(|k| cell_centre(radius, resolution, k))
        .collect()
}

/// The centre of cell k: −r + h (i + ½) on each axis, (i, j, l) = (k mod R, ⌊k/R⌋ mod R, ⌊k/R²⌋).
fn cell_centre(radius: f64, resolution: usize, k: usize) -> DVec3 {
    let n = resolution;
    let ijk = DVec3::new((k % n) as f64, ((k / n) % n) as f64, (k / (n * n)) as f64);
    DVec3::splat(-radius) + 2.0 * radius / n as f64 * (ijk + 0.5)
}

impl OccupancyGrid {
    /// The grid of f's `values` at the [`cell_centres`] (R³ of them): occupied where
    /// |f(c)| ≤ (√3/2) h L + m (module doc) and `allowed` (all cells when `None`).
    pub fn from_values(
        radius: f64,
        resolution: usize,
        values: &[f64],
        lipschitz: f64,
        margin: f64,
        allowed: Option<&[bool]>,
    ) -> Self {
        let count = resolution.pow(3);
        assert_eq!(values.len(), count, "one value per cell");
        assert!(
            allowed.is_none_or(|a| a.len() == count),
            "one flag per cell"
        );
        let h = 2.0 * radius / resolution as f64;
        let threshold = 0.5 * 3f64.sqrt() * h * lipschitz + margin;
        let occupied = values
            .iter()
            .enumerate()
            // NaN is occupied: nothing says the cell is empty.
            .map(|(k, v)| (v.abs() <= threshold || v.is_nan()) && allowed.is_none_or(|a| a[k]))
            .collect();
        OccupancyGrid {
            resolution,
            radius,
            threshold,
            lipschitz,
            margin,
            values: values.iter().map(|&v| v as f32).collect(),
            occupied,
            fixed: false,
        }
    }

    /// The grid whose occupied cells are exactly `allowed` (e.g. those inside the masks' visual
    /// hull), with this grid's centre values for the minimal-f estimates of the rays that
    /// cross none: its empty cells do not depend on f, so [`Self::drifted`] never reports a
    /// drift against it.
    pub fn only_allowed(&self, allowed: &[bool]) -> OccupancyGrid {
        assert_eq!(allowed.len(), self.occupied.len(), "one flag per cell");
        OccupancyGrid {
            occupied: allowed.to_vec(),
            fixed: true,
            ..self.clone()
        }
    }

    /// The grid of `sdf` (a batch function) evaluated at the cell centres, as [`Self::from_values`].
    pub fn build(
        sdf: &dyn Fn(&[DVec3]) -> Vec<f64>,
        radius: f64,
        resolution: usize,
        lipschitz: f64,
        margin: f64,
        allowed: Option<&[bool]>,
    ) -> Self {
        let values = sdf(&cell_centres(radius, resolution));
        Self::from_values(radius, resolution, &values, lipschitz, margin, allowed)
    }

    pub fn resolution(&self) -> usize {
        self.resolution
    }

    /// h = 2r/R.
    pub fn cell_size(&self) -> f64 {
        2.0 * self.radius / self.resolution as f64
    }

    /// τ of the module doc.
    pub fn threshold(&self) -> f64 {
        self.threshold
    }

    pub fn is_occupied(&self, cell: usize) -> bool {
        self.occupied[cell]
    }

    /// Occupied cells over all cells.
    pub fn occupied_fraction(&self) -> f64 {
        self.occupied.iter().filter(|&&o| o).count() as f64 / self.occupied.len() as f64
    }

    /// The cell holding `p`, if p is in the cube.
    fn cell_at(&self, p: DVec3) -> Option<usize> {
        let c = ((p + self.radius) / self.cell_size()).floor();
        (c.min_element() >= 0.0 && c.max_element() < self.resolution as f64)
            .then(|| self.index([c.x as usize, c.y as usize, c.z as usize]))
    }

    /// f at each point, evaluated by `sdf` (one batch) only at the points in occupied cells (or
    /// outside the cube); a point in an empty cell gets the grid's value at its cell's centre,
    /// which has f's sign there: an empty cell has |f(c)| > (√3/2) h L, so f has no zero in it
    /// where it is L-Lipschitz (extraction's grid values; where a marching-cubes edge leaves an
    /// occupied cell its crossing is interpolated against that estimate).
    pub fn sdf_where_occupied(
        &self,
        sdf: &dyn Fn(&[DVec3]) -> Vec<f64>,
        points: &[DVec3],
    ) -> Vec<f64> {
        let cells: Vec<Option<usize>> = points.iter().map(|&p| self.cell_at(p)).collect();
        let evaluate = |c: &Option<usize>| c.is_none_or(|c| self.occupied[c]);
        let near: Vec<DVec3> = points
            .iter()
            .zip(&cells)
            .filter(|(_, c)| evaluate(c))
            .map(|(p, _)| *p)
            .collect();
        let mut values = if near.is_empty() {
            Vec::new()
        } else {
            sdf(&near)
        }
        .into_iter();
        cells
            .iter()
            .map(|c| match c {
                Some(c) if !self.occupied[*c] => f64::from(self.values[*c]),
                _ => values.next().expect("one value per point evaluated"),
            })
            .collect()
    }

    /// Whether f has moved by more than the margin at `p` since the grid was built, as far as
    /// its value `f_now` there shows: with c the centre of p's cell and f₀ the build's f,
    /// |f_now(p) − f₀(c)| ≤ |f_now(p) − f₀(p)| + L ‖p − c‖, so a difference above L ‖p − c‖ + m
    /// means a drift |f_now(p) − f₀(p)| > m, more than the test allows for (points outside the
    /// cube, or NaN, never count; nor any point of an [`Self::only_allowed`] grid).
    pub fn drifted(&self, p: DVec3, f_now: f64) -> bool {
        if self.fixed {
            return false;
        }
        let Some(cell) = self.cell_at(p) else {
            return false;
        };
        let centre = cell_centre(self.radius, self.resolution, cell);
        (f_now - f64::from(self.values[cell])).abs()
            > self.lipschitz * (p - centre).length() + self.margin
    }

    /// Whether no cell is occupied, or every one is (a grid that skips nothing).
    pub fn degenerate(&self) -> Option<Degenerate> {
        if !self.occupied.contains(&true) {
            Some(Degenerate::Empty)
        } else if !self.occupied.contains(&false) {
            Some(Degenerate::Full)
        } else {
            None
        }
    }

    /// The index of the cell with integer coordinates (x, y, z).
    fn index(&self, c: [usize; 3]) -> usize {
        (c[2] * self.resolution + c[1]) * self.resolution + c[0]
    }

    /// The cells the segment origin + t dir, t ∈ [t₀, t₁], crosses, in order, with the
    /// t-interval inside each (3D DDA, Amanatides & Woo): from the cell of the start point, step
    /// along the axis whose next cell boundary the ray meets first, t_max,a = (boundary − oₐ)/dₐ,
    /// the boundaries of an axis δₐ = h/|dₐ| apart in t. The segment must lie in the cube
    /// (the chord of the bounding sphere does); points on a cell boundary belong to either cell.
    pub fn walk(&self, origin: DVec3, dir: DVec3, (t0, t1): (f64, f64)) -> Vec<CellCrossing> {
        let n = self.resolution;
        let h = self.cell_size();
        let start = origin + t0 * dir;
        let mut cell = [0usize; 3];
        let mut step = [0isize; 3];
        let mut t_max = [f64::INFINITY; 3];
        let mut t_delta = [f64::INFINITY; 3];
        for a in 0..3 {
            let c = ((start[a] + self.radius) / h).floor();
            cell[a] = if c.is_finite() {
                c.clamp(0.0, (n - 1) as f64) as usize
            } else {
                0
            };
            // dₐ = 0 (or −0): the ray never leaves this slab.
            if dir[a] != 0.0 {
                let forward = dir[a] > 0.0;
                step[a] = if forward { 1 } else { -1 };
                let boundary = -self.radius + h * (cell[a] + usize::from(forward)) as f64;
                t_max[a] = (boundary - origin[a]) / dir[a];
                t_delta[a] = h / dir[a].abs();
            }
        }
        let mut crossings = Vec::new();
        let mut t = t0;
        loop {
            let a = (0..3)
                .min_by(|&x, &y| t_max[x].total_cmp(&t_max[y]))
                .expect("three axes");
            let t_out = t_max[a].min(t1).max(t);
            crossings.push(CellCrossing {
                cell: self.index(cell),
                t_in: t,
                t_out,
            });
            if t_max[a] >= t1 {
                break;
            }
            let next = cell[a] as isize + step[a];
            if next < 0 || next >= n as isize {
                break;
            }
            cell[a] = next as usize;
            t = t_out;
            t_max[a] += t_delta[a];
        }
        crossings
    }

    /// The occupied parts of the segment [t₀, t₁] of the ray, as sorted disjoint t-intervals
    /// (runs of occupied cells merged; empty when the segment crosses no occupied cell).
    pub fn occupied_intervals(
        &self,
        origin: DVec3,
        dir: DVec3,
        chord: (f64, f64),
    ) -> Vec<(f64, f64)> {
        let mut intervals: Vec<(f64, f64)> = Vec::new();
        for c in self.walk(origin, dir, chord) {
            if !self.occupied[c.cell] {
                continue;
            }
            match intervals.last_mut() {
                Some(last) if last.1 >= c.t_in => last.1 = c.t_out,
                _ => intervals.push((c.t_in, c.t_out)),
            }
        }
        intervals
    }

    /// The grid's estimate of the minimal f along the segment: over the cells it crosses, the
    /// least centre value, at the t of the segment's point nearest that centre (clamped to the
    /// cell's t-interval); (t, f). What a ray that crosses no occupied cell reports, without
    /// evaluating f.
    pub fn minimum_along(&self, origin: DVec3, dir: DVec3, chord: (f64, f64)) -> (f64, f64) {
        let best = self
            .walk(origin, dir, chord)
            .into_iter()
            .min_by(|a, b| self.values[a.cell].total_cmp(&self.values[b.cell]))
            .expect("a walk crosses at least one cell");
        let t = (cell_centre(self.radius, self.resolution, best.cell) - origin)
            .dot(dir)
            .clamp(best.t_in, best.t_out);
        (t, f64::from(self.values[best.cell]))
    }
}

/// The grid `config` asks for, from `sdf` at the cell centres and the cells `allowed` (all when
/// `None`); `None` when the config has it off. A degenerate grid — every cell empty, which
/// would make every ray a miss, or every cell occupied, which skips nothing — is not used, and
/// one line on stderr says so (the rays are then traced without a grid).
pub fn occupancy_grid(
    sdf: &dyn Fn(&[DVec3]) -> Vec<f64>,
    config: &RayTracerConfig,
    allowed: Option<&[bool]>,
) -> Option<OccupancyGrid> {
    if !config.occupancy {
        return None;
    }
    let grid = OccupancyGrid::build(
        sdf,
        config.bounding_sphere,
        config.occupancy_resolution,
        config.occupancy_lipschitz,
        config.occupancy_margin,
        allowed,
    );
    let n = grid.resolution;
    match grid.degenerate() {
        None => Some(grid),
        Some(Degenerate::Empty) => {
            eprintln!(
                "occupancy grid: all {n}³ cells are empty (|f| > {:.4} at every centre, or outside the masks' visual hull); tracing without it",
                grid.threshold
            );
            None
        }
        Some(Degenerate::Full) => {
            eprintln!(
                "occupancy grid: all {n}³ cells are occupied (|f| <= {:.4} at every centre: ray_tracer.occupancy_margin too large?), it would skip nothing; tracing without it",
                grid.threshold
            );
            None
        }
    }
}

/// Sorted disjoint t-intervals `pieces` clipped to [a, b] (those left, possibly none).
pub fn clip_intervals(pieces: &[(f64, f64)], (a, b): (f64, f64)) -> Vec<(f64, f64)> {
    pieces
        .iter()
        .map(|&(lo, hi)| (lo.max(a), hi.min(b)))
        .filter(|(lo, hi)| lo <= hi)
        .collect()
}

/// The total length of sorted disjoint intervals.
pub fn total_length(pieces: &[(f64, f64)]) -> f64 {
    pieces.iter().map(|(a, b)| b - a).sum()
}

/// Sample k of `count` (≥ 2) even samples of the concatenated `pieces` (sorted, disjoint, at
/// least one): t at arc length ℓ k/(count − 1), ℓ their total length (for one piece [a, b],
/// a + (b − a) k/(count − 1); the first piece's start when ℓ = 0).
pub fn point_at(pieces: &[(f64, f64)], k: usize, count: usize) -> f64 {
    let mut left = total_length(pieces) * k as f64 / (count - 1) as f64;
    for &(a, b) in pieces {
        if left <= b - a {
            return a + left;
        }
        left -= b - a;
    }
    pieces.last().expect("at least one piece").1
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fractions_walk_the_pieces_in_order() {
        let pieces = [(0.0, 1.0), (3.0, 4.0)];
        assert_eq!(point_at(&pieces, 0, 5), 0.0);
        assert_eq!(point_at(&pieces, 1, 5), 0.5);
        assert_eq!(point_at(&pieces, 3, 5), 3.5);
        assert_eq!(point_at(&pieces, 4, 5), 4.0);
        // Zero total length: the first start.
        assert_eq!(point_at(&[(2.0, 2.0)], 1, 3), 2.0);
        assert_eq!(
            clip_intervals(&pieces, (0.5, 3.5)),
            vec![(0.5, 1.0), (3.0, 3.5)]
        );
        assert!(clip_intervals(&pieces, (1.5, 2.5)).is_empty());
    }
}
