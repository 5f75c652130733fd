//! The trainer in f32 (as `idr train` runs): loss terms on hand-computed inputs, convergence on
//! a ray-cast torus, camera refinement from perturbed poses, the NaN/Inf guard, the run-folder
//! rules (fresh, resume, overwrite), and the volume renderer without masks (with a constant
//! background, and NeRF++'s background field learning a sky).

mod common;

use common::training::{all_weights, device, log_column, run_training, small_config};
use idr::field::params::edit_params;

use burn::tensor::{Device, Tensor, TensorData};
use glam::{DVec2, DVec3};
use idr::config::{BackgroundModel, RendererKind, RunConfig};
use idr::eval::eval_csv::read_eval_csv;
use idr::eval::periodic::PeriodicEval;
use idr::eval::view_metrics::view_metrics;
use idr::field::inference::SdfInference;
use idr::render::volume::{
    background_colour, field_background, outside_ray_samples, sphere_chord, LAST_SECTION,
};
use idr::run::checkpoint::{latest_checkpoint, load_model};
use idr::run::folder::RunStart;
use idr::synth_sdf::{raycast_scene, AnalyticShape, RaycastSettings};
use idr::train::loss::{curvature_loss, eikonal_loss, mask_loss, rgb_loss, sparseness_loss};

fn t2(v: Vec<f32>, cols: usize, device: &Device) -> Tensor<2> {
    let n = v.len() / cols;
    Tensor::<2>::from_data(TensorData::new(v, [n, cols]), device)
}

fn scalar(t: Tensor<1>) -> f64 {
    t.into_scalar::<f64>()
}

/// ∂L/∂t for the gradients `grads` of a loss L, as f32 values.
fn gradient_values(t: &Tensor<2>, grads: &burn::tensor::Gradients) -> Vec<f32> {
    t.grad(grads)
        .unwrap()
        .into_data()
        .convert::<f32>()
        .try_to_vec()
        .unwrap()
}

#[test]
fn the_sparseness_term_and_its_gradient_match_the_closed_form() {
    let d = device();
    // f = (0, 0.05, −0.1, 1), σ r = 0.1: e^0 + e^−0.5 + e^−1 + e^−10, over a batch of 8 points
    // (this part holds 4 of them).
    let f = [0.0f32, 0.05, -0.1, 1.0];
    let scale = 0.1;
    let sdf = t2(f.to_vec(), 1, &d).require_grad();
    let loss = sparseness_loss(sdf.clone(), scale, 8);
    let expected: f64 = f.iter().map(|&v| (-(v as f64).abs() / scale).exp()).sum();
    assert!((scalar(loss.clone()) - expected / 8.0).abs() < 1e-6);
    // ∂/∂f = −sign(f) e^{−|f|/(σ r)} / (σ r · 8): away from 0 on both sides, nothing at 0.
    let grads = loss.backward();
    let df = gradient_values(&sdf, &grads);
    for (&v, &g) in f.iter().zip(&df) {
        let v = v as f64;
        let expected =
            -v.signum() * (v != 0.0) as u8 as f64 * (-v.abs() / scale).exp() / (scale * 8.0);
        assert!(
            (g as f64 - expected).abs() < 1e-5,
            "f = {v}: {g} vs {expected}"
        );
    }
    // No point: 0, not 0/0.
    assert_eq!(scalar(sparseness_loss(t2(vec![], 1, &d), scale, 0)), 0.0);
}

#[test]
fn the_curvature_term_and_its_gradient_match_the_closed_form() {
    let d = device();
    // Δf = (2, −3, 0, 0.5), ε/ε₀ = 0.25, over a batch of 8 points (this part holds 4):
    // 0.25 · 5.5 / 8, and ∂/∂Δf = 0.25 · sign(Δf) / 8 (nothing at 0).
    let v = [2.0f32, -3.0, 0.0, 0.5];
    let laplacian = t2(v.to_vec(), 1, &d).require_grad();
    let loss = curvature_loss(laplacian.clone(), 0.25, 8);
    assert!((scalar(loss.clone()) - 0.25 * 5.5 / 8.0).abs() < 1e-7);
    let grads = loss.backward();
    for (&v, g) in v.iter().zip(gradient_values(&laplacian, &grads)) {
        let expected = 0.25 * (v as f64).signum() * (v != 0.0) as u8 as f64 / 8.0;
        assert!(
            (g as f64 - expected).abs() < 1e-7,
            "Δf = {v}: {g} vs {expected}"
        );
    }
    // No point: 0, not 0/0.
    assert_eq!(scalar(curvature_loss(t2(vec![], 1, &d), 0.25, 0)), 0.0);
}

#[test]
fn loss_terms_on_hand_computed_inputs() {
    let d = device();
    // rgb: |0.5−0.25| + |0.5−0.5| + |1−0| = 1.25 and |0|·3: sum 1.25, ×2 ([−1,1] scale) / N=4.
    let rgb = rgb_loss(
        t2(vec![0.5, 0.5, 1.0, 0.2, 0.2, 0.2], 3, &d),
        t2(vec![0.25, 0.5, 0.0, 0.2, 0.2, 0.2], 3, &d),
        None,
        4,
    );
    assert!((scalar(rgb) - 2.0 * 1.25 / 4.0).abs() < 1e-6);
    // Importance weights (0.5, 3) scale each pixel's term: 0.5 · 1.25 + 3 · 0.
    let weighted = rgb_loss(
        t2(vec![0.5, 0.5, 1.0, 0.2, 0.2, 0.2], 3, &d),
        t2(vec![0.25, 0.5, 0.0, 0.2, 0.2, 0.3], 3, &d),
        Some(t2(vec![0.5, 3.0], 1, &d)),
        4,
    );
    assert!((scalar(weighted) - 2.0 * (0.5 * 1.25 + 3.0 * 0.1) / 4.0).abs() < 1e-6);
    // mask: f = (0.01, −0.02), gt = (1, 0), α = 50: logits z = (−0.5, 1);
    // BCE(z, y) = ln(1 + e^{−z}) for y = 1, ln(1 + e^{z}) for y = 0; total/(α N), N = 2.
    let alpha = 50.0;
    let expected = ((1.0 + 0.5f64.exp()).ln() + (1.0 + 1f64.exp()).ln()) / (alpha * 2.0);
    let mask = mask_loss(
        t2(vec![0.01, -0.02], 1, &d),
        t2(vec![1.0, 0.0], 1, &d),
        None,
        alpha,
        2,
    );
    assert!((scalar(mask) - expected).abs() < 1e-6, "{expected}");
    let weighted = mask_loss(
        t2(vec![0.01, -0.02], 1, &d),
        t2(vec![1.0, 0.0], 1, &d),
        Some(t2(vec![2.0, 0.0], 1, &d)),
        alpha,
        2,
    );
    let first = (1.0 + 0.5f64.exp()).ln() / (alpha * 2.0);
    assert!((scalar(weighted) - 2.0 * first).abs() < 1e-6);
    // Large logits stay finite (the stable form): f = −1, α = 1600, gt = 0 → z = 1600.
    let big = mask_loss(t2(vec![-1.0], 1, &d), t2(vec![0.0], 1, &d), None, 1600.0, 1);
    assert!((scalar(big) - 1600.0 / 1600.0).abs() < 1e-4);
    // eikonal: ‖(3,4,0)‖ = 5 → 16; ‖(0,0,1)‖ = 1 → 0; ‖0‖ → 1 (floored norm); mean = 17/3.
    let g = t2(vec![3.0, 4.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0], 3, &d);
    let eik = eikonal_loss(g.clone().require_grad(), 3);
    assert!((scalar(eik) - 17.0 / 3.0).abs() < 1e-5);
    // As a part of a batch of 6 points (the other part adds its own), the sum over 6.
    let part = eikonal_loss(g.clone(), 6);
    assert!((scalar(part) - 17.0 / 6.0).abs() < 1e-5);
    // No point at all: 0, not 0/0.
    let none = eikonal_loss(t2(vec![], 3, &d), 0);
    assert_eq!(scalar(none), 0.0);
    // The floor keeps d(eikonal)/d∇f finite at ∇f = 0.
    let g = g.require_grad();
    let grads = eikonal_loss(g.clone(), 3).backward();
    let dg = gradient_values(&g, &grads);
    assert!(dg.iter().all(|v| v.is_finite()), "{dg:?}");
}

