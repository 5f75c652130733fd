//! NeRF++'s background field for the volume renderer (src/field/background.rs and the outside
//! samples and compositing of src/render/volume.rs): the inverted-sphere coordinates and the
//! outside depths against their formulas, the compositing against the plain sum and its
//! gradients against central differences (f64), the choice of the model from the views'
//! background, and a resumed run's model from its run.json. In f32 (tests/train.rs): the near
//! samples' weights beside an opaque last section, and a mask-free scene whose sky is learned
//! by the field.

mod common;

use common::{t2, values};

use burn::tensor::{Device, Tensor};
use glam::DVec3;
use idr::config::{BackgroundFieldConfig, BackgroundModel, RendererKind, RunConfig};
use idr::field::background::{inverted_sphere_coordinates, BackgroundField};
use idr::field::device::cpu_device;
use idr::render::volume::{
    background_colour, outside_ray_samples, outside_samples, outside_start, sphere_chord,
    LAST_SECTION, OUTSIDE_MIN_DISPARITY,
};
use idr::run::folder::RunInfo;
use idr::train::decisions::{background_model_for, resumed_background_model};
use rand::SeedableRng;

fn device(dtype: burn::tensor::FloatDType) -> Device {
    cpu_device(dtype).expect("CPU device")
}

fn f64_device() -> Device {
    device(burn::tensor::FloatDType::F64)
}

#[test]
fn inverted_sphere_coordinates_follow_the_formula_and_clamp_inside() {
    let d = f64_device();
    let r = 2.0;
    let x = t2(vec![0.0, 0.0, 8.0, 3.0, -4.0, 0.0, 0.5, 0.0, 0.0], 3, &d);
    let c = values(inverted_sphere_coordinates(x, r));
    let expected = [
        [0.0, 0.0, 1.0, 0.25],
        [0.6, -0.8, 0.0, 0.4],
        // Inside the sphere ‖x‖ is clamped to r: x/r and 1.
        [0.25, 0.0, 0.0, 1.0],
    ];
    for (row, e) in expected.iter().enumerate() {
        for (col, e) in e.iter().enumerate() {
            assert!((c[4 * row + col] - e).abs() < 1e-12, "row {row}: {c:?}");
        }
    }
}

#[test]
fn outside_samples_are_uniform_in_disparity_beyond_the_sphere() {
    let mut rng = rand::rngs::StdRng::seed_from_u64(1);
    let (o, dir, r) = (DVec3::new(0.0, 0.0, -3.0), DVec3::Z, 1.0);
    let far = sphere_chord(o, dir, r).unwrap().1;
    assert!((outside_start(o, dir, r) - far).abs() < 1e-12 && (far - 4.0).abs() < 1e-12);
    // NeuS: t = far/u with u = 1 − (k + ½)(1 − ε)/n.
    let n = 8;
    let (t, delta) = outside_samples(far, r, n, false, &mut rng);
    for (k, t) in t.iter().enumerate() {
        let u = 1.0 - (k as f64 + 0.5) * (1.0 - OUTSIDE_MIN_DISPARITY) / n as f64;
        assert!((t - far / u).abs() < 1e-9 * t, "sample {k}: {t}");
    }
    assert!(t[0] > far && t.windows(2).all(|w| w[1] > w[0]));
    assert!(
        t[n - 1] > 10.0 * far,
        "the last sample is far away: {}",
        t[n - 1]
    );
    assert!((delta[0] - (t[1] - t[0])).abs() < 1e-12 && delta[n - 1] == LAST_SECTION);
    // Jittered samples stay in their strata.
    let (jittered, _) = outside_samples(far, r, n, true, &mut rng);
    let bound = |j: f64| far / (1.0 - j * (1.0 - OUTSIDE_MIN_DISPARITY) / n as f64);
    for (k, &t) in jittered.iter().enumerate() {
        assert!(t >= bound(k as f64) && t <= bound(k as f64 + 1.0));
    }
    // A ray that misses the sphere starts at its point nearest the centre, and a ray that looks
    // away from it at the camera (depth 0): its samples are still positive and increasing
    // (h = max(start, r) guards the zero start).
    let past = DVec3::new(2.0, 0.0, -3.0);
    assert!((outside_start(past, DVec3::Z, r) - 3.0).abs() < 1e-12);
    // Its samples lie outside the sphere, farther and farther along the ray.
    let (t, _) = outside_samples(3.0, r, n, true, &mut rng);
    assert!(t.windows(2).all(|w| w[1] > w[0]), "{t:?}");
    assert!(
        t.iter().all(|&t| (past + t * DVec3::Z).length() >= r),
        "{t:?}"
    );
    assert_eq!(outside_start(o, -DVec3::Z, r), 0.0);
    let (t, _) = outside_samples(0.0, r, n, false, &mut rng);
    assert!(t[0] > 0.0 && t.windows(2).all(|w| w[1] > w[0]), "{t:?}");
    assert_eq!(outside_start(o, DVec3::ZERO, r), 0.0, "a zero direction");
    let all = outside_ray_samples(&[o, past], &[dir, DVec3::Z], r, n, false, &mut rng);
    assert_eq!((all.rays, all.depths.len()), (vec![0, 1], 2 * n));
}

