//! The fractal (scale-invariant Gaussian) prior on mesh wavelet coefficients: normal details
//! d_n ~ N(0, σ² ℓ^{2H}) and parallel details d_∥ ~ N(0, τ² ℓ² I₂), independent, ℓ the local
//! scale — the 3-D analogue of fractional Brownian motion with Hurst exponent H. The parallel
//! term keeps the mesh regular (vertices near their predicted place along the surface).
//!
//! Negative log-prior: the quadratic part
//!   E(p) = Σ_v d_n² / (2σ² ℓ^{2H}) + ‖d_∥‖² / (2τ² ℓ²)
//! plus the normalising term (H + 2) Σ_v log ℓ_v + const ([`FractalPrior::log_normaliser`]),
//! with d = p_v − Σ w_k p_k, d_n = d · n, ‖d_∥‖² = ‖d‖² − d_n². Its gradient with respect to
//! every vertex position goes through d, through the normal n = m/‖m‖ of the parent faces and
//! through ℓ = ‖b − a‖; τ = 0 drops the parallel term (and samples no parallel detail).
//!
//! Computed free of scale, so that a surface of any size (down to ~1e-300, where positions are
//! still normal f64 numbers) gets the same terms: with r = d/ℓ, r_n = r · n and the normal from
//! edge vectors divided by ℓ,
//!   E_v = A r_n² + B (‖r‖² − r_n²),  A = ℓ^{2−2H}/(2σ²),  B = 1/(2τ²),
//! and every part of the gradient is a scale-free quantity divided by ℓ (computing ℓ², ℓ^{2H}
//! and the unnormalised normal (~ℓ²) directly underflowed below ℓ ~ 1e-154 and dropped every
//! term: E = 0). A zero local scale (coincident edge ends) or a zero parent normal (degenerate
//! or flat-folded parent faces) leaves a term undefined: an error names the vertex.

use glam::DVec3;
use rand::Rng;
use rand_distr::{Distribution, StandardNormal};

use super::butterfly::NONE;
use super::subdivision::SemiRegularMesh;
use super::wavelet::local_frame;
use crate::error::{Error, Result};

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

impl Default for FractalPrior {
    /// `idr fit`'s defaults: H = 0.8, σ = 0.05, τ = 0.05 (normalised units).
    fn default() -> Self {
        FractalPrior {
            hurst: 0.8,
            sigma: 0.05,
            tau: 0.05,
        }
    }
}

impl FractalPrior {
    /// E(p) and ∂E/∂p for all vertices (see the module doc); an error for positions that do not
    /// fit the mesh or are not finite, a vertex whose term is undefined, or an energy or gradient
    /// beyond f64 (a local scale so small that 1/ℓ overflows).
    pub fn energy_and_gradient(
        &self,
        mesh: &SemiRegularMesh,
        positions: &[DVec3],
    ) -> Result<(f64, Vec<DVec3>)> {
        self.energy_and_gradient_local(mesh, positions, None)
    }

