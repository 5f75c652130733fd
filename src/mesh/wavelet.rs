//! Wavelets on a semi-regular mesh (lifting with the butterfly predictor, no update step): the
//! detail of a vertex added at level j+1 is its position minus its prediction from level j,
//!   d = p − Σ_k w_k p_k,
//! so positions ⇄ (root positions, details per level) is an exact linear bijection. Each detail
//! is split against a local frame into a normal part (a scalar) and a parallel part (2-D).
//!
//! Local frame of a new vertex on parent edge (a, b) with parent faces (a, b, c), (b, a, d):
//! normal n ∝ (b − a) × (c − a) + (a − b) × (d − b) (the area-weighted mean of the parent
//! faces' normals), tangent t along b − a projected off n, bitangent n × t; local scale
//! ℓ = ‖b − a‖, the parent edge length, so that details at every level and every place are
//! measured against the size of the mesh there.

use glam::{DVec2, DVec3};

use super::butterfly::NONE;
use super::subdivision::{Level, SemiRegularMesh};

/// Root positions and the details of every level, finest last.
#[derive(Clone, Debug, PartialEq)]
pub struct Details {
    pub root: Vec<DVec3>,
    pub levels: Vec<Vec<DVec3>>,
}

/// Forward transform: positions (nested numbering, all levels) → root + details.
pub fn forward(mesh: &SemiRegularMesh, positions: &[DVec3]) -> Details {
    assert_eq!(
        positions.len(),
        mesh.vertex_count(),
        "positions of every level"
    );
    let levels = mesh
        .levels
        .iter()
        .map(|level| {
            let first = level.first_vertex as usize;
            (0..level.len())
                .map(|i| positions[first + i] - level.predict(i, positions))
                .collect()
        })
        .collect();
    Details {
        root: positions[..mesh.root_vertices].to_vec(),
        levels,
    }
}

/// Inverse transform: root + details → positions, level by level.
pub fn inverse(mesh: &SemiRegularMesh, details: &Details) -> Vec<DVec3> {
    let mut p = details.root.clone();
    p.reserve(mesh.vertex_count() - p.len());
    for (level, d) in mesh.levels.iter().zip(&details.levels) {
        for (i, di) in d.iter().enumerate() {
            let x = level.predict(i, &p) + *di;
            p.push(x);
        }
    }
    p
}

/// The local frame of a new vertex (see the module doc).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LocalFrame {
    pub normal: DVec3,
    pub tangent: DVec3,
    pub bitangent: DVec3,
    /// ℓ, the parent edge length.
    pub scale: f64,
}

/// Unnormalised normal of the parent faces of new vertex `i`: (b − a) × (c − a) + (a − b) × (d − b).
pub fn parent_normal(level: &Level, i: usize, positions: &[DVec3]) -> DVec3 {
    let [a, b] = level.edges[i].map(|v| positions[v as usize]);
    let [c, d] = level.opposite[i];
    let mut m = DVec3::ZERO;
    if c != NONE {
        m += (b - a).cross(positions[c as usize] - a);
    }
    if d != NONE {
        m += (a - b).cross(positions[d as usize] - b);
    }
    m
}

/// The frame of new vertex `i` of `level`, from level-j `positions`. A degenerate neighbourhood
/// (zero normal or zero-length edge) gets an arbitrary orthonormal frame.
pub fn local_frame(level: &Level, i: usize, positions: &[DVec3]) -> LocalFrame {
    let [a, b] = level.edges[i].map(|v| positions[v as usize]);
    let edge = b - a;
    let normal = parent_normal(level, i, positions)
        .try_normalize()
        .unwrap_or_else(|| edge.any_orthonormal_vector());
    let tangent = (edge - edge.dot(normal) * normal)
        .try_normalize()
        .unwrap_or_else(|| normal.any_orthonormal_vector());
    LocalFrame {
        normal,
        tangent,
        bitangent: normal.cross(tangent),
        scale: edge.length(),
    }
}

/// A detail in its local frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LocalDetail {
    /// d · n.
    pub normal: f64,
    /// (d · t, d · (n × t)).
    pub parallel: DVec2,
    /// ℓ.
    pub scale: f64,
}

/// Splits every detail into normal and parallel parts (frames from the coarse positions, which
/// are the same before and after the transform: the scheme is interpolating).
pub fn local_details(
    mesh: &SemiRegularMesh,
    positions: &[DVec3],
    details: &Details,
) -> Vec<Vec<LocalDetail>> {
    mesh.levels
        .iter()
        .zip(&details.levels)
        .map(|(level, d)| {
            d.iter()
                .enumerate()
                .map(|(i, di)| {
                    let f = local_frame(level, i, positions);
                    LocalDetail {
                        normal: di.dot(f.normal),
                        parallel: DVec2::new(di.dot(f.tangent), di.dot(f.bitangent)),
                        scale: f.scale,
                    }
                })
                .collect()
        })
        .collect()
}
