//! NeuS's volume rendering of an SDF (Wang et al. 2021, its `NeuSRenderer`): the samples along
//! a ray (plain functions, no gradient, the SDF through any closure such as the f32
//! [`crate::field::inference::SdfInference`]) and the compositing of the sampled colours (burn
//! tensors, differentiable in the SDF values, their directional derivatives, the sharpness and
//! the colours).
//!
//! With Φ_s(x) = 1/(1 + e^{−s x}), the section of a ray around sample i, of length δᵢ, has the
//! SDF estimated at its ends from the value fᵢ at its middle and the slope cᵢ along the ray,
//! f_prev = fᵢ − cᵢ δᵢ/2 and f_next = fᵢ + cᵢ δᵢ/2, and the discrete opacity
//!   αᵢ = clamp((Φ_s(f_prev) − Φ_s(f_next) + ε) / (Φ_s(f_prev) + ε), 0, 1),   ε = 10⁻⁵;
//! the weights are wᵢ = αᵢ Πⱼ<ᵢ (1 − αⱼ + 10⁻⁷) and the colour C = Σ wᵢ cᵢ + (1 − Σ wᵢ) c_bg,
//! c_bg a learned constant or each ray's composite of NeRF++'s background field at samples
//! beyond the sphere ([`outside_samples`], [`background_colour`]).
//! In training cᵢ = ∇f·v annealed by NeuS's ratio r (0 → 1):
//!   cᵢ = −[relu(−∇f·v/2 + 1/2)(1 − r) + relu(−∇f·v) r].
//!
//! Sampling ([`sample_rays`]): `n_samples` stratified samples of the bounding-sphere chord, then
//! `up_sample_steps` rounds each adding `n_importance / up_sample_steps` samples by inverse-CDF
//! sampling (NeuS's `sample_pdf`, deterministic) of the weights at the fixed sharpness
//! s = `up_sample_s` · 2^k, the slopes there estimated from consecutive samples
//! (cᵢ = min(slope of section i − 1, slope of section i), clipped to [−10³, 0]).

use burn::tensor::activation::{relu, sigmoid};
use burn::tensor::Tensor;
use glam::DVec3;
use rand::rngs::StdRng;
use rand::Rng;

use crate::config::VolumeConfig;
use crate::field::background::BackgroundField;

/// NeuS's ε in αᵢ's numerator and denominator (keeps Φ_s(f_prev) → 0 finite).
pub const ALPHA_EPSILON: f64 = 1e-5;
/// NeuS's 10⁻⁷ in the transmittance Π (1 − αⱼ + 10⁻⁷): keeps its logarithm finite at α = 1.
pub const TRANSMITTANCE_EPSILON: f64 = 1e-7;
/// NeuS's floor on the sample spacing in the up-sampler's slopes, and on the CDF steps and
/// weights of its inverse-CDF sampling.
pub const SPACING_EPSILON: f64 = 1e-5;
/// NeuS's clip of the up-sampler's slopes: [−10³, 0].
pub const SLOPE_CLIP: f64 = 1e3;

/// Φ_s(x) = 1/(1 + e^{−s x}).
pub fn logistic_cdf(x: f64, s: f64) -> f64 {
    1.0 / (1.0 + (-s * x).exp())
}

/// αᵢ of a section whose SDF goes from `f_prev` to `f_next`, at sharpness `s`.
pub fn section_alpha(f_prev: f64, f_next: f64, s: f64) -> f64 {
    let (p, n) = (logistic_cdf(f_prev, s), logistic_cdf(f_next, s));
    ((p - n + ALPHA_EPSILON) / (p + ALPHA_EPSILON)).clamp(0.0, 1.0)
}

/// wᵢ = αᵢ Πⱼ<ᵢ (1 − αⱼ + 10⁻⁷).
pub fn weights(alphas: &[f64]) -> Vec<f64> {
    let mut transmittance = 1.0;
    alphas
        .iter()
        .map(|&a| {
            let w = a * transmittance;
            transmittance *= 1.0 - a + TRANSMITTANCE_EPSILON;
            w
        })
        .collect()
}

