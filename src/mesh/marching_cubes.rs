//! Marching cubes over a regular grid of scalar values (e.g. an SDF): one vertex per grid edge
//! that the iso-surface crosses, shared by the (up to four) cells around that edge, so the
//! result is an indexed, watertight mesh wherever the surface stays inside the grid. The case
//! tables are Bourke's, from the `marching-cubes` crate; inside = value < iso, and triangles are
//! wound so that normals point towards increasing values (outward for an SDF).
//!
//! Values exactly at the iso level (an SDF sampled where a grid point lies on the surface:
//! planes of zeros, single zero corners) put the crossings of every edge at that grid point
//! into the same place: they become one vertex (keyed by the grid point, as is any crossing
//! within [`SNAP`] of an end of its edge), and the triangles that collapse are dropped, so no
//! face has zero area and the mesh stays closed where the level set is a closed surface. A
//! grid point at the level with only inside (or only outside) neighbours is a single point of
//! the level set and yields no faces. ±0 compare equal, so the sign of a zero does not matter.

use std::collections::HashMap;

use glam::DVec3;
use marching_cubes::tables::{EDGE_TABLE, TRI_TABLE};
use rayon::prelude::*;

use super::topology::remove_unreferenced_vertices;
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

/// Crossings within this fraction of an edge from one of its ends are put at that end (a grid
/// point), shared by every edge meeting there: exactly at the level (t = 0 or 1) the crossings
/// of different edges coincide, and for t below ~1e-16 × |position| / spacing they round to
/// the grid point anyway; either way distinct vertices at one place would make zero-area faces.
pub const SNAP: f64 = 1e-9;

/// Where a vertex lies: on a grid edge (its lower grid point's flat index and axis), or at a
/// grid point (flat index).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
enum VertexKey {
    Edge(usize, u8),
    Point(usize),
}

/// What one z-slab of cells yields: triangles as vertex keys, and each vertex's position.
type SlabOutput = (Vec<[VertexKey; 3]>, Vec<(VertexKey, DVec3)>);

/// The crossing on the edge from grid point a to b (b = a + one step along `axis`), computed
/// from the lower end so every cell sharing the edge gets the same point; within [`SNAP`] of an
/// end it is that grid point.
fn crossing(
    grid: &ScalarGrid,
    a: [usize; 3],
    b: [usize; 3],
    axis: u8,
    iso: f64,
) -> (VertexKey, DVec3) {
    let (va, vb) = (grid.value(a), grid.value(b));
    let t = if va.is_finite() && vb.is_finite() && vb != va {
        ((iso - va) / (vb - va)).clamp(0.0, 1.0)
    } else if va.is_finite() {
        1.0
    } else {
        0.0
    };
    if t <= SNAP {
        (VertexKey::Point(grid.index(a)), grid.position(a))
    } else if t >= 1.0 - SNAP {
        (VertexKey::Point(grid.index(b)), grid.position(b))
    } else {
        (
            VertexKey::Edge(grid.index(a), axis),
            grid.position(a).lerp(grid.position(b), t),
        )
    }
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
                    let mut keys = [VertexKey::Point(0); 12];
                    for (e, ends) in EDGES.iter().enumerate() {
                        if EDGE_TABLE[case] & (1 << e) != 0 {
                            let (a, b) = (corner(ends[0]), corner(ends[1]));
                            let (lo, hi) = if a <= b { (a, b) } else { (b, a) };
                            let axis = (0..3)
                                .find(|&k| a[k] != b[k])
                                .expect("an edge spans one axis");
                            let (key, p) = crossing(grid, lo, hi, axis as u8, iso);
                            keys[e] = key;
                            points.push((key, p));
                        }
                    }
                    for t in TRI_TABLE[case].chunks(3).take_while(|t| t[0] >= 0) {
                        // Bourke's winding faces the inside; reversed to face increasing values.
                        tris.push([t[0], t[2], t[1]].map(|e| keys[e as usize]));
                    }
                }
            }
            (tris, points)
        })
        .collect();
    let mut ids: HashMap<VertexKey, u32> = HashMap::new();
    let mut mesh = TriMesh::default();
    let mut at_grid_point = Vec::new();
    for (_, points) in &slabs {
        for &(key, p) in points {
            ids.entry(key).or_insert_with(|| {
                mesh.positions.push(p);
                at_grid_point.push(matches!(key, VertexKey::Point(_)));
                mesh.positions.len() as u32 - 1
            });
        }
    }
    // Triangles with a repeated vertex (collapsed at a grid point) are dropped.
    let mut dropped = false;
    for (tris, _) in &slabs {
        for t in tris {
            let f = t.map(|k| ids[&k]);
            if f[0] != f[1] && f[1] != f[2] && f[0] != f[2] {
                mesh.faces.push(f);
            } else {
                dropped = true;
            }
        }
    }
    dropped |= cancel_opposite_pairs(&mut mesh.faces, &at_grid_point);
    if !dropped {
        return mesh;
    }
    if mesh.faces.is_empty() {
        return TriMesh::default();
    }
    remove_unreferenced_vertices(&mesh)
}

/// Removes pairs of faces on the same three vertices with opposite orientations (among faces
/// with a vertex at a grid point, the only ones that can pair): a wall of values at the level
/// between inside cells is an outside region of zero thickness, whose two sheets coincide once
/// their vertices are snapped. Whether any face was removed.
fn cancel_opposite_pairs(faces: &mut Vec<[u32; 3]>, at_grid_point: &[bool]) -> bool {
    let reversed = |a: [u32; 3], b: [u32; 3]| {
        let r = [a[0], a[2], a[1]];
        b == r || b == [r[1], r[2], r[0]] || b == [r[2], r[0], r[1]]
    };
    let mut unpaired: HashMap<[u32; 3], Vec<usize>> = HashMap::new();
    let mut keep = vec![true; faces.len()];
    for (i, &f) in faces.iter().enumerate() {
        if !f.iter().any(|&v| at_grid_point[v as usize]) {
            continue;
        }
        let mut key = f;
        key.sort_unstable();
        let open = unpaired.entry(key).or_default();
        if let Some(k) = open.iter().position(|&j| reversed(faces[j], f)) {
            keep[open.swap_remove(k)] = false;
            keep[i] = false;
        } else {
            open.push(i);
        }
    }
    if keep.iter().all(|&k| k) {
        return false;
    }
    let mut flags = keep.into_iter();
    faces.retain(|_| flags.next().unwrap_or(true));
    true
}