/// The plain NeRF colour of one ray's outside samples.
fn plain_background(density: &[f64], colour: &[f64], dist: &[f64]) -> f64 {
    let mut transmittance = 1.0;
    let mut c = 0.0;
    for ((s, col), d) in density.iter().zip(colour).zip(dist) {
        let alpha = 1.0 - (-s * d).exp();
        c += transmittance * alpha * col;
        transmittance *= 1.0 - alpha;
    }
    c
}

#[test]
fn background_compositing_matches_the_plain_sum_and_its_gradients_finite_differences() {
    let d = f64_device();
    // Two rays of three samples; the last section is the rest of the ray.
    let density = vec![0.8, 0.3, 0.05, 0.1, 2.0, 0.4];
    let dist = vec![0.5, 1.5, LAST_SECTION, 0.2, 0.7, LAST_SECTION];
    let grey = vec![0.2, 0.7, 0.4, 0.9, 0.1, 0.6];
    let colour_of = |density: Tensor<2>, grey: Tensor<2>| {
        let colours = grey.reshape([2, 3, 1]).repeat_dim(2, 3);
        background_colour(density, colours, t2(dist.clone(), 3, &d))
    };
    let s_leaf = t2(density.clone(), 3, &d).require_grad();
    let c_leaf = t2(grey.clone(), 3, &d).require_grad();
    let out = colour_of(s_leaf.clone(), c_leaf.clone());
    let c = values(out.clone());
    for ray in 0..2 {
        let r = 3 * ray..3 * ray + 3;
        let plain = plain_background(&density[r.clone()], &grey[r.clone()], &dist[r]);
        assert!(
            (c[3 * ray] - plain).abs() < 1e-12,
            "ray {ray}: {} vs {plain}",
            c[3 * ray]
        );
    }
    // With an opaque last section the weights sum to 1: a colour of 1 everywhere comes back.
    let white = colour_of(t2(density.clone(), 3, &d), t2(vec![1.0; 6], 3, &d));
    for total in values(white) {
        assert!((total - 1.0).abs() < 1e-12, "weights sum {total}");
    }
    let grads = out.sum().backward();
    let ds = values(s_leaf.grad(&grads).unwrap());
    let dc = values(c_leaf.grad(&grads).unwrap());
    let h = 1e-6;
    let total = |density: &[f64], grey: &[f64]| {
        values(colour_of(t2(density.to_vec(), 3, &d), t2(grey.to_vec(), 3, &d)).sum())[0]
    };
    for i in 0..6 {
        let shifted = |which: usize, delta: f64| {
            let (mut s, mut g) = (density.clone(), grey.clone());
            [&mut s, &mut g][which][i] += delta;
            total(&s, &g)
        };
        for (which, name, analytic) in [(0, "density", &ds), (1, "colour", &dc)] {
            let numeric = (shifted(which, h) - shifted(which, -h)) / (2.0 * h);
            assert!(
                (analytic[i] - numeric).abs() < 1e-6 * (1.0 + numeric.abs()),
                "d/d{name}[{i}]: {} vs {numeric}",
                analytic[i]
            );
        }
    }
    assert!(ds[0].abs() > 1e-2, "the first density matters: {}", ds[0]);
}