/// The depths (near, far) where the ray o + t d is inside the sphere of radius r about the
/// origin (near ≥ 0); `None` for a ray that misses it or a zero direction.
pub fn sphere_chord(o: DVec3, d: DVec3, r: f64) -> Option<(f64, f64)> {
    // |o + t d|² = r²: a t² + 2 b t + c = 0.
    let (a, b, c) = (d.dot(d), o.dot(d), o.dot(o) - r * r);
    let disc = b * b - a * c;
    if a <= 0.0 || disc <= 0.0 {
        return None;
    }
    let root = disc.sqrt();
    let (near, far) = (((-b - root) / a).max(0.0), (-b + root) / a);
    (far > near).then_some((near, far))
}

/// NeuS's least disparity of the samples outside the sphere: the farthest lies at about 1/ε
/// of the depth where the ray leaves the sphere.
pub const OUTSIDE_MIN_DISPARITY: f64 = 1e-3;
/// NeRF's (and NeRF++'s) length of the last outside section: the rest of the ray, so that what
/// the ray has left at its last sample is taken by that sample's colour. Its alpha
/// 1 − e^{−σ·10¹⁰} is 1 for any density above ~10⁻⁸; its derivative by σ, 10¹⁰·e^{−σ·10¹⁰}, is
/// large only for densities that small (10⁵ at σ = 10⁻⁹, times what the ray has left), as in
/// NeRF.
pub const LAST_SECTION: f64 = 1e10;

/// Where the ray o + t d is outside the sphere of radius r for good: the far end of its chord,
/// or, for a ray that misses the sphere, the depth of its point nearest the centre (≥ 0).
pub fn outside_start(o: DVec3, d: DVec3, r: f64) -> f64 {
    match sphere_chord(o, d, r) {
        Some((_, far)) => far,
        None => (-o.dot(d) / d.dot(d).max(f64::MIN_POSITIVE)).max(0.0),
    }
}

/// The depths and section lengths of `n` samples of a ray beyond depth `start` (NeRF++'s
/// inverted sphere, NeuS's `z_vals_outside`), uniform in disparity:
///   t_k = start + h (1/u_k − 1),   u_k = 1 − (k + ξ_k)(1 − ε)/n,   h = max(start, r),
/// ξ_k = ½, or uniform in [0, 1) with `perturb`. Where start ≥ r (the ray leaves the sphere at
/// least r from its origin) this is NeuS's t = far/u; nearer (a camera within r√2 of the
/// centre, or a ray that misses the sphere: start is then its point nearest the centre) h = r
/// still spreads the samples over the same disparities. δ_k = t_{k+1} − t_k, the last
/// δ = [`LAST_SECTION`].
pub fn outside_samples(
    start: f64,
    radius: f64,
    n: usize,
    perturb: bool,
    rng: &mut StdRng,
) -> (Vec<f64>, Vec<f64>) {
    let h = start.max(radius);
    let depths: Vec<f64> = (0..n)
        .map(|k| {
            let xi = if perturb { rng.random::<f64>() } else { 0.5 };
            let u = 1.0 - (k as f64 + xi) * (1.0 - OUTSIDE_MIN_DISPARITY) / n as f64;
            start + h * (1.0 / u - 1.0)
        })
        .collect();
    let dists = (0..n)
        .map(|k| {
            depths
                .get(k + 1)
                .map_or(LAST_SECTION, |next| next - depths[k])
        })
        .collect();
    (depths, dists)
}

/// [`outside_samples`] of every ray (`origins`, `dirs`) beyond [`outside_start`], as
/// [`RaySamples`] over all the rays (`depths` are the samples themselves, not section
/// middles: a section's colour is its sample's).
pub fn outside_ray_samples(
    origins: &[DVec3],
    dirs: &[DVec3],
    radius: f64,
    n: usize,
    perturb: bool,
    rng: &mut StdRng,
) -> RaySamples {
    let mut depths = Vec::with_capacity(origins.len() * n);
    let mut dists = Vec::with_capacity(origins.len() * n);
    for (&o, &d) in origins.iter().zip(dirs) {
        let (t, delta) = outside_samples(outside_start(o, d, radius), radius, n, perturb, rng);
        depths.extend(t);
        dists.extend(delta);
    }
    RaySamples {
        rays: (0..origins.len()).collect(),
        per_ray: n,
        depths,
        dists,
    }
}

