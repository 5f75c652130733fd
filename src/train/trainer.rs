//! The training loop of IDR: per step one view, N random pixels, the loss of [`super::step`],
//! backward, Adam with IDR's schedule (learning rate and mask-loss α by fraction of training);
//! RUN/log.csv, checkpoints, renders of a chosen view; with `train.train_cameras` the poses of
//! [`super::cameras`] are a second module with their own Adam (constant learning rate, as IDR),
//! and with reference poses their errors are reported at the start, in RUN/eval.csv and at the
//! end; a NaN or Inf in any loss term or
//! parameter gradient skips the step (named in the message) and keeps the last good state, so
//! it never reaches a checkpoint. `steps`, a time limit or a stop flag (Ctrl-C) end training
//! cleanly with a final checkpoint, final renders and the log flushed.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Instant;

use burn::module::{Module, ModuleVisitor, ParamId};
use burn::optim::{AdamConfig, GradientsParams, ModuleOptimizer};
use burn::tensor::{Device, Tensor};
use indicatif::{ProgressBar, ProgressStyle};
use rand::rngs::StdRng;
use rand::SeedableRng;

use super::cameras::CameraRefinement;
use super::checkpoint::{
    latest_checkpoint, load_cameras, load_model, load_optimizer, load_state, save_checkpoint,
    CameraCheckpoint, TrainState,
};
use super::run::{prepare_run_dir, CameraReference, CsvLog, RunInfo, RunStart};
use super::sampling::{sample_batch, sample_view};
use super::step::{step_loss, LossSwitches, RayTensors};
use crate::camera::{Camera, Pose};
use crate::config::RunConfig;
use crate::data::image::{write_mask_png, write_rgb_png};
use crate::data::{LoadOptions, Scene};
use crate::error::{Error, Result};
use crate::eval::chamfer::ChamferOptions;
use crate::eval::pose::{pose_errors, PoseErrors};
use crate::eval::run_eval::{spread_views, PeriodicEval};
use crate::field::inference::SdfInference;
use crate::field::model::IdrModel;
use crate::render::render_view;

/// How a training session runs.
#[derive(Clone, Debug, Default)]
pub struct TrainOptions {
    /// Stop after this many wall-clock seconds of this session.
    pub time_limit: Option<f64>,
    /// Set from outside (Ctrl-C) to stop after the current step.
    pub stop: Arc<AtomicBool>,
    /// Draw a progress bar (off in tests).
    pub progress_bar: bool,
    /// Ground-truth surface points (world coordinates) and Chamfer settings for the
    /// error-against-time record.
    pub gt: Option<(Vec<glam::DVec3>, ChamferOptions)>,
    /// Reference poses of the scene's views (in order) for the pose-error report.
    pub reference_poses: Option<Vec<Pose>>,
    /// Where those came from (written to run.json for `idr eval`).
    pub camera_reference: Option<CameraReference>,
}

/// Why training ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum StopReason {
    /// All `train.steps` done.
    Finished,
    TimeLimit,
    Interrupted,
}

/// What a session did.
#[derive(Clone, Debug)]
pub struct TrainSummary {
    pub start_step: usize,
    pub end_step: usize,
    /// Total training seconds of the run (all sessions).
    pub seconds: f64,
    pub reason: StopReason,
    /// Steps skipped for a NaN/Inf.
    pub bad_steps: usize,
    pub final_checkpoint: PathBuf,
    /// The loss terms each step uses (mask off for scenes without masks).
    pub switches: LossSwitches,
    /// Pose errors against the reference at the start and the end of this session.
    pub pose_errors: Option<(PoseErrors, PoseErrors)>,
}

/// The refined cameras of a run and their Adam state.
type Cameras = (CameraRefinement, ModuleOptimizer);

/// View `view`'s camera: the scene's, with the refined pose when cameras are trained.
fn camera_of(scene: &Scene, cameras: Option<&Cameras>, view: usize) -> Camera {
    let mut camera = scene.views[view].camera;
    if let Some((refinement, _)) = cameras {
        camera.pose = refinement.pose(view);
    }
    camera
}