/// A small ray-cast torus scene of `views` views at 32×24.
fn small_scene(views: usize) -> idr::data::Scene {
    raycast_scene(
        torus(),
        &RaycastSettings {
            views,
            width: 32,
            height: 24,
            ..RaycastSettings::default()
        },
    )
}

fn torus() -> AnalyticShape {
    AnalyticShape::Torus {
        major: 0.5,
        minor: 0.2,
    }
}

/// Points on the torus surface, evenly in its parameters.
fn torus_points(major: f64, minor: f64) -> Vec<DVec3> {
    let n = 40;
    (0..n * n)
        .map(|k| {
            let (u, v) = (
                (k / n) as f64 / n as f64 * std::f64::consts::TAU,
                (k % n) as f64 / n as f64 * std::f64::consts::TAU,
            );
            let ring = major + minor * v.cos();
            DVec3::new(ring * u.cos(), ring * u.sin(), minor * v.sin())
        })
        .collect()
}

#[test]
fn training_on_a_ray_cast_torus_converges() {
    let d = device();
    let scene = raycast_scene(torus(), &RaycastSettings::default());
    let mut config = small_config(700);
    config.train.eval_seconds = 5.0;
    // Asked for, but the sparseness term is for volume rendering: off with masks.
    config.loss.sparseness_weight = 0.1;
    let run = common::tempdir().unwrap();
    let summary = run_training(&scene, &config, run.path(), RunStart::Fresh).unwrap();
    assert_eq!(summary.end_step, 700);
    assert_eq!(summary.bad_steps, 0);
    assert!(!summary.switches.sparseness);
    assert!(log_column(run.path(), "sparseness_loss")
        .iter()
        .all(|v| v.is_empty()));
    // The tracing's SDF evaluations per ray of the batch, logged each step: above 1 here,
    // where most rays enter the sphere (2 evaluations at its two ends at least; rays that miss
    // it cost none), and below what every phase can spend on each.
    let per_ray: Vec<f64> = log_column(run.path(), "sdf_evaluations_per_ray")
        .iter()
        .map(|v| v.parse().unwrap())
        .collect();
    let rt = &config.ray_tracer;
    let most =
        (2 * (rt.sphere_tracing_iters + rt.n_steps + 1) + rt.n_steps + rt.n_secant_steps + 16)
            as f64;
    assert!(
        !per_ray.is_empty() && per_ray.iter().all(|&e| e > 1.0 && e < most),
        "{per_ray:?}"
    );
    let model = load_model(&summary.final_checkpoint, &config, &d).unwrap();
    let sdf = SdfInference::from_network(&model.sdf);
    let at_surface = sdf.sdf(&torus_points(0.5, 0.2));
    let mean_abs = at_surface.iter().map(|f| f.abs()).sum::<f64>() / at_surface.len() as f64;
    // At the start f ≈ ‖x‖ − 0.6: mean |f| ≈ 0.13 on the torus. 0.03 is 15% of the tube radius
    // (3 pixels at this resolution: the masks cannot place the surface much better).
    let views: Vec<usize> = (0..scene.views.len()).step_by(4).collect();
    let metrics = view_metrics(&model, &config, &scene, &views);
    let ious: Vec<f64> = metrics.iter().map(|m| m.mask_iou.unwrap()).collect();
    let iou = ious.iter().sum::<f64>() / ious.len() as f64;
    eprintln!("torus: mean |f| at the surface {mean_abs:.4}, mask IoU {iou:.3} ({ious:?})");
    assert!(mean_abs < 0.03, "mean |f| at the true surface {mean_abs}");
    assert!(iou > 0.9, "mask IoU {iou}");
    let log = std::fs::read_to_string(run.path().join("log.csv")).unwrap();
    assert_eq!(
        log.lines().count(),
        1 + 70,
        "header + one line per 10 steps"
    );
    // Error against run time: the time column is monotone and PSNR rises.
    let rows = read_eval_csv(&run.path().join("eval.csv")).unwrap();
    assert!(
        run.path().join("eval.png").is_file(),
        "the curves are drawn at the end"
    );
    assert!(rows.len() >= 3, "{} evaluations", rows.len());
    assert!(rows
        .windows(2)
        .all(|w| w[1].seconds > w[0].seconds && w[1].step >= w[0].step));
    let (first, last) = (rows[0].psnr.unwrap(), rows.last().unwrap().psnr.unwrap());
    eprintln!(
        "eval.csv: {} rows, PSNR {first:.2} -> {last:.2} dB",
        rows.len()
    );
    assert!(last > first + 3.0, "PSNR {first} -> {last}");
    assert_eq!(rows.last().unwrap().step, 700);
    // Evaluation stays a small part of the run (the 9x spacing rule, plus the forced last one).
    let eval_time: f64 = rows.iter().map(|r| r.eval_seconds).sum();
    assert!(
        eval_time < 0.25 * rows.last().unwrap().seconds,
        "{eval_time} s of evaluation"
    );
}

#[test]
fn a_resumed_run_ends_with_the_weights_and_average_of_an_uninterrupted_one() {
    let mut config = small_config(20);
    config.train.weight_average = 0.9;
    resumed_run_matches_an_uninterrupted_one(&config);
}