/// The colour of R rays' backgrounds from their K outside samples (NeRF's compositing):
/// densities σ (R × K, ≥ 0), colours (R × K × 3), section lengths δ (R × K):
///   a_j = σ_j δ_j,   w_j = (1 − e^{−a_j}) e^{−Σ_{k<j} a_k},   c_bg = Σ_j w_j c_j   (R × 3).
pub fn background_colour(density: Tensor<2>, colours: Tensor<3>, dists: Tensor<2>) -> Tensor<2> {
    let [r, k] = density.dims();
    let depth = density.mul(dists);
    // Σ_{k<j} a_k as the cumulative sum of a shifted by one, not Σ_{k≤j} − a_j: the last a is
    // ~10¹⁰ σ and would cancel the others away in f32.
    let first = depth.zeros_like().narrow(1, 0, 1);
    let before = if k > 1 {
        Tensor::cat(vec![first, depth.clone().narrow(1, 0, k - 1)], 1)
    } else {
        first
    };
    let transmittance = before.cumsum(1).neg().exp();
    let weights = depth.neg().exp().neg().add_scalar(1.0).mul(transmittance);
    colours
        .mul(weights.unsqueeze_dim::<3>(2))
        .sum_dim(1)
        .reshape([r, 3])
}

/// The points x = c + t v of R rays' K samples (origins c and unit directions v: R × 3, depths
/// t: R × K) and each sample's direction, both RK × 3 (ray-major).
pub fn sample_points(c: Tensor<2>, v: Tensor<2>, t: Tensor<2>) -> (Tensor<2>, Tensor<2>) {
    let [r, k] = t.dims();
    let x = c
        .unsqueeze_dim::<3>(1)
        .add(t.unsqueeze_dim::<3>(2).mul(v.clone().unsqueeze_dim::<3>(1)))
        .reshape([r * k, 3]);
    let dirs = v.unsqueeze_dim::<3>(1).repeat_dim(1, k).reshape([r * k, 3]);
    (x, dirs)
}

/// c_bg of R rays (origins c, directions v: R × 3) from NeRF++'s background field at their
/// outside samples (depths t and section lengths δ: R × K, [`outside_samples`]), composited
/// by [`background_colour`]: R × 3.
pub fn field_background(
    field: &BackgroundField,
    c: Tensor<2>,
    v: Tensor<2>,
    t: Tensor<2>,
    dists: Tensor<2>,
    radius: f64,
) -> Tensor<2> {
    let [r, k] = t.dims();
    let (x, dirs) = sample_points(c, v, t);
    let samples = field.forward(x, dirs, radius);
    background_colour(
        samples.density.reshape([r, k]),
        samples.rgb.reshape([r, k, 3]),
        dists,
    )
}

/// The up-sampler's αᵢ of the sections between consecutive samples at depths `z` (sorted)
/// with SDF values `f`, at sharpness `s` (module doc: the slopes from the samples).
pub fn sample_section_alphas(z: &[f64], f: &[f64], s: f64) -> Vec<f64> {
    let slopes: Vec<f64> = (0..z.len().saturating_sub(1))
        .map(|i| (f[i + 1] - f[i]) / (z[i + 1] - z[i] + SPACING_EPSILON))
        .collect();
    (0..slopes.len())
        .map(|i| {
            let previous = if i == 0 { 0.0 } else { slopes[i - 1] };
            let c = slopes[i].min(previous).clamp(-SLOPE_CLIP, 0.0);
            let (mid, delta) = (0.5 * (f[i] + f[i + 1]), z[i + 1] - z[i]);
            section_alpha(mid - 0.5 * c * delta, mid + 0.5 * c * delta, s)
        })
        .collect()
}

