//! MAP estimation on one subdivision level by damped Gauss-Newton (Levenberg–Marquardt) with a
//! matrix-free preconditioned conjugate gradient. The energy is the negative log-posterior
//!
//!   E(x) = ½ ‖r_data(x)‖² + E_prior(x) + E_norm(x)
//!          (+ ½ Σ_views |C − C₀|²/σ_C²) (+ ½ Σ_edges (i,j) Σ_c (a_ic − a_jc)²/σ_a²)
//!
//! (`likelihood.rs`, `prior_terms.rs`, [`FractalPrior::log_normaliser`]; the camera-centre term
//! when the centres C are estimated, about the given C₀: [`Problem::centre_sigma`]; the albedo
//! smoothness term with per-vertex albedo and [`Problem::albedo_sigma`]). Each iteration
//! linearises the renderer and the prior around x, r ≈ r + J δ, and solves
//!
//!   (JᵀJ + λ D) δ = −g,   D = diag(JᵀJ) (floored),  g = ∇E (exact gradient),
//!
//! by PCG (Jacobi preconditioner, JᵀJ·v = Jᵀ(J v) from the sparse rows, never formed); the
//! step is kept when E falls (then λ ← λ/3), otherwise λ ← 4λ and the system is solved again.
//! A level ends when the relative decrease falls below a tolerance, after a number of
//! iterations, or at a named [`Stop`] (reported, not an error: the state is the last one that
//! lowered E): no damping gave a decrease, λ passed its cap (E rising at every step tried), the
//! gradient or the step is not finite (NaN or ∞ in the renderer's output), or every step tried
//! made the surface degenerate. Candidate states are checked by the prior first (finite
//! positions, non-degenerate faces), so a collapsed or non-finite surface is never rendered.

use super::cg::conjugate_gradient;
use super::likelihood::{DataFit, ImageModel, Observation};
use super::prior_terms::prior_rows;
use super::sparse::SparseRows;
use super::state::{AlbedoModel, FitState, Unknowns};
use crate::error::{Error, Result};
use crate::mesh::prior::FractalPrior;
use crate::mesh::subdivision::SemiRegularMesh;

/// Settings of the Gauss-Newton iterations (every constant of the solver).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GaussNewtonSettings {
    /// Iterations per level at most.
    pub max_iterations: usize,
    /// CG iterations per solve at most.
    pub cg_iterations: usize,
    /// CG stops at ‖residual‖ ≤ this × ‖g‖.
    pub cg_tolerance: f64,
    /// A level is done when an accepted step lowers E by less than this fraction.
    pub tolerance: f64,
    /// λ₀, the initial Marquardt damping.
    pub damping: f64,
    /// Damping increases tried per iteration before the level stops.
    pub retries: usize,
    /// λ's cap: a λ above it ends the level ([`Stop::DampingCap`]).
    pub max_damping: f64,
}

impl Default for GaussNewtonSettings {
    fn default() -> Self {
        GaussNewtonSettings {
            max_iterations: 12,
            cg_iterations: 40,
            cg_tolerance: 1e-3,
            tolerance: 1e-3,
            damping: 1e-2,
            retries: 6,
            max_damping: 1e10,
        }
    }
}

/// The terms of E at one state.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Energy {
    pub total: f64,
    /// ½ ‖r_data‖².
    pub data: f64,
    /// The prior's quadratic terms, with the linear priors' ½ Σ r² (camera centres, albedo
    /// smoothness: [`Problem::linear_prior_rows`]).
    pub prior: f64,
    /// The prior's normalising term (H + k) Σ log ℓ (0 when left out).
    pub normaliser: f64,
    pub fit: DataFit,
}

impl Energy {
    /// The same state's energy at noise σ `noise`: only the data term changes (½ Σ (I − y)²/σ²),
    /// so no view is rendered again.
    pub fn at_noise(&self, noise: f64) -> Energy {
        let data = self.fit.energy(noise);
        Energy {
            total: data + self.prior + self.normaliser,
            data,
            ..*self
        }
    }
}

/// One level's MAP problem.
pub struct Problem<'a> {
    /// This level's connectivity (depth = the level).
    pub mesh: &'a SemiRegularMesh,
    pub observations: &'a [Observation],
    pub image: ImageModel,
    pub prior: FractalPrior,
    /// σ of every vertex's normal detail (the adaptive model); `None`: the prior's σ.
    pub local_sigma: Option<&'a [f64]>,
    /// Whether E includes the prior's normalising term.
    pub normaliser: bool,
    pub unknowns: Unknowns,
    /// σ_C of the prior on estimated camera centres, C ~ N(C₀, σ_C² I) about the given ones
    /// (normalised units): it holds the similarity gauge that free centres and a free surface
    /// would leave. `None`: no such prior (what a fit without estimated centres,
    /// `unknowns.centres` = 0, has).
    pub centre_sigma: Option<f64>,
    /// σ_a of the albedo smoothness prior (per-vertex albedo only): each channel's difference
    /// across a mesh edge ~ N(0, σ_a²); `None`: no such prior.
    pub albedo_sigma: Option<f64>,
}

