//! Iso-surface extraction from an implicit function: the function is sampled on a regular
//! grid over a box (in chunks of grid slices, in parallel), triangulated by marching cubes,
//! reduced to its largest connected component by default, and mapped by an affine map (e.g. a
//! scene's normalised → world `scale_mat`).

use glam::{DMat4, DVec3};
use rayon::prelude::*;

use super::marching_cubes::{marching_cubes, ScalarGrid};
use super::topology::largest_component;
use super::TriMesh;

/// Grid slices evaluated per call of the implicit function.
const SLICES_PER_CHUNK: usize = 4;
/// Points per call of the implicit function in the banded evaluation.
const CHUNK_POINTS: usize = 65_536;

/// What to extract.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ExtractOptions {
    /// Grid points per axis over the box.
    pub resolution: usize,
    pub min: DVec3,
    pub max: DVec3,
    pub iso: f64,
    /// Keep only the largest connected component (drops floaters).
    pub largest_component: bool,
    /// For distance-like functions with |∇f| ≤ L: `Some(L)` evaluates a grid 4× coarser first
    /// and then f itself only in the coarse cells that can hold the level set (some corner
    /// within 2L × the cell diagonal of it); elsewhere the grid takes the trilinear
    /// interpolation of the coarse values, whose sign there is exact. `None` evaluates every
    /// grid point.
    pub lipschitz: Option<f64>,
}

/// Fine grid steps per coarse step of the banded evaluation.
const COARSE_STRIDE: usize = 4;

/// f on the grid points min + spacing · stride · (x, y, z), x < dims[0] …, z-major slices
/// evaluated in parallel chunks.
fn dense_values(
    f: &(impl Fn(&[DVec3]) -> Vec<f64> + Sync),
    min: DVec3,
    spacing: DVec3,
    dims: [usize; 3],
    stride: usize,
) -> Vec<f64> {
    let [nx, ny, nz] = dims;
    let step = spacing * stride as f64;
    let chunks: Vec<Vec<f64>> = (0..nz.div_ceil(SLICES_PER_CHUNK))
        .into_par_iter()
        .map(|c| {
            let z0 = c * SLICES_PER_CHUNK;
            let z1 = (z0 + SLICES_PER_CHUNK).min(nz);
            let points: Vec<DVec3> = (z0..z1)
                .flat_map(|z| {
                    (0..ny).flat_map(move |y| {
                        (0..nx).map(move |x| DVec3::new(x as f64, y as f64, z as f64))
                    })
                })
                .map(|g| min + step * g)
                .collect();
            let values = f(&points);
            assert_eq!(values.len(), points.len(), "one value per point");
            values
        })
        .collect();
    chunks.into_iter().flatten().collect()
}

