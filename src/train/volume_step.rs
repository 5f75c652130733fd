//! One training step's forward pass with NeuS's volume rendering instead of IDR's surface
//! rendering (for scenes without masks: the weights carve the background from the colours
//! alone):
//! 1. the samples of every ray by [`crate::render::volume::sample_rays`] on the gradient-free
//!    f32 copy of the SDF network (coarse + up-sampled, no gradient);
//! 2. f, z and ∇ₓf at the final samples x = c + t v (functions of the poses when cameras are
//!    refined) and at uniform Eikonal points of [−r, r]³, in one
//!    [`crate::field::sdf::SdfNetwork::forward_with_gradient`] pass (with
//!    `sdf.hashgrid.numerical_eikonal` the Eikonal term's ∇ₓf at the same points by central
//!    differences, [`crate::field::sdf::SdfNetwork::central_differences`]: 6 more evaluations
//!    of f per point; with the curvature term its Δf by the same stencil, 7 more per point
//!    whichever ∇ₓf the Eikonal term takes, one pass for both);
//! 3. the colour of each sample M(x, ∇ₓf, z, −v), composited with NeuS's weights and the
//!    background ([`crate::render::volume::composite`]): the learned constant colour, or
//!    NeRF++'s field composited at each ray's samples beyond the sphere
//!    ([`crate::render::volume::background_colour`]); a ray that misses the bounding sphere
//!    sees the background;
//! 4. the loss: L1 rgb over all rays (as [`super::loss::rgb_loss`]) + w_eik · the Eikonal term
//!    over the samples and the uniform points (+ w_sp · SparseNeuS's sparseness term over the
//!    uniform points, [`super::loss::sparseness_loss`]; + w_curv · the curvature term over the
//!    Eikonal points, [`super::loss::curvature_loss`]). No mask term: the volume renderer is
//!    what runs without masks.
//!
//! Steps 2–4 and the backward pass run in `train.parallel_parts` parts ([`super::parallel`]),
//! each on a share of the rays that cross the sphere (the first part also on those that miss
//! it) and of the uniform points, divided by the whole batch's counts.

use burn::tensor::{Device, Tensor};
use rand::rngs::StdRng;

use super::loss::{eikonal_loss, rgb_loss, sparseness_loss, LossTerm};
use super::parallel::{parts_gradients, shares};
use super::sampling::PixelBatch;
use super::step::{
    batch_weights, central_differences_use, ray_tensors, uniform_points, weighted_total,
    CountedSdf, LossSwitches, LossTotals, RayTensors, StepCameras, StepGradients, StepLoss,
};
use crate::config::RunConfig;
use crate::field::model::IdrModel;
use crate::field::tensor::{rows_of, tensor_from};
use crate::render::volume::{
    composite, field_background, outside_ray_samples, sample_points, sample_rays, RaySamples,
};

