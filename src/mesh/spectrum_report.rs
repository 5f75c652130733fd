//! Reports of multiscale detail spectra: the table `idr spectrum` prints (per-level statistics,
//! ratios to a reference, the fitted power laws E|d_n| = σ √(2/π) ℓ^H over the trusted levels
//! and the detail-loss level among them; untrusted levels are marked `*`) and the log–log PNG
//! plot of mean |normal detail| against mean local scale. The
//! statistics themselves are computed in [`super::spectrum`].

use std::path::Path;

use super::mesh_spectrum::{compare_spectra, MeshSpectrum, SpectrumComparison};
use super::spectrum::{fit_power_law, LevelSpectrum, DETAIL_LOSS_THRESHOLD};
use crate::error::{Error, Result};
use crate::plot::{plot_panels, Series};

/// The table `idr spectrum` prints: one row per level (`*` after the level where it is not
/// trusted), with the ratio to a reference spectrum when given, then the power law(s) fitted
/// over the trusted levels and the detail-loss level among the levels both trust.
pub fn format_table(test: &MeshSpectrum, reference: Option<&MeshSpectrum>) -> String {
    let mut out = String::from("level  vertices   mean scale    mean |d_n|    mean |d_par|");
    if reference.is_some() {
        out.push_str("   ref |d_n|     ratio");
    }
    out.push('\n');
    let comparison = reference.map(|r| compare_spectra(test, r));
    for (j, l) in test.levels.iter().enumerate() {
        let mark = if j < test.trusted { ' ' } else { '*' };
        out.push_str(&format!(
            "{:>4}{mark}  {:>8}  {:>11.4e}  {:>12.4e}  {:>13.4e}",
            l.level, l.count, l.mean_scale, l.mean_abs_normal, l.mean_abs_parallel
        ));
        if let Some(rl) = reference.and_then(|r| r.levels.get(j)) {
            let mark = if j < reference.map_or(0, |r| r.trusted) {
                ' '
            } else {
                '*'
            };
            let q = comparison
                .as_ref()
                .and_then(|c| c.ratio.get(j))
                .map_or_else(|| "-".to_string(), |q| format!("{q:.3}"));
            out.push_str(&format!("  {:>10.4e}{mark} {q:>8}", rl.mean_abs_normal));
        }
        out.push('\n');
    }
    let law = |name: &str, s: &MeshSpectrum| match fit_power_law(s.trusted_levels()) {
        Some(p) => format!(
            "{name}: Hurst exponent H = {:.3}, roughness sigma = {:.4e} (levels 1-{})\n",
            p.hurst, p.sigma, s.trusted
        ),
        None => format!("{name}: no power law (fewer than two trusted levels with detail)\n"),
    };
    out.push_str(&law("fit", test));
    if let (Some(r), Some(c)) = (reference, &comparison) {
        out.push_str(&law("reference fit", r));
        out.push_str(&describe_comparison(c));
        out.push('\n');
    }
    out
}

/// One line on the resolved scale of a comparison.
pub fn describe_comparison(c: &SpectrumComparison) -> String {
    let percent = 100.0 * DETAIL_LOSS_THRESHOLD;
    match (c.lost_from, c.resolved_scale) {
        (Some(j), Some(scale)) => format!(
            "detail lost from level {j} on (resolved scale {scale:.4e}): below {percent:.0}% of the reference"
        ),
        (None, Some(scale)) => format!(
            "no trusted level (1-{}) falls below {percent:.0}% of the reference detail (resolved scale <= {scale:.4e})",
            c.ratio.len()
        ),
        _ => "no level is trusted in both spectra: no resolved scale".to_string(),
    }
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
