//! Multiscale detail spectra of semi-regular meshes: per level, the mean |normal detail| and
//! the mean local scale; the least-squares line log E|d_n| = log(σ √(2/π)) + H log ℓ gives the
//! Hurst exponent H and the roughness σ (for d_n ~ N(0, σ² ℓ^{2H}), E|d_n| = σ ℓ^H √(2/π)).
//! Comparing two spectra level by level shows the scale at which a reconstruction loses detail.
//! The printed table and the plot are in [`super::spectrum_report`].

use glam::DVec3;

use super::subdivision::SemiRegularMesh;
use super::wavelet::{forward, local_details};

/// One level of a spectrum.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LevelSpectrum {
    /// j + 1: the level the details belong to (1 = first subdivision).
    pub level: usize,
    pub count: usize,
    /// Mean |d · n|.
    pub mean_abs_normal: f64,
    /// Mean ‖d_∥‖.
    pub mean_abs_parallel: f64,
    /// Mean ℓ.
    pub mean_scale: f64,
}

/// A fitted power law E|d_n| = σ √(2/π) ℓ^H.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PowerLaw {
    pub hurst: f64,
    pub sigma: f64,
}

/// The spectrum of `positions` on `mesh`.
pub fn spectrum(mesh: &SemiRegularMesh, positions: &[DVec3]) -> Vec<LevelSpectrum> {
    let details = forward(mesh, positions);
    local_details(mesh, positions, &details)
        .iter()
        .enumerate()
        .map(|(j, level)| {
            let n = level.len().max(1) as f64;
            LevelSpectrum {
                level: j + 1,
                count: level.len(),
                mean_abs_normal: level.iter().map(|d| d.normal.abs()).sum::<f64>() / n,
                mean_abs_parallel: level.iter().map(|d| d.parallel.length()).sum::<f64>() / n,
                mean_scale: level.iter().map(|d| d.scale).sum::<f64>() / n,
            }
        })
        .collect()
}

/// Least-squares line through (log ℓ, log E|d_n|) of the given levels; `None` with fewer
/// than two usable levels (zero details or scales have no logarithm) or equal scales.
pub fn fit_power_law(levels: &[LevelSpectrum]) -> Option<PowerLaw> {
    let pts: Vec<(f64, f64)> = levels
        .iter()
        .filter(|l| l.mean_abs_normal > 0.0 && l.mean_scale > 0.0)
        .map(|l| (l.mean_scale.ln(), l.mean_abs_normal.ln()))
        .collect();
    if pts.len() < 2 {
        return None;
    }
    let n = pts.len() as f64;
    let (mx, my) = (
        pts.iter().map(|p| p.0).sum::<f64>() / n,
        pts.iter().map(|p| p.1).sum::<f64>() / n,
    );
    let sxx: f64 = pts.iter().map(|p| (p.0 - mx).powi(2)).sum();
    if sxx <= 1e-300 {
        return None;
    }
    let sxy: f64 = pts.iter().map(|p| (p.0 - mx) * (p.1 - my)).sum();
    let hurst = sxy / sxx;
    let intercept = my - hurst * mx;
    Some(PowerLaw {
        hurst,
        sigma: intercept.exp() / (2.0 / std::f64::consts::PI).sqrt(),
    })
}

/// Per-level ratio mean|d_n|(test) / mean|d_n|(reference); infinite where the reference is 0.
pub fn detail_ratio(test: &[LevelSpectrum], reference: &[LevelSpectrum]) -> Vec<f64> {
    test.iter()
        .zip(reference)
        .map(|(t, r)| {
            if r.mean_abs_normal > 0.0 {
                t.mean_abs_normal / r.mean_abs_normal
            } else {
                f64::INFINITY
            }
        })
        .collect()
}

/// The coarsest level whose detail ratio falls below `threshold` (a reconstruction with
/// less than that fraction of the reference's detail from there on), if any.
pub fn detail_loss_level(ratio: &[f64], threshold: f64) -> Option<usize> {
    ratio.iter().position(|&r| r < threshold).map(|j| j + 1)
}

/// The fraction of the reference's detail below which a level counts as lost.
pub const DETAIL_LOSS_THRESHOLD: f64 = 0.5;
