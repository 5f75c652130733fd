//! RUN/eval.csv, the error-against-run-time record of a training run: one row per evaluation
//! (seconds, step, PSNR, mask IoU, Chamfer, pose errors, the evaluation's own duration), written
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
    /// Mean and median rotation error (degrees) and mean centre error of refined cameras.
    pub rotation_mean_deg: Option<f64>,
    pub rotation_median_deg: Option<f64>,
    pub centre_mean: Option<f64>,
    /// How long this evaluation took.
    pub eval_seconds: f64,
}

/// The header line of eval.csv.
pub const EVAL_HEADER: &str = "seconds,step,psnr,mask_iou,chamfer,rotation_mean_deg,rotation_median_deg,centre_mean,eval_seconds";

/// Reads RUN/eval.csv back.
pub fn read_eval_csv(path: &Path) -> Result<Vec<EvalRow>> {
    let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
    let mut lines = text.lines();
    if lines.next() != Some(EVAL_HEADER) {
        return Err(Error::data(
            path,
            format!("expected the header `{EVAL_HEADER}`"),
        ));
    }
    lines
        .enumerate()
        .map(|(k, line)| {
            let bad = || Error::data(path, format!("line {}: malformed row `{line}`", k + 2));
            let f: Vec<&str> = line.split(',').collect();
            if f.len() != 9 {
                return Err(bad());
            }
            let opt = |s: &str| -> Result<Option<f64>> {
                if s.is_empty() {
                    Ok(None)
                } else {
                    s.parse().map(Some).map_err(|_| bad())
                }
            };
            Ok(EvalRow {
                seconds: f[0].parse().map_err(|_| bad())?,
                step: f[1].parse().map_err(|_| bad())?,
                psnr: opt(f[2])?,
                mask_iou: opt(f[3])?,
                chamfer: opt(f[4])?,
                rotation_mean_deg: opt(f[5])?,
                rotation_median_deg: opt(f[6])?,
                centre_mean: opt(f[7])?,
                eval_seconds: f[8].parse().map_err(|_| bad())?,
            })
        })
        .collect()
}
