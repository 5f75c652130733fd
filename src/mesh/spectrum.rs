//! Multiscale detail spectra of semi-regular meshes: per level, the mean |normal detail| and
//! the mean local scale; the least-squares line log E|d_n| = log(σ √(2/π)) + H log ℓ gives the
//! Hurst exponent H and the roughness σ (for d_n ~ N(0, σ² ℓ^{2H}), E|d_n| = σ ℓ^H √(2/π)).
//! Comparing two spectra level by level shows the scale at which a reconstruction loses detail.

use std::path::Path;

use crate::plot::{plot_panels, Series};
use glam::DVec3;

use super::subdivision::SemiRegularMesh;
use super::wavelet::{forward, local_details};
use crate::error::{Error, Result};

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

/// The table `idr spectrum` prints: one row per level, with the ratio to a reference spectrum
/// when given, then the fitted power law(s) and the detail-loss level.
pub fn format_table(test: &[LevelSpectrum], reference: Option<&[LevelSpectrum]>) -> String {
    let mut out = String::from("level  vertices   mean scale    mean |d_n|    mean |d_par|");
    if reference.is_some() {
        out.push_str("   ref |d_n|     ratio");
    }
    out.push('\n');
    let ratio = reference.map(|r| detail_ratio(test, r));
    for (j, l) in test.iter().enumerate() {
        out.push_str(&format!(
            "{:>5}  {:>8}  {:>11.4e}  {:>12.4e}  {:>13.4e}",
            l.level, l.count, l.mean_scale, l.mean_abs_normal, l.mean_abs_parallel
        ));
        if let (Some(r), Some(ratio)) = (reference, &ratio) {
            out.push_str(&format!(
                "  {:>10.4e}  {:>8.3}",
                r[j].mean_abs_normal, ratio[j]
            ));
        }
        out.push('\n');
    }
    let law = |name: &str, s: &[LevelSpectrum]| match fit_power_law(s) {
        Some(p) => format!(
            "{name}: Hurst exponent H = {:.3}, roughness sigma = {:.4e}\n",
            p.hurst, p.sigma
        ),
        None => format!("{name}: no power law (fewer than two levels with detail)\n"),
    };
    out.push_str(&law("fit", test));
    if let (Some(r), Some(ratio)) = (reference, &ratio) {
        out.push_str(&law("reference fit", r));
        match detail_loss_level(ratio, DETAIL_LOSS_THRESHOLD) {
            Some(j) => out.push_str(&format!(
                "detail lost from level {j} on (scale {:.4e}): below {:.0}% of the reference\n",
                test[j - 1].mean_scale,
                100.0 * DETAIL_LOSS_THRESHOLD
            )),
            None => out.push_str(&format!(
                "no level falls below {:.0}% of the reference detail\n",
                100.0 * DETAIL_LOSS_THRESHOLD
            )),
        }
    }
    out
}

/// The fraction of the reference's detail below which a level counts as lost.
pub const DETAIL_LOSS_THRESHOLD: f64 = 0.5;

/// Writes a log–log plot of mean |normal detail| against mean local scale, one line per
/// named spectrum, to a PNG.
pub fn plot_spectra(path: &Path, spectra: &[(&str, &[LevelSpectrum])]) -> Result<()> {
    let series: Vec<Series> = spectra
        .iter()
        .map(|(name, s)| {
            let pts = s
                .iter()
                .filter(|l| l.mean_abs_normal > 0.0 && l.mean_scale > 0.0)
                .map(|l| (l.mean_scale.log10(), l.mean_abs_normal.log10()))
                .collect();
            (name.to_string(), pts)
        })
        .collect();
    if series.iter().all(|(_, p)| p.is_empty()) {
        return Err(Error::data(
            path,
            "no level has a non-zero detail: nothing to plot",
        ));
    }
    plot_panels(
        path,
        &[(
            "detail spectrum",
            "log10 local scale ℓ",
            "log10 mean |normal detail|",
            series,
        )],
    )
}