fn checkpoint_of(cameras: &Option<Cameras>) -> Option<CameraCheckpoint<'_>> {
    cameras
        .as_ref()
        .map(|(refinement, optimizer)| CameraCheckpoint {
            refinement,
            optimizer,
        })
}

/// Seed of step `step`'s pixel and Eikonal samples: training is reproducible and a resumed
/// run draws what an uninterrupted one would.
fn step_seed(seed: u64, step: usize) -> u64 {
    seed ^ (step as u64 + 1).wrapping_mul(0x9E37_79B9_7F4A_7C15)
}

/// The loss terms a scene supports.
pub fn loss_switches(config: &RunConfig, scene: &Scene) -> LossSwitches {
    LossSwitches {
        rgb: config.loss.rgb,
        mask: config.loss.mask && scene.has_masks(),
        eikonal: config.loss.eikonal,
    }
}

/// The first parameter whose gradient holds a NaN or Inf.
struct NonFiniteGradient<'a> {
    grads: &'a GradientsParams,
    found: Option<String>,
}

impl ModuleVisitor for NonFiniteGradient<'_> {
    fn visit_float_with_path<const D: usize>(
        &mut self,
        path: &[String],
        id: ParamId,
        _value: &Tensor<D>,
    ) {
        if self.found.is_some() {
            return;
        }
        if let Some(g) = self.grads.get::<D>(id) {
            let sum: f64 = g.abs().sum().into_scalar::<f64>();
            if !sum.is_finite() {
                self.found = Some(path.join("."));
            }
        }
    }
}

/// The error that ends a run after `count` bad steps in a row.
fn stopped(step: usize, count: usize, problem: &str, run: &Path) -> Error {
    Error::Invalid(format!(
        "training stopped at step {step}: {count} steps in a row with a NaN or Inf ({problem}); the checkpoints in {} hold the last good state",
        super::checkpoint::checkpoints_dir(run).display()
    ))
}

