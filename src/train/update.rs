//! One training step (IDR's `train` loop body): draw a view and its pixels (seeded by the step
//! and the attempt at it, so a resumed run draws what an uninterrupted one would and a retry
//! draws other samples), the loss and its gradients of [`super::step`] (in data-parallel
//! parts, [`super::parallel`]), and Adam on the networks (and, with camera refinement, on the
//! sampled view's pose correction). The NaN guard: a NaN or Inf in a loss term or a parameter
//! gradient rejects the attempt; an update that makes a weight or a pose non-finite is undone.
//! Either way the step reports what it found, nothing non-finite is kept, and the caller tries
//! the step again.

use burn::module::{Module, ModuleVisitor, Param, ParamGroup};
use burn::optim::lr_scheduler::module_lr_scheduler::{ModuleLearningRate, ModuleLrScheduler};
use burn::optim::{GradientsParams, ModuleOptimizer};
use burn::tensor::{Device, Tensor};
use rand::rngs::StdRng;
use rand::SeedableRng;

use super::cameras::CameraRefinement;
use super::loss::LossTerm;
use super::sampling::{sample_view, PixelSampler};
use super::sparse_adam::SparseAdam;
use super::step::{step_gradients, LossSwitches, StepCameras, StepGradients, StepSchedule};
use crate::camera::{Camera, Pose};
use crate::config::{RendererKind, RunConfig, SdfEncoding, ADAM_BETA_1, ADAM_BETA_2};
use crate::data::Scene;
use crate::field::average::{averaged, decay_at};
use crate::field::model::IdrModel;
use crate::trace::occupancy::OccupancyGrid;

/// The refined cameras of a run and their Adam state.
pub type Cameras = (CameraRefinement, ModuleOptimizer);

/// What the steps learn: the networks, their Adam state and the refined cameras, and with
/// `train.weight_average` the moving average of the networks' weights.
#[derive(Clone)]
pub struct Learned {
    pub model: IdrModel,
    pub optimizer: ModuleOptimizer,
    pub cameras: Option<Cameras>,
    pub average: Option<IdrModel>,
}

impl Learned {
    /// The networks a run returns: the weight average, or the last step's weights.
    pub fn returned(&self) -> &IdrModel {
        self.average.as_ref().unwrap_or(&self.model)
    }

    /// View `view`'s camera: the scene's, with the refined pose when cameras are trained.
    pub fn camera(&self, scene: &Scene, view: usize) -> Camera {
        let mut camera = scene.views[view].camera;
        if let Some((refinement, _)) = &self.cameras {
            camera.pose = refinement.pose(view);
        }
        camera
    }

    /// The poses of all views: refined, or the scene's.
    pub fn poses(&self, scene: &Scene) -> Vec<Pose> {
        match &self.cameras {
            Some((refinement, _)) => refinement.poses(),
            None => scene.views.iter().map(|v| v.camera.pose).collect(),
        }
    }

    /// The refined poses (`None` with fixed cameras).
    pub fn refined_poses(&self) -> Option<Vec<Pose>> {
        self.cameras.as_ref().map(|(r, _)| r.poses())
    }
}

/// What the hash-grid table's parameter path contains (`sdf.hashgrid.table`).
const TABLE_PATH: &str = "hashgrid";

/// Adam for the networks (`train.adam()`); with the hash grid, the table in its own group
/// with ε = `sdf.hashgrid.adam_epsilon` (instant-ngp: 1e-15 — an entry that a step's points
/// do not touch gets a zero gradient, and its second moment decays towards ε), by
/// [`SparseAdam`] with `sdf.hashgrid.sparse_adam`.
pub fn network_optimizer(config: &RunConfig) -> ModuleOptimizer {
    let adam = config.train.adam().init();
    let grid = &config.sdf.hashgrid;
    let table = ParamGroup::from_predicate(TABLE_PATH);
    match (config.sdf.encoding, grid.sparse_adam) {
        (SdfEncoding::Fourier, _) => adam,
        (SdfEncoding::Hashgrid, false) => adam.with_group(
            table,
            config
                .train
                .adam()
                .with_epsilon(grid.adam_epsilon as f32)
                .build(),
            None,
        ),
        (SdfEncoding::Hashgrid, true) => adam.with_group(
            table,
            SparseAdam {
                beta_1: ADAM_BETA_1,
                beta_2: ADAM_BETA_2,
                epsilon: grid.adam_epsilon,
            },
            None,
        ),
    }
}