/// NeuS's deterministic `sample_pdf`: `n` depths at the quantiles (k + ½)/n of the piecewise
/// uniform density with weight wᵢ + 10⁻⁵ on each bin [bᵢ, bᵢ₊₁] (`weights` has one entry
/// fewer than `bins`).
pub fn sample_pdf(bins: &[f64], weights: &[f64], n: usize) -> Vec<f64> {
    let padded: Vec<f64> = weights.iter().map(|w| w + SPACING_EPSILON).collect();
    let total: f64 = padded.iter().sum();
    let mut cdf = Vec::with_capacity(bins.len());
    cdf.push(0.0);
    for w in &padded {
        cdf.push(cdf.last().expect("non-empty") + w / total);
    }
    (0..n)
        .map(|k| {
            let u = (k as f64 + 0.5) / n as f64;
            // The first CDF entry above u (searchsorted, right side).
            let above = cdf.partition_point(|&c| c <= u).min(cdf.len() - 1);
            let below = above.saturating_sub(1);
            let step = cdf[above] - cdf[below];
            let step = if step < SPACING_EPSILON { 1.0 } else { step };
            let t = (u - cdf[below]) / step;
            bins[below] + t * (bins[above] - bins[below])
        })
        .collect()
}

/// The final samples of some rays: each ray that crosses the bounding sphere has the same
/// number of samples, at the middles of their sections.
#[derive(Clone, Debug, Default)]
pub struct RaySamples {
    /// The rays (indices into the batch) that cross the sphere.
    pub rays: Vec<usize>,
    /// Samples per ray.
    pub per_ray: usize,
    /// Depth of each sample (the section's middle), `rays.len()` × `per_ray`, row-major.
    pub depths: Vec<f64>,
    /// Length δᵢ of each sample's section, laid out as `depths`.
    pub dists: Vec<f64>,
}

impl RaySamples {
    /// The sample points c + t v, in the order of `depths`.
    pub fn points(&self, origins: &[DVec3], dirs: &[DVec3]) -> Vec<DVec3> {
        self.rays
            .iter()
            .enumerate()
            .flat_map(|(k, &i)| {
                let row = &self.depths[k * self.per_ray..(k + 1) * self.per_ray];
                row.iter().map(move |&t| origins[i] + t * dirs[i])
            })
            .collect()
    }
}

/// The samples of the rays (`origins`, `dirs`) in the sphere of radius `radius` (module doc),
/// with the SDF `sdf` evaluated on all rays' new samples of a round at once; `rng` jitters the
/// coarse samples when `config.perturb`.
pub fn sample_rays(
    sdf: &dyn Fn(&[DVec3]) -> Vec<f64>,
    origins: &[DVec3],
    dirs: &[DVec3],
    radius: f64,
    config: &VolumeConfig,
    rng: &mut StdRng,
) -> RaySamples {
    let chords: Vec<(usize, (f64, f64))> = (0..origins.len())
        .filter_map(|i| sphere_chord(origins[i], dirs[i], radius).map(|c| (i, c)))
        .collect();
    let n = config.n_samples;
    // Per ray: the sorted depths and the SDF at them.
    let mut z: Vec<Vec<f64>> = chords
        .iter()
        .map(|&(_, (near, far))| {
            (0..n)
                .map(|k| {
                    let u = if config.perturb {
                        rng.random::<f64>()
                    } else {
                        0.5
                    };
                    near + (far - near) * (k as f64 + u) / n as f64
                })
                .collect()
        })
        .collect();
    let evaluate = |z: &[Vec<f64>]| -> Vec<Vec<f64>> {
        let points: Vec<DVec3> = chords
            .iter()
            .zip(z)
            .flat_map(|(&(i, _), zs)| zs.iter().map(move |&t| origins[i] + t * dirs[i]))
            .collect();
        let values = sdf(&points);
        let mut offset = 0;
        z.iter()
            .map(|zs| {
                offset += zs.len();
                values[offset - zs.len()..offset].to_vec()
            })
            .collect()
    };
    let mut f = if config.n_importance > 0 {
        evaluate(&z)
    } else {
        Vec::new()
    };
    let per_round = config
        .n_importance
        .checked_div(config.up_sample_steps)
        .unwrap_or(0);
    for round in 0..config.up_sample_steps.min(config.n_importance) {
        let s = config.up_sample_s * 2f64.powi(round as i32);
        let new_z: Vec<Vec<f64>> = z
            .iter()
            .zip(&f)
            .map(|(zs, fs)| sample_pdf(zs, &weights(&sample_section_alphas(zs, fs, s)), per_round))
            .collect();
        // The last round's values are not needed: the final samples go through the network.
        let new_f = if round + 1 < config.up_sample_steps {
            evaluate(&new_z)
        } else {
            new_z.iter().map(|zs| vec![0.0; zs.len()]).collect()
        };
        for (k, (zs, fs)) in new_z.into_iter().zip(new_f).enumerate() {
            let mut merged: Vec<(f64, f64)> = z[k]
                .iter()
                .copied()
                .zip(f[k].iter().copied())
                .chain(zs.into_iter().zip(fs))
                .collect();
            merged.sort_by(|a, b| a.0.total_cmp(&b.0));
            (z[k], f[k]) = merged.into_iter().unzip();
        }
    }
    let last_dist = 2.0 * radius / n as f64;
    let per_ray = config.samples_per_ray();
    let mut depths = Vec::with_capacity(z.len() * per_ray);
    let mut dists = Vec::with_capacity(z.len() * per_ray);
    for zs in &z {
        for (i, &t) in zs.iter().enumerate() {
            let delta = zs.get(i + 1).map_or(last_dist, |next| next - t);
            depths.push(t + 0.5 * delta);
            dists.push(delta);
        }
    }
    RaySamples {
        rays: chords.iter().map(|&(i, _)| i).collect(),
        per_ray,
        depths,
        dists,
    }
}

