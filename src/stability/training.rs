//! Stability cases: training under stress. A learning rate, an Eikonal weight or a mask weight
//! far from IDR's; NaN in the photos or in a checkpoint; and the spread of what a run returns
//! over its last 10%. Whatever happens, nothing non-finite is kept: a rejected step is retried
//! with other samples, a run that cannot go on stops naming the loss term, and a corrupted
//! checkpoint is refused naming the file and the layer.

use std::sync::{Arc, Mutex};

use burn::module::Module;
use glam::DVec3;

use super::harness::{
    device, score, scratch, small_config, soundness, sphere_scene, torus_scene, train_into,
    train_scratch, Scores, Trained,
};
use super::{Budget, Case, Observed};
use crate::camera::Pose;
use crate::config::RunConfig;
use crate::data::{LoadOptions, Scene};
use crate::error::Result;
use crate::field::inference::SdfInference;
use crate::field::model::IdrModel;
use crate::field::params::edit_params;
use crate::mesh::TriMesh;
use crate::run::checkpoint::{latest_checkpoint, load_model, load_state};
use crate::run::folder::RunStart;
use crate::run::loaded::load_run;
use crate::synth_sdf::RaycastSettings;
use crate::train::evaluation::Evaluation;
use crate::train::trainer::{train, TrainOptions};

/// The training cases.
pub fn cases() -> Vec<Case> {
    vec![
        Case {
            name: "learning_rate_times_100",
            extreme: "learning rate 0.1 (100 × the small config's)",
            expected: "every step done or a clear NaN stop; the returned weights finite",
            check: |b| stressed(b, |c| c.train.learning_rate *= 100.0),
        },
        Case {
            name: "eikonal_weight_10",
            extreme: "Eikonal weight 10 (IDR: 0.1)",
            expected: "every step done, none rejected, weights finite",
            check: |b| stressed(b, |c| c.loss.eikonal_weight = 10.0),
        },
        Case {
            name: "mask_weight_1e4",
            extreme: "mask weight 1e4 (IDR: 100)",
            expected: "every step done, none rejected, weights finite",
            check: |b| stressed(b, |c| c.loss.mask_weight = 1e4),
        },
        Case {
            name: "exploding_learning_rate",
            extreme: "learning rate 1e30: the forward pass overflows",
            expected: "stops naming NaN/Inf; the newest checkpoint finite",
            check: exploding_learning_rate,
        },
        Case {
            name: "nan_colours_in_one_view",
            extreme: "one view of four with NaN colours",
            expected: "steps drawing it rejected and retried with other samples; run finishes",
            check: nan_colours_in_one_view,
        },
        Case {
            name: "nan_colours_everywhere",
            extreme: "every pixel NaN",
            expected: "stops naming the rgb loss; no checkpoint written",
            check: nan_colours_everywhere,
        },
        Case {
            name: "nan_weight_in_checkpoint",
            extreme: "a NaN weight written into model.bpk",
            expected: "inference yields NaN (no plausible garbage); loading refuses, naming file and layer",
            check: nan_weight_in_checkpoint,
        },
        Case {
            name: "end_of_training_spread",
            extreme: "the last 10% of a run, every 2% of the steps (what a checkpoint there holds), torus and sphere",
            expected: "spread (max − min)/mean of Chamfer and of PSNR ≤ 5% (weight average 0.99 as in the presets, train.lr_anneal = 0.3)",
            check: end_of_training_spread,
        },
    ]
}

/// The small torus scene of the stress cases.
fn stress_scene(budget: Budget) -> (crate::data::Scene, crate::mesh::TriMesh) {
    budget.pick(torus_scene(8, 32, 24), torus_scene(16, 64, 48))
}

/// Trains the small config changed by `change` and reports how the run went: sound, or
/// stopped for a NaN with a finite newest checkpoint.
fn stressed(budget: Budget, change: fn(&mut RunConfig)) -> Result<Observed> {
    let steps = budget.pick(40, 600);
    let (scene, truth) = stress_scene(budget);
    let mut config = small_config(steps);
    config.train.checkpoint_every = steps / 4;
    change(&mut config);
    config.validate().map_err(crate::Error::Invalid)?;
    let dir = scratch()?;
    let run = dir.path().join("run");
    match train_into(&run, &scene, &config) {
        Ok(summary) => {
            let trained = Trained {
                summary,
                run: load_run(&run, &device()?)?,
                dir,
            };
            let (ok, text) = soundness(&trained, steps);
            let scores = score(&trained.run.model, &config, &scene, &truth, 48);
            Ok(Observed::new(ok, format!("{text}; {scores}")))
        }
        Err(e) if e.to_string().contains("NaN or Inf") => {
            let newest = latest_checkpoint(&run)?;
            let finite = match &newest {
                Some(c) => load_model(c, &config, &device()?).is_ok(),
                None => true,
            };
            Ok(Observed::new(
                finite,
                format!(
                    "stopped: {e}; newest checkpoint {}",
                    newest.map_or("none".into(), |c| format!(
                        "step {} ({})",
                        load_state(&c).map_or(0, |s| s.step),
                        if finite { "finite" } else { "NON-FINITE" }
                    ))
                ),
            ))
        }
        Err(e) => Err(e),
    }
}