    /// [`Self::energy_and_gradient`] with a roughness σ_v of every vertex's normal detail
    /// (`local_sigma[v]`, the adaptive model of [`super::prior_estimate`]) instead of σ.
    pub fn energy_and_gradient_local(
        &self,
        mesh: &SemiRegularMesh,
        positions: &[DVec3],
        local_sigma: Option<&[f64]>,
    ) -> Result<(f64, Vec<DVec3>)> {
        if positions.len() != mesh.vertex_count() {
            return Err(Error::Invalid(format!(
                "fractal prior: {} positions for a mesh of {} vertices",
                positions.len(),
                mesh.vertex_count()
            )));
        }
        if let Some(v) = positions.iter().position(|p| !p.is_finite()) {
            return Err(Error::Invalid(format!(
                "fractal prior: vertex {v} is not finite: {}",
                positions[v]
            )));
        }
        let mut energy = 0.0;
        let mut grad = vec![DVec3::ZERO; positions.len()];
        let h = self.hurst;
        let b_coef = if self.tau > 0.0 {
            1.0 / (2.0 * self.tau * self.tau)
        } else {
            0.0
        };
        for (j, level) in mesh.levels.iter().enumerate() {
            let first = level.first_vertex as usize;
            for i in 0..level.len() {
                let vertex = first + i;
                let undefined = |what: &str| {
                    Err(Error::Invalid(format!(
                        "fractal prior: vertex {vertex} (level {}) has {what}",
                        j + 1
                    )))
                };
                let [ia, ib] = level.edges[i].map(|v| v as usize);
                let ell = scaled_length(positions[ib] - positions[ia]);
                if ell <= 0.0 {
                    return undefined(&format!(
                        "a zero local scale: its parent edge's ends {ia} and {ib} coincide"
                    ));
                }
                // Positions relative to a, divided by ℓ.
                let unit = |k: usize| (positions[k] - positions[ia]) / ell;
                let [ic, id] = level.opposite[i];
                let mut m = DVec3::ZERO;
                if ic != NONE {
                    m += unit(ib).cross(unit(ic as usize));
                }
                if id != NONE {
                    m += (-unit(ib)).cross(unit(id as usize) - unit(ib));
                }
                let m_len = scaled_length(m);
                if m_len <= 0.0 {
                    return undefined("no parent normal: its parent faces are degenerate");
                }
                let n = m / m_len;
                let r = (positions[vertex] - level.predict(i, positions)) / ell;
                let rn = r.dot(n);
                let par2 = (r.length_squared() - rn * rn).max(0.0);
                let sigma = self.sigma_at(vertex, local_sigma);
                let a_coef = ell.powf(2.0 - 2.0 * h) / (2.0 * sigma * sigma);
                energy += a_coef * rn * rn + b_coef * par2;

                // Through d = ℓ r: ∂E/∂d = (2A r_n n + 2B (r − r_n n))/ℓ.
                let g_d = (2.0 * a_coef * rn * n + 2.0 * b_coef * (r - rn * n)) / ell;
                grad[vertex] += g_d;
                let range = level.offsets[i] as usize..level.offsets[i + 1] as usize;
                for (&k, &w) in level.indices[range.clone()]
                    .iter()
                    .zip(&level.weights[range])
                {
                    grad[k as usize] -= w * g_d;
                }
                // Through ℓ = ‖b − a‖ (d, n fixed): ∂E/∂ℓ = −(2H A r_n² + 2B ‖r_∥‖²)/ℓ.
                let g_ell = -(2.0 * h * a_coef * rn * rn + 2.0 * b_coef * par2) / ell;
                let u = unit(ib);
                grad[ib] += g_ell * u;
                grad[ia] -= g_ell * u;
                // Through n = m/‖m‖, m = (b − a) × (c − a) + (a − b) × (d − b) = ℓ² m′:
                // ∂E/∂n = 2(A − B) r_n r, ∂E/∂m = (I − nnᵀ) ∂E/∂n / (ℓ² ‖m′‖), and a face term
                // eu × ew contributes ew × ∂E/∂m to eu and ∂E/∂m × eu to ew (each ~ℓ).
                let g_n = 2.0 * (a_coef - b_coef) * rn * r;
                let g = (g_n - g_n.dot(n) * n) / m_len;
                for (x, y, z) in [(ia, ib, ic), (ib, ia, id)] {
                    if z == NONE {
                        continue;
                    }
                    let z = z as usize;
                    let (eu, ew) = (unit(y) - unit(x), unit(z) - unit(x));
                    let (g_u, g_w) = (ew.cross(g) / ell, g.cross(eu) / ell);
                    grad[y] += g_u;
                    grad[z] += g_w;
                    grad[x] -= g_u + g_w;
                }
            }
        }
        if !energy.is_finite() || grad.iter().any(|g| !g.is_finite()) {
            return Err(Error::Invalid(format!(
                "fractal prior: the energy ({energy:e}) or its gradient overflows (local scales \
                 down to {:e})",
                smallest_scale(mesh, positions)
            )));
        }
        Ok((energy, grad))
    }

