//! Evaluating a trained run: loading its newest checkpoint, extracting its surface (the SDF on
//! a grid over the bounding sphere's cube, marching cubes, largest component, mapped to world
//! coordinates by the scene's `scale_mat`), its image metrics on chosen views (masked PSNR over
//! the GT mask, as IDR reports, and mask IoU of the network's mask against the GT), and the
//! error-against-time record RUN/eval.csv that training writes as it goes.

use std::path::{Path, PathBuf};

use burn::tensor::Device;
use glam::DVec3;

use super::chamfer::{chamfer, evaluation_points, ChamferOptions};
use super::metrics::{mask_iou, masked_psnr};
use super::pose::pose_errors;
use crate::camera::Pose;
use crate::config::RunConfig;
use crate::data::Scene;
use crate::error::{Error, Result};
use crate::field::inference::SdfInference;
use crate::field::model::IdrModel;
use crate::mesh::extract::{extract_isosurface, ExtractOptions};
use crate::mesh::TriMesh;
use crate::render::render_view;
use crate::train::checkpoint::{
    latest_checkpoint, load_model, load_refined_poses, load_state, TrainState,
};
use crate::train::run::{read_run_config, CsvLog, RunInfo};

/// A run's newest checkpoint, ready to evaluate.
pub struct LoadedRun {
    pub config: RunConfig,
    pub info: RunInfo,
    pub model: IdrModel,
    pub state: TrainState,
    pub checkpoint: PathBuf,
    /// The checkpoint's refined poses when the run trained its cameras.
    pub poses: Option<Vec<Pose>>,
}

impl LoadedRun {
    /// The run's scene (at `downscale` if given, else the run's), with the refined poses when
    /// the run trained its cameras.
    pub fn scene(&self, downscale: Option<u32>) -> Result<Scene> {
        let mut scene = self.info.load_scene(downscale)?;
        if let Some(poses) = &self.poses {
            if poses.len() != scene.views.len() {
                return Err(Error::data(
                    &self.checkpoint,
                    format!(
                        "poses.json has {} views, the run's scene {}",
                        poses.len(),
                        scene.views.len()
                    ),
                ));
            }
            for (view, pose) in scene.views.iter_mut().zip(poses) {
                view.camera.pose = *pose;
            }
        }
        Ok(scene)
    }
}

/// Loads RUN's config, run.json and newest checkpoint.
pub fn load_run(run: &Path, device: &Device) -> Result<LoadedRun> {
    let info = RunInfo::read(run)?;
    let config = read_run_config(run)?;
    let checkpoint =
        latest_checkpoint(run)?.ok_or_else(|| Error::data(run, "the run has no checkpoint yet"))?;
    Ok(LoadedRun {
        model: load_model(&checkpoint, &config, device)?,
        state: load_state(&checkpoint)?,
        poses: load_refined_poses(&checkpoint)?,
        config,
        info,
        checkpoint,
    })
}

/// The zero level set of `model`'s SDF on a `resolution`³ grid over [−r, r]³ (r: the ray
/// tracer's bounding sphere), in world coordinates.
pub fn extract_surface(
    model: &IdrModel,
    config: &RunConfig,
    scale_mat: &glam::DMat4,
    resolution: usize,
    largest_component: bool,
) -> TriMesh {
    let sdf = SdfInference::from_network(&model.sdf);
    let r = config.ray_tracer.bounding_sphere;
    extract_isosurface(
        |p: &[DVec3]| sdf.sdf(p),
        &ExtractOptions {
            resolution,
            min: DVec3::splat(-r),
            max: DVec3::splat(r),
            iso: 0.0,
            largest_component,
            // The Eikonal term keeps |∇f| near 1; 2 leaves room (and the band doubles it).
            lipschitz: Some(2.0),
        },
        scale_mat,
    )
}

/// Image metrics of one view.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct ViewMetrics {
    pub view: String,
    /// Masked PSNR (dB) over the GT mask (the whole image without masks).
    pub psnr: Option<f64>,
    /// IoU of the rendered mask against the GT mask (None without masks).
    pub mask_iou: Option<f64>,
}

/// Renders views `indices` of `scene` (at the scene's resolution) and compares them.
pub fn view_metrics(
    model: &IdrModel,
    config: &RunConfig,
    scene: &Scene,
    indices: &[usize],
) -> Vec<ViewMetrics> {
    let sdf = SdfInference::from_network(&model.sdf);
    indices
        .iter()
        .filter_map(|&i| scene.views.get(i))
        .map(|view| {
            let r = render_view(
                &sdf,
                &model.appearance,
                &view.camera,
                view.image.width,
                view.image.height,
                &config.ray_tracer,
            );
            let all = crate::data::Grid::filled(view.image.width, view.image.height, true);
            let mask = view.mask.as_ref().unwrap_or(&all);
            ViewMetrics {
                view: view.name.clone(),
                psnr: masked_psnr(&r.rgb, &view.image, mask),
                mask_iou: view.mask.as_ref().and_then(|m| mask_iou(&r.mask, m)),
            }
        })
        .collect()
}

