//! The fractal prior as least-squares rows, for Gauss-Newton. With the local frame (n, t, b)
//! and the local scale ℓ of each new vertex frozen at the current positions, its terms
//! A r_n² + B ‖r_∥‖² ([`FractalPrior`], r = d/ℓ, d = p_v − Σ w_k p_k) are ½ of the squares of
//!
//!   √(2A) n·d/ℓ,  √(2B) t·d/ℓ,  √(2B) b·d/ℓ,   A = ℓ^{2−2H}/(2σ²),  B = 1/(2τ²),
//!
//! linear in the positions: the rows of J_prior, with n/ℓ-weighted entries at v and −w_k at
//! its stencil. The gradient the fit uses is the exact one ([`FractalPrior::energy_and_gradient`]
//! plus the normalising term), so only the curvature is approximated.

use super::sparse::SparseRows;
use super::state::Unknowns;
use crate::mesh::prior::FractalPrior;
use crate::mesh::subdivision::SemiRegularMesh;
use crate::mesh::wavelet::local_frame;
use glam::DVec3;

/// The prior's residual rows at `positions`: (residuals, J) with J's columns `unknowns`; σ per
/// vertex when `local_sigma` is given (the adaptive model).
pub fn prior_rows(
    prior: &FractalPrior,
    mesh: &SemiRegularMesh,
    positions: &[DVec3],
    unknowns: &Unknowns,
    local_sigma: Option<&[f64]>,
) -> (Vec<f64>, SparseRows) {
    let mut residuals = Vec::new();
    let mut jacobian = SparseRows::new(unknowns.count());
    let b_weight = if prior.tau > 0.0 {
        (2.0 * (1.0 / (2.0 * prior.tau * prior.tau))).sqrt()
    } else {
        0.0
    };
    for level in &mesh.levels {
        let first = level.first_vertex as usize;
        for i in 0..level.len() {
            let frame = local_frame(level, i, positions);
            if frame.scale.is_nan() || frame.scale <= 0.0 {
                continue;
            }
            let d = positions[first + i] - level.predict(i, positions);
            let sigma = prior.sigma_at(first + i, local_sigma);
            let a = frame.scale.powf(2.0 - 2.0 * prior.hurst) / (2.0 * sigma * sigma);
            let mut directions = vec![(frame.normal, (2.0 * a).sqrt())];
            if b_weight > 0.0 {
                directions.push((frame.tangent, b_weight));
                directions.push((frame.bitangent, b_weight));
            }
            let range = level.offsets[i] as usize..level.offsets[i + 1] as usize;
            for (e, weight) in directions {
                let s = weight / frame.scale;
                residuals.push(s * e.dot(d));
                let mut entries = Vec::with_capacity(3 * (range.len() + 1));
                for axis in 0..3 {
                    entries.push((unknowns.position(first + i, axis), s * e[axis]));
                    for (&k, &w) in level.indices[range.clone()]
                        .iter()
                        .zip(&level.weights[range.clone()])
                    {
                        entries.push((unknowns.position(k as usize, axis), -w * s * e[axis]));
                    }
                }
                jacobian.push_row(entries);
            }
        }
    }
    (residuals, jacobian)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fit::state::AlbedoModel;
    use crate::mesh::fractal::{fractal_surface, FractalShape};

    #[test]
    fn half_the_squared_rows_is_the_prior_energy_and_their_gradient_its_frozen_frame_part() {
        let prior = FractalPrior {
            hurst: 0.7,
            sigma: 0.05,
            tau: 0.1,
        };
        let (mesh, positions) = fractal_surface(FractalShape::Asteroid, &prior, 2, 3);
        let unknowns = Unknowns {
            vertices: positions.len(),
            albedo: AlbedoModel::Constant,
            light: false,
            cameras: 0,
            centres: 0,
        };
        let (r, j) = prior_rows(&prior, &mesh, &positions, &unknowns, None);
        let half: f64 = 0.5 * r.iter().map(|v| v * v).sum::<f64>();
        let (energy, _) = prior.energy_and_gradient(&mesh, &positions).unwrap();
        assert!(
            (half - energy).abs() <= 1e-10 * energy,
            "{half} vs {energy}"
        );
        // The rows are linear in the positions with the frame frozen: J applied to a step equals
        // the change of the residuals computed with the same frames.
        let mut x: Vec<f64> = positions.iter().flat_map(|p| p.to_array()).collect();
        x.extend([0.0; 3]);
        let from_j = j.mul(&x);
        for (a, b) in from_j.iter().zip(&r) {
            assert!(
                (a - b).abs() < 1e-9 * (1.0 + b.abs()),
                "J·p = r: {a} vs {b}"
            );
        }
    }
}