/// The banded evaluation of [`ExtractOptions::lipschitz`]: a coarse cell (side 4 fine steps,
/// diagonal δ) whose corners all have |f| > 2Lδ holds no zero of f (|f| changes by at most Lδ
/// inside it), so its fine points take trilinear interpolations of its corners — same sign, no
/// triangles. The factor 2 leaves room for a network whose |∇f| exceeds L somewhat.
fn banded_values(
    f: &(impl Fn(&[DVec3]) -> Vec<f64> + Sync),
    options: &ExtractOptions,
    n: usize,
    spacing: DVec3,
    lipschitz: f64,
) -> Vec<f64> {
    let s = COARSE_STRIDE;
    let nc = (n - 1).div_ceil(s) + 1;
    let coarse = dense_values(f, options.min, spacing, [nc; 3], s);
    let margin = 2.0 * lipschitz * (spacing * s as f64).length();
    let ci = |x: usize, y: usize, z: usize| (z * nc + y) * nc + x;
    let fine = |x: usize, y: usize, z: usize| (z * n + y) * n + x;
    // Near coarse cells, and the fine points inside them to evaluate.
    let mut values = vec![0.0f64; n * n * n];
    let mut near = vec![false; n * n * n];
    for cz in 0..nc - 1 {
        for cy in 0..nc - 1 {
            for cx in 0..nc - 1 {
                let corners = [
                    coarse[ci(cx, cy, cz)],
                    coarse[ci(cx + 1, cy, cz)],
                    coarse[ci(cx, cy + 1, cz)],
                    coarse[ci(cx + 1, cy + 1, cz)],
                    coarse[ci(cx, cy, cz + 1)],
                    coarse[ci(cx + 1, cy, cz + 1)],
                    coarse[ci(cx, cy + 1, cz + 1)],
                    coarse[ci(cx + 1, cy + 1, cz + 1)],
                ];
                let is_near = corners.iter().any(|v| (v - options.iso).abs() <= margin);
                for z in cz * s..=((cz + 1) * s).min(n - 1) {
                    for y in cy * s..=((cy + 1) * s).min(n - 1) {
                        for x in cx * s..=((cx + 1) * s).min(n - 1) {
                            if is_near {
                                near[fine(x, y, z)] = true;
                            } else if !near[fine(x, y, z)] {
                                let (u, v, w) = (
                                    (x - cx * s) as f64 / s as f64,
                                    (y - cy * s) as f64 / s as f64,
                                    (z - cz * s) as f64 / s as f64,
                                );
                                let lerp = |a: f64, b: f64, t: f64| a + (b - a) * t;
                                let bottom = lerp(
                                    lerp(corners[0], corners[1], u),
                                    lerp(corners[2], corners[3], u),
                                    v,
                                );
                                let top = lerp(
                                    lerp(corners[4], corners[5], u),
                                    lerp(corners[6], corners[7], u),
                                    v,
                                );
                                values[fine(x, y, z)] = lerp(bottom, top, w);
                            }
                        }
                    }
                }
            }
        }
    }
    let indices: Vec<usize> = (0..n * n * n).filter(|&k| near[k]).collect();
    let exact: Vec<f64> = indices
        .par_chunks(CHUNK_POINTS)
        .flat_map_iter(|chunk| {
            let points: Vec<DVec3> = chunk
                .iter()
                .map(|&k| {
                    let g = DVec3::new((k % n) as f64, ((k / n) % n) as f64, (k / (n * n)) as f64);
                    options.min + spacing * g
                })
                .collect();
            let values = f(&points);
            assert_eq!(values.len(), points.len(), "one value per point");
            values
        })
        .collect();
    for (k, v) in indices.into_iter().zip(exact) {
        values[k] = v;
    }
    values
}

/// `f` intersected with the ball of `radius` at the origin: max(f(x), ‖x‖ − radius) — a level
/// set of f ≤ 0 that reaches the sphere is closed by the sphere's part inside it, so that
/// every extraction of it is watertight. For a function defined only inside a bounding sphere
/// (IDR's SDF: the tracer clips every ray to it) nothing outside the sphere is surface. The
/// result is as Lipschitz as f (‖x‖ − r is 1-Lipschitz) and equals f wherever f ≥ ‖x‖ − r,
/// i.e. everywhere inside the sphere where f ≥ 0 and outside it where f ≥ its distance.
pub fn closed_by_sphere(
    f: impl Fn(&[DVec3]) -> Vec<f64> + Sync,
    radius: f64,
) -> impl Fn(&[DVec3]) -> Vec<f64> + Sync {
    move |points: &[DVec3]| {
        f(points)
            .into_iter()
            .zip(points)
            .map(|(value, p)| value.max(p.length() - radius))
            .collect()
    }
}

/// Samples `f` (called with batches of points, returning one value per point) on the grid
/// and extracts `f = iso`; vertices are mapped by `to_world`.
pub fn extract_isosurface(
    f: impl Fn(&[DVec3]) -> Vec<f64> + Sync,
    options: &ExtractOptions,
    to_world: &DMat4,
) -> TriMesh {
    let n = options.resolution.max(2);
    let spacing = (options.max - options.min) / (n - 1) as f64;
    let values = match options.lipschitz {
        Some(l) if n > 2 * COARSE_STRIDE => banded_values(&f, options, n, spacing, l),
        _ => dense_values(&f, options.min, spacing, [n; 3], 1),
    };
    let grid = ScalarGrid {
        values: &values,
        dims: [n; 3],
        origin: options.min,
        spacing,
    };
    let mut mesh = marching_cubes(&grid, options.iso);
    if options.largest_component {
        mesh = largest_component(&mesh);
    }
    mesh.positions
        .iter_mut()
        .for_each(|p| *p = to_world.transform_point3(*p));
    mesh
}
