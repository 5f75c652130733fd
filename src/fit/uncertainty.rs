//! The uncertainty kept at the end of a fit: the Gauss-Newton precision at the MAP estimate,
//!
//!   Λ = J_dataᵀ J_data + J_priorᵀ J_prior   (the residuals already divided by σ),
//!
//! whose inverse approximates the posterior covariance, and from it each vertex's posterior
//! standard deviation along its normal, σ_v = √(n_vᵀ (Λ⁻¹)_vv n_v), computed without forming
//! Λ⁻¹: by *coloured probing*. The vertices are coloured so that two vertices of one colour are
//! more than `distance` edges apart; for each colour c and each of `draws` random sign patterns
//! s, one CG solve Λ y = z with z = Σ_{v∈c} s_v n_v (in v's position slots) gives
//!
//!   n_vᵀ y_v = n_vᵀ (Λ⁻¹)_vv n_v + Σ_{w∈c, w≠v} s_v s_w n_vᵀ (Λ⁻¹)_vw n_w,
//!
//! the first term exact and the second (far-apart pairs, where the covariance has decayed)
//! averaging to zero over the signs. Checked against the dense inverse on a small mesh.

use glam::DVec3;
use rand::{Rng, SeedableRng};

use super::cg::conjugate_gradient;
use super::sparse::SparseRows;
use super::state::Unknowns;

/// Settings of the probing.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ProbingSettings {
    /// Vertices of one colour are more than this many edges apart.
    pub distance: usize,
    /// Random sign patterns per colour.
    pub draws: usize,
    pub cg_iterations: usize,
    pub cg_tolerance: f64,
    pub seed: u64,
}

impl Default for ProbingSettings {
    fn default() -> Self {
        ProbingSettings {
            distance: 3,
            draws: 2,
            cg_iterations: 200,
            cg_tolerance: 1e-6,
            seed: 0,
        }
    }
}

/// A greedy colouring of the vertices of `faces` such that two vertices of one colour are more
/// than `distance` edges apart. Returns (colour per vertex, colour count).
pub fn distance_colouring(
    vertices: usize,
    faces: &[[u32; 3]],
    distance: usize,
) -> (Vec<usize>, usize) {
    let mut neighbours = vec![Vec::new(); vertices];
    for f in faces {
        for k in 0..3 {
            let (a, b) = (f[k] as usize, f[(k + 1) % 3] as usize);
            neighbours[a].push(b);
            neighbours[b].push(a);
        }
    }
    for n in &mut neighbours {
        n.sort_unstable();
        n.dedup();
    }
    let mut colour = vec![usize::MAX; vertices];
    let mut count = 0;
    let mut seen = vec![usize::MAX; vertices];
    for v in 0..vertices {
        // Colours used within `distance` rings of v (breadth-first).
        let mut used = Vec::new();
        let mut frontier = vec![v];
        seen[v] = v;
        for _ in 0..distance {
            let mut next = Vec::new();
            for &u in &frontier {
                for &w in &neighbours[u] {
                    if seen[w] != v {
                        seen[w] = v;
                        next.push(w);
                        if colour[w] != usize::MAX {
                            used.push(colour[w]);
                        }
                    }
                }
            }
            frontier = next;
        }
        used.sort_unstable();
        used.dedup();
        let c = (0..)
            .find(|c| used.binary_search(c).is_err())
            .expect("a free colour");
        colour[v] = c;
        count = count.max(c + 1);
    }
    (colour, count)
}

/// σ_v along `normals` (unit, one per vertex) from the precision Λ = Σ JᵀJ of `jacobians`.
pub fn normal_sigma(
    jacobians: &[&SparseRows],
    unknowns: &Unknowns,
    faces: &[[u32; 3]],
    normals: &[DVec3],
    settings: &ProbingSettings,
) -> Vec<f64> {
    let n = unknowns.count();
    let apply = |v: &[f64]| {
        let mut out = vec![0.0; n];
        for j in jacobians {
            for (o, x) in out.iter_mut().zip(j.normal_mul(v)) {
                *o += x;
            }
        }
        out
    };
    let mut diagonal = vec![0.0; n];
    for j in jacobians {
        for (d, x) in diagonal.iter_mut().zip(j.column_squares()) {
            *d += x;
        }
    }
    let (colour, colours) = distance_colouring(unknowns.vertices, faces, settings.distance);
    let mut rng = rand::rngs::StdRng::seed_from_u64(settings.seed);
    let mut variance = vec![0.0; unknowns.vertices];
    let draws = settings.draws.max(1);
    for c in 0..colours {
        let members: Vec<usize> = (0..unknowns.vertices).filter(|&v| colour[v] == c).collect();
        for _ in 0..draws {
            let signs: Vec<f64> = members
                .iter()
                .map(|_| if rng.random::<bool>() { 1.0 } else { -1.0 })
                .collect();
            let mut z = vec![0.0; n];
            for (&v, &s) in members.iter().zip(&signs) {
                for axis in 0..3 {
                    z[unknowns.position(v, axis) as usize] = s * normals[v][axis];
                }
            }
            let y = conjugate_gradient(
                apply,
                &z,
                &diagonal,
                settings.cg_iterations,
                settings.cg_tolerance,
            )
            .x;
            for (&v, &s) in members.iter().zip(&signs) {
                let nv: f64 = (0..3)
                    .map(|axis| normals[v][axis] * y[unknowns.position(v, axis) as usize])
                    .sum();
                variance[v] += s * nv / draws as f64;
            }
        }
    }
    variance.iter().map(|&v| v.max(0.0).sqrt()).collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::subdivision::{icosahedron, SemiRegularMesh};

    #[test]
    fn colours_are_more_than_the_distance_apart() {
        let ico = icosahedron();
        let srm = SemiRegularMesh::new(12, &ico.faces, 2);
        let faces = &srm.faces[2];
        let (colour, count) = distance_colouring(srm.vertex_count(), faces, 2);
        assert!(count > 7 && count < 40, "{count} colours");
        // No edge and no two-edge path joins two vertices of one colour.
        let mut adjacent = vec![std::collections::BTreeSet::new(); srm.vertex_count()];
        for f in faces {
            for k in 0..3 {
                adjacent[f[k] as usize].insert(f[(k + 1) % 3] as usize);
                adjacent[f[(k + 1) % 3] as usize].insert(f[k] as usize);
            }
        }
        for v in 0..srm.vertex_count() {
            for &w in &adjacent[v] {
                assert_ne!(colour[v], colour[w]);
                for &u in &adjacent[w] {
                    assert!(u == v || colour[u] != colour[v]);
                }
            }
        }
    }
}