/// The learning rate of each parameter at base rate `rate`: `rate`, and for the hash-grid
/// table `rate` · `sdf.hashgrid.learning_rate_factor`.
pub fn learning_rates(config: &RunConfig, rate: f64) -> ModuleLearningRate {
    let mut rates = ModuleLrScheduler::new(rate);
    if config.sdf.encoding == SdfEncoding::Hashgrid {
        rates = rates.with_group(
            ParamGroup::from_predicate(TABLE_PATH),
            rate * config.sdf.hashgrid.learning_rate_factor,
        );
    }
    rates.step()
}

/// Where a step stands in the schedule.
#[derive(Clone, Copy, Debug)]
pub struct Schedule {
    pub step: usize,
    /// Earlier attempts at this step that the NaN guard rejected: a retry draws other samples.
    pub attempt: usize,
    /// Mask-loss α, NeuS's cos-anneal ratio (volume rendering) and learning rate at this step.
    pub alpha: f64,
    pub cos_anneal_ratio: f64,
    pub learning_rate: f64,
    /// The SDF network stays as it is (the first `init.appearance_steps` after a pre-fit).
    pub geometry_frozen: bool,
    /// Hash-grid levels switched on (`sdf.hashgrid.active_levels`; unused by Fourier).
    pub active_levels: usize,
}

impl Schedule {
    /// IDR's schedule at `progress` ([`RunConfig::progress_at`]), for attempt `attempt` of step
    /// `step`; `warm_up` (a run started from a pre-fit) scales the learning rate by
    /// `init.warmup_factor`, freezes the geometry for `init.appearance_steps` and keeps the mask
    /// loss's α at least `init.alpha`; the volume renderer warms up over
    /// `volume.lr_warmup_steps`.
    pub fn at(
        config: &RunConfig,
        progress: f64,
        step: usize,
        attempt: usize,
        warm_up: bool,
    ) -> Self {
        let scheduled_alpha = config.alpha_at(progress);
        let (warmup, alpha) = if warm_up {
            (
                config.init.warmup_factor(step),
                config.init.alpha_floor(scheduled_alpha),
            )
        } else {
            (1.0, scheduled_alpha)
        };
        let volume_warmup = if config.renderer.kind == RendererKind::Volume {
            config.volume.warmup_factor(step)
        } else {
            1.0
        };
        Schedule {
            step,
            attempt,
            alpha,
            cos_anneal_ratio: config.volume.cos_anneal_ratio(progress),
            learning_rate: config.learning_rate_at(progress) * warmup * volume_warmup,
            geometry_frozen: warm_up && config.init.geometry_frozen(step),
            active_levels: config.sdf.hashgrid.active_levels(step),
        }
    }
}

/// The loss values of a step that was applied.
#[derive(Clone, Debug)]
pub struct StepValues {
    pub total: f64,
    /// Each term present, unweighted.
    pub terms: Vec<(LossTerm, f64)>,
    pub surface_rays: usize,
    /// Traced points where f has moved beyond the occupancy grid's margin since its build.
    pub drifted_points: usize,
    /// Wall-clock seconds of the gradient-free tracing or sampling, and the points it
    /// evaluated f at.
    pub trace_seconds: f64,
    pub trace_points: usize,
    /// The rays of the step's batch.
    pub rays: usize,
}

impl StepValues {
    /// SDF evaluations per ray of the step's tracing or sampling (0 for an empty batch).
    pub fn evaluations_per_ray(&self) -> f64 {
        self.trace_points as f64 / self.rays.max(1) as f64
    }