#[test]
fn a_resumed_hash_grid_run_ends_with_the_table_and_level_count_of_an_uninterrupted_one() {
    let mut config = small_grid_config(20);
    // Both Adams; the numerical Eikonal ∇ₓf and the curvature term with both renderers (each
    // renderer's weights then differ from the analytic ∇ₓf's without it: the key reaches the
    // step; log.csv has the curvature column filled exactly when the term is on).
    let mut analytic = std::collections::HashMap::new();
    for (sparse_adam, numerical_eikonal, curvature_weight, renderer) in [
        (false, false, 0.0, RendererKind::Surface),
        (true, false, 0.0, RendererKind::Surface),
        (false, true, 0.0, RendererKind::Surface),
        (false, false, 0.05, RendererKind::Surface),
        (false, false, 0.0, RendererKind::Volume),
        (false, true, 0.0, RendererKind::Volume),
        (false, true, 0.05, RendererKind::Volume),
    ] {
        config.sdf.hashgrid.sparse_adam = sparse_adam;
        config.sdf.hashgrid.numerical_eikonal = numerical_eikonal;
        config.loss.curvature_weight = curvature_weight;
        config.renderer.kind = renderer;
        config.validate().unwrap();
        let (weights, curvature) = resumed_run_matches_an_uninterrupted_one(&config);
        assert!(
            curvature.iter().all(|v| if curvature_weight > 0.0 {
                v.parse::<f64>().is_ok_and(|v| v > 0.0 && v.is_finite())
            } else {
                v.is_empty()
            }),
            "{renderer:?}, curvature weight {curvature_weight}: curvature_loss {curvature:?}"
        );
        let key = format!("{renderer:?}");
        if !sparse_adam && !numerical_eikonal && curvature_weight == 0.0 {
            analytic.insert(key, weights);
        } else if !sparse_adam {
            assert!(
                analytic[&key] != weights,
                "{renderer:?}: numerical Eikonal {numerical_eikonal}, curvature {curvature_weight} changed nothing"
            );
        }
    }
}

/// [`small_config`] with a 6-level hash grid, weight average 0.9; one level at the start, one
/// more every 3 steps: 4 at step 10, all 6 at 20.
fn small_grid_config(steps: usize) -> RunConfig {
    let mut config = small_config(steps);
    config.train.weight_average = 0.9;
    config.sdf.encoding = idr::config::SdfEncoding::Hashgrid;
    config.sdf.skip_in = vec![];
    config.sdf.hidden = vec![32, 32];
    let h = &mut config.sdf.hashgrid;
    (h.levels, h.log2_table_size, h.max_resolution) = (6, 10, 64);
    (h.start_levels, h.level_steps) = (1, 3);
    config
}

#[test]
fn a_resume_across_the_two_table_adams_says_that_the_table_state_starts_again() {
    use idr::run::checkpoint::{load_state, TrainState};
    let scene = small_scene(4);
    let dense = small_grid_config(10);
    let run = common::tempdir().unwrap();
    let first = run_training(&scene, &dense, run.path(), RunStart::Fresh).unwrap();
    let state = load_state(&first.final_checkpoint).unwrap();
    assert_eq!(state.sparse_adam, Some(false));
    // RUN/config.toml edited to the sparse Adam (and a longer schedule): said, and the resume
    // goes on with it.
    let mut sparse = small_grid_config(20);
    sparse.sdf.hashgrid.sparse_adam = true;
    let note = state
        .table_adam_change(&sparse)
        .expect("a changed Adam is said");
    assert!(note.contains("sdf.hashgrid.sparse_adam is true"), "{note}");
    assert_eq!(state.table_adam_change(&dense), None);
    let sparse_state = TrainState {
        sparse_adam: Some(true),
        ..state
    };
    let back = sparse_state.table_adam_change(&dense).expect("and back");
    assert!(
        back.contains("is false, the checkpoint's Adam state was written with true"),
        "{back}"
    );
    // A checkpoint from before the field, or a Fourier run: nothing to compare.
    let old = TrainState {
        sparse_adam: None,
        ..state
    };
    assert_eq!(old.table_adam_change(&sparse), None);
    let fourier = TrainState::of(10, 1.0, &small_config(10));
    assert_eq!(fourier.sparse_adam, None);
    let resumed = run_training(&scene, &sparse, run.path(), RunStart::Resume).unwrap();
    assert_eq!((resumed.start_step, resumed.end_step), (10, 20));
    assert_eq!(
        load_state(&resumed.final_checkpoint).unwrap().sparse_adam,
        Some(true)
    );
}

/// `config` trained 20 steps at once and as 10 + 10 with a resume: the same weights (with the
/// hash grid: table and active level count) and average; returns the weights and the
/// uninterrupted run's log.csv column `curvature_loss`.
fn resumed_run_matches_an_uninterrupted_one(config: &RunConfig) -> (Vec<f64>, Vec<String>) {
    use idr::run::checkpoint::load_average;
    let d = device();
    let scene = small_scene(4);
    let config = config.clone();
    let whole = common::tempdir().unwrap();
    let uninterrupted = run_training(&scene, &config, whole.path(), RunStart::Fresh).unwrap();
    // The same run stopped after step 10 (as Ctrl-C does: the stop flag, set by a callback at
    // the end of step 10), then resumed.
    struct StopAt(usize, std::sync::Arc<std::sync::atomic::AtomicBool>);
    impl idr::train::evaluation::Evaluation for StopAt {
        fn is_due(&self, step: usize, _: f64, _: bool) -> bool {
            step == self.0
        }
        fn evaluate(
            &mut self,
            _: &idr::field::model::IdrModel,
            _: Option<&[idr::camera::Pose]>,
            _: usize,
            _: f64,
            _: bool,
        ) -> idr::Result<()> {
            self.1.store(true, std::sync::atomic::Ordering::Relaxed);
            Ok(())
        }
        fn finish(&mut self) -> idr::Result<()> {
            Ok(())
        }
    }
    let split = common::tempdir().unwrap();
    let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let mut options = idr::train::trainer::TrainOptions {
        stop: stop.clone(),
        evaluation: Some(Box::new(StopAt(10, stop))),
        ..Default::default()
    };
    let stopped = idr::train::trainer::train(
        &scene,
        &idr::data::LoadOptions::default(),
        &config,
        split.path(),
        RunStart::Fresh,
        &mut options,
        &d,
    )
    .unwrap();
    assert_eq!(stopped.end_step, 10);
    let resumed = run_training(&scene, &config, split.path(), RunStart::Resume).unwrap();
    assert_eq!((resumed.start_step, resumed.end_step), (10, 20));
    let load = |summary: &idr::train::trainer::TrainSummary| {
        let dir = &summary.final_checkpoint;
        (
            all_weights(&load_model(dir, &config, &d).unwrap()),
            all_weights(
                &load_average(dir, &config, &d)
                    .unwrap()
                    .expect("average.bpk"),
            ),
        )
    };
    let (weights, average) = load(&uninterrupted);
    let (resumed_weights, resumed_average) = load(&resumed);
    assert!(weights == resumed_weights, "resumed weights differ");
    if let Some(grid) = load_model(&resumed.final_checkpoint, &config, &d)
        .unwrap()
        .sdf
        .hashgrid()
    {
        assert_eq!(grid.active_levels(), config.sdf.hashgrid.active_levels(19));
    }
    assert!(average == resumed_average, "resumed average differs");
    assert!(
        average != weights,
        "the average is not the last step's weights"
    );
    (weights, log_column(whole.path(), "curvature_loss"))
}

