//! The pre-fit of the SDF network to a closed surface (DeepSDF-style regression, with IGR's
//! Eikonal term): samples x with their signed distances d(x) to the surface
//! ([`crate::mesh::signed_distance`]) — surface points displaced by N(0, σ²) and uniform points
//! of the bounding sphere, drawn once into a pool — and Adam steps on
//!   L(θ) = mean_B |f(x; θ) − d(x)| + w_eik · mean_B (‖∇ₓf(x; θ)‖ − 1)²
//! over batches B of the pool, for a bounded number of steps and seconds (`[init]` of the
//! config). Every `check_every` steps the mean |f − d| over held-out near-surface samples is
//! measured; below the tolerance the pre-fit ends. The optimiser state is the pre-fit's own:
//! training starts with a fresh Adam, as from IDR's sphere.

use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use burn::optim::{GradientsParams, ModuleOptimizer};
use burn::tensor::Device;
use glam::DVec3;
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use rand_distr::{Distribution, Normal};

use super::loss::eikonal_loss;
use crate::config::RunConfig;
use crate::field::inference::SdfInference;
use crate::field::sdf::SdfNetwork;
use crate::field::tensor::{point_values, tensor_from};
use crate::mesh::sampling::sample_surface;
use crate::mesh::signed_distance::SignedDistance;
use crate::mesh::TriMesh;

/// What a pre-fit did.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PrefitReport {
    pub steps: usize,
    pub seconds: f64,
    /// Mean |f − d| over the held-out samples near the surface (what the tolerance bounds) and
    /// uniform in the bounding sphere, at the end.
    pub mean_error_near: f64,
    pub mean_error_uniform: f64,
    /// Whether `mean_error_near` fell below `init.tolerance`.
    pub reached: bool,
}

/// Points with their signed distances.
struct Samples {
    points: Vec<DVec3>,
    distances: Vec<f64>,
}

impl Samples {
    fn new(points: Vec<DVec3>, distance: &SignedDistance) -> Self {
        Samples {
            distances: distance.distances(&points),
            points,
        }
    }

    /// Mean |f − d| of `net` over the samples.
    fn mean_error(&self, net: &SdfInference) -> f64 {
        let f = net.sdf(&self.points);
        f.iter()
            .zip(&self.distances)
            .map(|(f, d)| (f - d).abs())
            .sum::<f64>()
            / self.points.len().max(1) as f64
    }
}

/// `count` surface points of `mesh` displaced along N(0, σ²) in each axis, σ cycling through
/// `sigmas`.
fn near_surface(mesh: &TriMesh, count: usize, sigmas: &[f64], rng: &mut StdRng) -> Vec<DVec3> {
    let normals: Vec<Normal<f64>> = sigmas
        .iter()
        .map(|&s| Normal::new(0.0, s).expect("validated σ > 0"))
        .collect();
    sample_surface(mesh, count, rng.random())
        .into_iter()
        .enumerate()
        .map(|(k, p)| {
            let normal = &normals[k % normals.len()];
            p + DVec3::new(normal.sample(rng), normal.sample(rng), normal.sample(rng))
        })
        .collect()
}

/// `count` uniform points of the ball of radius `radius` (rejection from its cube).
fn uniform_in_ball(count: usize, radius: f64, rng: &mut StdRng) -> Vec<DVec3> {
    let mut points = Vec::with_capacity(count);
    while points.len() < count {
        let p = DVec3::new(
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
        );
        if p.length_squared() <= 1.0 {
            points.push(p * radius);
        }
    }
    points
}

/// Pre-fits `sdf` to the signed distance of `surface` (closed, normalised space) as the
/// config's `[init]` says; stops early when `stop` is set. Returns the fitted network.
pub fn prefit(
    mut sdf: SdfNetwork,
    surface: &TriMesh,
    config: &RunConfig,
    stop: &AtomicBool,
    device: &Device,
) -> (SdfNetwork, PrefitReport) {
    let start = Instant::now();
    let init = &config.init;
    let radius = config.ray_tracer.bounding_sphere;
    let distance = SignedDistance::new(surface);
    let mut rng = StdRng::seed_from_u64(config.train.seed ^ 0x5EED_1417);
    let near_count = (init.sample_pool as f64 * init.surface_fraction).round() as usize;
    let mut pool_points = near_surface(surface, near_count, &init.surface_sigmas, &mut rng);
    pool_points.extend(uniform_in_ball(
        init.sample_pool - near_count,
        radius,
        &mut rng,
    ));
    let pool = Samples::new(pool_points, &distance);
    let near = Samples::new(
        near_surface(
            surface,
            init.validation_points,
            &init.surface_sigmas,
            &mut rng,
        ),
        &distance,
    );
    let uniform = Samples::new(
        uniform_in_ball(init.validation_points, radius, &mut rng),
        &distance,
    );
    let mut optimizer: ModuleOptimizer = config.train.adam().init();
    let mut error = near.mean_error(&SdfInference::from_network(&sdf));
    let mut steps = 0;
    while error >= init.tolerance
        && steps < init.prefit_steps
        && start.elapsed().as_secs_f64() < init.prefit_seconds
        && !stop.load(Ordering::Relaxed)
    {
        let batch: Vec<usize> = (0..init.prefit_points)
            .map(|_| rng.random_range(0..pool.points.len()))
            .collect();
        let x: Vec<DVec3> = batch.iter().map(|&i| pool.points[i]).collect();
        let d: Vec<f64> = batch.iter().map(|&i| pool.distances[i]).collect();
        let out = sdf.forward_with_gradient(tensor_from(point_values(&x), 3, device));
        let regression = out.sdf.sub(tensor_from(d, 1, device)).abs().mean();
        let eikonal = eikonal_loss(out.gradient.expect("asked for ∇ₓf"), batch.len());
        let loss = regression.add(eikonal.mul_scalar(init.eikonal_weight));
        if !loss.clone().into_scalar::<f64>().is_finite() {
            // Keep the last finite weights; training's own guard takes over from here.
            break;
        }
        let grads = GradientsParams::from_grads(loss.backward(), &sdf);
        sdf = optimizer.step(init.learning_rate, sdf, grads);
        steps += 1;
        if steps % init.check_every == 0 || steps == init.prefit_steps {
            error = near.mean_error(&SdfInference::from_network(&sdf));
        }
    }
    let fitted = SdfInference::from_network(&sdf);
    let mean_error_near = near.mean_error(&fitted);
    let report = PrefitReport {
        steps,
        seconds: start.elapsed().as_secs_f64(),
        mean_error_near,
        mean_error_uniform: uniform.mean_error(&fitted),
        reached: mean_error_near < init.tolerance,
    };
    (sdf, report)
}
