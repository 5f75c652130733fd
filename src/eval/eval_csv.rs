//! RUN/eval.csv, the error-against-run-time record of a training run: one row per evaluation
//! (seconds, step, PSNR, mask IoU, Chamfer, resolved scale, pose errors, the evaluation's own
//! duration), written
//! by [`super::periodic`] and read back for the curves of [`super::curves`].

use std::path::Path;

use crate::error::{Error, Result};

/// One row of eval.csv.
#[derive(Clone, Debug, PartialEq)]
pub struct EvalRow {
    pub seconds: f64,
    pub step: usize,
    pub psnr: Option<f64>,
    pub mask_iou: Option<f64>,
    pub chamfer: Option<f64>,
    /// The resolved scale of the multiscale comparison with the GT (world units).
    pub resolved_scale: Option<f64>,
    /// Mean and median rotation error (degrees) and mean centre error of refined cameras.
    pub rotation_mean_deg: Option<f64>,
    pub rotation_median_deg: Option<f64>,
    pub centre_mean: Option<f64>,
    /// How long this evaluation took.
    pub eval_seconds: f64,
}

/// The header line of eval.csv.
pub const EVAL_HEADER: &str = "seconds,step,psnr,mask_iou,chamfer,resolved_scale,rotation_mean_deg,rotation_median_deg,centre_mean,eval_seconds";

/// The header of runs written before the resolved-scale column, still read.
const EVAL_HEADER_WITHOUT_RESOLVED_SCALE: &str = "seconds,step,psnr,mask_iou,chamfer,rotation_mean_deg,rotation_median_deg,centre_mean,eval_seconds";

/// Reads RUN/eval.csv back (either header; a column a file lacks reads as empty).
pub fn read_eval_csv(path: &Path) -> Result<Vec<EvalRow>> {
    let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
    let mut lines = text.lines();
    let header = lines.next().unwrap_or_default();
    if header != EVAL_HEADER && header != EVAL_HEADER_WITHOUT_RESOLVED_SCALE {
        return Err(Error::data(
            path,
            format!("expected the header `{EVAL_HEADER}`"),
        ));
    }
    let names: Vec<&str> = header.split(',').collect();
    lines
        .enumerate()
        .map(|(k, line)| {
            let bad = || Error::data(path, format!("line {}: malformed row `{line}`", k + 2));
            let f: Vec<&str> = line.split(',').collect();
            if f.len() != names.len() {
                return Err(bad());
            }
            let field = |name: &str| names.iter().position(|&n| n == name).map_or("", |i| f[i]);
            let opt = |name: &str| -> Result<Option<f64>> {
                match field(name) {
                    "" => Ok(None),
                    s => s.parse().map(Some).map_err(|_| bad()),
                }
            };
            Ok(EvalRow {
                seconds: field("seconds").parse().map_err(|_| bad())?,
                step: field("step").parse().map_err(|_| bad())?,
                psnr: opt("psnr")?,
                mask_iou: opt("mask_iou")?,
                chamfer: opt("chamfer")?,
                resolved_scale: opt("resolved_scale")?,
                rotation_mean_deg: opt("rotation_mean_deg")?,
                rotation_median_deg: opt("rotation_median_deg")?,
                centre_mean: opt("centre_mean")?,
                eval_seconds: field("eval_seconds").parse().map_err(|_| bad())?,
            })
        })
        .collect()
}

/// The fields of one row, in the order of [`EVAL_HEADER`] (missing values empty).
pub fn format_row(row: &EvalRow) -> Vec<String> {
    let opt = |v: Option<f64>| v.map_or(String::new(), |v| format!("{v:.5}"));
    vec![
        format!("{:.3}", row.seconds),
        row.step.to_string(),
        opt(row.psnr),
        opt(row.mask_iou),
        opt(row.chamfer),
        row.resolved_scale
            .map_or(String::new(), |v| format!("{v:.5e}")),
        opt(row.rotation_mean_deg),
        opt(row.rotation_median_deg),
        opt(row.centre_mean),
        format!("{:.3}", row.eval_seconds),
    ]
}

/// Rewrites an eval.csv of the older header (no resolved-scale column) with [`EVAL_HEADER`],
/// so that a resumed run appends rows of one shape; other files are left as they are.
pub fn upgrade_eval_csv(path: &Path) -> Result<()> {
    let old = std::fs::read_to_string(path)
        .is_ok_and(|text| text.lines().next() == Some(EVAL_HEADER_WITHOUT_RESOLVED_SCALE));
    if !old {
        return Ok(());
    }
    let mut text = format!("{EVAL_HEADER}\n");
    for row in read_eval_csv(path)? {
        text.push_str(&format_row(&row).join(","));
        text.push('\n');
    }
    std::fs::write(path, text).map_err(|e| Error::io(path, e))
}
