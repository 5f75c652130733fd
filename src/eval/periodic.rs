//! The error-against-time record of a training run (RUN/eval.csv, drawn into RUN/eval.png at
//! the end), as the trainer's [`Evaluation`]: PSNR and mask IoU on a few views at reduced
//! resolution, with ground truth the Chamfer distance of a coarse extraction (culled by the
//! masks as `idr eval --data` culls) and its resolved scale (at [`super::resolved_scale::PERIODIC_LEVELS`]
//! levels), with refined cameras their pose errors.

use std::path::{Path, PathBuf};
use std::time::Instant;

use super::curves::plot_eval_curves;
use super::eval_csv::{format_row, read_eval_csv, upgrade_eval_csv, EvalRow, EVAL_HEADER};
use super::ground_truth::GroundTruth;
use super::view_metrics::{mean_of, view_metrics};
use crate::camera::alignment::pose_errors;
use crate::camera::Pose;
use crate::config::RunConfig;
use crate::data::{downscale_views, Scene};
use crate::error::Result;
use crate::field::model::IdrModel;
use crate::render::surface::extract_surface;
use crate::run::csv_log::CsvLog;
use crate::train::evaluation::Evaluation;

/// A row in a few words: `PSNR 24.1 dB, IoU 0.981, Chamfer 2.13e-3 at step 1500` (the columns
/// the row has).
pub fn summary_of(row: &EvalRow) -> String {
    let mut parts = Vec::new();
    if let Some(p) = row.psnr {
        parts.push(format!("PSNR {p:.2} dB"));
    }
    if let Some(iou) = row.mask_iou {
        parts.push(format!("IoU {iou:.3}"));
    }
    if let Some(c) = row.chamfer {
        parts.push(format!("Chamfer {c:.3e}"));
    }
    if let Some(r) = row.rotation_mean_deg {
        parts.push(format!("rotation error {r:.3}°"));
    }
    format!("{} at step {}", parts.join(", "), row.step)
}

/// When the periodic evaluation runs: every `every` seconds of training, and at least 9× its own
/// duration (without the multiscale comparison) after one ends, so that it takes at most a tenth
/// of the time however slow it is; the multiscale comparison (the resolved-scale column, ~3 s
/// on a genus-0 mesh of the bunny or spot scenes where the rest takes ~0.5–1 s) by the same
/// rule on its own duration, in the evaluations that fall after that (and in the run's last).
/// Each of the two thus takes at most a tenth of the time; before, one 9× rule over both put
/// ~35 s between the first evaluations of a 20-s cadence.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Spacing {
    every: f64,
    /// Seconds of training at which the next evaluation is due.
    pub next_at: f64,
    /// … and from which the next one computes the multiscale comparison.
    pub next_multiscale_at: f64,
}

impl Spacing {
    pub fn new(every: f64) -> Self {
        Spacing {
            every,
            next_at: 0.0,
            next_multiscale_at: 0.0,
        }
    }

    /// Whether an evaluation at `seconds` computes the multiscale comparison.
    pub fn multiscale_due(&self, seconds: f64) -> bool {
        seconds >= self.next_multiscale_at
    }

    /// After an evaluation at `seconds` that took `total` seconds, `multiscale` of them in the
    /// multiscale comparison (`None`: not computed).
    pub fn after(&mut self, seconds: f64, total: f64, multiscale: Option<f64>) {
        let rest = total - multiscale.unwrap_or(0.0);
        self.next_at = seconds + total + self.every.max(9.0 * rest);
        if let Some(m) = multiscale {
            self.next_multiscale_at = seconds + total + 9.0 * m;
        }
    }
}

/// Evenly spread view indices: `count` of `total` (all when count ≥ total).
fn spread_views(total: usize, count: usize) -> Vec<usize> {
    if count >= total {
        return (0..total).collect();
    }
    (0..count).map(|k| k * total / count).collect()
}

/// The error-against-time evaluation during training (RUN/eval.csv): every `train.eval_seconds`,
/// PSNR and mask IoU on a few views at reduced resolution and, with ground-truth points, the
/// Chamfer distance of a coarse extraction. Kept cheap by (1) few views, downscaled; (2) a
/// coarse grid; (3) the [`Spacing`] rule.
pub struct PeriodicEval {
    run: PathBuf,
    config: RunConfig,
    /// The evaluation scene (the training scene, usually downscaled).
    scene: Scene,
    views: Vec<usize>,
    /// The ground truth of the Chamfer column, when the data has it.
    gt: Option<GroundTruth>,
    resolution: usize,
    /// Reference poses (the training scene's views, in order) for the pose-error columns.
    reference_poses: Option<Vec<Pose>>,
    log: Option<CsvLog>,
    spacing: Spacing,
    last_step: Option<usize>,
    /// The latest row written.
    latest: Option<EvalRow>,
}

