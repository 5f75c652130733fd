//! The training loop of IDR: steps of [`super::update`] with IDR's schedule (learning rate and
//! mask-loss α by fraction of training), RUN/log.csv, checkpoints, renders of a chosen view and
//! periodic evaluation through the [`Evaluation`] the caller hands in (its latest figures on the
//! progress bar), live surface snapshots (RUN/meshes/, `train.mesh_every`); with `train.train_cameras`
//! the poses of [`super::cameras`] are a second module with their own Adam (constant learning
//! rate, as IDR), and with reference poses their errors are reported at the start and the end.
//! With `train.weight_average` the moving average of the weights ([`crate::field::average`]) is
//! what evaluation and renders see and what checkpoints hand to later jobs.
//! A new run with [`TrainOptions::init`] other than the sphere first pre-fits the SDF network to
//! that surface ([`super::init`]); the time it takes is training time (RUN/eval.csv's seconds,
//! the time limit), it is recorded in run.json, and a resumed run does not do it again.
//! An attempt the NaN guard rejects is named and the step tried again with other samples; after
//! `train.max_bad_steps` rejected attempts in a row training stops with an error, and the
//! checkpoints keep the last good state. `steps`, a time
//! limit or a stop flag (Ctrl-C) end training cleanly with a final checkpoint, final renders,
//! a last evaluation and the log flushed.
//! With `ray_tracer.occupancy` the steps trace with an occupancy grid rebuilt from the
//! training network as [`super::occupancy`] says, its cells outside the masks' visual hull
//! ([`crate::fit::hull::hull_cells`], carved once per session) always empty.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Instant;

use burn::tensor::Device;

use super::cameras::{load_cameras, CameraRefinement};
use super::decisions::{background_model_for, resumed_background_model, Decisions};
use super::evaluation::Evaluation;
use super::init::{initial_surface, start_from_surface, InitSurface, SurfaceInit};
use super::loss::LossTerm;
use super::occupancy::{session_hull, OccupancySchedule};
use super::sampling::PixelSampler;
use super::scene_measures::pixel_footprint;
use super::step::{loss_switches, renderer_for, LossSwitches};
use super::update::{network_optimizer, train_step, Learned, Schedule, StepScene, StepValues};
use crate::camera::alignment::{pose_errors, PoseErrors};
use crate::camera::Pose;
use crate::config::{RendererKind, RunConfig};
use crate::data::image::{write_mask_png, write_rgb_png};
use crate::data::{LoadOptions, Scene};
use crate::error::{Error, Result};
use crate::field::inference::SdfInference;
use crate::field::model::IdrModel;
use crate::field::volume_params::VolumeParams;
use crate::mesh::ply::{write_ply, PlyEncoding};
use crate::render::render_view;
use crate::render::surface::extract_surface;
use crate::run::checkpoint::{
    checkpoints_dir, latest_checkpoint, load_average, load_model, load_optimizer, load_state,
    save_checkpoint, CameraCheckpoint, TrainState,
};
use crate::run::csv_log::CsvLog;
use crate::run::folder::{
    prepare_run_dir, write_run_config, CameraReference, GroundTruthRecord, InitRecord, RunInfo,
    RunStart, RUN_INFO,
};
use crate::run::progress::progress_bar;

/// How a training session runs.
#[derive(Default)]
pub struct TrainOptions {
    /// Stop after this many wall-clock seconds of this session.
    pub time_limit: Option<f64>,
    /// Set from outside (Ctrl-C) to stop after the current step.
    pub stop: Arc<AtomicBool>,
    /// Draw a progress bar (off in tests).
    pub progress_bar: bool,
    /// Reference poses of the scene's views (in order) for the pose-error report.
    pub reference_poses: Option<Vec<Pose>>,
    /// Where those came from (written to run.json for `idr eval`).
    pub camera_reference: Option<CameraReference>,
    /// Periodic evaluation (RUN/eval.csv); none: no evaluation during training.
    pub evaluation: Option<Box<dyn Evaluation>>,
    /// What a new run's SDF network starts from (ignored on resume).
    pub init: SurfaceInit,
    /// The settings a new run took from its data ([`super::decisions::decide`]), for run.json.
    pub decisions: Option<Decisions>,
    /// What the evaluation's Chamfer is measured against, for run.json (a resumed run's is
    /// written when it had none or the same file has moved).
    pub ground_truth: Option<GroundTruthRecord>,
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
    /// Attempts rejected for a NaN/Inf (each retried with other samples).
    pub bad_steps: usize,
    pub final_checkpoint: PathBuf,
    /// The loss terms each step uses (mask off for scenes without masks).
    pub switches: LossSwitches,
    /// Pose errors against the reference at the start and the end of this session.
    pub pose_errors: Option<(PoseErrors, PoseErrors)>,
    /// The pre-fit this session started with (a new run with a surface to start from).
    pub init: Option<InitRecord>,
}