/// The forward pass, loss and gradients of one volume-rendered step on `batch` (drawn from view
/// `cameras.view` when cameras are refined), at NeuS's cos-anneal ratio `cos_anneal_ratio`.
#[allow(clippy::too_many_arguments)]
pub fn volume_step_gradients(
    model: &IdrModel,
    batch: &PixelBatch,
    cameras: Option<StepCameras>,
    config: &RunConfig,
    switches: LossSwitches,
    cos_anneal_ratio: f64,
    rng: &mut StdRng,
    device: &Device,
) -> StepGradients {
    let n = batch.origins.len();
    let radius = config.ray_tracer.bounding_sphere;
    let sample_start = std::time::Instant::now();
    let counted = CountedSdf::new(model, None);
    let samples = sample_rays(
        &|p| counted.sdf(p),
        &batch.origins,
        &batch.dirs,
        radius,
        &config.volume,
        rng,
    );
    let outside = model.background.as_ref().map(|_| {
        outside_ray_samples(
            &batch.origins,
            &batch.dirs,
            radius,
            config.volume.background_field.samples,
            config.volume.perturb,
            rng,
        )
    });
    let trace_seconds = sample_start.elapsed().as_secs_f64();
    let (r, k) = (samples.rays.len(), samples.per_ray);
    let uniform = uniform_points(n, config, switches, rng);
    let eikonal_points = r * k + uniform.len() / 3;
    let totals = LossTotals {
        pixels: n,
        eikonal_points,
        uniform_points: uniform.len() / 3,
        curvature_points: eikonal_points,
    };
    let mut inside = vec![false; n];
    samples.rays.iter().for_each(|&i| inside[i] = true);
    let missing: Vec<usize> = (0..n).filter(|&i| !inside[i]).collect();
    let shares = shares(r, uniform.len() / 3, config.train.parallel_parts);
    let view = cameras.map(|c| c.view);
    let gradients = parts_gradients(
        model,
        cameras.map(|c| c.refinement),
        shares.len(),
        |p, model, cameras| {
            let share = VolumeShare {
                samples: &samples,
                outside: outside.as_ref(),
                crossing: shares[p].rays.clone(),
                missing: if p == 0 { &missing } else { &[] },
                uniform: shares[p].coordinates(&uniform),
                totals,
            };
            let rays = ray_tensors(cameras.zip(view), batch, device);
            volume_loss(
                model,
                batch,
                rays,
                share,
                config,
                switches,
                cos_anneal_ratio,
                device,
            )
        },
    );
    StepGradients {
        gradients,
        trace_seconds,
        trace_points: counted.evaluations(),
        drifted_points: 0,
    }
}

/// A part of a volume-rendered batch: the crossing rays `samples.rays[crossing]` with their
/// samples, the rays that miss the sphere, the uniform Eikonal points, and the batch's counts;
/// with the background field, every ray's samples beyond the sphere (`outside`).
struct VolumeShare<'a> {
    samples: &'a RaySamples,
    outside: Option<&'a RaySamples>,
    crossing: std::ops::Range<usize>,
    missing: &'a [usize],
    uniform: &'a [f32],
    totals: LossTotals,
}