fn exploding_learning_rate(budget: Budget) -> Result<Observed> {
    let (scene, _) = torus_scene(4, 32, 24);
    let mut config = small_config(budget.pick(50, 200));
    config.train.learning_rate = 1e30;
    config.train.checkpoint_every = 1;
    config.train.max_bad_steps = 3;
    let dir = scratch()?;
    let run = dir.path().join("run");
    let Err(e) = train_into(&run, &scene, &config) else {
        return Ok(Observed::new(
            false,
            "training went on at learning rate 1e30",
        ));
    };
    let message = e.to_string();
    let Some(newest) = latest_checkpoint(&run)? else {
        return Ok(Observed::new(
            false,
            format!("stopped ({message}) before any checkpoint"),
        ));
    };
    let step = load_state(&newest)?.step;
    let finite = load_model(&newest, &config, &device()?).is_ok();
    Ok(Observed::new(
        message.contains("NaN or Inf") && finite && step >= 1,
        format!(
            "stopped: {message}; newest checkpoint step {step}, {}",
            if finite { "finite" } else { "NON-FINITE" }
        ),
    ))
}

fn nan_colours_in_one_view(budget: Budget) -> Result<Observed> {
    let (mut scene, _) = torus_scene(4, 32, 24);
    scene.views[1]
        .image
        .data
        .iter_mut()
        .for_each(|p| *p = [f32::NAN; 3]);
    let steps = budget.pick(40, 400);
    let mut config = small_config(steps);
    config.train.max_bad_steps = 6;
    let trained = train_scratch(&scene, &config)?;
    let (_, text) = soundness(&trained, steps);
    let s = &trained.summary;
    Ok(Observed::new(
        s.end_step == steps && s.bad_steps > 0 && trained.run.model.non_finite_weight().is_none(),
        text,
    ))
}

fn nan_colours_everywhere(_: Budget) -> Result<Observed> {
    let (mut scene, _) = torus_scene(2, 32, 24);
    for view in &mut scene.views {
        view.image.data.iter_mut().for_each(|p| *p = [f32::NAN; 3]);
    }
    let mut config = small_config(10);
    config.train.max_bad_steps = 2;
    let dir = scratch()?;
    let run = dir.path().join("run");
    let Err(e) = train_into(&run, &scene, &config) else {
        return Ok(Observed::new(false, "training finished on NaN colours"));
    };
    let checkpoint = latest_checkpoint(&run)?;
    Ok(Observed::new(
        e.to_string().contains("rgb loss is NaN") && checkpoint.is_none(),
        format!(
            "stopped: {e}; {}",
            checkpoint.map_or("no checkpoint".into(), |c| format!(
                "checkpoint {}",
                c.display()
            ))
        ),
    ))
}

fn nan_weight_in_checkpoint(_: Budget) -> Result<Observed> {
    let (scene, _) = torus_scene(2, 32, 24);
    let config = small_config(1);
    let trained = train_scratch(&scene, &config)?;
    let checkpoint = &trained.summary.final_checkpoint;
    let model = load_model(checkpoint, &config, &device()?)?;
    // Only the first layer's V: its activations are NaN, every later weight is finite.
    let first = model.sdf.layers()[0].v().id;
    let poisoned = edit_params(model, Some(first), |v, _| v.fill(f64::NAN));
    let f = SdfInference::from_network(&poisoned.sdf).sdf(&[DVec3::ZERO, DVec3::X]);
    let path = checkpoint.join("model.bpk");
    poisoned
        .save_file(&path)
        .map_err(|e| crate::Error::data(&path, e.to_string()))?;
    let message = match load_model(checkpoint, &config, &device()?) {
        Ok(_) => return Ok(Observed::new(false, "the poisoned checkpoint loaded")),
        Err(e) => e.to_string(),
    };
    let named = message.contains("model.bpk") && message.contains("sdf layer 0");
    Ok(Observed::new(
        f.iter().all(|v| v.is_nan()) && named && message.contains("NaN"),
        format!("inference f = {f:?}; load: {message}"),
    ))
}

