//! Marching cubes over a regular grid of scalar values (e.g. an SDF): one vertex per grid edge
//! that the iso-surface crosses, shared by the (up to four) cells around that edge, so the
//! result is an indexed, watertight mesh wherever the surface stays inside the grid. The case
//! tables are Bourke's, from the `marching-cubes` crate; inside = value < iso, and triangles are
//! wound so that normals point towards increasing values (outward for an SDF).

use std::collections::HashMap;

use glam::DVec3;
use marching_cubes::tables::{EDGE_TABLE, TRI_TABLE};
use rayon::prelude::*;

use super::TriMesh;

/// Corner offsets of a cell in Bourke's order.
const CORNERS: [[usize; 3]; 8] = [
    [0, 0, 0],
    [1, 0, 0],
    [1, 1, 0],
    [0, 1, 0],
    [0, 0, 1],
    [1, 0, 1],
    [1, 1, 1],
    [0, 1, 1],
];
/// The corners each of the 12 cell edges joins.
const EDGES: [[usize; 2]; 12] = [
    [0, 1],
    [1, 2],
    [2, 3],
    [3, 0],
    [4, 5],
    [5, 6],
    [6, 7],
    [7, 4],
    [0, 4],
    [1, 5],
    [2, 6],
    [3, 7],
];

/// A regular grid of samples: `values[x + nx·(y + ny·z)]` at `origin + spacing ∘ (x, y, z)`.
pub struct ScalarGrid<'a> {
    pub values: &'a [f64],
    pub dims: [usize; 3],
    pub origin: DVec3,
    pub spacing: DVec3,
}

impl ScalarGrid<'_> {
    fn index(&self, p: [usize; 3]) -> usize {
        p[0] + self.dims[0] * (p[1] + self.dims[1] * p[2])
    }

    /// The value at a grid point; NaN counts as far outside.
    fn value(&self, p: [usize; 3]) -> f64 {
        let v = self.values[self.index(p)];
        if v.is_nan() {
            f64::INFINITY
        } else {
            v
        }
    }

    fn position(&self, p: [usize; 3]) -> DVec3 {
        self.origin + self.spacing * DVec3::new(p[0] as f64, p[1] as f64, p[2] as f64)
    }
}

/// A grid edge: its lower grid point (flat index) and axis.
type EdgeKey = (usize, u8);
/// What one z-slab of cells yields: triangles as edge keys, and each crossed edge's point.
type SlabOutput = (Vec<[EdgeKey; 3]>, Vec<(EdgeKey, DVec3)>);

/// The crossing on the edge from grid point a to b (b = a + one step along an axis), computed
/// from the lower end so every cell sharing the edge gets the same point.
fn crossing(grid: &ScalarGrid, a: [usize; 3], b: [usize; 3], iso: f64) -> DVec3 {
    let (va, vb) = (grid.value(a), grid.value(b));
    let t = if va.is_finite() && vb.is_finite() && vb != va {
        ((iso - va) / (vb - va)).clamp(0.0, 1.0)
    } else if va.is_finite() {
        1.0
    } else {
        0.0
    };
    grid.position(a).lerp(grid.position(b), t)
}

/// Extracts the iso-surface `value = iso` as a triangle mesh.
pub fn marching_cubes(grid: &ScalarGrid, iso: f64) -> TriMesh {
    let [nx, ny, nz] = grid.dims;
    assert_eq!(grid.values.len(), nx * ny * nz, "one value per grid point");
    if nx < 2 || ny < 2 || nz < 2 {
        return TriMesh::default();
    }
    // Per z-slab of cells: triangles as edge keys, and the crossing of each new edge.
    let slabs: Vec<SlabOutput> = (0..nz - 1)
        .into_par_iter()
        .map(|z| {
            let mut tris = Vec::new();
            let mut points = Vec::new();
            for y in 0..ny - 1 {
                for x in 0..nx - 1 {
                    let corner =
                        |c: usize| [x + CORNERS[c][0], y + CORNERS[c][1], z + CORNERS[c][2]];
                    let mut case = 0usize;
                    for c in 0..8 {
                        if grid.value(corner(c)) < iso {
                            case |= 1 << c;
                        }
                    }
                    if EDGE_TABLE[case] == 0 {
                        continue;
                    }
                    let key = |e: usize| -> EdgeKey {
                        let (a, b) = (corner(EDGES[e][0]), corner(EDGES[e][1]));
                        let lower = if a <= b { a } else { b };
                        let axis = (0..3)
                            .find(|&k| a[k] != b[k])
                            .expect("an edge spans one axis");
                        (grid.index(lower), axis as u8)
                    };
                    for (e, ends) in EDGES.iter().enumerate() {
                        if EDGE_TABLE[case] & (1 << e) != 0 {
                            let (a, b) = (corner(ends[0]), corner(ends[1]));
                            let (lo, hi) = if a <= b { (a, b) } else { (b, a) };
                            points.push((key(e), crossing(grid, lo, hi, iso)));
                        }
                    }
                    for t in TRI_TABLE[case].chunks(3).take_while(|t| t[0] >= 0) {
                        // Bourke's winding faces the inside; reversed to face increasing values.
                        tris.push([key(t[0] as usize), key(t[2] as usize), key(t[1] as usize)]);
                    }
                }
            }
            (tris, points)
        })
        .collect();
    let mut ids: HashMap<EdgeKey, u32> = HashMap::new();
    let mut mesh = TriMesh::default();
    for (_, points) in &slabs {
        for &(key, p) in points {
            ids.entry(key).or_insert_with(|| {
                mesh.positions.push(p);
                mesh.positions.len() as u32 - 1
            });
        }
    }
    for (tris, _) in &slabs {
        for t in tris {
            let f = t.map(|k| ids[&k]);
            if f[0] != f[1] && f[1] != f[2] && f[0] != f[2] {
                mesh.faces.push(f);
            }
        }
    }
    mesh
}
