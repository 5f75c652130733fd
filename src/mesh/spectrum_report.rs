//! Reports of multiscale detail spectra: the table `idr spectrum` prints (per-level statistics,
//! ratios to a reference, the fitted power laws E|d_n| = σ √(2/π) ℓ^H and the detail-loss
//! level) and the log–log PNG plot of mean |normal detail| against mean local scale. The
//! statistics themselves are computed in [`super::spectrum`].

use std::path::Path;

use super::spectrum::{
    detail_loss_level, detail_ratio, fit_power_law, LevelSpectrum, DETAIL_LOSS_THRESHOLD,
};
use crate::error::{Error, Result};
use crate::plot::{plot_panels, Series};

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