#[test]
fn the_weight_average_blends_by_id_and_is_what_a_run_returns() {
    use idr::field::average::{averaged, decay_at};
    use idr::field::model::IdrModel;
    let d = device();
    let config = small_config(1);
    let before = IdrModel::new(&config, &d);
    // Every float parameter plus 1, ids kept (what an optimiser step does to a module).
    let after = edit_params(before.clone(), None, |v, _| {
        v.iter_mut().for_each(|x| *x += 1.0)
    });
    // θ̄ = d θ̄ + (1 − d) θ for every parameter (V, g and b: the effective weights follow).
    let blended = averaged(before.clone(), &after, 0.75);
    let (a, b) = (
        before.sdf.layers()[1].v().val(),
        blended.sdf.layers()[1].v().val(),
    );
    let values = |t: Tensor<2>| t.into_data().convert::<f64>().try_to_vec::<f64>().unwrap();
    let (a, b) = (values(a), values(b));
    // f32 storage: exact to its rounding.
    assert!(a
        .iter()
        .zip(&b)
        .all(|(x, y)| (y - (x + 0.25)).abs() < 1e-6 * (1.0 + x.abs())));
    // The hash grid's table (6 levels × 2¹⁰ × 2 entries, blended in parallel chunks): every
    // entry, chunk borders included, exactly d a + (1 − d) c in f64 rounded once to f32.
    let grid = IdrModel::new(&small_grid_config(1), &d);
    let moved = edit_params(grid.clone(), None, |v, _| {
        v.iter_mut().for_each(|x| *x += 1.0)
    });
    let table = |m: &IdrModel| values(m.sdf.hashgrid().unwrap().table().val());
    let (a, c) = (table(&grid), table(&moved));
    let b = table(&averaged(grid.clone(), &moved, 0.75));
    assert!(a.len() > 10_000, "{}", a.len());
    let exact = |i: usize| f64::from((0.75 * a[i] + 0.25 * c[i]) as f32);
    assert!((0..a.len()).all(|i| b[i] == exact(i)));
    assert!((0..a.len()).all(|i| (b[i] - (a[i] + 0.25)).abs() < 1e-6 * (1.0 + a[i].abs())));
    // Parameters of another module (other ids) are left alone.
    let other = IdrModel::new(&config, &d);
    let untouched = averaged(before.clone(), &other, 0.5);
    assert!(all_weights(&untouched) == all_weights(&before));
    // The warm-up: min(d, (1 + t)/(10 + t)).
    assert_eq!(decay_at(0.99, 0), 0.1);
    assert_eq!(decay_at(0.99, 90), 0.91);
    assert_eq!(decay_at(0.99, 100_000), 0.99);
    // A run with the average returns it: load_run gives average.bpk, not model.bpk.
    let mut config = small_config(15);
    config.train.weight_average = 0.9;
    let run = common::tempdir().unwrap();
    let summary = run_training(&small_scene(2), &config, run.path(), RunStart::Fresh).unwrap();
    let loaded = idr::run::loaded::load_run(run.path(), &device()).unwrap();
    let last = load_model(&summary.final_checkpoint, &config, &device()).unwrap();
    assert!(all_weights(&loaded.model) != all_weights(&last));
}

#[test]
fn a_ground_truth_record_sees_a_changed_setting_not_a_json_round_trip() {
    let record = idr::run::folder::GroundTruthRecord {
        path: "/data/gt.ply".into(),
        bytes: 1000,
        crc32: 7,
        density: 0.1 + 0.2,
        max_dist: 1.0,
        observed: false,
    };
    // The same file elsewhere, the density one ulp off (serde_json's parse may round so).
    let mut same = record.clone();
    same.path = "/moved/gt.ply".into();
    same.density = f64::from_bits(record.density.to_bits() + 1);
    assert_eq!(record.changes(&same), None);
    let json = serde_json::to_string(&record).unwrap();
    let back: idr::run::folder::GroundTruthRecord = serde_json::from_str(&json).unwrap();
    assert_eq!(record.changes(&back), None);
    let mut other = same.clone();
    other.max_dist = 2.0;
    other.crc32 = 8;
    let changes = record.changes(&other).expect("two changes");
    assert!(
        changes.contains("another file") && changes.contains("cut-off 2 instead of 1"),
        "{changes}"
    );
}

#[test]
fn run_folder_rules_fresh_resume_overwrite() {
    let scene = small_scene(4);
    let config = small_config(20);
    let run = common::tempdir().unwrap();
    let go = |start: RunStart, config: &RunConfig| run_training(&scene, config, run.path(), start);
    go(RunStart::Fresh, &config).unwrap();
    let err = go(RunStart::Fresh, &config).expect_err("non-empty run folder");
    assert!(err.to_string().contains("--resume"), "{err}");
    // Resume with a longer schedule (as `idr train --resume --steps 30`): continues at step 20,
    // and RUN/config.toml records the new length.
    let mut longer = config.clone();
    longer.train.steps = 30;
    // Without run.json (a run killed between writing config.toml and run.json): written again.
    std::fs::remove_file(run.path().join("run.json")).unwrap();
    let resumed = go(RunStart::Resume, &longer).unwrap();
    assert_eq!((resumed.start_step, resumed.end_step), (20, 30));
    assert!(idr::run::folder::RunInfo::read(run.path()).is_ok());
    let recorded = idr::run::folder::read_run_config(run.path()).unwrap();
    assert_eq!(recorded.train.steps, 30);
    let log = std::fs::read_to_string(run.path().join("log.csv")).unwrap();
    let steps: Vec<usize> = log
        .lines()
        .skip(1)
        .map(|l| l.split(',').next().unwrap().parse().unwrap())
        .collect();
    assert_eq!(steps, vec![10, 20, 30], "the log continues");
    // Overwrite starts again from 0.
    let again = go(RunStart::Overwrite, &config).unwrap();
    assert_eq!((again.start_step, again.end_step), (0, 20));
    // --overwrite refuses a folder that is not a run.
    let other = common::tempdir().unwrap();
    std::fs::write(other.path().join("precious.txt"), "keep").unwrap();
    let err =
        run_training(&scene, &config, other.path(), RunStart::Overwrite).expect_err("not a run");
    assert!(err.to_string().contains("not a run folder"), "{err}");
    assert!(other.path().join("precious.txt").exists());
}

