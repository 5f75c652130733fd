//! Pixel sampling for a training step: one view, N pixels, their rays (from the camera centre
//! through the pixel centres, unit directions, in normalised space), colours, mask values and
//! importance weights.
//!
//! IDR's sampler draws N distinct pixels uniformly (weights 1). With a boundary share b > 0
//! ([`PixelSampler`]) n_b = ⌊bN⌉ of them are drawn distinct and uniformly from the band B of
//! pixels within `boundary_band_px` of the mask's boundary (where the silhouette is decided)
//! and n_u = N − n_b uniformly from the whole image, as two strata. Each pixel i then carries
//! the balance-heuristic weight of the mixture p(i) = (n_u/N)/P + (n_b/N)[i ∈ B]/|B| (P pixels):
//!   w_i = (1/P) / p(i) = 1 / (n_u/N + (n_b/N) · P/|B| · [i ∈ B]),
//! and a loss term Σ_i w_i ℓ_i / N over the batch is an unbiased estimate of the image's mean
//! (1/P) Σ ℓ_i, as the uniform batch's Σ ℓ_i / N is: E[Σ_{U} w ℓ + Σ_{S_B} w ℓ] =
//! Σ_i w_i ℓ_i (n_u/P + n_b [i ∈ B]/|B|) = N/P Σ_i ℓ_i. A view without a mask, or whose band
//! is empty, is sampled uniformly.

use glam::DVec3;
use rand::rngs::StdRng;
use rand::Rng;

use crate::camera::{pixel_rays, Camera};
use crate::data::image::dilate;
use crate::data::{Mask, View};

/// The sampled pixels of one view.
#[derive(Clone, Debug, Default)]
pub struct PixelBatch {
    pub origins: Vec<DVec3>,
    pub dirs: Vec<DVec3>,
    /// GT colour in [0, 1].
    pub rgb: Vec<[f32; 3]>,
    /// GT mask (all true for a view without a mask).
    pub mask: Vec<bool>,
    /// Importance weight w of each pixel (module doc; 1 for IDR's uniform sampler).
    pub weights: Vec<f32>,
}

impl PixelBatch {
    /// The pixels `range` of the batch.
    pub fn rows(&self, range: std::ops::Range<usize>) -> PixelBatch {
        PixelBatch {
            origins: self.origins[range.clone()].to_vec(),
            dirs: self.dirs[range.clone()].to_vec(),
            rgb: self.rgb[range.clone()].to_vec(),
            mask: self.mask[range.clone()].to_vec(),
            weights: self.weights[range].to_vec(),
        }
    }
}

/// `n` distinct random pixel indices (row-major) of a `count`-pixel image (all when n ≥ count).
pub fn sample_pixel_indices(count: usize, n: usize, rng: &mut StdRng) -> Vec<usize> {
    if n >= count {
        return (0..count).collect();
    }
    rand::seq::index::sample(rng, count, n).into_vec()
}

/// The batch of pixels `pixels` of `view` with weights `weights`, their rays from `camera`.
fn batch_of(view: &View, camera: &Camera, pixels: &[usize], weights: Vec<f32>) -> PixelBatch {
    let image = &view.image;
    let (origins, dirs) = pixel_rays(camera, image.width, pixels);
    PixelBatch {
        origins,
        dirs,
        rgb: pixels.iter().map(|&p| image.data[p]).collect(),
        mask: pixels
            .iter()
            .map(|&p| view.mask.as_ref().is_none_or(|m| m.data[p]))
            .collect(),
        weights,
    }
}

/// IDR's batch: `n` distinct uniform pixels of `view`, their rays from `camera` (the view's
/// camera, or its refined pose when cameras are trained).
pub fn sample_batch(view: &View, camera: &Camera, n: usize, rng: &mut StdRng) -> PixelBatch {
    let pixels = sample_pixel_indices(view.image.data.len(), n, rng);
    batch_of(view, camera, &pixels, vec![1.0; pixels.len()])
}

/// The pixels (row-major) within `radius` pixels of `mask`'s boundary: those whose square
/// neighbourhood of that radius holds both object and background.
pub fn boundary_band(mask: &Mask, radius: u32) -> Vec<u32> {
    let grown = dilate(mask, radius);
    let inverted = Mask {
        width: mask.width,
        height: mask.height,
        data: mask.data.iter().map(|&m| !m).collect(),
    };
    let background_grown = dilate(&inverted, radius);
    (0..mask.data.len() as u32)
        .filter(|&i| grown.data[i as usize] && background_grown.data[i as usize])
        .collect()
}

/// The sampler of a run: IDR's, or with `train.boundary_fraction` > 0 the stratified one of
/// the module doc, with each view's boundary band found once.
pub struct PixelSampler {
    fraction: f64,
    bands: Vec<Vec<u32>>,
}

impl PixelSampler {
    /// The sampler for `views` with boundary share `fraction` and band radius `radius` pixels.
    pub fn new(views: &[View], fraction: f64, radius: u32) -> Self {
        let bands = if fraction > 0.0 {
            views
                .iter()
                .map(|v| {
                    v.mask
                        .as_ref()
                        .map_or(Vec::new(), |m| boundary_band(m, radius))
                })
                .collect()
        } else {
            Vec::new()
        };
        PixelSampler { fraction, bands }
    }

    /// A batch of `n` pixels of view `index` of `views`, rays from `camera`.
    pub fn sample(
        &self,
        views: &[View],
        index: usize,
        camera: &Camera,
        n: usize,
        rng: &mut StdRng,
    ) -> PixelBatch {
        let view = &views[index];
        let band = self.bands.get(index).map_or(&[][..], Vec::as_slice);
        let total = view.image.data.len();
        let n = n.min(total);
        // At least one uniform pixel keeps every pixel's probability > 0 (the estimate unbiased).
        let n_band = ((n as f64 * self.fraction).round() as usize)
            .min(band.len())
            .min(n.saturating_sub(1));
        if n_band == 0 {
            return sample_batch(view, camera, n, rng);
        }
        let n_uniform = n - n_band;
        let mut pixels = sample_pixel_indices(total, n_uniform, rng);
        pixels.extend(
            sample_pixel_indices(band.len(), n_band, rng)
                .into_iter()
                .map(|k| band[k] as usize),
        );
        // |B| ≥ n_band ≥ 1 here, so the band's density is finite.
        let (share_u, share_b) = (n_uniform as f64 / n as f64, n_band as f64 / n as f64);
        let band_density = total as f64 / band.len() as f64;
        let in_band = |p: usize| band.binary_search(&(p as u32)).is_ok();
        let weights = pixels
            .iter()
            .map(|&p| {
                let b = if in_band(p) { band_density } else { 0.0 };
                (1.0 / (share_u + share_b * b)) as f32
            })
            .collect();
        batch_of(view, camera, &pixels, weights)
    }
}

/// A uniformly random view index.
pub fn sample_view(count: usize, rng: &mut StdRng) -> usize {
    rng.random_range(0..count)
}