/// Steps 2–4 of the module doc for `share` of `batch` (its rays as `rays`).
#[allow(clippy::too_many_arguments)]
fn volume_loss(
    model: &IdrModel,
    batch: &PixelBatch,
    rays: RayTensors,
    share: VolumeShare,
    config: &RunConfig,
    switches: LossSwitches,
    cos_anneal_ratio: f64,
    device: &Device,
) -> StepLoss {
    let k = share.samples.per_ray;
    let range = share.crossing.clone();
    let crossing_rays = &share.samples.rays[range.clone()];
    let r = crossing_rays.len();
    let sample_rows = k * range.start..k * range.end;
    let mut parts = Vec::new();
    let crossing = (r > 0).then(|| {
        let c = rows_of(&rays.origins, crossing_rays, device);
        let v = rows_of(&rays.dirs, crossing_rays, device);
        let t = tensor_from(
            share.samples.depths[sample_rows.clone()].to_vec(),
            k,
            device,
        );
        let (x, v_samples) = sample_points(c, v, t);
        parts.push(x.clone());
        (x, v_samples)
    });
    if !share.uniform.is_empty() {
        parts.push(tensor_from(share.uniform.to_vec(), 3, device));
    }
    let mut terms = Vec::new();
    // The backgrounds of the crossing rays, then of the missing ones.
    let order: Vec<usize> = crossing_rays.iter().chain(share.missing).copied().collect();
    let background = (switches.rgb && !order.is_empty())
        .then(|| ray_backgrounds(model, config, &rays, share.outside, &order, device));
    let mut crossing_colour = None;
    if !parts.is_empty() {
        // All the points, for central differences only (the pass takes them in parts).
        let differences = central_differences_use(model, config, switches);
        let x_all = differences.map(|_| Tensor::cat(parts.clone(), 0));
        // Each part encoded apart: the uniform points are constants even when refined poses
        // make the ray samples tracked.
        let out = model.sdf.forward_with_gradient_of_parts(parts);
        let gradient = out.gradient.expect("∇f");
        // The pass's analytic ∇ₓf for the Eikonal term, or the numerical one
        // (sdf.hashgrid.numerical_eikonal), with the curvature term's Δf.
        if switches.eikonal && !differences.is_some_and(|d| d.eikonal) {
            terms.push((
                LossTerm::Eikonal,
                eikonal_loss(gradient.clone(), share.totals.eikonal_points),
            ));
        }
        if let (Some(differences), Some(x_all)) = (differences, x_all) {
            let rows = x_all.dims()[0];
            terms.extend(differences.terms(model, x_all, rows, share.totals));
        }
        if switches.sparseness && !share.uniform.is_empty() {
            let rows = out.sdf.dims()[0];
            terms.push((
                LossTerm::Sparseness,
                sparseness_loss(
                    out.sdf.clone().narrow(0, r * k, rows - r * k),
                    config.loss.sparseness_scale * config.ray_tracer.bounding_sphere,
                    share.totals.uniform_points,
                ),
            ));
        }
        if let (Some((x, v)), Some(background)) = (crossing, &background) {
            let normals = gradient.narrow(0, 0, r * k);
            let cos = normals.clone().mul(v.clone()).sum_dim(1).reshape([r, k]);
            let feature = out.feature.narrow(0, 0, r * k);
            let colours = model
                .appearance
                .forward(x, normals, feature, v.neg())
                .reshape([r, k, 3]);
            let rendered = composite(
                out.sdf.narrow(0, 0, r * k).reshape([r, k]),
                cos,
                tensor_from(share.samples.dists[sample_rows].to_vec(), k, device),
                model.volume.sharpness(config.volume.variance_scale),
                cos_anneal_ratio,
                colours,
                background.clone().narrow(0, 0, r),
            );
            crossing_colour = Some(rendered.colour);
        }
    }
    if let Some(background) = background {
        // The crossing rays' composites, then the missing rays' backgrounds.
        let mut rendered: Vec<Tensor<2>> = crossing_colour.into_iter().collect();
        if !share.missing.is_empty() {
            rendered.push(background.narrow(0, r, share.missing.len()));
        }
        let gt: Vec<f32> = order.iter().flat_map(|&i| batch.rgb[i]).collect();
        terms.push((
            LossTerm::Rgb,
            rgb_loss(
                Tensor::cat(rendered, 0),
                tensor_from(gt, 3, device),
                batch_weights(batch, &order, device),
                share.totals.pixels,
            ),
        ));
    }
    StepLoss {
        total: weighted_total(&terms, config, device),
        terms,
        surface_rays: r,
    }
}

/// The background colours (|order| × 3) of the rays `order` of the batch (their tensors
/// `rays`): the learned constant colour, or with the background field its composite at each
/// ray's samples `outside` (x = c + t v, functions of the poses when cameras are refined).
fn ray_backgrounds(
    model: &IdrModel,
    config: &RunConfig,
    rays: &RayTensors,
    outside: Option<&RaySamples>,
    order: &[usize],
    device: &Device,
) -> Tensor<2> {
    let n = order.len();
    let (Some(field), Some(outside)) = (&model.background, outside) else {
        return model
            .volume
            .background(config.volume.learn_background)
            .repeat_dim(0, n);
    };
    let k = outside.per_ray;
    let c = rows_of(&rays.origins, order, device);
    let v = rows_of(&rays.dirs, order, device);
    let t: Vec<f64> = order
        .iter()
        .flat_map(|&i| outside.depths[i * k..(i + 1) * k].iter().copied())
        .collect();
    let dists: Vec<f64> = order
        .iter()
        .flat_map(|&i| outside.dists[i * k..(i + 1) * k].iter().copied())
        .collect();
    field_background(
        field,
        c,
        v,
        tensor_from(t, k, device),
        tensor_from(dists, k, device),
        config.ray_tracer.bounding_sphere,
    )
}