/// NeuS's slope cᵢ of the module doc from ∇f·v (`cos`) and the anneal ratio r.
pub fn annealed_slope(cos: f64, ratio: f64) -> f64 {
    -((0.5 - 0.5 * cos).max(0.0) * (1.0 - ratio) + (-cos).max(0.0) * ratio)
}

/// The composited rays: colour C (R × 3) and the weights w (R × K).
pub struct Composite {
    pub colour: Tensor<2>,
    pub weights: Tensor<2>,
}

/// NeuS's compositing of R rays of K samples each (module doc): SDF values `sdf` and ∇f·v
/// `cos` at the samples (R × K), section lengths `dists` (R × K), sharpness `s` (1 × 1),
/// anneal ratio `ratio`, sample colours `colours` (R × K × 3) and the background colour
/// `background` (1 × 3, or R × 3: each ray's own).
pub fn composite(
    sdf: Tensor<2>,
    cos: Tensor<2>,
    dists: Tensor<2>,
    s: Tensor<2>,
    ratio: f64,
    colours: Tensor<3>,
    background: Tensor<2>,
) -> Composite {
    let [r, k] = sdf.dims();
    let slope = relu(cos.clone().mul_scalar(-0.5).add_scalar(0.5))
        .mul_scalar(1.0 - ratio)
        .add(relu(cos.neg()).mul_scalar(ratio))
        .neg();
    let half_step = slope.mul(dists).mul_scalar(0.5);
    let prev = sigmoid(sdf.clone().sub(half_step.clone()).mul(s.clone()));
    let next = sigmoid(sdf.add(half_step).mul(s));
    let alpha = prev
        .clone()
        .sub(next)
        .add_scalar(ALPHA_EPSILON)
        .div(prev.add_scalar(ALPHA_EPSILON))
        .clamp(0.0, 1.0);
    // Πⱼ<ᵢ (1 − αⱼ + 10⁻⁷) = exp(Σⱼ≤ᵢ ln(…) − ln(…)ᵢ).
    let log_keep = alpha
        .clone()
        .neg()
        .add_scalar(1.0 + TRANSMITTANCE_EPSILON)
        .log();
    let transmittance = log_keep.clone().cumsum(1).sub(log_keep).exp();
    let weights = alpha.mul(transmittance);
    let covered = weights.clone().sum_dim(1);
    let colour = colours
        .mul(weights.clone().unsqueeze_dim::<3>(2))
        .sum_dim(1)
        .reshape([r, 3])
        .add(covered.neg().add_scalar(1.0).mul(background));
    debug_assert_eq!(weights.dims(), [r, k]);
    Composite { colour, weights }
}