/// Lowers the hash grid's finest resolution to what `scene`'s images resolve
/// ([`RunConfig::limit_hashgrid_resolution`]), saying so in one line; before a new run is
/// built (a resumed run's RUN/config.toml already holds the lowered value).
pub fn fit_grid_to_images(config: &mut RunConfig, scene: &Scene) {
    if let Some(line) = config.limit_hashgrid_resolution(pixel_footprint(scene)) {
        println!("note: {line}");
    }
}

/// Trains `scene` (read with `load`) into `run`.
pub fn train(
    scene: &Scene,
    load: &LoadOptions,
    config: &RunConfig,
    run: &Path,
    start: RunStart,
    options: &mut TrainOptions,
    device: &Device,
) -> Result<TrainSummary> {
    let began = Instant::now();
    if scene.views.is_empty() {
        return Err(Error::data(&scene.root, "the scene has no views"));
    }
    // The renderer resolved for the scene, so that RUN/config.toml records the one that ran.
    let mut resolved = config.clone();
    resolved.renderer.kind = renderer_for(config, scene).0;
    // A resumed run's run.json, read once, before anything is written (a corrupt one stops the
    // resume with the folder as it was): the run keeps the background model its checkpoint was
    // written with and warms up as it started (a run folder of an older version may lack
    // run.json: it started from the sphere).
    let resumed_info = match start {
        RunStart::Resume => RunInfo::read_if_present(run)?,
        _ => None,
    };
    resolved.volume.background_model = match start {
        RunStart::Resume => {
            resumed_background_model(config.volume.background_model, resumed_info.as_ref())
        }
        _ => background_model_for(config, scene).0,
    };
    let config = &resolved;
    // Before the run folder is touched, so a bad surface never replaces a previous run.
    let surface = match start {
        RunStart::Resume => None,
        _ => initial_surface(&options.init, scene, config)?,
    };
    prepare_run_dir(run, start)?;
    let (mut learned, state, init) = start_state(
        scene,
        config,
        run,
        start,
        surface.as_ref(),
        &options.stop,
        device,
    )?;
    let names: Vec<String> = scene.views.iter().map(|v| v.name.clone()).collect();
    let report = |learned: &Learned| {
        options
            .reference_poses
            .as_ref()
            .and_then(|r| pose_errors(&learned.poses(scene), r, &names))
    };
    if let Some(evaluation) = options.evaluation.as_mut() {
        evaluation.start(state.step, state.seconds)?;
    }
    let start_errors = report(&learned);
    if let Some(e) = &start_errors {
        println!("camera poses at the start: {}", e.summary());
    }
    // Written once the checkpoint is known to fit it, so a wrong config never replaces a run's.
    write_run_config(run, config)?;
    let warm_up = match start {
        RunStart::Resume => resumed_info.as_ref().is_some_and(|i| i.init.is_some()),
        _ => init.is_some(),
    };
    // On resume too when run.json is missing (a run killed between the two writes, or an
    // older version's folder): this session's scene is the run's.
    if start != RunStart::Resume || !run.join(RUN_INFO).is_file() {
        let mut info = RunInfo::new(scene, load);
        info.camera_reference = options.camera_reference.clone();
        info.init = init.clone();
        info.ground_truth = options.ground_truth.clone();
        if let Some(d) = &options.decisions {
            info.decisions = d.records.clone();
            info.extraction_resolution = d.extraction_resolution;
            info.background_colour = d.background_colour;
        }
        info.write(run)?;
    } else if let (Some(record), Some(mut info)) = (&options.ground_truth, resumed_info) {
        // A resumed run's ground truth (the caller refused other settings): recorded when the
        // run had none (an older version's, or started without one), its path brought up to
        // date when the same file has moved.
        if info.ground_truth.as_ref().map(|r| &r.path) != Some(&record.path) {
            info.ground_truth = Some(record.clone());
            info.write(run)?;
        }
    }
    let hull = session_hull(scene, &config.ray_tracer)?;
    let session = Session {
        scene,
        config,
        run,
        hull,
        switches: loss_switches(config, scene),
        sampler: PixelSampler::new(
            &scene.views,
            config.train.boundary_fraction,
            config.train.boundary_band_px,
        ),
        warm_up,
        start: began,
        seconds_before: state.seconds,
        time_limit: options.time_limit,
        stop: &options.stop,
        progress_bar: options.progress_bar,
        device,
    };
    let start_step = state.step;
    let (reason, step, bad_steps) =
        session.run_steps(&mut learned, start_step, &mut options.evaluation)?;
    let state = TrainState::of(step, session.seconds(), config);
    let final_checkpoint = session.checkpoint(&learned, &state)?;
    let end_errors = report(&learned);
    if let (Some(start), Some(end), true) = (&start_errors, &end_errors, learned.cameras.is_some())
    {
        println!("camera poses at the end: {}", end.summary());
        write_pose_errors(run, step, start, end)?;
    }
    if let Some(evaluation) = options.evaluation.as_mut() {
        session.evaluate(evaluation.as_mut(), &learned, &state, true)?;
        evaluation.finish()?;
    }
    write_renders(run, scene, &learned, config, step)?;
    Ok(TrainSummary {
        start_step,
        end_step: step,
        seconds: state.seconds,
        reason,
        bad_steps,
        final_checkpoint,
        switches: session.switches,
        pose_errors: start_errors.zip(end_errors),
        init,
    })
}