/// Budget: 16 views of 128×96 (finer pixels than the convergence test: 1 px ≈ 0.5°), 800 steps
/// of 512 pixels, camera learning rate 1e-2 (IDR's 1e-4 is for 2000 epochs). Measured: mean
/// rotation error 2.99° → 1.13° (median 1.10°), centre error 0.029 → 0.035 (the centres absorb
/// part of the rotation: a turn by δ and a sideways shift by d·δ look alike from distance d).
#[test]
fn camera_refinement_halves_the_rotation_error() {
    use idr::train::cameras::perturbed_poses;
    use idr::train::trainer::{train, TrainOptions};
    let mut scene = raycast_scene(
        torus(),
        &RaycastSettings {
            width: 128,
            height: 96,
            ..RaycastSettings::default()
        },
    );
    let reference: Vec<_> = scene.views.iter().map(|v| v.camera.pose).collect();
    // 3° about a random axis and 3% of the object sphere's radius, per view.
    let noisy = perturbed_poses(&reference, 3.0, 0.03, 7);
    for (view, pose) in scene.views.iter_mut().zip(noisy) {
        view.camera.pose = pose;
    }
    let mut config = small_config(800);
    config.train.train_cameras = true;
    config.train.camera_learning_rate = 1e-2;
    config.train.eval_seconds = 10.0;
    let run = common::tempdir().unwrap();
    let mut options = TrainOptions {
        evaluation: PeriodicEval::for_training(
            run.path(),
            &scene,
            &config,
            None,
            Some(reference.clone()),
        ),
        reference_poses: Some(reference),
        ..TrainOptions::default()
    };
    let summary = train(
        &scene,
        &idr::data::LoadOptions::default(),
        &config,
        run.path(),
        RunStart::Fresh,
        &mut options,
        &device(),
    )
    .unwrap();
    let (start, end) = summary.pose_errors.expect("reference given");
    eprintln!("start: {}\nend: {}", start.summary(), end.summary());
    assert!(
        (start.rotation_mean_deg - 3.0).abs() < 0.3,
        "{}",
        start.summary()
    );
    assert!(
        end.rotation_mean_deg < 0.5 * start.rotation_mean_deg,
        "{} -> {}",
        start.summary(),
        end.summary()
    );
    // The error-against-time record has the pose columns, from the start to the end value.
    let rows = read_eval_csv(&run.path().join("eval.csv")).unwrap();
    let (first, last) = (&rows[0], rows.last().unwrap());
    assert!((first.rotation_mean_deg.unwrap() - start.rotation_mean_deg).abs() < 0.2);
    assert!((last.rotation_mean_deg.unwrap() - end.rotation_mean_deg).abs() < 1e-4);
    assert_eq!(last.step, 800);
    // The checkpoint holds the refined poses: a loaded run renders with them.
    let loaded = idr::run::loaded::load_run(run.path(), &device()).unwrap();
    let poses = loaded.poses.expect("poses.json");
    assert_eq!(poses.len(), scene.views.len());
    let errors =
        idr::camera::alignment::pose_errors(&poses, options.reference_poses.as_ref().unwrap(), &[])
            .unwrap();
    assert!((errors.rotation_mean_deg - end.rotation_mean_deg).abs() < 1e-9);
    // Per view at the start and the end, in RUN/pose_errors.json.
    let json: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(run.path().join("pose_errors.json")).unwrap(),
    )
    .unwrap();
    assert_eq!(json["end"]["views"].as_array().unwrap().len(), 16);
    let first_view = json["start"]["views"][0]["rotation_deg"].as_f64().unwrap();
    assert!((first_view - start.views[0].rotation_deg).abs() < 1e-9);
}

/// The f32 training device's hash-grid encoding (its weights written in f32, not converted)
/// against the f32 inference copy, another code path: f, z and ∇ₓf (the f64 forms are
/// checked against finite differences in tests/hashgrid.rs).
#[test]
fn the_f32_hash_grid_encoding_matches_the_inference_copy() {
    let d = device();
    let config = common::grid_network_config(false);
    let net = idr::field::sdf::SdfNetwork::new(&config, 4, 21, &d);
    let mut rng = common::Rng::new(19);
    let p: Vec<DVec3> = (0..700).map(|_| rng.vec3(-1.1, 1.1)).collect();
    common::assert_inference_matches(&net, &p, &d);
}

/// The periodic evaluation's multiscale comparison is spaced by its own duration: an
/// evaluation between two comparisons still has its Chamfer distance, and the run's last one
/// always has the comparison (RUN/eval.csv).
#[test]
fn an_evaluation_without_the_multiscale_comparison_keeps_its_chamfer() {
    use idr::eval::chamfer::ChamferOptions;
    use idr::eval::ground_truth::GroundTruth;
    use idr::eval::periodic::Spacing;
    let d = device();
    let scene = small_scene(4);
    let mut config = small_config(10);
    config.train.eval_seconds = 1.0;
    config.train.eval_resolution = 32;
    let options = ChamferOptions {
        density: 0.02,
        max_dist: 1.0,
        seed: 0,
    };
    // A genus-0 reference, so that the comparison is available.
    let gt = GroundTruth::new(&idr::mesh::shapes::sphere(0.5, 3), options, None, None);
    let run = common::tempdir().unwrap();
    let mut evaluation =
        PeriodicEval::for_training(run.path(), &scene, &config, Some(gt), None).unwrap();
    let model = idr::field::model::IdrModel::new(&config, &d);
    evaluation.start(0, 0.0).unwrap();
    // The first evaluation computes the comparison; the spacing rule puts the next one at
    // least 9x its duration later, so an evaluation 1 ms after the first goes without it.
    assert!(Spacing::new(1.0).multiscale_due(0.0));
    evaluation.evaluate(&model, None, 1, 0.0, false).unwrap();
    evaluation.evaluate(&model, None, 2, 0.001, false).unwrap();
    evaluation.evaluate(&model, None, 3, 0.002, true).unwrap();
    evaluation.finish().unwrap();
    let rows = read_eval_csv(&run.path().join("eval.csv")).unwrap();
    let columns: Vec<_> = rows
        .iter()
        .map(|r| (r.step, r.chamfer.is_some(), r.resolved_scale.is_some()))
        .collect();
    assert_eq!(
        columns,
        [(1, true, true), (2, true, false), (3, true, true)],
        "{rows:?}"
    );
    // The same mesh: the same Chamfer distance with and without the comparison.
    assert_eq!(rows[0].chamfer, rows[1].chamfer);
    assert!(rows[0].chamfer.unwrap() > 0.0);
}

