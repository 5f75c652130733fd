//! Small training runs for the stability cases and the tests: IDR's networks cut down to
//! 4 × 64 + 1 × 64 (f32, as `idr train`), trained in a scratch folder and scored in normalised
//! space against the exact shape (Chamfer), the photos (masked PSNR) and the masks (IoU).

use std::path::Path;

use burn::tensor::{Device, FloatDType};
use glam::DMat4;

use super::scratch::{tempdir, TempDir};
use crate::config::RunConfig;
use crate::data::{LoadOptions, Scene};
use crate::error::{Error, Result};
use crate::eval::chamfer::{chamfer, evaluation_points, ChamferOptions};
use crate::eval::view_metrics::{mean_of, view_metrics};
use crate::field::device::cpu_device;
use crate::field::model::IdrModel;
use crate::mesh::{shapes, TriMesh};
use crate::render::surface::extract_surface;
use crate::run::folder::RunStart;
use crate::run::loaded::{load_run, LoadedRun};
use crate::synth_sdf::{raycast_scene, AnalyticShape, RaycastSettings};
use crate::train::trainer::{train, TrainOptions, TrainSummary};

/// The f32 CPU device of `idr train`.
pub fn device() -> Result<Device> {
    cpu_device(FloatDType::F32).map_err(Error::Invalid)
}

/// A config small enough for tests: 4 × 64 SDF, 1 × 64 appearance, 16 features, 512 pixels
/// per step, learning rate 1e-3, one checkpoint at the end.
pub fn small_config(steps: usize) -> RunConfig {
    let mut c = RunConfig {
        feature_size: 16,
        ..RunConfig::default()
    };
    c.sdf.hidden = vec![64; 4];
    c.sdf.skip_in = vec![2];
    c.sdf.multires = 4;
    c.appearance.hidden = vec![64];
    c.train.steps = steps;
    c.train.pixels_per_step = 512;
    c.train.learning_rate = 1e-3;
    c.train.render_every = 0;
    c.train.checkpoint_every = steps;
    c
}

/// A finished training run in a scratch folder (removed when this is dropped).
pub struct Trained {
    pub summary: TrainSummary,
    pub run: LoadedRun,
    pub dir: TempDir,
}

/// Trains `scene` with `config` into `run` (a new folder; no periodic evaluation).
pub fn train_into(run: &Path, scene: &Scene, config: &RunConfig) -> Result<TrainSummary> {
    train(
        scene,
        &LoadOptions::default(),
        config,
        run,
        RunStart::Fresh,
        &mut TrainOptions::default(),
        &device()?,
    )
}

/// A new scratch folder.
pub fn scratch() -> Result<TempDir> {
    tempdir().map_err(|e| Error::io(std::env::temp_dir(), e))
}

/// Trains `scene` with `config` in a scratch folder and loads the run it returns.
pub fn train_scratch(scene: &Scene, config: &RunConfig) -> Result<Trained> {
    let dir = scratch()?;
    let run_dir = dir.path().join("run");
    let summary = train_into(&run_dir, scene, config)?;
    let run = load_run(&run_dir, &device()?)?;
    Ok(Trained { summary, run, dir })
}

/// How close a model is to a scene with a known surface.
#[derive(Clone, Copy, Debug)]
pub struct Scores {
    /// Chamfer distance in normalised units (None: nothing extracted).
    pub chamfer: Option<f64>,
    /// Masked PSNR over the views, dB.
    pub psnr: Option<f64>,
    pub mask_iou: Option<f64>,
}

impl std::fmt::Display for Scores {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let show =
            |v: Option<f64>, digits: usize| v.map_or("n/a".into(), |v| format!("{v:.digits$}"));
        write!(
            f,
            "Chamfer {}, PSNR {} dB, IoU {}",
            show(self.chamfer, 4),
            show(self.psnr, 2),
            show(self.mask_iou, 3)
        )
    }
}

/// Scores `model` on `scene` against `truth` (a mesh in normalised space): the surface
/// extracted on a `resolution`³ grid, Chamfer at point density 0.01, every view rendered.
pub fn score(
    model: &IdrModel,
    config: &RunConfig,
    scene: &Scene,
    truth: &TriMesh,
    resolution: usize,
) -> Scores {
    let options = ChamferOptions {
        density: 0.01,
        max_dist: 0.5,
        seed: 0,
    };
    let surface = extract_surface(model, config, &DMat4::IDENTITY, resolution, true);
    let result = chamfer(
        &evaluation_points(&surface, &options),
        &evaluation_points(truth, &options),
        options.max_dist,
    );
    let views: Vec<usize> = (0..scene.views.len()).collect();
    let metrics = view_metrics(model, config, scene, &views);
    Scores {
        chamfer: result.overall,
        psnr: mean_of(metrics.iter().map(|m| m.psnr)),
        mask_iou: mean_of(metrics.iter().map(|m| m.mask_iou)),
    }
}

/// Trains `scene` for `steps` with the small config and scores the returned model against
/// `truth` ([`score`] at `resolution`): whether the run was sound, a line saying how it went,
/// and the scores.
pub fn train_and_score(
    scene: &Scene,
    truth: &TriMesh,
    steps: usize,
    resolution: usize,
) -> Result<(bool, String, Scores)> {
    let config = small_config(steps);
    let trained = train_scratch(scene, &config)?;
    let (sound, text) = soundness(&trained, steps);
    let scores = score(&trained.run.model, &config, scene, truth, resolution);
    Ok((sound, format!("{text}; {scores}"), scores))
}

/// |a − b| / |b|, with 0 for two zeros and ∞ when only `b` vanishes.
pub fn relative_difference(a: f64, b: f64) -> f64 {
    if a == b {
        0.0
    } else if b == 0.0 {
        f64::INFINITY
    } else {
        ((a - b) / b).abs()
    }
}

/// A ray-cast torus (R 0.5, r 0.2), its exact mesh, and views of `width` × `height`.
pub fn torus_scene(views: usize, width: u32, height: u32) -> (Scene, TriMesh) {
    let (major, minor) = (0.5, 0.2);
    let scene = raycast_scene(
        AnalyticShape::Torus { major, minor },
        &RaycastSettings {
            views,
            width,
            height,
            ..RaycastSettings::default()
        },
    );
    (scene, shapes::torus(major, minor, 96, 48))
}

/// A ray-cast sphere of `radius` and its mesh.
pub fn sphere_scene(radius: f64, settings: &RaycastSettings) -> (Scene, TriMesh) {
    let scene = raycast_scene(AnalyticShape::Sphere { radius }, settings);
    (scene, shapes::sphere(radius, 4))
}

/// Whether a finished run is sound — every step done, none rejected, every returned weight
/// finite — and a line saying so.
pub fn soundness(trained: &Trained, steps: usize) -> (bool, String) {
    let s = &trained.summary;
    let bad_weight = trained.run.model.non_finite_weight();
    let ok = s.end_step == steps && s.bad_steps == 0 && bad_weight.is_none();
    let weights = bad_weight.map_or("weights finite".into(), |w| format!("non-finite {w}"));
    (
        ok,
        format!(
            "{}/{steps} steps, {} rejected, {weights}",
            s.end_step, s.bad_steps
        ),
    )
}
