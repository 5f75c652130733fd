//! The coarse-to-fine MAP fit: solve level j by Gauss-Newton (`gauss_newton.rs`), predict
//! level j + 1 (new vertices at their butterfly prediction, i.e. zero details), go on, up to
//! the finest level; then the uncertainty at the estimate (`uncertainty.rs`).
//!
//! The noise σ is given, or estimated: at the start of every level it is set to the RMS
//! residual over the object's pixels (an EM-like update; within a level it is fixed, so the
//! energies Gauss-Newton compares are of one function). The light direction is estimated by
//! alternating with the surface when asked (`calibrate_light`): it is part of the unknowns of
//! each Gauss-Newton step, a joint step of the alternation's two blocks.
//!
//! The prior's (H, σ_S) are given, or estimated by alternating with the surface
//! ([`PriorModel`]): at the start of every level after the first, the maximum-likelihood
//! (H, σ) of the details of the levels fitted so far ([`estimate_prior`]: σ² closed-form for
//! fixed H, then a 1-D search in H; H kept while those levels span too few scales) sets the
//! prior that level is solved with; within a level the prior is fixed (one function for
//! Gauss-Newton to lower). At the end the estimate from every level is reported. The details
//! at the start of the first level are the start's own (a sphere's are ~0), so nothing is
//! estimated there.

use std::time::Instant;

use glam::DVec3;

use super::gauss_newton::{Energy, GaussNewtonSettings, Problem, Stop};
use super::likelihood::{ImageModel, Observation};
use super::state::{AlbedoModel, FitRoot, FitState, Unknowns};
use super::uncertainty::{normal_sigma, ProbingSettings};
use crate::error::{Error, Result};
use crate::mesh::measure::vertex_normals;
use crate::mesh::prior::FractalPrior;
use crate::mesh::prior_estimate::{
    estimate_prior, normal_details, root_face_regions, EstimateSettings, PriorEstimate,
};
use crate::mesh::subdivision::SemiRegularMesh;
use crate::mesh::TriMesh;

/// How much longer a Gauss-Newton iteration of the next level is expected to take (4× the
/// faces; the derivative render's cost grows about as fast).
const LEVEL_COST: f64 = 4.0;

/// Smallest noise σ an estimate may give (a perfect fit would make the data weight infinite).
pub const MIN_NOISE: f64 = 1e-4;

/// How the prior's (H, σ_S) are set.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum PriorModel {
    /// As given (`--hurst`, `--sigma`).
    Given,
    /// One (H, σ) estimated from the fitted details at the start of every level after the
    /// first (`--estimate-prior`).
    Estimated,
    /// H and one σ per root face estimated likewise (`--prior adaptive`, the adaptive model of
    /// [`crate::mesh::prior_estimate`]).
    Adaptive,
}

/// Everything that sets up a fit.
#[derive(Clone, Debug)]
pub struct FitSettings {
    /// The root mesh: the icosahedron (closed objects) or a square grid (height fields).
    pub root: FitRoot,
    /// First and last subdivision level of the root (coarse to fine).
    pub levels: (usize, usize),
    pub albedo: AlbedoModel,
    pub calibrate_light: bool,
    /// Estimate every view's rotation.
    pub calibrate_cameras: bool,
    /// Estimate every view's optical centre, with this σ_C of the prior that holds the centres
    /// near the given ones (normalised units; [`Problem::centre_sigma`]); `None`: fixed.
    pub calibrate_centres: Option<f64>,
    /// σ_a of the albedo smoothness prior over the mesh edges (per-vertex albedo;
    /// [`Problem::albedo_sigma`]); `None`: none.
    pub albedo_smoothness: Option<f64>,
    /// The prior (its H and σ the starting values when estimated).
    pub prior: FractalPrior,
    pub prior_model: PriorModel,
    /// Whether E includes the prior's normalising term.
    pub normaliser: bool,
    /// Noise σ; `None` estimates it.
    pub noise: Option<f64>,
    /// PSF σ in pixels (0 = none).
    pub psf: f64,
    pub shadows: bool,
    pub solver: GaussNewtonSettings,
    /// Seconds the fit may take: it keeps its last state rather than start an iteration
    /// expected to end past them.
    pub time_limit: Option<f64>,
    /// `None`: no uncertainty.
    pub probing: Option<ProbingSettings>,
}

/// One row of the fit's log.
#[derive(Clone, Copy, Debug)]
pub struct LogRow {
    pub iteration: usize,
    pub seconds: f64,
    pub level: usize,
    pub energy: Energy,
    pub noise: f64,
    pub cg_iterations: usize,
    /// The prior's H and σ_S this level is solved with (σ_S pooled over the surface for the
    /// adaptive model).
    pub hurst: f64,
    pub sigma: f64,
}