#[test]
fn the_field_is_finite_from_the_sphere_to_infinity() {
    let d = f64_device();
    let config = BackgroundFieldConfig {
        hidden: vec![16, 16],
        ..BackgroundFieldConfig::default()
    };
    let field = BackgroundField::new(&config, 3, &d);
    let dir = DVec3::new(0.3, -0.5, 0.8).normalize();
    let mut points = Vec::new();
    // Inside (‖x‖ clamped: (x/r, 1)), on the sphere, far, farther, and at 10¹² (coordinates
    // → (x/‖x‖, 0)).
    for scale in [0.2, 1.0, 1e3, 1e6, 1e12] {
        points.extend((dir * scale).to_array());
    }
    let x = t2(points, 3, &d);
    let dirs = t2([dir.to_array(); 5].concat(), 3, &d);
    let out = field.forward(x, dirs, 1.0);
    let (sigma, rgb) = (values(out.density), values(out.rgb));
    assert!(
        sigma.iter().all(|s| s.is_finite() && *s >= 0.0),
        "{sigma:?}"
    );
    assert!(rgb.iter().all(|c| *c > 0.0 && *c < 1.0), "{rgb:?}");
    // Continuity at infinity: 10⁶ and 10¹² differ by less than 10⁻⁵.
    assert!((sigma[3] - sigma[4]).abs() < 1e-5, "{sigma:?}");
}

#[test]
fn the_sparseness_term_is_decided_by_the_background_model() {
    use idr::train::decisions::decide;
    let sparseness = |scene: &idr::data::Scene, config: &mut RunConfig| {
        let decisions = decide(scene, config).unwrap();
        let record = decisions
            .records
            .iter()
            .find(|d| d.setting == "sparseness")
            .cloned();
        (record, config.loss.sparseness_weight)
    };
    // A sky behind the torus, no masks: the field, and with it the term at adapt's weight.
    let mut config = RunConfig::default();
    let (record, weight) = sparseness(&common::torus_under_a_sky(), &mut config);
    let record = record.expect("a volume run decides it");
    assert_eq!(weight, config.adapt.sparseness_weight);
    assert_eq!(record.choice, "0.3");
    assert!(
        record.reason.contains("not one colour"),
        "{}",
        record.reason
    );
    // One background colour (the black torus without masks): off.
    let mut plain = common::sky_torus_scene();
    plain.views.iter_mut().for_each(|v| v.mask = None);
    let mut config = RunConfig::default();
    let (record, weight) = sparseness(&plain, &mut config);
    assert_eq!((record.unwrap().choice.as_str(), weight), ("off", 0.0));
    // The field set in the config (not measured): on, and the reason says where it came from.
    let mut config = RunConfig::default();
    config.volume.background_model = BackgroundModel::Field;
    let (record, weight) = sparseness(&plain, &mut config);
    let record = record.unwrap();
    assert_eq!((record.choice.as_str(), weight), ("0.3", 0.3));
    assert!(
        record.reason.starts_with("volume.background_model = field"),
        "{}",
        record.reason
    );
    // A weight set in the config is kept; the switch off leaves the term off.
    let mut config = RunConfig::default();
    config.loss.sparseness_weight = 0.02;
    let (record, weight) = sparseness(&common::torus_under_a_sky(), &mut config);
    assert_eq!(weight, 0.02);
    assert!(record.unwrap().reason.contains("set"));
    let mut config = RunConfig::default();
    config.adapt.sparseness = false;
    let (record, weight) = sparseness(&common::torus_under_a_sky(), &mut config);
    assert_eq!((record.unwrap().choice.as_str(), weight), ("off", 0.0));
    // Surface rendering (the torus with its masks): no decision, no term.
    let mut config = RunConfig::default();
    let (record, weight) = sparseness(&common::sky_torus_scene(), &mut config);
    assert_eq!((record, weight), (None, 0.0));
}