/// Why an iteration kept the state it started from: the level ends there, with its last good
/// state.
#[derive(Clone, Debug, PartialEq)]
pub enum Stop {
    /// Every damping tried raised E.
    NoDecrease,
    /// λ passed [`GaussNewtonSettings::max_damping`]: E rose at every step tried.
    DampingCap { damping: f64 },
    /// The gradient or the Gauss-Newton step is not finite (NaN or ∞ in the renderer's output
    /// or its derivatives).
    NonFinite { what: &'static str },
    /// The surface has no defined energy: every step tried (or, at the start of a level, the
    /// subdivided surface) is degenerate or renders to a non-finite image; `why` says which.
    Degenerate { why: String },
}

impl std::fmt::Display for Stop {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Stop::NoDecrease => write!(f, "no damping lowered the energy"),
            Stop::DampingCap { damping } => write!(
                f,
                "diverging: the energy rose at every step until the damping λ = {damping:e} \
                 passed its cap"
            ),
            Stop::NonFinite { what } => write!(f, "{what} is not finite (NaN or ∞)"),
            Stop::Degenerate { why } => write!(f, "degenerate surface: {why}"),
        }
    }
}

/// The outcome of one iteration.
#[derive(Clone, Debug)]
pub struct Iteration {
    pub state: FitState,
    pub energy: Energy,
    /// CG iterations over every solve tried.
    pub cg_iterations: usize,
    /// Why no step was taken (`state` is then the input state); `None`: a step lowered E.
    pub stop: Option<Stop>,
}

impl Iteration {
    /// Whether a step lowered E.
    pub fn accepted(&self) -> bool {
        self.stop.is_none()
    }

    fn stopped(state: &FitState, energy: &Energy, cg_iterations: usize, stop: Stop) -> Self {
        Iteration {
            state: state.clone(),
            energy: *energy,
            cg_iterations,
            stop: Some(stop),
        }
    }
}