/// The result of a fit.
#[derive(Clone, Debug)]
pub struct FitOutcome {
    /// The connectivity of the last level fitted.
    pub mesh: SemiRegularMesh,
    pub state: FitState,
    pub noise: f64,
    /// Posterior σ along the vertex normals (normalised units), when computed.
    pub sigma: Option<Vec<f64>>,
    /// The prior's parameters estimated at the start of each level (level, estimate) and, last,
    /// from every level of the result (level = the last fitted + 1); empty with
    /// [`PriorModel::Given`].
    pub estimates: Vec<(usize, PriorEstimate)>,
    /// The named stops (level, why) of levels that ended without converging.
    pub stops: Vec<(usize, Stop)>,
    /// Why a level or the fit stopped early (time limit, no decrease), if it did.
    pub notes: Vec<String>,
    pub seconds: f64,
}

/// Fits the surface to `observations` from `start` (its positions those of level
/// `settings.levels.0`), calling `on_step` after every accepted iteration.
pub fn fit_surface(
    observations: &[Observation],
    start: FitState,
    settings: &FitSettings,
    mut on_step: impl FnMut(&LogRow, &FitState, &SemiRegularMesh),
) -> Result<FitOutcome> {
    let clock = Instant::now();
    let (first, last) = settings.levels;
    if first > last {
        return Err(Error::Invalid(format!(
            "fit: levels {first}..{last}: the first level is above the last"
        )));
    }
    if settings.prior.tau.is_nan() || settings.prior.tau <= 0.0 {
        return Err(Error::Invalid(
            "fit: the parallel prior τ must be > 0 (it keeps the mesh regular)".into(),
        ));
    }
    if settings.calibrate_light && observations.iter().any(|o| o.light_direction.is_some()) {
        return Err(Error::Invalid(
            "fit: the light is fixed in the camera frame (one direction per view): it cannot be \
             calibrated as one world light"
                .into(),
        ));
    }
    for (what, sigma) in [
        ("the camera centres' prior σ_C", settings.calibrate_centres),
        ("the albedo smoothness σ_a", settings.albedo_smoothness),
    ] {
        if let Some(sigma) = sigma.filter(|s| !(*s > 0.0 && s.is_finite())) {
            return Err(Error::Invalid(format!(
                "fit: {what} must be a positive number (got {sigma})"
            )));
        }
    }
    let meshes = settings.root.level_meshes(last);
    if start.positions.len() != meshes[first].vertex_count() {
        return Err(Error::Invalid(format!(
            "fit: the start has {} vertices, level {first} has {}",
            start.positions.len(),
            meshes[first].vertex_count()
        )));
    }
    let mut state = start;
    let mut notes = Vec::new();
    let mut iteration = 0;
    let mut noise = settings.noise.unwrap_or(1.0);
    let mut fitted_level = first;
    let mut last_iteration: Option<f64> = None;
    let mut prior = settings.prior;
    let mut local_sigma: Option<Vec<f64>> = None;
    let mut estimates = Vec::new();
    let regions = root_face_regions(&meshes[last]);
    let estimate = |mesh: &SemiRegularMesh, positions: &[DVec3], levels: usize, hurst: f64| {
        let adaptive = settings.prior_model == PriorModel::Adaptive;
        estimate_prior(
            &normal_details(mesh, positions, levels),
            adaptive.then_some((regions.as_slice(), meshes[0].faces[0].len())),
            hurst,
            &EstimateSettings::default(),
        )
    };
    let mut stops = Vec::new();
    'levels: for (level, level_mesh) in meshes.iter().enumerate().skip(first) {
        // What the fit falls back to when this level cannot start.
        let kept = (state.clone(), prior, local_sigma.clone());
        if level > first {
            state = state.subdivided(&level_mesh.levels[level - 1]);
            if settings.prior_model != PriorModel::Given {
                if let Some(e) = estimate(level_mesh, &state.positions, level - 1, prior.hurst) {
                    prior.hurst = e.hurst;
                    prior.sigma = e.sigma;
                    local_sigma = e.region_sigma.as_ref().map(|r| {
                        regions[..level_mesh.vertex_count()]
                            .iter()
                            .map(|&g| r[g])
                            .collect()
                    });
                    estimates.push((level, e));
                }
            }
        }
        let mut problem = problem(
            level_mesh,
            observations,
            settings,
            noise,
            prior,
            local_sigma.as_deref(),
        );
        let mut energy = match problem.energy(&state) {
            Ok(e) => e,
            Err(why) if level > first => {
                let stop = Stop::Degenerate {
                    why: why.to_string(),
                };
                notes.push(format!(
                    "level {level}: {stop}; the fit ends with level {}",
                    level - 1
                ));
                stops.push((level, stop));
                (state, prior, local_sigma) = kept;
                break 'levels;
            }
            Err(why) => {
                return Err(Error::Invalid(format!(
                    "fit: the starting surface (level {level}) has no defined energy: {why}"
                )))
            }
        };
        fitted_level = level;
        if settings.noise.is_none() {
            noise = energy.fit.object_rms().max(MIN_NOISE);
            problem.image.noise = noise;
            energy = energy.at_noise(noise);
        }
        let mut damping = settings.solver.damping;
        let row = |iteration, energy, cg_iterations| LogRow {
            iteration,
            seconds: clock.elapsed().as_secs_f64(),
            level,
            energy,
            noise,
            cg_iterations,
            hurst: prior.hurst,
            sigma: prior.sigma,
        };
        on_step(&row(iteration, energy, 0), &state, level_mesh);
        for k in 0..settings.solver.max_iterations {
            if let Some(limit) = settings.time_limit {
                // The next iteration is expected to take as long as the last one, or, first of
                // a level, LEVEL_COST times the last of the level before (4× the faces).
                let expected =
                    last_iteration.map_or(0.0, |s| if k == 0 { LEVEL_COST * s } else { s });
                let now = clock.elapsed().as_secs_f64();
                if now + expected > limit {
                    notes.push(format!(
                        "time limit {limit} s: stopped at level {level} after {now:.1} s (the next iteration would take ~{expected:.1} s)"
                    ));
                    break 'levels;
                }
            }
            let began = clock.elapsed().as_secs_f64();
            let step = problem.iterate(&state, &energy, &mut damping, &settings.solver)?;
            last_iteration = Some(clock.elapsed().as_secs_f64() - began);
            if let Some(stop) = step.stop {
                // No decrease ends the level; divergence, a non-finite render or a collapse
                // ends the fit, both with the last state that lowered E.
                let ends_fit = stop != Stop::NoDecrease;
                notes.push(format!(
                    "level {level}: {stop} after iteration {iteration}; the {} ends at its last \
                     improvement",
                    if ends_fit { "fit" } else { "level" }
                ));
                stops.push((level, stop));
                if ends_fit {
                    break 'levels;
                }
                break;
            }
            iteration += 1;
            let decrease =
                (energy.total - step.energy.total) / energy.total.abs().max(f64::MIN_POSITIVE);
            state = step.state;
            energy = step.energy;
            on_step(
                &row(iteration, energy, step.cg_iterations),
                &state,
                level_mesh,
            );
            if decrease < settings.solver.tolerance {
                break;
            }
        }
    }
    let mesh = meshes[fitted_level].clone();
    if settings.prior_model != PriorModel::Given {
        if let Some(e) = estimate(&mesh, &state.positions, fitted_level, prior.hurst) {
            estimates.push((fitted_level + 1, e));
        }
    }
    let sigma = match settings.probing {
        Some(probing) => {
            let problem = problem(
                &mesh,
                observations,
                settings,
                noise,
                prior,
                local_sigma.as_deref(),
            );
            let (j_data, j_prior, _) = problem.linearise(&state)?;
            let faces = problem.faces();
            let normals = vertex_normals(&TriMesh::new(state.positions.clone(), faces.to_vec()));
            Some(normal_sigma(
                &[&j_data, &j_prior],
                &problem.unknowns,
                faces,
                &normals,
                &probing,
            ))
        }
        None => None,
    };
    Ok(FitOutcome {
        mesh,
        state,
        noise,
        sigma,
        estimates,
        stops,
        notes,
        seconds: clock.elapsed().as_secs_f64(),
    })
}