/// The networks, Adam state and cameras to start from — new (the SDF network pre-fitted to
/// `surface` if given), or on resume the newest checkpoint's (loaded with `config`, the run's
/// own config as the caller read it, possibly with a longer schedule); refinement starts from
/// the scene's poses or continues a checkpoint's.
fn start_state(
    scene: &Scene,
    config: &RunConfig,
    run: &Path,
    start: RunStart,
    surface: Option<&InitSurface>,
    stop: &AtomicBool,
    device: &Device,
) -> Result<(Learned, TrainState, Option<InitRecord>)> {
    let checkpoint = if start == RunStart::Resume {
        latest_checkpoint(run)?
    } else {
        None
    };
    let adam = config.train.adam();
    let (model, optimizer, state, loaded_cameras, loaded_average, init) = match &checkpoint {
        Some(dir) => (
            load_model(dir, config, device)?,
            load_optimizer(dir, network_optimizer(config))?,
            load_state(dir)?,
            load_cameras(dir, adam.init(), device)?,
            load_average(dir, config, device)?,
            None,
        ),
        None => {
            let (model, init) = new_model(scene, config, surface, stop, device);
            let optimizer = network_optimizer(config);
            (model, optimizer, TrainState::default(), None, None, init)
        }
    };
    if let Some(dir) = &checkpoint {
        println!("resuming at step {} from {}", state.step, dir.display());
        if let Some(note) = state.table_adam_change(config) {
            println!("{note}");
        }
    }
    // The average starts from the weights (or continues a checkpoint's).
    let average = (config.train.weight_average > 0.0)
        .then(|| loaded_average.unwrap_or_else(|| model.clone()));
    let cameras = match (config.train.train_cameras, loaded_cameras) {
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
            adam.init(),
        )),
    };
    let learned = Learned {
        model,
        optimizer,
        cameras,
        average,
    };
    Ok((learned, state, init))
}