#[test]
fn the_background_model_follows_the_views_background() {
    let mut config = RunConfig::default();
    // The ray-cast torus has a black background: one colour.
    let (model, why) = background_model_for(&config, &common::sky_torus_scene());
    assert_eq!(model, BackgroundModel::Constant, "{why}");
    let mut plain = common::sky_torus_scene();
    plain.views.iter_mut().for_each(|v| v.mask = None);
    let (model, why) = background_model_for(&config, &plain);
    assert_eq!(model, BackgroundModel::Constant, "{why}");
    // Without masks and with a sky: the field.
    let (model, why) = background_model_for(&config, &common::torus_under_a_sky());
    assert_eq!(model, BackgroundModel::Field, "{why}");
    assert!(why.contains("not one colour"), "{why}");
    // Surface rendering needs none; an explicit choice is kept.
    config.renderer.kind = RendererKind::Surface;
    assert_eq!(
        background_model_for(&config, &common::torus_under_a_sky()).0,
        BackgroundModel::Constant
    );
    config.volume.background_model = BackgroundModel::Field;
    let (model, why) = background_model_for(&config, &common::sky_torus_scene());
    assert_eq!(
        model,
        BackgroundModel::Constant,
        "a field nothing renders: {why}"
    );
    assert!(why.contains("left out"), "{why}");
    config.renderer.kind = RendererKind::Volume;
    assert_eq!(
        background_model_for(&config, &common::sky_torus_scene()).0,
        BackgroundModel::Field
    );
    let parsed = RunConfig::from_toml(
        "[volume]\nbackground_model = \"field\"\n[volume.background_field]\nhidden = [32]\nsamples = 8",
    )
    .unwrap();
    assert_eq!(
        (
            parsed.volume.background_model,
            parsed.volume.background_field.samples
        ),
        (BackgroundModel::Field, 8)
    );
    let bad = RunConfig::from_toml("[volume.background_field]\nsamples = 0").unwrap_err();
    assert!(bad.contains("volume.background_field"), "{bad}");
}

#[test]
fn a_resumed_run_keeps_the_background_model_its_start_recorded() {
    let run = common::tempdir().unwrap();
    // The model for `model` in the run's config, from its run.json as the trainer reads it.
    let resumed = |model| {
        let info = RunInfo::read_if_present(run.path()).unwrap();
        resumed_background_model(model, info.as_ref())
    };
    // No run.json, or one without the decision (a run from before the field): the constant.
    assert_eq!(resumed(BackgroundModel::Auto), BackgroundModel::Constant);
    let info = |decisions: &str| {
        format!(
            r#"{{"data": "/x", "cameras": null, "downscale": 1, "background": "black",
                "scale_mat": [1,0,0,0, 0,1,0,0, 0,0,1,0, 0,0,0,1], "decisions": [{decisions}]}}"#
        )
    };
    std::fs::write(run.path().join("run.json"), info("")).unwrap();
    assert_eq!(resumed(BackgroundModel::Auto), BackgroundModel::Constant);
    let field = r#"{"setting": "background model", "choice": "field", "reason": "sky"}"#;
    std::fs::write(run.path().join("run.json"), info(field)).unwrap();
    assert_eq!(resumed(BackgroundModel::Auto), BackgroundModel::Field);
    // An explicit model in the run's config is what its checkpoint was written with.
    assert_eq!(
        resumed(BackgroundModel::Constant),
        BackgroundModel::Constant
    );
    // A run.json that does not parse is an error naming it, not a run without the record.
    std::fs::write(run.path().join("run.json"), "{\"data\": ").unwrap();
    let err = RunInfo::read_if_present(run.path())
        .unwrap_err()
        .to_string();
    assert!(err.contains("run.json"), "{err}");
}
