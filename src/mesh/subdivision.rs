//! 1→4 midpoint subdivision of a root mesh (icosahedron or octahedron for closed objects, a
//! square grid for height fields) to level J, keeping the level structure: which parent edge
//! each new vertex came from, its parent faces, and its prediction stencil (the butterfly
//! stencil of [`super::butterfly`] on the parent level).
//!
//! Numbering is nested: the vertices of level j are 0..n_j, and level j+1 appends one vertex per
//! edge of level j (n_{j+1} = n_j + E_j). A face (a, b, c) with edge vertices ab, bc, ca becomes
//! (a, ab, ca), (ab, b, bc), (ca, bc, c), (ab, bc, ca), so orientation is kept.

use std::collections::HashMap;

use glam::DVec3;

use super::butterfly::{butterfly_stencil, Neighbourhood};
use super::TriMesh;

/// The vertices added by one subdivision step, j → j+1.
#[derive(Clone, Debug)]
pub struct Level {
    /// n_j: vertex count before this step; the new vertices are n_j, n_j + 1, ...
    pub first_vertex: u32,
    /// Parent edge [a, b] of each new vertex (level-j indices), with (a, b, c) a parent face.
    pub edges: Vec<[u32; 2]>,
    /// The vertices c and d opposite the parent edge in its faces (a, b, c) and (b, a, d);
    /// [`NONE`](super::butterfly::NONE) where the edge has only one face.
    pub opposite: Vec<[u32; 2]>,
    /// Prediction stencils in compressed rows: new vertex i is predicted as
    /// Σ_k weights[k] · p[indices[k]] for k in offsets[i]..offsets[i+1].
    pub offsets: Vec<u32>,
    pub indices: Vec<u32>,
    pub weights: Vec<f64>,
}

impl Level {
    /// Number of vertices this step adds.
    pub fn len(&self) -> usize {
        self.edges.len()
    }

    pub fn is_empty(&self) -> bool {
        self.edges.is_empty()
    }

    /// The prediction of new vertex `i` from level-j `positions`.
    pub fn predict(&self, i: usize, positions: &[DVec3]) -> DVec3 {
        let range = self.offsets[i] as usize..self.offsets[i + 1] as usize;
        self.indices[range.clone()]
            .iter()
            .zip(&self.weights[range])
            .map(|(&v, &w)| w * positions[v as usize])
            .sum()
    }
}

/// The connectivity of a subdivided root mesh, all levels.
#[derive(Clone, Debug)]
pub struct SemiRegularMesh {
    /// Faces of level 0 (the root) to level J.
    pub faces: Vec<Vec<[u32; 3]>>,
    /// Vertex count of the root.
    pub root_vertices: usize,
    /// Steps 0→1, ..., J−1→J.
    pub levels: Vec<Level>,
}

impl SemiRegularMesh {
    /// Subdivides the root connectivity `levels` times.
    pub fn new(root_vertices: usize, root_faces: &[[u32; 3]], levels: usize) -> Self {
        let mut faces = vec![root_faces.to_vec()];
        let mut steps = Vec::with_capacity(levels);
        let mut n = root_vertices as u32;
        for _ in 0..levels {
            let coarse = faces.last().expect("root level");
            let neighbourhood = Neighbourhood::new(n as usize, coarse);
            let mut edge_vertex: HashMap<(u32, u32), u32> = HashMap::new();
            let mut level = Level {
                first_vertex: n,
                edges: Vec::new(),
                opposite: Vec::new(),
                offsets: vec![0],
                indices: Vec::new(),
                weights: Vec::new(),
            };
            let mut vertex_of = |a: u32, b: u32, level: &mut Level| -> u32 {
                let key = (a.min(b), a.max(b));
                *edge_vertex.entry(key).or_insert_with(|| {
                    let id = n + level.edges.len() as u32;
                    level.edges.push([a, b]);
                    level
                        .opposite
                        .push([neighbourhood.third(a, b), neighbourhood.third(b, a)]);
                    for (v, w) in butterfly_stencil(&neighbourhood, a, b) {
                        level.indices.push(v);
                        level.weights.push(w);
                    }
                    level.offsets.push(level.indices.len() as u32);
                    id
                })
            };
            let mut fine = Vec::with_capacity(coarse.len() * 4);
            for &[a, b, c] in coarse {
                let ab = vertex_of(a, b, &mut level);
                let bc = vertex_of(b, c, &mut level);
                let ca = vertex_of(c, a, &mut level);
                fine.extend([[a, ab, ca], [ab, b, bc], [ca, bc, c], [ab, bc, ca]]);
            }
            n += level.len() as u32;
            faces.push(fine);
            steps.push(level);
        }
        SemiRegularMesh {
            faces,
            root_vertices,
            levels: steps,
        }
    }