/// The mean colour of the views' border pixels (the first and last rows and columns), those
/// with a non-finite channel left out.
pub fn border_colour(scene: &Scene) -> [f64; 3] {
    let (mut sum, mut count) = ([0.0; 3], 0usize);
    for view in &scene.views {
        let (w, h) = (view.image.width as usize, view.image.height as usize);
        for (p, rgb) in view.image.data.iter().enumerate() {
            let (x, y) = (p % w, p / w);
            let border = x == 0 || y == 0 || x + 1 == w || y + 1 == h;
            if border && rgb.iter().all(|c| c.is_finite()) {
                sum.iter_mut()
                    .zip(rgb)
                    .for_each(|(s, &c)| *s += f64::from(c));
                count += 1;
            }
        }
    }
    // No usable pixel (empty or all-NaN images): black.
    sum.map(|s| s / count.max(1) as f64)
}

/// New networks (the volume renderer's background colour started at the views' border colour
/// with `volume.background_from_borders`); with a surface, the SDF network pre-fitted to it, and the pre-fit's record.
fn new_model(
    scene: &Scene,
    config: &RunConfig,
    surface: Option<&InitSurface>,
    stop: &AtomicBool,
    device: &Device,
) -> (IdrModel, Option<InitRecord>) {
    let mut model = IdrModel::new(config, device);
    if config.volume.background_from_borders && config.renderer.kind == RendererKind::Volume {
        model.volume = VolumeParams::with_background(&config.volume, border_colour(scene), device);
    }
    let record = surface.map(|surface| {
        let (sdf, record) = start_from_surface(model.sdf.clone(), surface, config, stop, device);
        model.sdf = sdf;
        record
    });
    (model, record)
}

/// One training session of a run: what the steps share.
struct Session<'a> {
    scene: &'a Scene,
    config: &'a RunConfig,
    run: &'a Path,
    /// The occupancy grid's cells inside the masks' visual hull (with the grid and masks).
    hull: Option<Vec<bool>>,
    switches: LossSwitches,
    sampler: PixelSampler,
    /// Whether the run started from a pre-fit (its learning rate warms up, its geometry may be
    /// frozen first, its mask loss's α is at least `init.alpha`).
    warm_up: bool,
    start: Instant,
    /// Training seconds of the run's earlier sessions.
    seconds_before: f64,
    /// [`TrainOptions`]'s.
    time_limit: Option<f64>,
    stop: &'a AtomicBool,
    progress_bar: bool,
    device: &'a Device,
}