/// Spread (max − min)/mean of the values (0 for one value).
fn spread(values: &[f64]) -> f64 {
    let (min, max) = values
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &v| {
            (lo.min(v), hi.max(v))
        });
    let mean = values.iter().sum::<f64>() / values.len() as f64;
    if max == min {
        0.0
    } else {
        (max - min) / mean.abs()
    }
}

/// Scores the returned model every `every` steps from `from` on (what a checkpoint there
/// would hold), into a shared list.
struct Tail {
    from: usize,
    every: usize,
    scene: Scene,
    truth: TriMesh,
    config: RunConfig,
    resolution: usize,
    scores: Arc<Mutex<Vec<(usize, Scores)>>>,
}

impl Evaluation for Tail {
    fn is_due(&self, step: usize, _: f64, _: bool) -> bool {
        let done = self
            .scores
            .lock()
            .map_or(true, |s| s.last().is_some_and(|l| l.0 == step));
        step >= self.from && step.is_multiple_of(self.every) && !done
    }

    fn evaluate(
        &mut self,
        model: &IdrModel,
        _: Option<&[Pose]>,
        step: usize,
        _: f64,
        _: bool,
    ) -> Result<()> {
        let scores = score(
            model,
            &self.config,
            &self.scene,
            &self.truth,
            self.resolution,
        );
        if let Ok(mut list) = self.scores.lock() {
            list.push((step, scores));
        }
        Ok(())
    }

    fn finish(&mut self) -> Result<()> {
        Ok(())
    }
}

fn end_of_training_spread(budget: Budget) -> Result<Observed> {
    let steps = budget.pick(200, 3000);
    let settings = RaycastSettings {
        views: budget.pick(6, 16),
        width: budget.pick(32, 64),
        height: budget.pick(24, 48),
        ..RaycastSettings::default()
    };
    let scenes = [
        (
            "torus",
            torus_scene(settings.views, settings.width, settings.height),
        ),
        ("sphere", sphere_scene(0.5, &settings)),
    ];
    // The presets' weight average, and the learning rate annealed over the last 30%.
    let mut config = small_config(steps);
    config.train.weight_average = 0.99;
    config.train.lr_anneal = 0.3;
    let (mut pass, mut text) = (true, Vec::new());
    for (name, (scene, truth)) in scenes {
        let list = Arc::new(Mutex::new(Vec::new()));
        let tail = Tail {
            from: steps - steps / 10,
            every: steps / 50,
            scene: scene.clone(),
            truth,
            config: config.clone(),
            resolution: budget.pick(48, 96),
            scores: Arc::clone(&list),
        };
        let dir = scratch()?;
        let summary = train(
            &scene,
            &LoadOptions::default(),
            &config,
            &dir.path().join("run"),
            RunStart::Fresh,
            &mut TrainOptions {
                evaluation: Some(Box::new(tail)),
                ..TrainOptions::default()
            },
            &device()?,
        )?;
        let list = list.lock().map(|l| l.clone()).unwrap_or_default();
        let chamfers: Vec<f64> = list
            .iter()
            .map(|(_, s)| s.chamfer.unwrap_or(f64::NAN))
            .collect();
        let psnrs: Vec<f64> = list
            .iter()
            .map(|(_, s)| s.psnr.unwrap_or(f64::NAN))
            .collect();
        let (sc, sp) = (spread(&chamfers), spread(&psnrs));
        let sound = summary.end_step == steps && summary.bad_steps == 0;
        pass &= sound && chamfers.len() >= 3 && sc <= 0.05 && sp <= 0.05;
        let range = |v: &[f64]| {
            let lo = v.iter().cloned().fold(f64::INFINITY, f64::min);
            let hi = v.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
            format!("{lo:.4}–{hi:.4}")
        };
        text.push(format!(
            "{name}: {} evaluations over steps {}–{steps}, Chamfer {} (spread {:.1}%), PSNR {} dB (spread {:.1}%)",
            chamfers.len(),
            list.first().map_or(0, |l| l.0),
            range(&chamfers),
            100.0 * sc,
            range(&psnrs),
            100.0 * sp
        ));
    }
    Ok(Observed::new(pass, text.join("; ")))
}