    /// Number of levels J.
    pub fn depth(&self) -> usize {
        self.levels.len()
    }

    /// n_j, the vertex count of level j.
    pub fn vertex_count_at(&self, level: usize) -> usize {
        if level == 0 {
            self.root_vertices
        } else {
            let l = &self.levels[level - 1];
            l.first_vertex as usize + l.len()
        }
    }

    /// Vertex count of the finest level.
    pub fn vertex_count(&self) -> usize {
        self.vertex_count_at(self.depth())
    }

    /// Positions of the subdivided root with zero details: each level predicted from the one
    /// before (butterfly subdivision surface of the root).
    pub fn subdivide_positions(&self, root: &[DVec3]) -> Vec<DVec3> {
        let mut p = root.to_vec();
        p.reserve(self.vertex_count() - root.len());
        for level in &self.levels {
            for i in 0..level.len() {
                let x = level.predict(i, &p);
                p.push(x);
            }
        }
        p
    }

    /// The level-j mesh with the first n_j of `positions`.
    pub fn mesh_at(&self, level: usize, positions: &[DVec3]) -> TriMesh {
        TriMesh::new(
            positions[..self.vertex_count_at(level)].to_vec(),
            self.faces[level].clone(),
        )
    }

    /// The finest mesh.
    pub fn mesh(&self, positions: &[DVec3]) -> TriMesh {
        self.mesh_at(self.depth(), positions)
    }
}

/// The regular icosahedron inscribed in the unit sphere, faces counter-clockwise from outside.
pub fn icosahedron() -> TriMesh {
    let t = (1.0 + 5f64.sqrt()) / 2.0;
    let raw = [
        (-1.0, t, 0.0),
        (1.0, t, 0.0),
        (-1.0, -t, 0.0),
        (1.0, -t, 0.0),
        (0.0, -1.0, t),
        (0.0, 1.0, t),
        (0.0, -1.0, -t),
        (0.0, 1.0, -t),
        (t, 0.0, -1.0),
        (t, 0.0, 1.0),
        (-t, 0.0, -1.0),
        (-t, 0.0, 1.0),
    ];
    let positions = raw
        .iter()
        .map(|&(x, y, z)| DVec3::new(x, y, z).normalize())
        .collect();
    let faces = vec![
        [0, 11, 5],
        [0, 5, 1],
        [0, 1, 7],
        [0, 7, 10],
        [0, 10, 11],
        [1, 5, 9],
        [5, 11, 4],
        [11, 10, 2],
        [10, 7, 6],
        [7, 1, 8],
        [3, 9, 4],
        [3, 4, 2],
        [3, 2, 6],
        [3, 6, 8],
        [3, 8, 9],
        [4, 9, 5],
        [2, 4, 11],
        [6, 2, 10],
        [8, 6, 7],
        [9, 8, 1],
    ];
    TriMesh::new(positions, faces)
}

/// The regular octahedron inscribed in the unit sphere, faces counter-clockwise from outside.
pub fn octahedron() -> TriMesh {
    let positions = vec![
        DVec3::X,
        -DVec3::X,
        DVec3::Y,
        -DVec3::Y,
        DVec3::Z,
        -DVec3::Z,
    ];
    let faces = vec![
        [0, 2, 4],
        [2, 1, 4],
        [1, 3, 4],
        [3, 0, 4],
        [2, 0, 5],
        [1, 2, 5],
        [3, 1, 5],
        [0, 3, 5],
    ];
    TriMesh::new(positions, faces)
}

/// A flat grid of n × n squares over [0, 1]² at z = 0, each split along the same diagonal
/// (interior valence 6, a regular triangulation), faces counter-clockwise seen from +z.
pub fn square_grid(n: u32) -> TriMesh {
    let n = n.max(1);
    let idx = |i: u32, j: u32| j * (n + 1) + i;
    let positions = (0..=n)
        .flat_map(|j| {
            (0..=n).map(move |i| DVec3::new(i as f64 / n as f64, j as f64 / n as f64, 0.0))
        })
        .collect();
    let faces = (0..n)
        .flat_map(|j| {
            (0..n).flat_map(move |i| {
                [
                    [idx(i, j), idx(i + 1, j), idx(i + 1, j + 1)],
                    [idx(i, j), idx(i + 1, j + 1), idx(i, j + 1)],
                ]
            })
        })
        .collect();
    TriMesh::new(positions, faces)
}