impl Session<'_> {
    /// Training seconds of the run so far.
    fn seconds(&self) -> f64 {
        self.seconds_before + self.start.elapsed().as_secs_f64()
    }

    /// The schedules' progress at `step`: by steps, or with a time limit by whichever of steps
    /// and time (the run's earlier sessions' seconds plus this one's limit) is further along.
    fn progress(&self, step: usize) -> f64 {
        let budget = self.time_limit.map(|limit| self.seconds_before + limit);
        self.config.progress_at(step, self.seconds(), budget)
    }

    /// Why the session should stop before `step`, if it should.
    fn stop_reason(&self, step: usize) -> Option<StopReason> {
        if step >= self.config.train.steps {
            Some(StopReason::Finished)
        } else if self.stop.load(Ordering::Relaxed) {
            Some(StopReason::Interrupted)
        } else if self
            .time_limit
            .is_some_and(|limit| self.start.elapsed().as_secs_f64() >= limit)
        {
            Some(StopReason::TimeLimit)
        } else {
            None
        }
    }

    /// The steps from `step` until a stop: (why, the step reached, attempts rejected).
    fn run_steps(
        &self,
        learned: &mut Learned,
        mut step: usize,
        evaluation: &mut Option<Box<dyn Evaluation>>,
    ) -> Result<(StopReason, usize, usize)> {
        let t = &self.config.train;
        let first_step = step;
        let mut log = CsvLog::open_after_step(&self.run.join("log.csv"), &log_header(), 0, step)?;
        let bar = progress_bar(self.progress_bar, t.steps, step);
        let mut last_checkpoint = Instant::now();
        let (mut bad_steps, mut bad_in_a_row) = (0, 0);
        let mut latest_eval = None;
        let mut occupancy = OccupancySchedule::new(self.hull.clone());
        // SDF evaluations and rays of this session's tracing (or sampling).
        let (mut evaluations, mut rays) = (0usize, 0usize);
        let reason = loop {
            if let Some(reason) = self.stop_reason(step) {
                break reason;
            }
            let grid = occupancy.grid_for(step, &learned.model.sdf, &self.config.ray_tracer);
            let schedule = Schedule::at(
                self.config,
                self.progress(step),
                step,
                bad_in_a_row,
                self.warm_up,
            );
            let data = StepScene {
                scene: self.scene,
                sampler: &self.sampler,
                occupancy: grid,
            };
            let values = match train_step(
                learned,
                data,
                self.config,
                self.switches,
                schedule,
                self.device,
            ) {
                Ok(values) => values,
                Err(bad) => {
                    bad_steps += 1;
                    bad_in_a_row += 1;
                    bar.suspend(|| eprintln!("step {step}: {}; {}", bad.problem, bad.remedy));
                    if bad_in_a_row >= t.max_bad_steps {
                        bar.finish_and_clear();
                        return Err(stopped(step, bad_in_a_row, &bad.problem, self.run));
                    }
                    continue;
                }
            };
            bad_in_a_row = 0;
            occupancy.record(values.drifted_points);
            evaluations += values.trace_points;
            rays += values.rays;
            step += 1;
            bar.set_position(step as u64);
            if step.is_multiple_of(t.log_every) || step == t.steps {
                log.row(&log_row(step, self.seconds(), &values, schedule))?;
            }
            let state = TrainState::of(step, self.seconds(), self.config);
            if step.is_multiple_of(t.checkpoint_every)
                || last_checkpoint.elapsed().as_secs_f64() >= t.checkpoint_seconds
            {
                self.checkpoint(learned, &state)?;
                last_checkpoint = Instant::now();
            }
            if let Some(evaluation) = evaluation.as_mut() {
                self.evaluate(evaluation.as_mut(), learned, &state, false)?;
                latest_eval = evaluation.summary();
            }
            bar.set_message(match &latest_eval {
                Some(figures) => {
                    format!("{} | {figures}", progress_message(&values, schedule.alpha))
                }
                None => progress_message(&values, schedule.alpha),
            });
            if t.render_every > 0 && step.is_multiple_of(t.render_every) && step < t.steps {
                write_renders(self.run, self.scene, learned, self.config, step)?;
            }
            if t.mesh_every > 0 && step.is_multiple_of(t.mesh_every) {
                write_snapshot_mesh(self.run, self.scene, learned, self.config, step)?;
            }
        };
        bar.finish_and_clear();
        if self.config.ray_tracer.occupancy {
            println!("{}", occupancy.summary());
        }
        if rays > 0 {
            println!(
                "{}: {:.1} SDF evaluations per ray on average over this session's {} steps",
                match self.switches.renderer {
                    RendererKind::Volume => "sampling",
                    _ => "tracing",
                },
                evaluations as f64 / rays as f64,
                step - first_step
            );
        }
        Ok((reason, step, bad_steps))
    }

    /// A checkpoint of the current state.
    fn checkpoint(&self, learned: &Learned, state: &TrainState) -> Result<PathBuf> {
        let cameras = learned
            .cameras
            .as_ref()
            .map(|(refinement, optimizer)| CameraCheckpoint {
                corrections: refinement,
                optimizer,
                initial: refinement.initial(),
                refined: refinement.poses(),
            });
        save_checkpoint(
            self.run,
            &learned.model,
            &learned.optimizer,
            learned.average.as_ref(),
            cameras,
            state,
            self.config.train.checkpoints_kept,
        )
    }

    /// An evaluation when due (`last`: at the end of the run).
    fn evaluate(
        &self,
        evaluation: &mut dyn Evaluation,
        learned: &Learned,
        state: &TrainState,
        last: bool,
    ) -> Result<()> {
        if !evaluation.is_due(state.step, state.seconds, last) {
            return Ok(());
        }
        let poses = learned.refined_poses();
        evaluation.evaluate(
            learned.returned(),
            poses.as_deref(),
            state.step,
            state.seconds,
            last,
        )
    }
}

/// The progress bar's message after a step.
fn progress_message(values: &StepValues, alpha: f64) -> String {
    let term = |t: LossTerm| values.term(t).unwrap_or(0.0);
    format!(
        "loss {:.4} rgb {:.4} mask {:.4} eik {:.4} α {alpha}",
        values.total,
        term(LossTerm::Rgb),
        term(LossTerm::Mask),
        term(LossTerm::Eikonal)
    )
}

