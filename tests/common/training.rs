//! Small training runs for the tests (f32, as `idr train`).

use burn::tensor::{Device, FloatDType};
use idr::config::RunConfig;
use idr::data::{LoadOptions, Scene};
use idr::eval::periodic::PeriodicEval;
use idr::field::device::cpu_device;
use idr::run::folder::RunStart;
use idr::train::trainer::{train, TrainOptions, TrainSummary};

pub fn device() -> Device {
    cpu_device(FloatDType::F32).expect("f32 CPU device")
}

/// A config small enough for tests: 4 × 64 SDF, 1 × 64 appearance, 16 features.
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
    c.validate().unwrap();
    c
}

/// Trains `scene` (read with `load`) into `run` with default options and the periodic
/// evaluation of `idr train` (RUN/eval.csv when `train.eval_seconds` > 0).
pub fn run_training_with(
    scene: &Scene,
    load: &LoadOptions,
    config: &RunConfig,
    run: &std::path::Path,
    start: RunStart,
) -> idr::Result<TrainSummary> {
    train(
        scene,
        load,
        config,
        run,
        start,
        &mut TrainOptions {
            evaluation: PeriodicEval::for_training(run, scene, config, None, None),
            ..TrainOptions::default()
        },
        &device(),
    )
}

/// [`run_training_with`] for an in-memory scene.
pub fn run_training(
    scene: &Scene,
    config: &RunConfig,
    run: &std::path::Path,
    start: RunStart,
) -> idr::Result<TrainSummary> {
    run_training_with(scene, &LoadOptions::default(), config, run, start)
}
