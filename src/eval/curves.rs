//! Error-against-run-time curves of training runs (RUN/eval.png, `idr eval --curve`): PSNR and
//! mask IoU against seconds, and the Chamfer distance, the resolved scale and the mean camera rotation error when a
//! run recorded them, one line per run.

use std::path::Path;

use super::eval_csv::EvalRow;
use crate::error::Result;
use crate::plot::{plot_panels, Series};

/// Error against run time of one or more runs: PSNR, mask IoU and (where recorded) Chamfer,
/// resolved scale and the mean camera rotation error against wall-clock seconds.
pub fn plot_eval_curves(path: &Path, runs: &[(String, Vec<EvalRow>)]) -> Result<()> {
    let series = |value: fn(&EvalRow) -> Option<f64>| -> Vec<Series> {
        runs.iter()
            .map(|(name, rows)| {
                let pts = rows
                    .iter()
                    .filter_map(|r| value(r).map(|v| (r.seconds, v)))
                    .collect();
                (name.clone(), pts)
            })
            .collect()
    };
    let mut panels = vec![
        ("PSNR", "seconds", "dB", series(|r| r.psnr)),
        ("mask IoU", "seconds", "IoU", series(|r| r.mask_iou)),
    ];
    let optional = [
        ("Chamfer", "distance (world units)", series(|r| r.chamfer)),
        (
            "resolved scale",
            "local scale (world units)",
            series(|r| r.resolved_scale),
        ),
        (
            "camera rotation error (mean)",
            "degrees",
            series(|r| r.rotation_mean_deg),
        ),
    ];
    for (title, unit, values) in optional {
        if values.iter().any(|(_, p)| !p.is_empty()) {
            panels.push((title, "seconds", unit, values));
        }
    }
    plot_panels(path, &panels)
}
