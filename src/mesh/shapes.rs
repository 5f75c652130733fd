//! Closed test shapes for synthetic scenes: sphere, torus and box, finely tessellated so that
//! per-vertex albedo patterns have detail, all outward-oriented.

use glam::DVec3;

use super::subdivision::{icosahedron, SemiRegularMesh};
use super::TriMesh;

/// A sphere of `radius`: the icosahedron subdivided `levels` times, projected to the sphere.
pub fn sphere(radius: f64, levels: usize) -> TriMesh {
    let ico = icosahedron();
    let srm = SemiRegularMesh::new(12, &ico.faces, levels);
    let p: Vec<DVec3> = srm
        .subdivide_positions(&ico.positions)
        .into_iter()
        .map(|x| radius * x.normalize())
        .collect();
    srm.mesh(&p)
}

/// A torus around z with tube centre radius `major` and tube radius `minor`, `nu` × `nv` quads.
pub fn torus(major: f64, minor: f64, nu: u32, nv: u32) -> TriMesh {
    let tau = std::f64::consts::TAU;
    let positions = (0..nu)
        .flat_map(|i| {
            (0..nv).map(move |j| {
                let (u, v) = (tau * i as f64 / nu as f64, tau * j as f64 / nv as f64);
                let r = major + minor * v.cos();
                DVec3::new(r * u.cos(), r * u.sin(), minor * v.sin())
            })
        })
        .collect();
    let idx = |i: u32, j: u32| (i % nu) * nv + (j % nv);
    let faces = (0..nu)
        .flat_map(|i| {
            (0..nv).flat_map(move |j| {
                let (a, b, c, d) = (idx(i, j), idx(i + 1, j), idx(i + 1, j + 1), idx(i, j + 1));
                [[a, b, c], [a, c, d]]
            })
        })
        .collect();
    TriMesh::new(positions, faces)
}

/// The box [−h.x, h.x] × [−h.y, h.y] × [−h.z, h.z], each face an n × n grid of quads, with
/// shared vertices along the edges (closed, watertight).
pub fn cuboid(half: DVec3, n: u32) -> TriMesh {
    let n = n.max(1);
    let mut positions: Vec<DVec3> = Vec::new();
    let mut index = std::collections::HashMap::new();
    let mut vertex = |p: DVec3, positions: &mut Vec<DVec3>| -> u32 {
        // Lattice coordinates make the edge vertices of adjacent faces identical.
        let key = ((p / half * n as f64).round().to_array()).map(|v| v as i64);
        *index.entry(key).or_insert_with(|| {
            positions.push(p);
            positions.len() as u32 - 1
        })
    };
    let mut faces = Vec::new();
    // Each face: outward normal axis k with sign s, spanned by axes (u, w) with u × w = s·e_k.
    for (k, s) in [
        (0usize, 1.0),
        (0, -1.0),
        (1, 1.0),
        (1, -1.0),
        (2, 1.0),
        (2, -1.0),
    ] {
        let (u, w) = if s > 0.0 {
            ((k + 1) % 3, (k + 2) % 3)
        } else {
            ((k + 2) % 3, (k + 1) % 3)
        };
        let point = |a: u32, b: u32| {
            let mut p = DVec3::ZERO;
            p[k] = s * half[k];
            p[u] = half[u] * (2.0 * a as f64 / n as f64 - 1.0);
            p[w] = half[w] * (2.0 * b as f64 / n as f64 - 1.0);
            p
        };
        for a in 0..n {
            for b in 0..n {
                let q = [
                    point(a, b),
                    point(a + 1, b),
                    point(a + 1, b + 1),
                    point(a, b + 1),
                ]
                .map(|p| vertex(p, &mut positions));
                faces.push([q[0], q[1], q[2]]);
                faces.push([q[0], q[2], q[3]]);
            }
        }
    }
    TriMesh::new(positions, faces)
}