    /// The value of `term`, if present.
    pub fn term(&self, term: LossTerm) -> Option<f64> {
        self.terms.iter().find(|(t, _)| *t == term).map(|(_, v)| *v)
    }
}

/// A step the guard rejected: what it found, and what was done about it.
#[derive(Clone, Debug)]
pub struct BadStep {
    pub problem: String,
    pub remedy: &'static str,
}

const SKIPPED: &str = "step skipped, parameters kept from the last good step";

/// Seed of the pixel and Eikonal samples of attempt `attempt` at step `step`: training is
/// reproducible, a resumed run draws what an uninterrupted one would, and a step retried after
/// a rejected attempt draws another view and other pixels instead of failing the same way.
fn step_seed(seed: u64, step: usize, attempt: usize) -> u64 {
    seed ^ (step as u64 + 1).wrapping_mul(0x9E37_79B9_7F4A_7C15)
        ^ (attempt as u64).wrapping_mul(0xD1B5_4A32_D192_ED03)
}

/// What a step draws its rays from and traces them through.
#[derive(Clone, Copy)]
pub struct StepScene<'a> {
    pub scene: &'a Scene,
    pub sampler: &'a PixelSampler,
    /// The occupancy grid to trace with, if there is one.
    pub occupancy: Option<&'a OccupancyGrid>,
}

/// Runs one step on `learned` (updated in place unless the guard rejects the step).
pub fn train_step(
    learned: &mut Learned,
    data: StepScene,
    config: &RunConfig,
    switches: LossSwitches,
    schedule: Schedule,
    device: &Device,
) -> Result<StepValues, BadStep> {
    let StepScene {
        scene,
        sampler,
        occupancy,
    } = data;
    let t = &config.train;
    if config.sdf.encoding == SdfEncoding::Hashgrid {
        activate_levels(learned, schedule.active_levels);
    }
    let mut rng = StdRng::seed_from_u64(step_seed(t.seed, schedule.step, schedule.attempt));
    let view_index = sample_view(scene.views.len(), &mut rng);
    let camera = learned.camera(scene, view_index);
    let batch = sampler.sample(
        &scene.views,
        view_index,
        &camera,
        switches.rays_per_step(config),
        &mut rng,
    );
    let cameras = learned.cameras.as_ref().map(|(refinement, _)| StepCameras {
        refinement,
        view: view_index,
    });
    let step = step_gradients(
        &learned.model,
        &batch,
        cameras,
        occupancy,
        config,
        switches,
        StepSchedule {
            alpha: schedule.alpha,
            cos_anneal_ratio: schedule.cos_anneal_ratio,
        },
        &mut rng,
        device,
    );
    let StepGradients {
        gradients,
        trace_seconds,
        trace_points,
        drifted_points,
    } = step;
    let values = StepValues {
        total: gradients.total,
        terms: gradients.terms,
        surface_rays: gradients.surface_rays,
        drifted_points,
        trace_seconds,
        trace_points,
        rays: batch.origins.len(),
    };
    if let Some((term, v)) = values.terms.iter().find(|(_, v)| !v.is_finite()) {
        return Err(BadStep {
            problem: format!("{} loss is {v}", term.name()),
            remedy: SKIPPED,
        });
    }
    if values.terms.is_empty() {
        return Ok(values);
    }
    let (grads, camera_grads) = (gradients.grads, gradients.camera_grads);
    if let Some(p) = non_finite_gradient(learned, &grads, camera_grads.as_ref()) {
        return Err(BadStep {
            problem: format!("the gradient of {p} has a NaN or Inf"),
            remedy: SKIPPED,
        });
    }
    apply_update(
        learned,
        grads,
        camera_grads,
        schedule,
        learning_rates(config, schedule.learning_rate),
        t.camera_learning_rate,
        view_index,
    )?;
    if let Some(average) = learned.average.take() {
        let decay = decay_at(t.weight_average, schedule.step);
        learned.average = Some(averaged(average, &learned.model, decay));
    }
    Ok(values)
}