/// RUN/log.csv's header: step, seconds, the total, each term of [`LossTerm::ALL`] as
/// `NAME_loss`, α, the learning rate, the surface rays and the SDF evaluations per ray of the
/// step's tracing (sampling, for volume rendering; the occupancy grid's builds not counted).
fn log_header() -> String {
    let terms: Vec<String> = LossTerm::ALL
        .iter()
        .map(|t| format!("{}_loss", t.name()))
        .collect();
    format!(
        "step,seconds,loss,{},alpha,learning_rate,surface_rays,sdf_evaluations_per_ray",
        terms.join(",")
    )
}

/// A row of RUN/log.csv (the terms in [`LossTerm::ALL`]'s order; empty when absent).
fn log_row(step: usize, seconds: f64, values: &StepValues, schedule: Schedule) -> Vec<String> {
    let mut row = vec![
        step.to_string(),
        format!("{seconds:.3}"),
        format!("{:.6}", values.total),
    ];
    row.extend(
        LossTerm::ALL
            .iter()
            .map(|&t| values.term(t).map_or(String::new(), |v| format!("{v:.6}"))),
    );
    row.extend([
        schedule.alpha.to_string(),
        schedule.learning_rate.to_string(),
        values.surface_rays.to_string(),
        format!("{:.2}", values.evaluations_per_ray()),
    ]);
    row
}

/// The error that ends a run after `count` bad steps in a row.
fn stopped(step: usize, count: usize, problem: &str, run: &Path) -> Error {
    Error::Invalid(format!(
        "training stopped at step {step}: {count} steps in a row with a NaN or Inf ({problem}); the checkpoints in {} hold the last good state",
        checkpoints_dir(run).display()
    ))
}

/// RUN/pose_errors.json: per view, at the start of this session and at `step`.
fn write_pose_errors(run: &Path, step: usize, start: &PoseErrors, end: &PoseErrors) -> Result<()> {
    let path = run.join("pose_errors.json");
    let json = serde_json::json!({ "step": step, "start": start, "end": end });
    std::fs::write(
        &path,
        serde_json::to_string_pretty(&json).expect("plain data"),
    )
    .map_err(|e| Error::io(&path, e))
}

/// RUN/`name`/, made if needed.
fn output_dir(run: &Path, name: &str) -> Result<PathBuf> {
    let dir = run.join(name);
    std::fs::create_dir_all(&dir).map_err(|e| Error::io(&dir, e))?;
    Ok(dir)
}

/// RUN/meshes/step_N.ply: the surface at `step` (world coordinates) on a coarse
/// `train.mesh_resolution`³ grid, written through a temporary file so a reader never sees half
/// a mesh.
fn write_snapshot_mesh(
    run: &Path,
    scene: &Scene,
    learned: &Learned,
    config: &RunConfig,
    step: usize,
) -> Result<()> {
    let dir = output_dir(run, "meshes")?;
    let mesh = extract_surface(
        learned.returned(),
        config,
        &scene.scale_mat,
        config.train.mesh_resolution,
        true,
    );
    let path = dir.join(format!("step_{step:07}.ply"));
    let tmp = dir.join(format!(".step_{step:07}.ply.tmp"));
    write_ply(&tmp, &mesh, PlyEncoding::BinaryLittleEndian)?;
    std::fs::rename(&tmp, &path).map_err(|e| Error::io(&path, e))
}

/// RUN/renders/step_NNNNNNN_{rgb,normal,mask}.png of the config's render view (at its refined
/// pose when cameras are trained).
fn write_renders(
    run: &Path,
    scene: &Scene,
    learned: &Learned,
    config: &RunConfig,
    step: usize,
) -> Result<()> {
    let dir = output_dir(run, "renders")?;
    let index = config.train.render_view.min(scene.views.len() - 1);
    let view = &scene.views[index];
    let factor = config.train.render_downscale;
    let camera = learned.camera(scene, index).downscaled(factor);
    let (w, h) = (view.image.width / factor, view.image.height / factor);
    let rendered = render_view(
        &SdfInference::from_network(&learned.returned().sdf),
        &learned.returned().appearance,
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
