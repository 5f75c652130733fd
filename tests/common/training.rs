//! Small training runs for the tests (f32, as `idr train`).

use burn::tensor::Device;
use idr::config::RunConfig;
use idr::data::{LoadOptions, Scene};
use idr::eval::periodic::PeriodicEval;
use idr::run::folder::RunStart;
use idr::train::trainer::{train, TrainOptions, TrainSummary};

pub fn device() -> Device {
    idr::stability::harness::device().expect("f32 CPU device")
}

/// [`idr::stability::harness::small_config`], validated.
pub fn small_config(steps: usize) -> RunConfig {
    let c = idr::stability::harness::small_config(steps);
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

/// Every effective weight and bias of both networks, in order, then the hash-grid table and
/// its active level count (if the SDF has a grid).
pub fn all_weights(model: &idr::field::model::IdrModel) -> Vec<f64> {
    let layers = model.sdf.layers().iter().chain(model.appearance.layers());
    let mut all: Vec<f64> = layers
        .flat_map(|layer| {
            let (w, b) = layer.effective_values();
            w.into_iter().chain(b)
        })
        .collect();
    if let Some(grid) = model.sdf.hashgrid() {
        let table = grid.table().val().into_data().convert::<f64>();
        all.extend(table.try_to_vec::<f64>().expect("float table"));
        all.push(grid.active_levels() as f64);
    }
    all
}

/// The column `name` of RUN/log.csv, one entry per row (empty where the row leaves it empty),
/// found by the header.
pub fn log_column(run: &std::path::Path, name: &str) -> Vec<String> {
    let text = std::fs::read_to_string(run.join("log.csv")).expect("RUN/log.csv");
    let mut lines = text.lines();
    let header = lines.next().expect("a header");
    let column = header
        .split(',')
        .position(|c| c == name)
        .unwrap_or_else(|| panic!("no column {name} in {header}"));
    lines
        .map(|l| l.split(',').nth(column).unwrap_or("").to_string())
        .collect()
}