impl Problem<'_> {
    pub fn faces(&self) -> &[[u32; 3]] {
        &self.mesh.faces[self.mesh.depth()]
    }

    /// The residuals of the Gaussian priors that are linear in the unknowns, each with its
    /// (constant) row: the estimated camera centres' (C − C₀)/σ_C and, with `albedo_sigma`, the
    /// per-vertex albedo's (a_i − a_j)/σ_a over every mesh edge (i, j) and channel.
    fn linear_prior_rows(&self, state: &FitState) -> Vec<(f64, Vec<(u32, f64)>)> {
        let mut out = Vec::new();
        if let Some(sigma) = self.centre_sigma {
            let views = state.cameras.iter().zip(self.observations).enumerate();
            for (view, (camera, obs)) in views {
                for k in 0..3 {
                    if let Some(u) = self.unknowns.centre(view, k) {
                        let shift = camera.pose.centre[k] - obs.camera.pose.centre[k];
                        out.push((shift / sigma, vec![(u, 1.0 / sigma)]));
                    }
                }
            }
        }
        if let (Some(sigma), AlbedoModel::Vertex) = (self.albedo_sigma, self.unknowns.albedo) {
            let mut edges: Vec<(u32, u32)> = self
                .faces()
                .iter()
                .flat_map(|&[a, b, c]| [(a, b), (b, c), (c, a)])
                .map(|(i, j)| (i.min(j), i.max(j)))
                .collect();
            edges.sort_unstable();
            edges.dedup();
            for (i, j) in edges {
                for c in 0..3 {
                    let (ai, aj) = (state.albedo[i as usize][c], state.albedo[j as usize][c]);
                    let row = vec![
                        (self.unknowns.albedo(i as usize, c), 1.0 / sigma),
                        (self.unknowns.albedo(j as usize, c), -1.0 / sigma),
                    ];
                    out.push(((ai - aj) / sigma, row));
                }
            }
        }
        out
    }

    /// E and its terms; an error when a term is undefined (a degenerate surface) or not finite.
    /// The prior comes first: it refuses non-finite positions and degenerate faces before
    /// anything is rendered. The prior term includes the linear priors' ½ Σ r²
    /// ([`Self::linear_prior_rows`]).
    pub fn energy(&self, state: &FitState) -> Result<Energy> {
        let (surface_prior, _) =
            self.prior
                .energy_and_gradient_local(self.mesh, &state.positions, self.local_sigma)?;
        let prior = surface_prior
            + 0.5
                * self
                    .linear_prior_rows(state)
                    .iter()
                    .map(|(r, _)| r * r)
                    .sum::<f64>();
        let normaliser = if self.normaliser {
            self.prior.log_normaliser(self.mesh, &state.positions)?.0
        } else {
            0.0
        };
        let fit = self.image.data_fit(self.faces(), state, self.observations);
        let data = fit.energy(self.image.noise);
        let total = data + prior + normaliser;
        if !total.is_finite() {
            return Err(Error::Invalid(format!(
                "fit: the energy is not finite (data {data:e}, prior {prior:e})"
            )));
        }
        Ok(Energy {
            total,
            data,
            prior,
            normaliser,
            fit,
        })
    }

    /// The linearised data and prior rows and the exact gradient ∇E at `state`.
    pub fn linearise(&self, state: &FitState) -> Result<(SparseRows, SparseRows, Vec<f64>)> {
        let (r_data, j_data) =
            self.image
                .linearise(self.faces(), state, self.observations, &self.unknowns);
        let (_, mut j_prior) = prior_rows(
            &self.prior,
            self.mesh,
            &state.positions,
            &self.unknowns,
            self.local_sigma,
        );
        let mut gradient = j_data.mul_transpose(&r_data);
        for (r, row) in self.linear_prior_rows(state) {
            for &(u, d) in &row {
                gradient[u as usize] += r * d;
            }
            j_prior.push_row(row);
        }
        let (_, prior_gradient) =
            self.prior
                .energy_and_gradient_local(self.mesh, &state.positions, self.local_sigma)?;
        let normaliser_gradient = if self.normaliser {
            Some(self.prior.log_normaliser(self.mesh, &state.positions)?.1)
        } else {
            None
        };
        for (v, g) in prior_gradient.iter().enumerate() {
            let n = normaliser_gradient
                .as_ref()
                .map_or(glam::DVec3::ZERO, |n| n[v]);
            for axis in 0..3 {
                gradient[self.unknowns.position(v, axis) as usize] += g[axis] + n[axis];
            }
        }
        Ok((j_data, j_prior, gradient))
    }

    /// One damped Gauss-Newton iteration from `state` (energy `energy`); `damping` is λ, updated.
    pub fn iterate(
        &self,
        state: &FitState,
        energy: &Energy,
        damping: &mut f64,
        settings: &GaussNewtonSettings,
    ) -> Result<Iteration> {
        let (j_data, j_prior, gradient) = self.linearise(state)?;
        if gradient.iter().any(|g| !g.is_finite()) {
            let stop = Stop::NonFinite {
                what: "the gradient ∇E",
            };
            return Ok(Iteration::stopped(state, energy, 0, stop));
        }
        let mut diagonal = j_data.column_squares();
        for (d, p) in diagonal.iter_mut().zip(j_prior.column_squares()) {
            *d += p;
        }
        let floor = 1e-9 * diagonal.iter().sum::<f64>() / diagonal.len().max(1) as f64;
        let d: Vec<f64> = diagonal
            .iter()
            .map(|&x| x.max(floor).max(f64::MIN_POSITIVE))
            .collect();
        let b: Vec<f64> = gradient.iter().map(|g| -g).collect();
        let mut cg_iterations = 0;
        // The error of the last candidate when every candidate so far was degenerate.
        let mut degenerate: Option<String> = None;
        for attempt in 0..=settings.retries {
            let lambda = *damping;
            if lambda > settings.max_damping {
                let stop = Stop::DampingCap { damping: lambda };
                return Ok(Iteration::stopped(state, energy, cg_iterations, stop));
            }
            let apply = |v: &[f64]| {
                let mut out = j_data.normal_mul(v);
                for (o, p) in out.iter_mut().zip(j_prior.normal_mul(v)) {
                    *o += p;
                }
                for ((o, &x), &di) in out.iter_mut().zip(v).zip(&d) {
                    *o += lambda * di * x;
                }
                out
            };
            let preconditioner: Vec<f64> = diagonal
                .iter()
                .zip(&d)
                .map(|(&a, &di)| a + lambda * di)
                .collect();
            let solution = conjugate_gradient(
                apply,
                &b,
                &preconditioner,
                settings.cg_iterations,
                settings.cg_tolerance,
            );
            cg_iterations += solution.iterations;
            if solution.x.iter().any(|x| !x.is_finite()) {
                let stop = Stop::NonFinite {
                    what: "the Gauss-Newton step",
                };
                return Ok(Iteration::stopped(state, energy, cg_iterations, stop));
            }
            let candidate = self.unknowns.apply(state, &solution.x);
            match self.energy(&candidate) {
                Ok(e) if e.total < energy.total => {
                    *damping = (lambda / 3.0).max(1e-9);
                    return Ok(Iteration {
                        state: candidate,
                        energy: e,
                        cg_iterations,
                        stop: None,
                    });
                }
                // A rise, or a step onto a degenerate surface: more damping.
                Ok(_) => degenerate = None,
                Err(why) if attempt == 0 || degenerate.is_some() => {
                    degenerate = Some(why.to_string())
                }
                Err(_) => {}
            }
            *damping = lambda * 4.0;
        }
        let stop = match degenerate {
            Some(why) => Stop::Degenerate { why },
            None => Stop::NoDecrease,
        };
        Ok(Iteration::stopped(state, energy, cg_iterations, stop))
    }
}
