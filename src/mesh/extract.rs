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
    let chunks: Vec<Vec<f64>> = (0..n.div_ceil(SLICES_PER_CHUNK))
        .into_par_iter()
        .map(|c| {
            let z0 = c * SLICES_PER_CHUNK;
            let z1 = (z0 + SLICES_PER_CHUNK).min(n);
            let points: Vec<DVec3> = (z0..z1)
                .flat_map(|z| {
                    (0..n).flat_map(move |y| {
                        (0..n).map(move |x| DVec3::new(x as f64, y as f64, z as f64))
                    })
                })
                .map(|g| options.min + spacing * g)
                .collect();
            let values = f(&points);
            assert_eq!(values.len(), points.len(), "one value per point");
            values
        })
        .collect();
    let values: Vec<f64> = chunks.into_iter().flatten().collect();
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
