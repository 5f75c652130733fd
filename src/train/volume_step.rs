//! One training step's forward pass with NeuS's volume rendering instead of IDR's surface
//! rendering (for scenes without masks: the weights carve the background from the colours
//! alone):
//! 1. the samples of every ray by [`crate::render::volume::sample_rays`] on the gradient-free
//!    f32 copy of the SDF network (coarse + up-sampled, no gradient);
//! 2. f, z and ∇ₓf at the final samples x = c + t v (functions of the poses when cameras are
//!    refined) and at uniform Eikonal points of [−r, r]³, in one
//!    [`crate::field::sdf::SdfNetwork::forward_with_gradient`] pass;
//! 3. the colour of each sample M(x, ∇ₓf, z, −v), composited with NeuS's weights and the
//!    learned background colour ([`crate::render::volume::composite`]); a ray that misses the
//!    bounding sphere sees the background;
//! 4. the loss: L1 rgb over all rays (as [`super::loss::rgb_loss`]) + w_eik · the Eikonal term
//!    over the samples and the uniform points. No mask term: the volume renderer is what runs
//!    without masks.
//!
//! Steps 2–4 and the backward pass run in `train.parallel_parts` parts ([`super::parallel`]),
//! each on a share of the rays that cross the sphere (the first part also on those that miss
//! it) and of the uniform points, divided by the whole batch's counts.

use burn::tensor::{Device, Tensor};
use rand::rngs::StdRng;

use super::loss::{eikonal_loss, rgb_loss, LossTerm};
use super::parallel::{parts_gradients, shares};
use super::sampling::PixelBatch;
use super::step::{
    batch_weights, eikonal_uniform_points, ray_tensors, weighted_total, CountedSdf, LossSwitches,
    LossTotals, RayTensors, StepCameras, StepGradients, StepLoss,
};
use crate::config::RunConfig;
use crate::field::model::IdrModel;
use crate::field::tensor::{rows_of, tensor_from};
use crate::render::volume::{composite, sample_rays, RaySamples};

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
    let trace_seconds = sample_start.elapsed().as_secs_f64();
    let (r, k) = (samples.rays.len(), samples.per_ray);
    let uniform = eikonal_uniform_points(n, config, switches, rng);
    let totals = LossTotals {
        pixels: n,
        eikonal_points: r * k + uniform.len() / 3,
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
        trace_points: counted.count.get(),
        drifted_points: 0,
    }
}

/// A part of a volume-rendered batch: the crossing rays `samples.rays[crossing]` with their
/// samples, the rays that miss the sphere, the uniform Eikonal points, and the batch's counts.
struct VolumeShare<'a> {
    samples: &'a RaySamples,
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
        // x = c + t v for every sample: R × K × 3, flattened to RK × 3.
        let x = c
            .unsqueeze_dim::<3>(1)
            .add(t.unsqueeze_dim::<3>(2).mul(v.clone().unsqueeze_dim::<3>(1)))
            .reshape([r * k, 3]);
        let v_samples = v.unsqueeze_dim::<3>(1).repeat_dim(1, k).reshape([r * k, 3]);
        parts.push(x.clone());
        (x, v_samples)
    });
    if !share.uniform.is_empty() {
        parts.push(tensor_from(share.uniform.to_vec(), 3, device));
    }
    let mut terms = Vec::new();
    if !parts.is_empty() {
        let out = model.sdf.forward_with_gradient(Tensor::cat(parts, 0));
        let gradient = out.gradient.expect("∇f");
        if switches.eikonal {
            terms.push((
                LossTerm::Eikonal,
                eikonal_loss(gradient.clone(), share.totals.eikonal_points),
            ));
        }
        if let (Some((x, v)), true) = (crossing, switches.rgb) {
            let normals = gradient.narrow(0, 0, r * k);
            let cos = normals.clone().mul(v.clone()).sum_dim(1).reshape([r, k]);
            let feature = out.feature.narrow(0, 0, r * k);
            let colours = model
                .appearance
                .forward(x, normals, feature, v.neg())
                .reshape([r, k, 3]);
            let background = model.volume.background(config.volume.learn_background);
            let rendered = composite(
                out.sdf.narrow(0, 0, r * k).reshape([r, k]),
                cos,
                tensor_from(share.samples.dists[sample_rows].to_vec(), k, device),
                model.volume.sharpness(config.volume.variance_scale),
                cos_anneal_ratio,
                colours,
                background.clone(),
            );
            terms.push((
                LossTerm::Rgb,
                rgb_of_rays(
                    rendered.colour,
                    background,
                    crossing_rays,
                    share.missing,
                    batch,
                    share.totals.pixels,
                    device,
                ),
            ));
        }
    }
    StepLoss {
        total: weighted_total(&terms, config, device),
        terms,
        surface_rays: r,
    }
}

/// L_rgb's share of the rays `crossing` the sphere, with their composited colours `colour`,
/// and of the rays `missing` it, with the background colour, in a batch of `n_pixels`.
fn rgb_of_rays(
    colour: Tensor<2>,
    background: Tensor<2>,
    crossing: &[usize],
    missing: &[usize],
    batch: &PixelBatch,
    n_pixels: usize,
    device: &Device,
) -> Tensor<1> {
    let order: Vec<usize> = crossing.iter().chain(missing).copied().collect();
    let gt: Vec<f32> = order.iter().flat_map(|&i| batch.rgb[i]).collect();
    let mut rendered = vec![colour];
    if !missing.is_empty() {
        rendered.push(background.repeat_dim(0, missing.len()));
    }
    let weights = batch_weights(batch, &order, device);
    rgb_loss(
        Tensor::cat(rendered, 0),
        tensor_from(gt, 3, device),
        weights,
        n_pixels,
    )
}