#[test]
fn refined_cameras_resume_from_the_checkpoint() {
    use idr::train::cameras::load_cameras;
    use idr::train::cameras::perturbed_poses;
    let d = device();
    let mut scene = small_scene(4);
    let truth: Vec<_> = scene.views.iter().map(|v| v.camera.pose).collect();
    for (view, pose) in scene
        .views
        .iter_mut()
        .zip(perturbed_poses(&truth, 2.0, 0.02, 1))
    {
        view.camera.pose = pose;
    }
    let initial: Vec<_> = scene.views.iter().map(|v| v.camera.pose).collect();
    let mut config = small_config(10);
    config.train.train_cameras = true;
    config.train.camera_learning_rate = 1e-2;
    let run = common::tempdir().unwrap();
    run_training(&scene, &config, run.path(), RunStart::Fresh).unwrap();
    let first = latest_checkpoint(run.path()).unwrap().unwrap();
    let (after_10, _) = load_cameras(&first, config.train.adam().init(), &d)
        .unwrap()
        .expect("cameras saved");
    assert_eq!(after_10.initial(), initial.as_slice());
    let moved = after_10
        .poses()
        .iter()
        .zip(&initial)
        .filter(|(a, b)| a != b)
        .count();
    assert!(moved > 0, "10 steps move the sampled views' poses");
    // Resuming continues from the refined poses (the scene passed in is not used for them).
    let mut longer = config.clone();
    longer.train.steps = 20;
    let resumed = run_training(&small_scene(4), &longer, run.path(), RunStart::Resume).unwrap();
    assert_eq!(resumed.start_step, 10);
    let (after_20, _) = load_cameras(&resumed.final_checkpoint, config.train.adam().init(), &d)
        .unwrap()
        .unwrap();
    assert_eq!(
        after_20.initial(),
        initial.as_slice(),
        "the initial poses are kept"
    );
    assert_ne!(after_20.poses(), after_10.poses());
    // A run with fixed cameras saves none.
    let fixed = common::tempdir().unwrap();
    let summary = run_training(&scene, &small_config(2), fixed.path(), RunStart::Fresh).unwrap();
    assert!(
        load_cameras(&summary.final_checkpoint, config.train.adam().init(), &d)
            .unwrap()
            .is_none()
    );
}

#[test]
fn a_run_resumed_after_losing_an_interval_logs_each_step_once() {
    // As after a kill -9 between checkpoints: the run went to step 30 with checkpoints at 10
    // and 20, the newest one is lost; the resumed run trains 21–30 again, and its logs must
    // read as one run (each step once, in order).
    let scene = small_scene(2);
    let mut config = small_config(30);
    config.train.checkpoint_every = 10;
    config.train.checkpoints_kept = 3;
    config.train.log_every = 5;
    config.train.eval_seconds = 1e-6;
    let run = common::tempdir().unwrap();
    run_training(&scene, &config, run.path(), RunStart::Fresh).unwrap();
    let checkpoints = run.path().join("checkpoints");
    let newest = latest_checkpoint(run.path()).unwrap().unwrap();
    assert!(newest.ends_with("step_0000030"), "{newest:?}");
    std::fs::remove_dir_all(&newest).unwrap();
    // A torn last line, as a killed write leaves it.
    let log_path = run.path().join("log.csv");
    let mut log = std::fs::read_to_string(&log_path).unwrap();
    log.push_str("35,1.0,0.5");
    std::fs::write(&log_path, log).unwrap();
    let resumed = run_training(&scene, &config, run.path(), RunStart::Resume).unwrap();
    assert_eq!((resumed.start_step, resumed.end_step), (20, 30));
    assert!(checkpoints.join("step_0000030").is_dir());
    let steps_of = |file: &str, column: usize| -> Vec<usize> {
        std::fs::read_to_string(run.path().join(file))
            .unwrap()
            .lines()
            .skip(1)
            .map(|l| l.split(',').nth(column).unwrap().parse().unwrap())
            .collect()
    };
    let logged = steps_of("log.csv", 0);
    assert_eq!(logged, vec![5, 10, 15, 20, 25, 30], "log.csv steps");
    let evaluated = steps_of("eval.csv", 1);
    assert!(
        evaluated.windows(2).all(|w| w[0] < w[1]) && evaluated.last() == Some(&30),
        "eval.csv steps {evaluated:?}"
    );
    assert!(
        evaluated.iter().any(|&s| s <= 20) && evaluated.iter().any(|&s| s > 20),
        "rows kept from before the checkpoint and written after it: {evaluated:?}"
    );
}

#[test]
fn a_damaged_checkpoint_is_passed_over_for_the_one_before() {
    let scene = small_scene(2);
    let mut config = small_config(20);
    config.train.checkpoint_every = 10;
    config.train.checkpoints_kept = 3;
    let run = common::tempdir().unwrap();
    run_training(&scene, &config, run.path(), RunStart::Fresh).unwrap();
    let checkpoints = run.path().join("checkpoints");
    let (ten, twenty) = (
        checkpoints.join("step_0000010"),
        checkpoints.join("step_0000020"),
    );
    assert!(twenty.join("manifest.json").is_file());
    assert!(idr::run::checkpoint::verify_checkpoint(&twenty).is_ok());
    // A truncated model file in the newest checkpoint.
    let model = twenty.join("model.bpk");
    let bytes = std::fs::read(&model).unwrap();
    std::fs::write(&model, &bytes[..bytes.len() / 2]).unwrap();
    let err = idr::run::checkpoint::verify_checkpoint(&twenty).unwrap_err();
    assert!(
        err.to_string().contains("model.bpk") && err.to_string().contains("bytes"),
        "{err}"
    );
    assert_eq!(latest_checkpoint(run.path()).unwrap(), Some(ten.clone()));
    let loaded = idr::run::loaded::load_run(run.path(), &device()).unwrap();
    assert_eq!(loaded.state.step, 10);
    // One flipped byte (same size) in the older one too: nothing intact is left.
    let optimizer = ten.join("optimizer.bpk");
    let mut bytes = std::fs::read(&optimizer).unwrap();
    let k = bytes.len() / 2;
    bytes[k] ^= 0x40;
    std::fs::write(&optimizer, bytes).unwrap();
    let err = latest_checkpoint(run.path()).unwrap_err().to_string();
    assert!(err.contains("every checkpoint is damaged"), "{err}");
    assert!(err.contains("model.bpk"), "names the newest problem: {err}");
    // Resuming says the same instead of starting over.
    let err = run_training(&scene, &config, run.path(), RunStart::Resume)
        .map(|_| ())
        .unwrap_err();
    assert!(
        err.to_string().contains("every checkpoint is damaged"),
        "{err}"
    );
}

#[test]
fn an_unwritable_run_folder_fails_at_once_naming_it() {
    use std::os::unix::fs::PermissionsExt;
    let scene = small_scene(2);
    let config = small_config(2);
    let dir = common::tempdir().unwrap();
    // A run folder below a regular file: no one can create it, root included.
    let file = dir.path().join("a_file");
    std::fs::write(&file, "x").unwrap();
    let below_file = file.join("run");
    let err = run_training(&scene, &config, &below_file, RunStart::Fresh)
        .map(|_| ())
        .unwrap_err()
        .to_string();
    assert!(
        err.starts_with(&format!(
            "{}: cannot write the run folder",
            below_file.display()
        )),
        "{err}"
    );
    // An existing run folder without write permission (a read-only disk reads the same). Root
    // writes there anyway: then only the case above applies.
    let read_only = dir.path().join("read_only");
    std::fs::create_dir(&read_only).unwrap();
    std::fs::set_permissions(&read_only, std::fs::Permissions::from_mode(0o555)).unwrap();
    let permissions_bite = std::fs::write(read_only.join("probe"), "x").is_err();
    let result = permissions_bite
        .then(|| run_training(&scene, &config, &read_only, RunStart::Fresh).map(|_| ()));
    std::fs::set_permissions(&read_only, std::fs::Permissions::from_mode(0o755)).unwrap();
    if let Some(result) = result {
        let err = result.unwrap_err().to_string();
        assert!(
            err.starts_with(&format!(
                "{}: cannot write the run folder",
                read_only.display()
            )) && err.contains("ermission denied"),
            "{err}"
        );
        assert_eq!(std::fs::read_dir(&read_only).unwrap().count(), 0);
    }
}

