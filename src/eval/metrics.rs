//! Image metrics as IDR reports them: PSNR over the masked pixels and channels of images in
//! [0, 1], PSNR = −10 log₁₀(MSE); and the intersection-over-union of two masks.

use crate::data::{Mask, RgbImage};

/// Masked PSNR in dB: MSE over the pixels where `mask` is set and all three channels. `None`
/// when the mask is empty (no pixels to compare) or the sizes differ; +∞ for identical
/// images (MSE = 0).
pub fn masked_psnr(rendered: &RgbImage, reference: &RgbImage, mask: &Mask) -> Option<f64> {
    let same = (rendered.width, rendered.height) == (reference.width, reference.height)
        && (mask.width, mask.height) == (reference.width, reference.height);
    if !same {
        return None;
    }
    let (mut sum, mut n) = (0.0f64, 0usize);
    for ((a, b), &m) in rendered.data.iter().zip(&reference.data).zip(&mask.data) {
        if m {
            for c in 0..3 {
                let d = a[c] as f64 - b[c] as f64;
                sum += d * d;
            }
            n += 3;
        }
    }
    if n == 0 {
        return None;
    }
    Some(psnr_from_mse(sum / n as f64))
}

/// −10 log₁₀(mse) for signals in [0, 1]; +∞ at mse = 0.
pub fn psnr_from_mse(mse: f64) -> f64 {
    if mse <= 0.0 {
        f64::INFINITY
    } else {
        -10.0 * mse.log10()
    }
}

/// |A ∩ B| / |A ∪ B|; 1 when both masks are empty (they agree everywhere); `None` when the
/// sizes differ.
pub fn mask_iou(a: &Mask, b: &Mask) -> Option<f64> {
    if (a.width, a.height) != (b.width, b.height) {
        return None;
    }
    let (mut inter, mut union) = (0usize, 0usize);
    for (&x, &y) in a.data.iter().zip(&b.data) {
        inter += (x && y) as usize;
        union += (x || y) as usize;
    }
    Some(if union == 0 {
        1.0
    } else {
        inter as f64 / union as f64
    })
}
