//! Mesh topology: connected components, the largest component, unreferenced-vertex removal,
//! merging of coincident vertices (OBJ seams), and closedness.

use std::collections::HashMap;

use glam::DVec3;

use super::TriMesh;

/// Union–find with path halving.
struct DisjointSets {
    parent: Vec<u32>,
}

impl DisjointSets {
    fn new(n: usize) -> Self {
        DisjointSets {
            parent: (0..n as u32).collect(),
        }
    }

    fn find(&mut self, mut x: u32) -> u32 {
        while self.parent[x as usize] != x {
            let grand = self.parent[self.parent[x as usize] as usize];
            self.parent[x as usize] = grand;
            x = grand;
        }
        x
    }

    fn union(&mut self, a: u32, b: u32) {
        let (ra, rb) = (self.find(a), self.find(b));
        if ra != rb {
            self.parent[ra.max(rb) as usize] = ra.min(rb);
        }
    }
}

/// Connected components of the faces (faces sharing a vertex are connected): a component
/// label per face, labels 0.. in order of first appearance, and the number of components.
pub fn face_components(mesh: &TriMesh) -> (Vec<u32>, usize) {
    let mut sets = DisjointSets::new(mesh.positions.len());
    for &[a, b, c] in &mesh.faces {
        sets.union(a, b);
        sets.union(a, c);
    }
    let mut labels = HashMap::new();
    let face_labels = mesh
        .faces
        .iter()
        .map(|f| {
            let root = sets.find(f[0]);
            let next = labels.len() as u32;
            *labels.entry(root).or_insert(next)
        })
        .collect();
    (face_labels, labels.len())
}

/// The faces for which `keep(face index)` holds, with the vertices they use (renumbered in
/// order, attributes carried along).
pub fn submesh(mesh: &TriMesh, keep: impl Fn(usize) -> bool) -> TriMesh {
    let faces: Vec<[u32; 3]> = (0..mesh.faces.len())
        .filter(|&f| keep(f))
        .map(|f| mesh.faces[f])
        .collect();
    remove_unreferenced_vertices(&TriMesh {
        faces,
        ..mesh.clone()
    })
}

/// The connected component with the most faces (the whole mesh if it has one component).
pub fn largest_component(mesh: &TriMesh) -> TriMesh {
    let (labels, count) = face_components(mesh);
    if count <= 1 {
        return mesh.clone();
    }
    let mut sizes = vec![0usize; count];
    for &l in &labels {
        sizes[l as usize] += 1;
    }
    let best = (0..count).max_by_key(|&l| sizes[l]).expect("count > 1") as u32;
    submesh(mesh, |f| labels[f] == best)
}

/// Keeps only the vertices that some face uses, renumbering faces; a mesh without faces (a
/// point cloud) is returned as is.
pub fn remove_unreferenced_vertices(mesh: &TriMesh) -> TriMesh {
    if mesh.faces.is_empty() {
        return mesh.clone();
    }
    let mut remap = vec![u32::MAX; mesh.positions.len()];
    let mut order = Vec::new();
    for face in &mesh.faces {
        for &i in face {
            if remap[i as usize] == u32::MAX {
                remap[i as usize] = order.len() as u32;
                order.push(i as usize);
            }
        }
    }
    reindexed(mesh, &order, &remap)
}

/// The mesh with vertices `order` (old indices) and faces mapped through `remap` (old → new);
/// faces that collapse (two equal corners) are dropped.
fn reindexed(mesh: &TriMesh, order: &[usize], remap: &[u32]) -> TriMesh {
    fn pick<T: Copy>(values: &[T], order: &[usize]) -> Vec<T> {
        order.iter().map(|&i| values[i]).collect()
    }
    TriMesh {
        positions: pick(&mesh.positions, order),
        faces: mesh
            .faces
            .iter()
            .map(|f| f.map(|i| remap[i as usize]))
            .filter(|[a, b, c]| a != b && b != c && a != c)
            .collect(),
        normals: mesh.normals.as_ref().map(|n| pick(n, order)),
        colors: mesh.colors.as_ref().map(|c| pick(c, order)),
    }
}

/// Merges vertices closer than `tolerance` (0 = bit-identical positions) into the first of
/// them, as needed to close meshes split along texture seams; collapsed faces are dropped.
pub fn merge_coincident_vertices(mesh: &TriMesh, tolerance: f64) -> TriMesh {
    let cell = if tolerance > 0.0 { tolerance } else { 1.0 };
    let key = |p: DVec3| -> [i64; 3] {
        if tolerance > 0.0 {
            (p / cell).floor().to_array().map(|v| v as i64)
        } else {
            p.to_array().map(|v| v.to_bits() as i64)
        }
    };
    let mut grid: HashMap<[i64; 3], Vec<u32>> = HashMap::new();
    let mut remap = vec![0u32; mesh.positions.len()];
    let mut order: Vec<usize> = Vec::new();
    for (i, &p) in mesh.positions.iter().enumerate() {
        let k = key(p);
        let found = if tolerance > 0.0 {
            let mut hit = None;
            'search: for dx in -1..=1 {
                for dy in -1..=1 {
                    for dz in -1..=1 {
                        for &j in grid
                            .get(&[k[0] + dx, k[1] + dy, k[2] + dz])
                            .into_iter()
                            .flatten()
                        {
                            if (mesh.positions[order[j as usize]] - p).length() <= tolerance {
                                hit = Some(j);
                                break 'search;
                            }
                        }
                    }
                }
            }
            hit
        } else {
            grid.get(&k).and_then(|v| v.first().copied())
        };
        remap[i] = found.unwrap_or_else(|| {
            let new = order.len() as u32;
            order.push(i);
            grid.entry(k).or_default().push(new);
            new
        });
    }
    reindexed(mesh, &order, &remap)
}

/// Number of edges used by exactly one face (boundary edges) and by more than two
/// (non-manifold edges).
pub fn edge_defects(mesh: &TriMesh) -> (usize, usize) {
    let mut uses: HashMap<(u32, u32), u32> = HashMap::new();
    for &[a, b, c] in &mesh.faces {
        for (u, v) in [(a, b), (b, c), (c, a)] {
            *uses.entry((u.min(v), u.max(v))).or_default() += 1;
        }
    }
    let boundary = uses.values().filter(|&&n| n == 1).count();
    let non_manifold = uses.values().filter(|&&n| n > 2).count();
    (boundary, non_manifold)
}

/// Whether every edge is shared by exactly two faces (a closed 2-manifold, watertight).
pub fn is_closed(mesh: &TriMesh) -> bool {
    !mesh.faces.is_empty() && edge_defects(mesh) == (0, 0)
}

/// Euler characteristic V − E + F of the referenced part (2 for a closed genus-0 surface).
pub fn euler_characteristic(mesh: &TriMesh) -> i64 {
    let mut edges = std::collections::HashSet::new();
    let mut used = vec![false; mesh.positions.len()];
    for &[a, b, c] in &mesh.faces {
        for (u, v) in [(a, b), (b, c), (c, a)] {
            edges.insert((u.min(v), u.max(v)));
        }
        for i in [a, b, c] {
            used[i as usize] = true;
        }
    }
    used.iter().filter(|&&u| u).count() as i64 - edges.len() as i64 + mesh.faces.len() as i64
}