/// Mean of the present values.
pub fn mean_of(values: impl Iterator<Item = Option<f64>>) -> Option<f64> {
    let v: Vec<f64> = values.flatten().filter(|v| v.is_finite()).collect();
    (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
}

/// Evenly spread view indices: `count` of `total` (all when count ≥ total).
pub fn spread_views(total: usize, count: usize) -> Vec<usize> {
    if count >= total {
        return (0..total).collect();
    }
    (0..count).map(|k| k * total / count).collect()
}

/// The error-against-time evaluation during training (RUN/eval.csv): every `every_seconds`,
/// PSNR and mask IoU on a few views at reduced resolution and, with ground-truth points, the
/// Chamfer distance of a coarse extraction. Kept cheap by (1) few views, downscaled; (2) a
/// coarse grid; (3) waiting at least 9× the last evaluation's own duration after it ends before
/// the next, so evaluation takes at most 10% of the wall-clock time however slow it is.
pub struct PeriodicEval {
    pub every_seconds: f64,
    /// The evaluation scene (the training scene, usually downscaled).
    pub scene: Scene,
    pub views: Vec<usize>,
    /// Ground-truth points (world) and the Chamfer settings, when the data has them.
    pub gt: Option<(Vec<DVec3>, ChamferOptions)>,
    pub resolution: usize,
    /// Reference poses (the training scene's views, in order) for the pose-error columns.
    pub reference_poses: Option<Vec<Pose>>,
    log: Option<CsvLog>,
    next_at: f64,
    last_step: Option<usize>,
}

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

pub const EVAL_HEADER: &str = "seconds,step,psnr,mask_iou,chamfer,rotation_mean_deg,rotation_median_deg,centre_mean,eval_seconds";

impl PeriodicEval {
    pub fn new(
        every_seconds: f64,
        scene: Scene,
        views: Vec<usize>,
        gt: Option<(Vec<DVec3>, ChamferOptions)>,
        resolution: usize,
        reference_poses: Option<Vec<Pose>>,
    ) -> Self {
        PeriodicEval {
            every_seconds,
            scene,
            views,
            gt,
            resolution,
            reference_poses,
            log: None,
            next_at: 0.0,
            last_step: None,
        }
    }

    /// Whether an evaluation at `seconds` of training (and `step`) is due: the spacing rule, or
    /// `force`d unless the last one was at this very step (the end of a run whose last periodic
    /// evaluation fell on its final step).
    pub fn is_due(&self, step: usize, seconds: f64, force: bool) -> bool {
        if force {
            self.last_step != Some(step)
        } else {
            seconds >= self.next_at
        }
    }

    /// Evaluates when due (`seconds` of training so far); appends to RUN/eval.csv. `poses`: the
    /// refined poses of all views when cameras are trained (renders use them; with reference
    /// poses they give the pose-error columns).
    #[allow(clippy::too_many_arguments)]
    pub fn maybe_run(
        &mut self,
        run: &Path,
        model: &IdrModel,
        config: &RunConfig,
        poses: Option<&[Pose]>,
        step: usize,
        seconds: f64,
        force: bool,
    ) -> Result<Option<EvalRow>> {
        if !self.is_due(step, seconds, force) {
            return Ok(None);
        }
        let start = std::time::Instant::now();
        if let Some(poses) = poses {
            for (view, pose) in self.scene.views.iter_mut().zip(poses) {
                view.camera.pose = *pose;
            }
        }
        let names: Vec<String> = self.scene.views.iter().map(|v| v.name.clone()).collect();
        let errors = poses
            .zip(self.reference_poses.as_deref())
            .and_then(|(p, r)| pose_errors(p, r, &names));
        let metrics = view_metrics(model, config, &self.scene, &self.views);
        let chamfer_distance = self.gt.as_ref().and_then(|(gt, options)| {
            let mesh = extract_surface(model, config, &self.scene.scale_mat, self.resolution, true);
            if mesh.faces.is_empty() {
                return None;
            }
            let points = evaluation_points(&mesh, options);
            chamfer(&points, gt, options.max_dist).overall
        });
        let eval_seconds = start.elapsed().as_secs_f64();
        let row = EvalRow {
            seconds,
            step,
            psnr: mean_of(metrics.iter().map(|m| m.psnr)),
            mask_iou: mean_of(metrics.iter().map(|m| m.mask_iou)),
            chamfer: chamfer_distance,
            rotation_mean_deg: errors.as_ref().map(|e| e.rotation_mean_deg),
            rotation_median_deg: errors.as_ref().map(|e| e.rotation_median_deg),
            centre_mean: errors.as_ref().map(|e| e.centre_mean),
            eval_seconds,
        };
        if self.log.is_none() {
            self.log = Some(CsvLog::open(&run.join("eval.csv"), EVAL_HEADER)?);
        }
        let opt = |v: Option<f64>| v.map_or(String::new(), |v| format!("{v:.5}"));
        self.log.as_mut().expect("opened").row(&[
            format!("{seconds:.3}"),
            step.to_string(),
            opt(row.psnr),
            opt(row.mask_iou),
            opt(row.chamfer),
            opt(row.rotation_mean_deg),
            opt(row.rotation_median_deg),
            opt(row.centre_mean),
            format!("{eval_seconds:.3}"),
        ])?;
        // The next one waits until this one is at most a tenth of the time since it started.
        self.next_at = seconds + eval_seconds + self.every_seconds.max(9.0 * eval_seconds);
        self.last_step = Some(step);
        Ok(Some(row))
    }
}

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