impl PeriodicEval {
    /// The evaluation that `config.train` asks for (every `eval_seconds`, on `eval_views` views
    /// downscaled by `eval_downscale`, with a `eval_resolution`³ extraction for the Chamfer
    /// distance to `gt`) of a training of `scene` into `run`, ready to hand to the trainer;
    /// `None` when `eval_seconds` is 0 (no evaluation during training).
    pub fn for_training(
        run: &Path,
        scene: &Scene,
        config: &RunConfig,
        gt: Option<GroundTruth>,
        reference_poses: Option<Vec<Pose>>,
    ) -> Option<Box<dyn Evaluation>> {
        let t = &config.train;
        if t.eval_seconds <= 0.0 {
            return None;
        }
        let mut scene = scene.clone();
        downscale_views(&mut scene.views, t.eval_downscale);
        let views = spread_views(scene.views.len(), t.eval_views);
        Some(Box::new(PeriodicEval {
            run: run.to_path_buf(),
            config: config.clone(),
            scene,
            views,
            gt,
            resolution: t.eval_resolution,
            reference_poses,
            log: None,
            spacing: Spacing::new(t.eval_seconds),
            last_step: None,
            latest: None,
        }))
    }

    /// The measurements of one evaluation (its duration included), the resolved scale only with
    /// `multiscale`; and the seconds its multiscale comparison took (`None`: not computed).
    fn measure(
        &mut self,
        model: &IdrModel,
        poses: Option<&[Pose]>,
        step: usize,
        seconds: f64,
        multiscale: bool,
    ) -> (EvalRow, Option<f64>) {
        let start = Instant::now();
        if let Some(poses) = poses {
            for (view, pose) in self.scene.views.iter_mut().zip(poses) {
                view.camera.pose = *pose;
            }
        }
        let names: Vec<String> = self.scene.views.iter().map(|v| v.name.clone()).collect();
        let errors = poses
            .zip(self.reference_poses.as_deref())
            .and_then(|(p, r)| pose_errors(p, r, &names));
        let metrics = view_metrics(model, &self.config, &self.scene, &self.views);
        let mut multiscale_seconds = None;
        let (chamfer_distance, resolved_scale) = self.gt.as_ref().map_or((None, None), |gt| {
            let mesh = extract_surface(
                model,
                &self.config,
                &self.scene.scale_mat,
                self.resolution,
                true,
            );
            if mesh.faces.is_empty() {
                return (None, None);
            }
            let resolved_scale = multiscale.then(|| {
                let start = Instant::now();
                let scale = gt.multiscale(&mesh).resolved_scale();
                multiscale_seconds = Some(start.elapsed().as_secs_f64());
                scale
            });
            (gt.chamfer(&mesh), resolved_scale.flatten())
        });
        let row = EvalRow {
            seconds,
            step,
            psnr: mean_of(metrics.iter().map(|m| m.psnr)),
            mask_iou: mean_of(metrics.iter().map(|m| m.mask_iou)),
            chamfer: chamfer_distance,
            resolved_scale,
            rotation_mean_deg: errors.as_ref().map(|e| e.rotation_mean_deg),
            rotation_median_deg: errors.as_ref().map(|e| e.rotation_median_deg),
            centre_mean: errors.as_ref().map(|e| e.centre_mean),
            eval_seconds: start.elapsed().as_secs_f64(),
        };
        (row, multiscale_seconds)
    }
}

impl Evaluation for PeriodicEval {
    /// The spacing rule, or at the end of the run unless the last evaluation was at this very
    /// step (a run whose last periodic evaluation fell on its final step).
    fn is_due(&self, step: usize, seconds: f64, last: bool) -> bool {
        if last {
            self.last_step != Some(step)
        } else {
            seconds >= self.spacing.next_at
        }
    }

    /// Opens RUN/eval.csv after the rows up to `step` (a resumed run drops those of the steps
    /// it trains again; a file of the older header gains the resolved-scale column).
    fn start(&mut self, step: usize, _: f64) -> Result<()> {
        upgrade_eval_csv(&self.run.join("eval.csv"))?;
        self.log = Some(CsvLog::open_after_step(
            &self.run.join("eval.csv"),
            EVAL_HEADER,
            1,
            step,
        )?);
        Ok(())
    }

    /// Appends a row to RUN/eval.csv; `poses`: the refined poses of all views when cameras are
    /// trained (renders use them; with reference poses they give the pose-error columns).
    fn evaluate(
        &mut self,
        model: &IdrModel,
        poses: Option<&[Pose]>,
        step: usize,
        seconds: f64,
        last: bool,
    ) -> Result<()> {
        let multiscale = last || self.spacing.multiscale_due(seconds);
        let (row, multiscale_seconds) = self.measure(model, poses, step, seconds, multiscale);
        if self.log.is_none() {
            self.log = Some(CsvLog::open(&self.run.join("eval.csv"), EVAL_HEADER)?);
        }
        self.log.as_mut().expect("opened").row(&format_row(&row))?;
        self.spacing
            .after(seconds, row.eval_seconds, multiscale_seconds);
        self.last_step = Some(step);
        self.latest = Some(row);
        Ok(())
    }

    fn summary(&self) -> Option<String> {
        self.latest.as_ref().map(summary_of)
    }

    /// Draws RUN/eval.csv into RUN/eval.png.
    fn finish(&mut self) -> Result<()> {
        let rows = read_eval_csv(&self.run.join("eval.csv"))?;
        let name = self
            .run
            .file_name()
            .map_or_else(|| "run".into(), |n| n.to_string_lossy().into_owned());
        plot_eval_curves(&self.run.join("eval.png"), &[(name, rows)])
    }
}
