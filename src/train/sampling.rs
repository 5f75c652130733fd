//! Pixel sampling for a training step (IDR's sampler): one view, N distinct pixels drawn
//! uniformly, their rays (from the camera centre through the pixel centres, unit directions, in
//! normalised space), colours and mask values.

use glam::DVec3;
use rand::rngs::StdRng;
use rand::Rng;

use crate::camera::{pixel_rays, Camera};
use crate::data::View;

/// The sampled pixels of one view.
#[derive(Clone, Debug, Default)]
pub struct PixelBatch {
    pub origins: Vec<DVec3>,
    pub dirs: Vec<DVec3>,
    /// GT colour in [0, 1].
    pub rgb: Vec<[f32; 3]>,
    /// GT mask (all true for a view without a mask).
    pub mask: Vec<bool>,
}

/// `n` distinct random pixel indices (row-major) of a `count`-pixel image (all when n ≥ count).
pub fn sample_pixel_indices(count: usize, n: usize, rng: &mut StdRng) -> Vec<usize> {
    if n >= count {
        return (0..count).collect();
    }
    rand::seq::index::sample(rng, count, n).into_vec()
}

/// A batch of `n` pixels of `view`, their rays from `camera` (the view's camera, or its refined
/// pose when cameras are trained).
pub fn sample_batch(view: &View, camera: &Camera, n: usize, rng: &mut StdRng) -> PixelBatch {
    let image = &view.image;
    let pixels = sample_pixel_indices(image.data.len(), n, rng);
    let (origins, dirs) = pixel_rays(camera, image.width, &pixels);
    PixelBatch {
        origins,
        dirs,
        rgb: pixels.iter().map(|&p| image.data[p]).collect(),
        mask: pixels
            .iter()
            .map(|&p| view.mask.as_ref().is_none_or(|m| m.data[p]))
            .collect(),
    }
}

/// A uniformly random view index.
pub fn sample_view(count: usize, rng: &mut StdRng) -> usize {
    rng.random_range(0..count)
}
