//! The fractal (scale-invariant Gaussian) prior on mesh wavelet coefficients: normal details
//! d_n ~ N(0, σ² ℓ^{2H}) and parallel details d_∥ ~ N(0, τ² ℓ² I₂), independent, ℓ the local
//! scale — the 3-D analogue of fractional Brownian motion with Hurst exponent H. The parallel
//! term keeps the mesh regular (vertices near their predicted place along the surface).
//!
//! Negative log-prior, up to a constant:
//!   E(p) = Σ_v d_n² / (2σ² ℓ^{2H}) + ‖d_∥‖² / (2τ² ℓ²),
//! with d = p_v − Σ w_k p_k, d_n = d · n, ‖d_∥‖² = ‖d‖² − d_n². Its gradient with respect to
//! every vertex position goes through d, through the normal n = m/‖m‖ of the parent faces and
//! through ℓ = ‖b − a‖; τ = 0 drops the parallel term (and samples no parallel detail).

use glam::DVec3;
use rand::Rng;
use rand_distr::{Distribution, StandardNormal};

use super::butterfly::NONE;
use super::subdivision::SemiRegularMesh;
use super::wavelet::{local_frame, parent_normal};

/// Parameters of the prior.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FractalPrior {
    /// H, the Hurst exponent (0 < H < 1 for fractal surfaces).
    pub hurst: f64,
    /// σ, the roughness: the standard deviation of d_n at ℓ = 1.
    pub sigma: f64,
    /// τ, the parallel (regularity) standard deviation relative to ℓ; 0 = no parallel term.
    pub tau: f64,
}

impl FractalPrior {
    /// E(p) and ∂E/∂p for all vertices (see the module doc). Vertices with a zero local scale
    /// or a degenerate parent normal contribute nothing (their terms are undefined).
    pub fn energy_and_gradient(
        &self,
        mesh: &SemiRegularMesh,
        positions: &[DVec3],
    ) -> (f64, Vec<DVec3>) {
        let mut energy = 0.0;
        let mut grad = vec![DVec3::ZERO; positions.len()];
        let h = self.hurst;
        for level in &mesh.levels {
            let first = level.first_vertex as usize;
            for i in 0..level.len() {
                let [ia, ib] = level.edges[i].map(|v| v as usize);
                let (a, b) = (positions[ia], positions[ib]);
                let ell = (b - a).length();
                let m = parent_normal(level, i, positions);
                let m_len = m.length();
                if ell <= 0.0 || m_len <= 0.0 {
                    continue;
                }
                let n = m / m_len;
                let d = positions[first + i] - level.predict(i, positions);
                let dn = d.dot(n);
                let alpha = 1.0 / (2.0 * self.sigma * self.sigma * ell.powf(2.0 * h));
                let beta = if self.tau > 0.0 {
                    1.0 / (2.0 * self.tau * self.tau * ell * ell)
                } else {
                    0.0
                };
                let par2 = (d.length_squared() - dn * dn).max(0.0);
                energy += alpha * dn * dn + beta * par2;

                // Through d.
                let g_d = 2.0 * alpha * dn * n + 2.0 * beta * (d - dn * n);
                grad[first + i] += g_d;
                let range = level.offsets[i] as usize..level.offsets[i + 1] as usize;
                for (&k, &w) in level.indices[range.clone()]
                    .iter()
                    .zip(&level.weights[range])
                {
                    grad[k as usize] -= w * g_d;
                }
                // Through ℓ = ‖b − a‖.
                let g_ell = -2.0 * h * alpha / ell * dn * dn - 2.0 * beta / ell * par2;
                let u = (b - a) / ell;
                grad[ib] += g_ell * u;
                grad[ia] -= g_ell * u;
                // Through n = m/‖m‖, m = (b − a) × (c − a) + (a − b) × (d − b).
                let g_n = 2.0 * (alpha - beta) * dn * d;
                let g = (g_n - g_n.dot(n) * n) / m_len;
                let [ic, id] = level.opposite[i];
                for (x, y, z) in [(ia, ib, ic), (ib, ia, id)] {
                    if z == NONE {
                        continue;
                    }
                    let z = z as usize;
                    let (eu, ew) = (positions[y] - positions[x], positions[z] - positions[x]);
                    // ∂(g · (eu × ew)) = ew × g w.r.t. eu, g × eu w.r.t. ew.
                    let (g_u, g_w) = (ew.cross(g), g.cross(eu));
                    grad[y] += g_u;
                    grad[z] += g_w;
                    grad[x] -= g_u + g_w;
                }
            }
        }
        (energy, grad)
    }

    /// Draws a surface from the prior: the root, then each level's prediction plus a detail
    /// sampled in that vertex's local frame.
    pub fn sample(&self, mesh: &SemiRegularMesh, root: &[DVec3], rng: &mut impl Rng) -> Vec<DVec3> {
        let mut p = root.to_vec();
        p.reserve(mesh.vertex_count() - root.len());
        for level in &mesh.levels {
            for i in 0..level.len() {
                let f = local_frame(level, i, &p);
                let mut gauss = || -> f64 { StandardNormal.sample(&mut *rng) };
                let dn = self.sigma * f.scale.powf(self.hurst) * gauss();
                let (dt, db) = (self.tau * f.scale * gauss(), self.tau * f.scale * gauss());
                let x = level.predict(i, &p) + dn * f.normal + dt * f.tangent + db * f.bitangent;
                p.push(x);
            }
        }
        p
    }
}