/// Reads RUN/log.csv's (step, seconds, learning rate) rows.
fn logged_learning_rates(run: &std::path::Path) -> Vec<(usize, f64, f64)> {
    let column = |name| log_column(run, name);
    let (steps, seconds, rates) = (column("step"), column("seconds"), column("learning_rate"));
    steps
        .iter()
        .zip(&seconds)
        .zip(&rates)
        .map(|((s, t), lr)| (s.parse().unwrap(), t.parse().unwrap(), lr.parse().unwrap()))
        .collect()
}

#[test]
fn a_time_limited_run_follows_its_schedule_by_time() {
    // Far more steps than the time allows: by steps the learning rate would stay at lr₀; by time
    // (train.time_schedule) step k's rate is lr(t_k / T) for a t_k between the seconds logged
    // after steps k − 1 and k, so each row lies between the rates of those two times.
    let scene = small_scene(2);
    let mut config = small_config(1_000_000);
    config.train.log_every = 1;
    config.train.lr_anneal = 0.3;
    config.train.checkpoint_every = 1_000_000;
    config.train.checkpoint_seconds = 1e9;
    let limit = 3.0;
    let train_for = |config: &RunConfig, run: &std::path::Path| {
        idr::train::trainer::train(
            &scene,
            &idr::data::LoadOptions::default(),
            config,
            run,
            RunStart::Fresh,
            &mut idr::train::trainer::TrainOptions {
                time_limit: Some(limit),
                ..Default::default()
            },
            &device(),
        )
        .unwrap();
        logged_learning_rates(run)
    };
    let run = common::tempdir().unwrap();
    let rows = train_for(&config, run.path());
    assert!(rows.len() >= 3, "{rows:?}");
    let lr0 = config.train.learning_rate;
    let rate_at = |seconds: f64| config.learning_rate_at(seconds / limit);
    let mut previous_seconds = 0.0f64;
    for &(step, seconds, lr) in &rows {
        // The log's seconds are rounded to 1 ms.
        let (high, low) = (
            rate_at((previous_seconds - 1e-3).max(0.0)),
            rate_at(seconds + 1e-3),
        );
        let tolerance = 1e-9 * lr0;
        assert!(
            lr <= high + tolerance && lr >= low - tolerance,
            "step {step} at {seconds} s: lr {lr} outside [{low}, {high}]"
        );
        previous_seconds = seconds;
    }
    let last = rows.last().unwrap();
    assert!(last.2 < lr0, "the run went past half its time: {last:?}");
    // By steps only: lr₀ throughout.
    config.train.time_schedule = false;
    let run = common::tempdir().unwrap();
    let rows = train_for(&config, run.path());
    assert!(rows.iter().all(|r| r.2 == lr0), "{rows:?}");
}

/// Chamfer distance (normalised units) between the torus and the surface of `model`, from the
/// vertices of its 48³ extraction.
fn torus_chamfer(model: &idr::field::model::IdrModel, config: &RunConfig) -> f64 {
    let mesh =
        idr::render::surface::extract_surface(model, config, &glam::DMat4::IDENTITY, 48, true);
    let reference = torus_points(0.5, 0.2);
    idr::eval::chamfer::chamfer(&mesh.positions, &reference, 1.0)
        .overall
        .expect("finite points")
}

#[test]
fn volume_rendering_trains_a_torus_without_its_masks() {
    let d = device();
    let mut scene = small_scene(16);
    for view in &mut scene.views {
        view.mask = None;
    }
    let mut config = small_config(400);
    // A small sample budget (README, "Training without masks"): 96 rays of 24 + 24 samples.
    config.volume.rays = 96;
    config.volume.n_samples = 24;
    config.volume.n_importance = 24;
    config.volume.up_sample_steps = 2;
    config.volume.cos_anneal = 0.2;
    config.volume.lr_warmup_steps = 50;
    config.train.learning_rate = 2e-3;
    config.loss.sparseness_weight = 0.05;
    let run = common::tempdir().unwrap();
    let summary = run_training(&scene, &config, run.path(), RunStart::Fresh).unwrap();
    assert_eq!(summary.switches.renderer, idr::config::RendererKind::Volume);
    assert!(!summary.switches.mask);
    // The sparseness term is on and logged: in (0, 1] per point, so its mean in [0, 1] (0 to
    // the log's 6 decimals when no point of a step lies near the surface), and not always 0.
    assert!(summary.switches.sparseness);
    let sparseness: Vec<f64> = log_column(run.path(), "sparseness_loss")
        .iter()
        .map(|v| v.parse().unwrap())
        .collect();
    assert!(
        sparseness.iter().all(|&v| (0.0..=1.0).contains(&v)) && sparseness.iter().any(|&v| v > 0.0),
        "{sparseness:?}"
    );
    assert_eq!(summary.bad_steps, 0);
    let recorded = idr::run::folder::read_run_config(run.path()).unwrap();
    assert_eq!(
        recorded.renderer.kind,
        idr::config::RendererKind::Volume,
        "RUN/config.toml records the renderer"
    );
    let model = load_model(&summary.final_checkpoint, &config, &d).unwrap();
    let (variance, background) = model.volume.values();
    let start = idr::field::model::IdrModel::new(&config, &d);
    let sphere = torus_chamfer(&start, &config);
    let trained = torus_chamfer(&model, &config);
    eprintln!("volume-rendered torus: Chamfer {trained:.4} (the start sphere: {sphere:.4}), variance {variance:.3}, background {background:?}");
    assert!(sphere > 0.08, "the start sphere's Chamfer {sphere}");
    assert!(trained < 0.05, "Chamfer {trained}");
    assert!(
        variance > config.volume.init_variance,
        "the sharpness grows: {variance}"
    );
}