/// The MAP problem of one level at noise σ with `prior` (σ per vertex `local_sigma`).
fn problem<'a>(
    mesh: &'a SemiRegularMesh,
    observations: &'a [Observation],
    settings: &FitSettings,
    noise: f64,
    prior: FractalPrior,
    local_sigma: Option<&'a [f64]>,
) -> Problem<'a> {
    Problem {
        mesh,
        observations,
        image: ImageModel {
            noise,
            psf: settings.psf,
            shadows: settings.shadows,
        },
        prior,
        local_sigma,
        normaliser: settings.normaliser,
        unknowns: Unknowns {
            vertices: mesh.vertex_count(),
            albedo: settings.albedo,
            light: settings.calibrate_light,
            cameras: if settings.calibrate_cameras {
                observations.len()
            } else {
                0
            },
            centres: if settings.calibrate_centres.is_some() {
                observations.len()
            } else {
                0
            },
        },
        centre_sigma: settings.calibrate_centres,
        albedo_sigma: settings.albedo_smoothness,
    }
}

/// A state with the given positions, one albedo, the light and the observations' cameras.
pub fn initial_state(
    positions: Vec<DVec3>,
    albedo: [f64; 3],
    light: crate::raster::Light,
    observations: &[Observation],
) -> FitState {
    FitState {
        cameras: observations.iter().map(|o| o.camera).collect(),
        albedo: vec![albedo; positions.len()],
        positions,
        light: crate::raster::Light {
            direction: light.direction.normalize(),
            ..light
        },
    }
}
