//! Stability cases: training under stress. A learning rate, an Eikonal weight or a mask weight
//! far from IDR's; NaN in the photos or in a checkpoint; and the spread of what a run returns
//! over its last 10%. Whatever happens, nothing non-finite is kept: a rejected step is retried
//! with other samples, a run that cannot go on stops naming the loss term, and a corrupted
//! checkpoint is refused naming the file and the layer.

use burn::module::Module;
use glam::DVec3;

use super::harness::{
    device, score, scratch, small_config, soundness, sphere_scene, torus_scene, train_into,
    train_scratch, Trained,
};
use super::{Budget, Case, Observed};
use crate::config::RunConfig;
use crate::error::Result;
use crate::field::inference::SdfInference;
use crate::field::params::edit_params;
use crate::run::checkpoint::{
    latest_checkpoint, list_checkpoints, load_model, load_returned, load_state,
};
use crate::run::loaded::load_run;
use crate::synth_sdf::RaycastSettings;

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
            extreme: "the last 10% of a run, checkpoint to checkpoint, torus and sphere",
            expected: "spread (max − min)/mean of Chamfer and of PSNR ≤ 5% (weight average 0.99)",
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
    let steps = budget.pick(80, 600);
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

fn end_of_training_spread(budget: Budget) -> Result<Observed> {
    let steps = budget.pick(300, 3000);
    let every = steps / 50;
    let settings = RaycastSettings {
        views: budget.pick(8, 16),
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
    let mut config = small_config(steps);
    config.train.weight_average = 0.99;
    config.train.checkpoint_every = every;
    config.train.checkpoints_kept = steps / 10 / every + 1;
    let (mut pass, mut text) = (true, Vec::new());
    for (name, (scene, truth)) in &scenes {
        let trained = train_scratch(scene, &config)?;
        let (sound, _) = soundness(&trained, steps);
        let (mut chamfers, mut psnrs) = (Vec::new(), Vec::new());
        for checkpoint in list_checkpoints(trained.dir.path().join("run").as_path())? {
            if load_state(&checkpoint)?.step * 10 < steps * 9 {
                continue;
            }
            let model = load_returned(&checkpoint, &config, &device()?)?;
            let scores = score(&model, &config, scene, truth, budget.pick(48, 96));
            chamfers.push(scores.chamfer.unwrap_or(f64::NAN));
            psnrs.push(scores.psnr.unwrap_or(f64::NAN));
        }
        let (sc, sp) = (spread(&chamfers), spread(&psnrs));
        pass &= sound && chamfers.len() >= 3 && sc <= 0.05 && sp <= 0.05;
        text.push(format!(
            "{name}: {} checkpoints, Chamfer {:.4}–{:.4} (spread {:.1}%), PSNR {:.2}–{:.2} dB (spread {:.1}%)",
            chamfers.len(),
            chamfers.iter().cloned().fold(f64::INFINITY, f64::min),
            chamfers.iter().cloned().fold(f64::NEG_INFINITY, f64::max),
            100.0 * sc,
            psnrs.iter().cloned().fold(f64::INFINITY, f64::min),
            psnrs.iter().cloned().fold(f64::NEG_INFINITY, f64::max),
            100.0 * sp
        ));
    }
    Ok(Observed::new(pass, text.join("; ")))
}
