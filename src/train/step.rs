//! One training step's forward pass (IDR's `IDRNetwork.forward` in training, with its loss):
//! 1. loss points of the sampled rays by gradient-free tracing ([`ray_points`]);
//! 2. f(x; θ) at the surface points S (hit ∩ GT mask);
//! 3. the differentiable surface points x̂ (implicit intersection) on S;
//! 4. f and ∇ₓf ([`crate::field::sdf::SdfNetwork::forward_with_gradient`]) at x̂, at uniform
//!    samples of [−r, r]³ and at the other rays' points — the normals n fed to the appearance
//!    network, the Eikonal points, and f at the mask-loss points;
//! 5. rgb = M(x̂, n, z, −v) and the loss terms of [`super::loss`].
//!
//! Deviations from IDR, for fewer network passes: the Eikonal term at surface rays uses x̂
//! (which equals the traced point in value) instead of a detached copy, so it also carries the
//! (second-order small) gradient through x̂(θ); the mask loss takes f at the other rays' points
//! from the pass of step 4 (the same points; IDR evaluates them twice), except when the rays
//! depend on refined poses — then they get a pass of their own, so that the Eikonal points stay
//! constants as in IDR.

use burn::tensor::{Device, Element, Int, Tensor, TensorData};
use glam::DVec3;
use rand::rngs::StdRng;
use rand::Rng;

use super::loss::{eikonal_loss, mask_loss, rgb_loss};
use super::sampling::PixelBatch;
use crate::config::RunConfig;
use crate::field::inference::SdfInference;
use crate::field::model::IdrModel;
use crate::trace::intersection::differentiable_points;
use crate::trace::ray_points::{ray_points, RayPoint};

/// Which loss terms this run uses (the config's switches, with the mask loss off for scenes
/// without masks).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LossSwitches {
    pub rgb: bool,
    pub mask: bool,
    pub eikonal: bool,
}

