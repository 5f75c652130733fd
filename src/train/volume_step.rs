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

use burn::tensor::{Device, Tensor};
use rand::rngs::StdRng;
use rand::Rng;

use super::loss::{eikonal_loss, rgb_loss, LossTerm};
use super::sampling::PixelBatch;
use super::step::{batch_weights, weighted_total, CountedSdf, LossSwitches, RayTensors, StepLoss};
use crate::config::RunConfig;
use crate::field::model::IdrModel;
use crate::field::tensor::{rows_of, tensor_from};
use crate::render::volume::{composite, sample_rays};

/// The forward pass and loss of one volume-rendered step on `batch` (its rays as `rays`), at
/// NeuS's cos-anneal ratio `cos_anneal_ratio`.
#[allow(clippy::too_many_arguments)]
pub fn volume_step_loss(
    model: &IdrModel,
    batch: &PixelBatch,
    rays: RayTensors,
    config: &RunConfig,
    switches: LossSwitches,
    cos_anneal_ratio: f64,
    rng: &mut StdRng,
    device: &Device,
) -> StepLoss {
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
    let sample_seconds = sample_start.elapsed().as_secs_f64();
    let (r, k) = (samples.rays.len(), samples.per_ray);
    let n_uniform = if switches.eikonal {
        ((n as f64) * config.loss.eikonal_uniform_fraction).round() as usize
    } else {
        0
    };
    let mut parts = Vec::new();
    let crossing = (r > 0).then(|| {
        let c = rows_of(&rays.origins, &samples.rays, device);
        let v = rows_of(&rays.dirs, &samples.rays, device);
        let t = tensor_from(samples.depths.clone(), k, device);
        // x = c + t v for every sample: R × K × 3, flattened to RK × 3.
        let x = c
            .unsqueeze_dim::<3>(1)
            .add(t.unsqueeze_dim::<3>(2).mul(v.clone().unsqueeze_dim::<3>(1)))
            .reshape([r * k, 3]);
        let v_samples = v.unsqueeze_dim::<3>(1).repeat_dim(1, k).reshape([r * k, 3]);
        parts.push(x.clone());
        (x, v_samples)
    });
    let s = config.ray_tracer.bounding_sphere as f32;
    let uniform: Vec<f32> = (0..3 * n_uniform)
        .map(|_| rng.random_range(-s..s))
        .collect();
    if n_uniform > 0 {
        parts.push(tensor_from(uniform, 3, device));
    }
    let mut terms = Vec::new();
    if !parts.is_empty() {
        let out = model.sdf.forward_with_gradient(Tensor::cat(parts, 0));
        let gradient = out.gradient.expect("∇f");
        if switches.eikonal {
            terms.push((LossTerm::Eikonal, eikonal_loss(gradient.clone())));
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
                tensor_from(samples.dists.clone(), k, device),
                model.volume.sharpness(config.volume.variance_scale),
                cos_anneal_ratio,
                colours,
                background.clone(),
            );
            terms.push((
                LossTerm::Rgb,
                rgb_of_all_rays(rendered.colour, background, &samples.rays, batch, device),
            ));
        }
    }
    StepLoss {
        total: weighted_total(&terms, config, device),
        terms,
        surface_rays: r,
        trace_seconds: sample_seconds,
        trace_points: counted.count.get(),
        drifted_points: 0,
    }
}

/// L_rgb over all N rays of `batch`: the rays `crossing` the sphere with their composited
/// colours `colour`, the others with the background colour.
fn rgb_of_all_rays(
    colour: Tensor<2>,
    background: Tensor<2>,
    crossing: &[usize],
    batch: &PixelBatch,
    device: &Device,
) -> Tensor<1> {
    let n = batch.origins.len();
    let mut inside = vec![false; n];
    crossing.iter().for_each(|&i| inside[i] = true);
    let missing: Vec<usize> = (0..n).filter(|&i| !inside[i]).collect();
    let order: Vec<usize> = crossing.iter().chain(&missing).copied().collect();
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
        n,
    )
}