/// Switches on the first `levels` hash-grid levels of the networks and of their average (the
/// count is a parameter of the grid, so checkpoints and a resumed run keep it).
fn activate_levels(learned: &mut Learned, levels: usize) {
    let current = learned.model.sdf.hashgrid().map(|g| g.active_levels());
    if current == Some(levels) {
        return;
    }
    learned.model.sdf = learned.model.sdf.clone().with_active_levels(levels);
    if let Some(average) = learned.average.as_mut() {
        average.sdf = average.sdf.clone().with_active_levels(levels);
    }
}

/// Adam on the networks (at `rates`) and the cameras. The update itself can overflow (a stiff
/// or exploding run): the state before it is kept, and restored if any weight is no longer
/// finite.
fn apply_update(
    learned: &mut Learned,
    grads: GradientsParams,
    camera_grads: Option<GradientsParams>,
    schedule: Schedule,
    rates: ModuleLearningRate,
    camera_learning_rate: f64,
    view: usize,
) -> Result<(), BadStep> {
    let previous = learned.clone();
    learned.model = learned.optimizer.step(rates, learned.model.clone(), grads);
    if schedule.geometry_frozen {
        learned.model.sdf = previous.model.sdf.clone();
    }
    if let (Some((refinement, camera_optimizer)), Some(g)) =
        (learned.cameras.as_mut(), camera_grads)
    {
        *refinement = camera_optimizer.step(camera_learning_rate, refinement.clone(), g);
    }
    // Only the sampled view's pose had a gradient, so only it can have changed.
    let bad_pose = learned
        .cameras
        .as_ref()
        .and_then(|(r, _)| r.non_finite_view(view));
    match learned.model.non_finite_weight().or(bad_pose) {
        Some(p) => {
            *learned = previous;
            Err(BadStep {
                problem: format!("the update made {p} NaN or Inf"),
                remedy: "the last good state is restored",
            })
        }
        None => Ok(()),
    }
}

/// The first parameter of the networks (or `cameras.` of the pose corrections) whose gradient
/// holds a NaN or Inf, by its path (`sdf.layers.3.v`).
fn non_finite_gradient(
    learned: &Learned,
    grads: &GradientsParams,
    camera_grads: Option<&GradientsParams>,
) -> Option<String> {
    let cameras = camera_grads.zip(learned.cameras.as_ref());
    first_non_finite_gradient(&learned.model, grads).or_else(|| {
        cameras.and_then(|(g, (refinement, _))| {
            first_non_finite_gradient(refinement, g).map(|p| format!("cameras.{p}"))
        })
    })
}

/// The path (`sdf.layers.3.v`) of the first float parameter of `module` whose gradient in
/// `grads` holds a NaN or Inf.
pub fn first_non_finite_gradient<M: Module>(module: &M, grads: &GradientsParams) -> Option<String> {
    let mut check = NonFiniteGradient {
        grads,
        path: Vec::new(),
        found: None,
    };
    module.visit(&mut check);
    check.found
}

/// The first parameter whose gradient holds a NaN or Inf. burn 0.22's `Module::visit` calls
/// `visit_float` (not `visit_float_with_path`), so the path is kept from `enter_module`.
struct NonFiniteGradient<'a> {
    grads: &'a GradientsParams,
    path: Vec<String>,
    found: Option<String>,
}

impl ModuleVisitor for NonFiniteGradient<'_> {
    fn enter_module(&mut self, name: &str, _container_type: &str) {
        self.path.push(name.to_string());
    }

    fn exit_module(&mut self, _name: &str, _container_type: &str) {
        self.path.pop();
    }

    fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
        if self.found.is_some() {
            return;
        }
        if let Some(g) = self.grads.get::<D>(param.id) {
            let sum: f64 = g.abs().sum().into_scalar::<f64>();
            if !sum.is_finite() {
                self.found = Some(self.path.join("."));
            }
        }
    }
}
