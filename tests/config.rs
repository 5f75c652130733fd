//! Run configurations: presets load, defaults are IDR's, bad keys and values are refused with
//! the key named, schedules follow their milestones.

mod common;

use idr::config::{AppearanceMode, RunConfig};

fn preset(name: &str) -> std::path::PathBuf {
    std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("configs")
        .join(name)
}

#[test]
fn presets_load_and_idr_preset_equals_the_defaults() {
    let idr = RunConfig::load(&preset("idr_dtu_fixed_cameras.toml")).unwrap();
    let defaults = RunConfig::default();
    assert_eq!(idr.sdf, defaults.sdf);
    assert_eq!(idr.appearance, defaults.appearance);
    assert_eq!(idr.loss, defaults.loss);
    assert_eq!(idr.init, defaults.init);
    assert_eq!(idr.feature_size, 256);
    assert_eq!(idr.sdf.hidden, vec![512; 8]);
    assert_eq!(idr.appearance.mode, AppearanceMode::Idr);
    let cpu = RunConfig::load(&preset("cpu.toml")).unwrap();
    assert_eq!(cpu.sdf.hidden, vec![256; 4]);
    assert_eq!(cpu.sdf.multires, 6, "unchanged keys keep IDR's values");
    // The resolved config round-trips through TOML.
    assert_eq!(RunConfig::from_toml(&cpu.to_toml()).unwrap(), cpu);
    // Every preset loads.
    for entry in std::fs::read_dir(preset("")).unwrap() {
        let path = entry.unwrap().path();
        RunConfig::load(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    }
    let small = RunConfig::load(&preset("idr_small.toml")).unwrap();
    assert_eq!(
        (small.feature_size, small.train.pixels_per_step),
        (256, 2048)
    );
}

#[test]
fn unknown_keys_and_impossible_values_are_refused() {
    let err = RunConfig::from_toml("[sdf]\nhiden = [64]\n").unwrap_err();
    assert!(err.contains("hiden"), "{err}");
    let err = RunConfig::from_toml("learning_rate = 1.0\n").unwrap_err();
    assert!(err.contains("learning_rate"), "{err}");
    let cases = [
        ("[sdf]\nhidden = []\n", "sdf.hidden"),
        ("[sdf]\nskip_in = [8]\n", "sdf.skip_in"),
        ("[sdf]\nbeta = 0.0\n", "sdf.beta"),
        (
            "[sdf]\nhidden = [32, 32, 32, 32]\nskip_in = [2]\n",
            "must exceed the encoding width 39",
        ),
        ("[train]\nlearning_rate = -1.0\n", "train.learning_rate"),
        ("[train]\nsteps = 0\n", "train.steps"),
        ("[train]\nlr_anneal = 1.0\n", "train.lr_anneal"),
        (
            "[train]\ncamera_learning_rate = 0.0\n",
            "train.camera_learning_rate",
        ),
        ("[train]\neval_resolution = 4\n", "train.eval_resolution"),
        ("[train]\nadam_epsilon = 0.0\n", "train.adam_epsilon"),
        (
            "[ray_tracer]\ngrazing_guard = 0.0\n",
            "ray_tracer.grazing_guard",
        ),
        (
            "[ray_tracer]\noccupancy_lipschitz = 0.5\n",
            "ray_tracer.occupancy_lipschitz",
        ),
        (
            "[ray_tracer]\noccupancy_margin = -0.01\n",
            "ray_tracer.occupancy_margin",
        ),
        (
            "[ray_tracer]\noccupancy_resolution = 2\n",
            "ray_tracer.occupancy_resolution",
        ),
        (
            "[loss]\nalpha_milestones = [0.5, 0.25]\n",
            "loss.alpha_milestones",
        ),
        ("[loss]\neikonal_weight = -0.1\n", "loss.eikonal_weight"),
        (
            "[loss]\ncurvature_weight = -1e-3\n",
            "loss.curvature_weight",
        ),
        (
            "[loss]\ncurvature_weight = 1e-3\n",
            "needs sdf.encoding = \"hashgrid\"",
        ),
        (
            "[loss]\nrgb = false\nmask = false\neikonal = false\n",
            "nothing to train",
        ),
        ("[appearance]\nmode = \"nerf\"\n", "nerf"),
        (
            "[ray_tracer]\nsdf_threshold = 0.0\n",
            "ray_tracer.sdf_threshold",
        ),
        ("[init]\ntolerance = 0.0\n", "init.tolerance"),
        ("[init]\nalpha = -1.0\n", "init.alpha"),
        ("[init]\nsurface_sigmas = []\n", "init.surface_sigmas"),
        ("[init]\nsurface_fraction = 1.5\n", "init.surface_fraction"),
        ("[init]\nhull_resolution = 4\n", "init.hull_resolution"),
        ("[init]\nprefit_seconds = 0.0\n", "init.prefit_seconds"),
    ];
    for (text, expected) in cases {
        let err = RunConfig::from_toml(text).unwrap_err();
        assert!(err.contains(expected), "{text:?}: {err}");
    }
    let dir = common::tempdir().unwrap();
    let path = dir.path().join("bad.toml");
    std::fs::write(&path, "[train]\nsteps = -5\n").unwrap();
    let err = RunConfig::load(&path).unwrap_err().to_string();
    assert!(err.contains("bad.toml") && err.contains("steps"), "{err}");
}

#[test]
fn alpha_and_learning_rate_schedules() {
    let c = RunConfig::default();
    assert_eq!(c.alpha_at(0.0), 50.0);
    assert_eq!(c.alpha_at(0.124), 50.0);
    assert_eq!(c.alpha_at(0.125), 100.0);
    assert_eq!(c.alpha_at(0.7), 1600.0);
    assert_eq!(c.alpha_at(1.0), 1600.0, "α stops at 50·2⁵");
    assert_eq!(c.learning_rate_at(0.49), 1e-4);
    assert_eq!(c.learning_rate_at(0.5), 5e-5);
    assert_eq!(c.learning_rate_at(0.8), 2.5e-5);
    // The end's half cosine over the last 10%: full at 0.9, half at 0.95, 0 at the end.
    let mut c = RunConfig::default();
    c.train.lr_anneal = 0.1;
    assert_eq!(c.learning_rate_at(0.9), 2.5e-5);
    assert!((c.learning_rate_at(0.95) - 1.25e-5).abs() < 1e-18);
    assert!(
        (c.learning_rate_at(0.925) - 2.5e-5 * 0.5 * (1.0 + (0.25 * std::f64::consts::PI).cos()))
            .abs()
            < 1e-18
    );
    assert!(c.learning_rate_at(1.0).abs() < 1e-20);
}

#[test]
fn schedule_progress_by_steps_or_time_with_guards() {
    use idr::config::schedule_progress;
    assert_eq!(schedule_progress(250, 1000, 5.0, None), 0.25);
    // A time budget: whichever is further along.
    assert_eq!(schedule_progress(250, 1000, 60.0, Some(100.0)), 0.6);
    assert_eq!(schedule_progress(900, 1000, 60.0, Some(100.0)), 0.9);
    // Past the budget or the steps: 1, not beyond.
    assert_eq!(schedule_progress(10, 1000, 150.0, Some(100.0)), 1.0);
    assert_eq!(schedule_progress(2000, 1000, 0.0, None), 1.0);
    // The vanishing divisors: no budget left or no steps counts as finished, never NaN/∞.
    assert_eq!(schedule_progress(0, 1000, 0.0, Some(0.0)), 1.0);
    assert_eq!(schedule_progress(0, 1000, 3.0, Some(-1.0)), 1.0);
    assert_eq!(schedule_progress(0, 0, 0.0, None), 1.0);
    // The config's switch: off, time is ignored.
    let mut c = RunConfig::default();
    c.train.steps = 1000;
    assert_eq!(c.progress_at(100, 50.0, Some(100.0)), 0.5);
    c.train.time_schedule = false;
    assert_eq!(c.progress_at(100, 50.0, Some(100.0)), 0.1);
}