/// Trains `scene` (read with `load`) into `run`.
pub fn train(
    scene: &Scene,
    load: &LoadOptions,
    config: &RunConfig,
    run: &Path,
    start: RunStart,
    options: &TrainOptions,
    device: &Device,
) -> Result<TrainSummary> {
    if scene.views.is_empty() {
        return Err(Error::data(&scene.root, "the scene has no views"));
    }
    prepare_run_dir(run, start)?;
    // On resume, the newest checkpoint of RUN (loaded with `config`, the run's own config as the
    // caller read it, possibly with a longer schedule).
    let checkpoint = if start == RunStart::Resume {
        latest_checkpoint(run)?
    } else {
        None
    };
    let (mut model, mut optimizer, state, loaded_cameras) = match &checkpoint {
        Some(dir) => (
            load_model(dir, config, device)?,
            load_optimizer(dir, AdamConfig::new().init())?,
            load_state(dir)?,
            load_cameras(dir, device)?,
        ),
        None => (
            IdrModel::new(config, device),
            AdamConfig::new().init(),
            TrainState::default(),
            None,
        ),
    };
    // Refinement starts from the scene's poses, or continues a checkpoint's.
    let mut cameras: Option<Cameras> = match (config.train.train_cameras, loaded_cameras) {
        (false, _) => None,
        (true, Some(loaded)) if loaded.0.len() != scene.views.len() => {
            return Err(Error::data(
                checkpoint.as_deref().unwrap_or(run),
                format!(
                    "the checkpoint refines {} cameras, the scene has {} views",
                    loaded.0.len(),
                    scene.views.len()
                ),
            ));
        }
        (true, Some(loaded)) => Some(loaded),
        (true, None) => Some((
            CameraRefinement::new(scene.views.iter().map(|v| v.camera.pose).collect(), device),
            AdamConfig::new().init(),
        )),
    };
    let current_poses = |cameras: &Option<Cameras>| -> Vec<Pose> {
        match cameras {
            Some((refinement, _)) => refinement.poses(),
            None => scene.views.iter().map(|v| v.camera.pose).collect(),
        }
    };
    let names: Vec<String> = scene.views.iter().map(|v| v.name.clone()).collect();
    let report = |cameras: &Option<Cameras>| {
        options
            .reference_poses
            .as_ref()
            .and_then(|r| pose_errors(&current_poses(cameras), r, &names))
    };
    let start_errors = report(&cameras);
    if let Some(e) = &start_errors {
        println!("camera poses at the start: {}", e.summary());
    }
    // Written once the checkpoint is known to fit it, so a wrong config never replaces a run's.
    let path = run.join("config.toml");
    std::fs::write(&path, config.to_toml()).map_err(|e| Error::io(&path, e))?;
    if start != RunStart::Resume {
        let mut info = RunInfo::new(scene, load);
        info.camera_reference = options.camera_reference.clone();
        info.write(run)?;
    }
    let switches = loss_switches(config, scene);
    let t = &config.train;
    let mut log = CsvLog::open(
        &run.join("log.csv"),
        "step,seconds,loss,rgb_loss,mask_loss,eikonal_loss,alpha,learning_rate,surface_rays",
    )?;
    let bar = if options.progress_bar {
        let bar = ProgressBar::new(t.steps as u64);
        bar.set_style(
            ProgressStyle::with_template(
                "{elapsed_precise} [{bar:30}] {pos}/{len} {per_sec} ETA {eta} {msg}",
            )
            .expect("valid template")
            .progress_chars("=> "),
        );
        bar
    } else {
        ProgressBar::hidden()
    };
    bar.set_position(state.step as u64);
    let mut evaluator = (t.eval_seconds > 0.0).then(|| {
        let mut eval_scene = scene.clone();
        crate::data::downscale_views(&mut eval_scene.views, t.eval_downscale);
        let views = spread_views(eval_scene.views.len(), t.eval_views);
        PeriodicEval::new(
            t.eval_seconds,
            eval_scene,
            views,
            options.gt.clone(),
            t.eval_resolution,
            options.reference_poses.clone(),
        )
    });
    // A checkpoint of the current state, and an evaluation (when due, or `force`d).
    let checkpoint_now = |model: &IdrModel,
                          optimizer: &ModuleOptimizer,
                          cameras: &Option<Cameras>,
                          state: &TrainState| {
        save_checkpoint(
            run,
            model,
            optimizer,
            checkpoint_of(cameras),
            state,
            t.checkpoints_kept,
        )
    };
    let evaluate = |evaluator: &mut Option<PeriodicEval>,
                    model: &IdrModel,
                    cameras: &Option<Cameras>,
                    state: &TrainState,
                    force: bool|
     -> Result<()> {
        if let Some(e) = evaluator
            .as_mut()
            .filter(|e| e.is_due(state.step, state.seconds, force))
        {
            let poses = cameras.as_ref().map(|(r, _)| r.poses());
            e.maybe_run(
                run,
                model,
                config,
                poses.as_deref(),
                state.step,
                state.seconds,
                force,
            )?;
        }
        Ok(())
    };
    let session = Instant::now();
    let seconds = |s: &Instant| state.seconds + s.elapsed().as_secs_f64();
    let start_step = state.step;
    let mut step = state.step;
    let mut last_checkpoint = Instant::now();
    let (mut bad_steps, mut bad_in_a_row) = (0, 0);
    let reason = loop {
        if step >= t.steps {
            break StopReason::Finished;
        }
        if options.stop.load(Ordering::Relaxed) {
            break StopReason::Interrupted;
        }
        if options
            .time_limit
            .is_some_and(|limit| session.elapsed().as_secs_f64() >= limit)
        {
            break StopReason::TimeLimit;
        }
        let progress = step as f64 / t.steps as f64;
        let alpha = config.alpha_at(progress);
        let lr = config.learning_rate_at(progress);
        let mut rng = StdRng::seed_from_u64(step_seed(t.seed, step));
        let view_index = sample_view(scene.views.len(), &mut rng);
        let view = &scene.views[view_index];
        let camera = camera_of(scene, cameras.as_ref(), view_index);
        let batch = sample_batch(view, &camera, t.pixels_per_step, &mut rng);
        let rays = match &cameras {
            Some((refinement, _)) => refinement.ray_tensors(view_index, &batch, device),
            None => RayTensors::constant(&batch, device),
        };
        let loss = step_loss(
            &model, &batch, rays, config, switches, alpha, &mut rng, device,
        );
        let total = loss.total.clone().into_scalar::<f64>();
        let values: Vec<(&str, f64)> = loss
            .terms
            .iter()
            .map(|(name, v)| (*name, v.clone().into_scalar::<f64>()))
            .collect();
        // A problem found, and what was done about it.
        let problem: Option<(String, &str)> =
            if let Some((name, v)) = values.iter().find(|(_, v)| !v.is_finite()) {
                Some((
                    format!("{name} loss is {v}"),
                    "step skipped, parameters kept from the last good step",
                ))
            } else if values.is_empty() {
                None
            } else {
                let mut all = loss.total.clone().backward();
                let grads = GradientsParams::from_module(&mut all, &model);
                let camera_grads = cameras
                    .as_ref()
                    .map(|(refinement, _)| GradientsParams::from_module(&mut all, refinement));
                let mut check = NonFiniteGradient {
                    grads: &grads,
                    found: None,
                };
                model.visit(&mut check);
                if let (Some(g), Some((refinement, _))) = (&camera_grads, &cameras) {
                    let mut camera_check = NonFiniteGradient {
                        grads: g,
                        found: None,
                    };
                    refinement.visit(&mut camera_check);
                    check.found = check
                        .found
                        .or(camera_check.found.map(|p| format!("cameras.{p}")));
                }
                if let Some(p) = check.found {
                    Some((
                        format!("the gradient of {p} has a NaN or Inf"),
                        "step skipped, parameters kept from the last good step",
                    ))
                } else {
                    // The update itself can overflow (a stiff or exploding run): keep the state
                    // before it, and go back to it if any weight is no longer finite.
                    let previous = (model.clone(), optimizer.clone(), cameras.clone());
                    model = optimizer.step(lr, model, grads);
                    if let (Some((refinement, camera_optimizer)), Some(g)) =
                        (cameras.as_mut(), camera_grads)
                    {
                        *refinement =
                            camera_optimizer.step(t.camera_learning_rate, refinement.clone(), g);
                    }
                    // Only the sampled view's pose had a gradient, so only it can have changed.
                    let bad_pose = cameras
                        .as_ref()
                        .and_then(|(r, _)| r.non_finite_view(view_index));
                    model.non_finite_weight().or(bad_pose).map(|p| {
                        (model, optimizer, cameras) = previous;
                        (
                            format!("the update made {p} NaN or Inf"),
                            "the last good state is restored",
                        )
                    })
                }
            };
        if let Some((problem, remedy)) = problem {
            bad_steps += 1;
            bad_in_a_row += 1;
            bar.suspend(|| eprintln!("step {step}: {problem}; {remedy}"));
            if bad_in_a_row >= t.max_bad_steps {
                bar.finish_and_clear();
                return Err(stopped(step, bad_in_a_row, &problem, run));
            }
            continue;
        }
        bad_in_a_row = 0;
        step += 1;
        bar.set_position(step as u64);
        let term = |name: &str| values.iter().find(|(n, _)| *n == name).map(|(_, v)| *v);
        bar.set_message(format!(
            "loss {total:.4} rgb {:.4} mask {:.4} eik {:.4} α {alpha}",
            term("rgb").unwrap_or(0.0),
            term("mask").unwrap_or(0.0),
            term("eikonal").unwrap_or(0.0)
        ));
        if step % t.log_every == 0 || step == t.steps {
            let opt = |v: Option<f64>| v.map_or(String::new(), |v| format!("{v:.6}"));
            log.row(&[
                step.to_string(),
                format!("{:.3}", seconds(&session)),
                format!("{total:.6}"),
                opt(term("rgb")),
                opt(term("mask")),
                opt(term("eikonal")),
                alpha.to_string(),
                lr.to_string(),
                loss.surface_rays.to_string(),
            ])?;
        }
        let state = TrainState {
            step,
            seconds: seconds(&session),
        };
        if step % t.checkpoint_every == 0
            || last_checkpoint.elapsed().as_secs_f64() >= t.checkpoint_seconds
        {
            checkpoint_now(&model, &optimizer, &cameras, &state)?;
            last_checkpoint = Instant::now();
        }
        evaluate(&mut evaluator, &model, &cameras, &state, false)?;
        if t.render_every > 0 && step % t.render_every == 0 && step < t.steps {
            write_renders(run, scene, cameras.as_ref(), &model, config, step)?;
        }
    };
    bar.finish_and_clear();
    let state = TrainState {
        step,
        seconds: seconds(&session),
    };
    let final_checkpoint = checkpoint_now(&model, &optimizer, &cameras, &state)?;
    let end_errors = report(&cameras);
    if let (Some(start), Some(end), true) = (&start_errors, &end_errors, cameras.is_some()) {
        println!("camera poses at the end: {}", end.summary());
        // Per view, at the start of this session and now.
        let path = run.join("pose_errors.json");
        let json = serde_json::json!({ "step": step, "start": start, "end": end });
        std::fs::write(
            &path,
            serde_json::to_string_pretty(&json).expect("plain data"),
        )
        .map_err(|e| Error::io(&path, e))?;
    }
    evaluate(&mut evaluator, &model, &cameras, &state, true)?;
    if evaluator.is_some() {
        let rows = crate::eval::run_eval::read_eval_csv(&run.join("eval.csv"))?;
        let name = run
            .file_name()
            .map_or_else(|| "run".into(), |n| n.to_string_lossy().into_owned());
        crate::plot::plot_eval_curves(&run.join("eval.png"), &[(name, rows)])?;
    }
    write_renders(run, scene, cameras.as_ref(), &model, config, step)?;
    Ok(TrainSummary {
        start_step,
        end_step: step,
        seconds: state.seconds,
        reason,
        bad_steps,
        final_checkpoint,
        switches,
        pose_errors: start_errors.zip(end_errors),
    })
}

/// RUN/renders/step_NNNNNNN_{rgb,normal,mask}.png of the config's render view (at its refined
/// pose when cameras are trained).
fn write_renders(
    run: &Path,
    scene: &Scene,
    cameras: Option<&Cameras>,
    model: &IdrModel,
    config: &RunConfig,
    step: usize,
) -> Result<()> {
    let dir = run.join("renders");
    std::fs::create_dir_all(&dir).map_err(|e| Error::io(&dir, e))?;
    let index = config.train.render_view.min(scene.views.len() - 1);
    let view = &scene.views[index];
    let factor = config.train.render_downscale;
    let camera = camera_of(scene, cameras, index).downscaled(factor);
    let (w, h) = (view.image.width / factor, view.image.height / factor);
    let rendered = render_view(
        &SdfInference::from_network(&model.sdf),
        &model.appearance,
        &camera,
        w.max(1),
        h.max(1),
        &config.ray_tracer,
    );
    let name = |kind: &str| dir.join(format!("step_{step:07}_{kind}.png"));
    write_rgb_png(&name("rgb"), &rendered.rgb)?;
    write_rgb_png(&name("normal"), &rendered.normal_image())?;
    write_mask_png(&name("mask"), &rendered.mask)
}