/// The NaN guard's gradient check names the first parameter whose gradient is not finite (it
/// once visited nothing: burn 0.22's `Module::visit` never calls `visit_float_with_path`).
#[test]
fn a_non_finite_gradient_is_found_and_named_by_its_path() {
    use burn::module::{Module, ModuleVisitor, Param};
    use burn::optim::GradientsParams;
    use idr::train::update::first_non_finite_gradient;

    /// Multiplies the gradient of the `index`-th float parameter by `factor`.
    struct Poison<'a> {
        grads: &'a mut GradientsParams,
        index: usize,
        seen: usize,
        factor: f64,
    }
    impl ModuleVisitor for Poison<'_> {
        fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
            if self.seen == self.index {
                let g = self.grads.remove::<D>(param.id).expect("a gradient");
                self.grads.register(param.id, g.mul_scalar(self.factor));
            }
            self.seen += 1;
        }
    }
    let device = device();
    let config = small_config(1);
    let model = idr::field::model::IdrModel::new(&config, &device);
    let fresh = || {
        let x = t2(vec![0.1, 0.2, 0.3, -0.4, 0.0, 0.5], 3, &device);
        let out = model.sdf.forward_with_gradient(x.clone());
        let gradient = out.gradient.expect("∇f");
        let rgb = model
            .appearance
            .forward(x.clone(), gradient, out.feature, x);
        let loss = out.sdf.sum().add(rgb.sum());
        GradientsParams::from_grads(loss.backward(), &model)
    };
    assert_eq!(first_non_finite_gradient(&model, &fresh()), None);
    /// Counts float parameters.
    struct Count(usize);
    impl ModuleVisitor for Count {
        fn visit_float<const D: usize>(&mut self, _param: &Param<Tensor<D>>) {
            self.0 += 1;
        }
    }
    let count = |m: &dyn Fn(&mut Count)| {
        let mut c = Count(0);
        m(&mut c);
        c.0
    };
    // The model visits the SDF network, then the appearance network, then the volume
    // parameters: the last appearance parameter comes after all the SDF network's.
    let last_appearance =
        count(&|c| model.sdf.visit(c)) + count(&|c| model.appearance.visit(c)) - 1;
    // small_config's appearance network: one hidden layer and the output layer (V, g, b each).
    let cases = [
        (0, f64::NAN, "sdf.layers.0.v"),
        (1, f64::INFINITY, "sdf.layers.0.g"),
        (last_appearance, f64::NAN, "appearance.layers.1.b"),
    ];
    for (index, factor, path) in cases {
        let mut grads = fresh();
        model.visit(&mut Poison {
            grads: &mut grads,
            index,
            seen: 0,
            factor,
        });
        let found = first_non_finite_gradient(&model, &grads);
        assert_eq!(found.as_deref(), Some(path), "parameter {index}");
    }
}

fn to_f64<const D: usize>(t: Tensor<D>) -> Vec<f64> {
    t.into_data().convert::<f64>().try_to_vec().unwrap()
}

#[test]
fn the_near_samples_keep_their_weights_in_f32_beside_an_opaque_last_section() {
    // Σ_{k≤j} a_k − a_j would lose the near samples' depths next to a_last ~ 10¹⁰ σ in f32.
    let d = device();
    let density = vec![0.5, 1.0, 0.3];
    let dist = vec![0.2, 0.3, LAST_SECTION as f32];
    let colours = vec![1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0];
    let c = to_f64(background_colour(
        t2(density, 3, &d),
        t2(colours, 3, &d).reshape([1, 3, 3]),
        t2(dist, 3, &d),
    ));
    let w0 = 1.0 - (-0.1f64).exp();
    let w1 = (-0.1f64).exp() * (1.0 - (-0.3f64).exp());
    let w2 = (-0.4f64).exp();
    for (got, want) in c.iter().zip([w0, w1, w2]) {
        assert!((got - want).abs() < 1e-6, "{c:?} vs {:?}", [w0, w1, w2]);
    }
}

#[test]
fn a_mask_free_scene_learns_its_sky_with_the_background_field() {
    let scene = common::torus_under_a_sky();
    let mut config = idr::stability::harness::small_config(300);
    config.volume.rays = 128;
    config.volume.n_samples = 16;
    config.volume.n_importance = 16;
    config.volume.up_sample_steps = 2;
    config.volume.cos_anneal = 0.2;
    config.volume.lr_warmup_steps = 30;
    config.volume.background_field.hidden = vec![32, 32];
    config.volume.background_field.samples = 8;
    config.train.learning_rate = 2e-3;
    let trained = idr::stability::harness::train_scratch(&scene, &config).unwrap();
    assert_eq!(trained.summary.switches.renderer, RendererKind::Volume);
    assert_eq!(trained.summary.bad_steps, 0);
    // RUN/config.toml records the field, and the run loads with it.
    assert_eq!(
        trained.run.config.volume.background_model,
        BackgroundModel::Field
    );
    let field = trained
        .run
        .model
        .background
        .as_ref()
        .expect("the run's model has the field");
    // The field's colour of rays that miss the bounding sphere against the sky, beside the
    // best one colour (the sky's mean over those rays).
    let unused = trained.run.model.volume.values().1;
    let radius = config.ray_tracer.bounding_sphere;
    let (mut origins, mut dirs) = (Vec::new(), Vec::new());
    for view in &scene.views {
        for row in (0..view.image.height).step_by(2) {
            for col in (0..view.image.width).step_by(2) {
                let dir = view
                    .camera
                    .ray_direction(DVec2::new(col as f64, row as f64));
                if sphere_chord(view.camera.pose.centre, dir, radius).is_none() {
                    origins.push(view.camera.pose.centre);
                    dirs.push(dir);
                }
            }
        }
    }
    assert!(
        origins.len() > 200,
        "{} rays miss the sphere",
        origins.len()
    );
    let dev = device();
    let mut rng = <rand::rngs::StdRng as rand::SeedableRng>::seed_from_u64(0);
    let k = config.volume.background_field.samples;
    let samples = outside_ray_samples(&origins, &dirs, radius, k, false, &mut rng);
    let n = dirs.len();
    assert_eq!(samples.rays, (0..n).collect::<Vec<_>>());
    let rows = |v: &[DVec3]| {
        t2(
            v.iter().flat_map(|p| p.as_vec3().to_array()).collect(),
            3,
            &dev,
        )
    };
    let row_major = |v: &[f64]| t2(v.iter().map(|&x| x as f32).collect(), k, &dev);
    let colour = to_f64(field_background(
        field,
        rows(&origins),
        rows(&dirs),
        row_major(&samples.depths),
        row_major(&samples.dists),
        radius,
    ));
    let truth: Vec<[f32; 3]> = dirs.iter().map(|&d| common::sky(d)).collect();
    let mean: [f64; 3] =
        std::array::from_fn(|c| truth.iter().map(|t| f64::from(t[c])).sum::<f64>() / n as f64);
    let error = |predict: &dyn Fn(usize, usize) -> f64| {
        (0..n)
            .flat_map(|i| (0..3).map(move |c| (i, c)))
            .map(|(i, c)| (predict(i, c) - f64::from(truth[i][c])).abs())
            .sum::<f64>()
            / (3 * n) as f64
    };
    let field_error = error(&|i, c| colour[3 * i + c]);
    let constant_error = error(&|_, c| mean[c]);
    eprintln!(
        "sky behind the torus: field error {field_error:.4}, best constant {constant_error:.4} (the unused constant colour {unused:?}), {n} rays"
    );
    assert!(constant_error > 0.05, "the sky varies: {constant_error}");
    assert!(
        field_error < 0.5 * constant_error,
        "the field learns the sky: {field_error} vs the best constant's {constant_error}"
    );
}