/// The loss of one step: the weighted total (for backward) and each term.
pub struct StepLoss {
    pub total: Tensor<1>,
    /// (name, unweighted value) of each term present.
    pub terms: Vec<(&'static str, Tensor<1>)>,
    /// Rays in S (hit by the network and inside the GT mask).
    pub surface_rays: usize,
    /// Wall-clock seconds of the gradient-free tracing (step 1).
    pub trace_seconds: f64,
    /// Points the tracing evaluated f at.
    pub trace_points: usize,
}

/// An N × cols tensor from f32 or f64 values (stored in the device's float type).
pub fn tensor_from<E: Element>(values: Vec<E>, cols: usize, device: &Device) -> Tensor<2> {
    let n = values.len() / cols.max(1);
    Tensor::<2>::from_data(TensorData::new(values, [n, cols]), device)
}

/// Points as rows (f64: an f64 device keeps them exact; f32 devices round once).
pub fn point_values(points: &[DVec3]) -> Vec<f64> {
    points.iter().flat_map(|p| p.to_array()).collect()
}

/// The rays of a batch as tensors (N × 3 each): constants, or functions of the pose
/// corrections when cameras are refined ([`super::cameras`]).
pub struct RayTensors {
    pub origins: Tensor<2>,
    pub dirs: Tensor<2>,
    /// Whether they are functions of the pose corrections (not constants).
    pub pose_dependent: bool,
}

impl RayTensors {
    /// The batch's rays as constants.
    pub fn constant(batch: &PixelBatch, device: &Device) -> Self {
        RayTensors {
            origins: tensor_from(point_values(&batch.origins), 3, device),
            dirs: tensor_from(point_values(&batch.dirs), 3, device),
            pose_dependent: false,
        }
    }
}

/// Rows `rows` of `t`.
fn rows_of(t: &Tensor<2>, rows: &[usize], device: &Device) -> Tensor<2> {
    let index: Vec<i64> = rows.iter().map(|&i| i as i64).collect();
    let n = index.len();
    t.clone().select(
        0,
        Tensor::<1, Int>::from_data(TensorData::new(index, [n]), device),
    )
}

/// The forward pass and loss of one step on `batch` (its rays as `rays`).
#[allow(clippy::too_many_arguments)]
pub fn step_loss(
    model: &IdrModel,
    batch: &PixelBatch,
    rays: RayTensors,
    config: &RunConfig,
    switches: LossSwitches,
    alpha: f64,
    rng: &mut StdRng,
    device: &Device,
) -> StepLoss {
    let trace_start = std::time::Instant::now();
    let inference = SdfInference::from_network(&model.sdf);
    let trace_points = std::cell::Cell::new(0);
    let sdf = |p: &[DVec3]| {
        trace_points.set(trace_points.get() + p.len());
        inference.sdf(p)
    };
    let points = ray_points(
        &sdf,
        &batch.origins,
        &batch.dirs,
        &batch.mask,
        &config.ray_tracer,
    );
    let trace_seconds = trace_start.elapsed().as_secs_f64();
    let mut loss = loss_at_points(
        model, &inference, batch, rays, &points, config, switches, alpha, rng, device,
    );
    loss.trace_seconds = trace_seconds;
    loss.trace_points = trace_points.get();
    loss
}

/// Steps 2–5 of the module doc for traced `points` (one per ray of `batch`); `inference` is the
/// f32 copy of `model.sdf` that gives ∇ₓf at the traced surface points.
#[allow(clippy::too_many_arguments)]
pub fn loss_at_points(
    model: &IdrModel,
    inference: &SdfInference,
    batch: &PixelBatch,
    rays: RayTensors,
    points: &[RayPoint],
    config: &RunConfig,
    switches: LossSwitches,
    alpha: f64,
    rng: &mut StdRng,
    device: &Device,
) -> StepLoss {
    let n = batch.origins.len();
    let (surface, rest): (Vec<usize>, Vec<usize>) =
        (0..n).partition(|&i| points[i].hit && batch.mask[i]);
    let point = |i: usize| batch.origins[i] + points[i].t * batch.dirs[i];
    let x_surface: Vec<DVec3> = surface.iter().map(|&i| point(i)).collect();
    let x_rest: Vec<DVec3> = rest.iter().map(|&i| point(i)).collect();
    let (m, k) = (surface.len(), rest.len());
    let mut terms = Vec::new();
    let depths = |idx: &[usize]| {
        tensor_from(
            idx.iter().map(|&i| points[i].t).collect::<Vec<f64>>(),
            1,
            device,
        )
    };
    // c, v and x = c + t v (t detached, as IDR's traced points) at S and at the other rays.
    let (c_surface, v_surface) = (
        rows_of(&rays.origins, &surface, device),
        rows_of(&rays.dirs, &surface, device),
    );
    let t_surface = depths(&surface);
    let along = |c: Tensor<2>, v: Tensor<2>, t: Tensor<2>| c.add(v.mul(t));

    // f(x; θ) at S, and at the mask-loss points unless the ∇ₓf pass below gives it: it
    // evaluates the same points when the Eikonal term is on, and they are constants unless the
    // rays depend on the poses (IDR's Eikonal points carry no pose gradient).
    let use_mask = switches.mask && k > 0;
    let mask_from_gradient_pass = switches.eikonal && !rays.pose_dependent;
    let mut sdf_points = Vec::new();
    if m > 0 {
        sdf_points.push(along(
            c_surface.clone(),
            v_surface.clone(),
            t_surface.clone(),
        ));
    }
    if use_mask && !mask_from_gradient_pass {
        sdf_points.push(along(
            rows_of(&rays.origins, &rest, device),
            rows_of(&rays.dirs, &rest, device),
            depths(&rest),
        ));
    }
    let sdf_all =
        (!sdf_points.is_empty()).then(|| model.sdf.forward(Tensor::cat(sdf_points, 0)).sdf);

    // x̂ on S, then f and ∇ₓf at [x̂, uniform samples, other rays' points].
    let x_hat = (m > 0).then(|| {
        let grad0 = inference.evaluate(&x_surface, false, true).gradient;
        differentiable_points(
            sdf_all.clone().expect("points").narrow(0, 0, m),
            tensor_from(grad0.into_iter().flatten().collect(), 3, device),
            c_surface,
            v_surface.clone(),
            t_surface,
            config.ray_tracer.grazing_guard,
        )
    });
    let r = config.ray_tracer.bounding_sphere as f32;
    let n_uniform = if switches.eikonal {
        ((n as f64) * config.loss.eikonal_uniform_fraction).round() as usize
    } else {
        0
    };
    let uniform: Vec<f32> = (0..3 * n_uniform)
        .map(|_| rng.random_range(-r..r))
        .collect();
    let mut parts: Vec<Tensor<2>> = x_hat.iter().cloned().collect();
    if switches.eikonal {
        parts.push(tensor_from(uniform, 3, device));
        if k > 0 {
            parts.push(tensor_from(point_values(&x_rest), 3, device));
        }
    }
    let rows: usize = parts.iter().map(|p| p.dims()[0]).sum();
    let out = (rows > 0).then(|| model.sdf.forward_with_gradient(Tensor::cat(parts, 0)));
    if use_mask {
        let f_rest = if mask_from_gradient_pass {
            out.as_ref()
                .expect("rest points")
                .sdf
                .clone()
                .narrow(0, m + n_uniform, k)
        } else {
            sdf_all.clone().expect("points").narrow(0, m, k)
        };
        let gt: Vec<f32> = rest
            .iter()
            .map(|&i| f32::from(u8::from(batch.mask[i])))
            .collect();
        terms.push((
            "mask",
            mask_loss(f_rest, tensor_from(gt, 1, device), alpha, n),
        ));
    }
    if let Some(out) = out {
        let gradient = out.gradient.expect("∇f");
        if switches.eikonal {
            terms.push(("eikonal", eikonal_loss(gradient.clone())));
        }
        if let (Some(x_hat), true) = (x_hat, switches.rgb) {
            let normals = gradient.narrow(0, 0, m);
            let feature = out.feature.narrow(0, 0, m);
            let view = v_surface.neg();
            let rgb = model.appearance.forward(x_hat, normals, feature, view);
            let gt: Vec<f32> = surface.iter().flat_map(|&i| batch.rgb[i]).collect();
            let gt = tensor_from(gt, 3, device);
            terms.push(("rgb", rgb_loss(rgb, gt, n)));
        }
    }
    let weight = |name: &str| match name {
        "rgb" => config.loss.rgb_weight,
        "mask" => config.loss.mask_weight,
        _ => config.loss.eikonal_weight,
    };
    let total = terms
        .iter()
        .map(|(name, t)| t.clone().mul_scalar(weight(name)))
        .reduce(|a, b| a.add(b))
        .unwrap_or_else(|| Tensor::<1>::zeros([1], device));
    StepLoss {
        total,
        terms,
        surface_rays: m,
        trace_seconds: 0.0,
        trace_points: 0,
    }
}