    /// The normalising term of the negative log-prior, which depends on the positions through
    /// the local scales: each new vertex's detail has the density N(d_n; 0, σ²ℓ^{2H}) ·
    /// N(d_∥; 0, τ²ℓ² I₂), whose normalisers add log(σℓ^H) + 2 log(τℓ) to −log p; the map from
    /// (root, details) to positions has unit Jacobian (orthonormal frames, triangular), so
    ///   E_norm(p) = (H + k) Σ_v log ℓ_v + const,  k = 2 with a parallel term (τ > 0), else 0,
    /// and ∂E_norm/∂p_b = (H + k)(p_b − p_a)/ℓ² = −∂E_norm/∂p_a for the parent edge (a, b).
    /// It rewards smaller local scales, i.e. it pulls a MAP fit towards *shrinking* (the
    /// quadratic terms do too, for H < 1); the data term holds the size. Errors as
    /// [`Self::energy_and_gradient`] for a zero local scale.
    pub fn log_normaliser(
        &self,
        mesh: &SemiRegularMesh,
        positions: &[DVec3],
    ) -> Result<(f64, Vec<DVec3>)> {
        let k = self.hurst + if self.tau > 0.0 { 2.0 } else { 0.0 };
        let mut energy = 0.0;
        let mut grad = vec![DVec3::ZERO; positions.len()];
        for (j, level) in mesh.levels.iter().enumerate() {
            for (i, &[a, b]) in level.edges.iter().enumerate() {
                let (a, b) = (a as usize, b as usize);
                let ell = scaled_length(positions[b] - positions[a]);
                if !(ell > 0.0 && ell.is_finite()) {
                    return Err(Error::Invalid(format!(
                        "fractal prior: vertex {} (level {}) has a zero local scale: its parent \
                         edge's ends {a} and {b} coincide",
                        level.first_vertex as usize + i,
                        j + 1
                    )));
                }
                energy += k * ell.ln();
                let g = k * ((positions[b] - positions[a]) / ell) / ell;
                grad[b] += g;
                grad[a] -= g;
            }
        }
        Ok((energy, grad))
    }

    /// σ of vertex `v`'s normal detail: `local_sigma[v]` when given, else σ.
    pub fn sigma_at(&self, v: usize, local_sigma: Option<&[f64]>) -> f64 {
        local_sigma.map_or(self.sigma, |s| s[v])
    }

    /// Draws a surface from the prior: the root, then each level's prediction plus a detail
    /// sampled in that vertex's local frame.
    pub fn sample(&self, mesh: &SemiRegularMesh, root: &[DVec3], rng: &mut impl Rng) -> Vec<DVec3> {
        self.sample_local(mesh, root, rng, None)
    }

    /// [`Self::sample`] with a roughness σ_v per vertex (see [`Self::energy_and_gradient_local`]).
    pub fn sample_local(
        &self,
        mesh: &SemiRegularMesh,
        root: &[DVec3],
        rng: &mut impl Rng,
        local_sigma: Option<&[f64]>,
    ) -> Vec<DVec3> {
        let mut p = root.to_vec();
        p.reserve(mesh.vertex_count() - root.len());
        for level in &mesh.levels {
            for i in 0..level.len() {
                let f = local_frame(level, i, &p);
                let mut gauss = || -> f64 { StandardNormal.sample(&mut *rng) };
                let sigma = self.sigma_at(p.len(), local_sigma);
                let dn = sigma * f.scale.powf(self.hurst) * gauss();
                let (dt, db) = (self.tau * f.scale * gauss(), self.tau * f.scale * gauss());
                let x = level.predict(i, &p) + dn * f.normal + dt * f.tangent + db * f.bitangent;
                p.push(x);
            }
        }
        p
    }
}

/// ‖v‖ without underflow or overflow of the squares: k ‖v/k‖ with k = max |v_i|.
fn scaled_length(v: DVec3) -> f64 {
    let k = v.abs().max_element();
    if k > 0.0 {
        k * (v / k).length()
    } else {
        0.0
    }
}

/// The smallest local scale ℓ of any level (for messages).
fn smallest_scale(mesh: &SemiRegularMesh, positions: &[DVec3]) -> f64 {
    mesh.levels
        .iter()
        .flat_map(|level| &level.edges)
        .map(|&[a, b]| scaled_length(positions[b as usize] - positions[a as usize]))
        .fold(f64::INFINITY, f64::min)
}
