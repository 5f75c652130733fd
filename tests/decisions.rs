//! The settings a run takes from its data (`[adapt]`, `idr::train::decisions`): each
//! measurement against a scene where its answer is known — consistent and rotated cameras,
//! Lambertian and view-dependent colours, black/white/varied backgrounds, an object that fills
//! almost nothing of the images — and a scene where every decision goes the other way still
//! trains, with the decisions in run.json.

mod common;

use common::training::{device, small_config};
use glam::DVec3;
use idr::camera::rotation_from_axis_angle;
use idr::config::{AdaptConfig, AppearanceMode, RunConfig};
use idr::data::{LoadOptions, Scene};
use idr::run::folder::{RunInfo, RunStart};
use idr::synth_sdf::{raycast_scene, AnalyticShape, RaycastSettings};
use idr::train::decisions::{decide, Decisions};
use idr::train::scene_measures::{
    background_colour, mask_agreement, object_coverage, pixel_footprint, rms_spread,
};
use idr::train::trainer::{train, TrainOptions};

fn torus_scene(views: usize) -> Scene {
    raycast_scene(
        AnalyticShape::Torus {
            major: 0.5,
            minor: 0.2,
        },
        &RaycastSettings {
            views,
            width: 64,
            height: 48,
            ..RaycastSettings::default()
        },
    )
}

fn choice<'a>(d: &'a Decisions, setting: &str) -> &'a str {
    &d.records
        .iter()
        .find(|r| r.setting == setting)
        .unwrap_or_else(|| panic!("no `{setting}` decision in {:?}", d.lines()))
        .choice
}

/// `scene` with view `k` rotated by `degrees` about its camera's x axis (its mask and image
/// kept: the pose no longer matches them).
fn rotate_view(scene: &mut Scene, k: usize, degrees: f64) {
    // Camera-to-world R: rotating about the camera's own x axis is R · exp([θ e_x]×).
    let pose = &mut scene.views[k].camera.pose;
    pose.rotation *= rotation_from_axis_angle(DVec3::X * degrees.to_radians());
}

#[test]
fn rms_spread_closed_form() {
    // Mean ½; each colour ‖±½(1,1,1)‖² = ¾ away: √((¾ + ¾)/(3·2)) = ½.
    let s = rms_spread(&[DVec3::ZERO, DVec3::ONE]);
    assert!((s - 0.5).abs() < 1e-15, "{s}");
    assert_eq!(rms_spread(&[DVec3::splat(0.3); 4]), 0.0);
}

#[test]
fn consistent_cameras_are_confirmed_and_a_rotated_one_is_not() {
    let mut scene = torus_scene(8);
    let agreement = mask_agreement(&scene, 1.0, 500, 2);
    assert!(agreement.iter().all(|&a| a >= 0.99), "{agreement:?}");
    let mut config = small_config(10);
    let d = decide(&scene, &mut config).unwrap();
    assert_eq!(choice(&d, "cameras"), "fixed");
    // 4° at 64 px wide (f ≈ 1.2·64): the silhouette moves by ~5 px, past the 2-px tolerance.
    rotate_view(&mut scene, 3, 4.0);
    let agreement = mask_agreement(&scene, 1.0, 500, 2);
    assert!(agreement[3] < 0.9, "{agreement:?}");
    let mut config = small_config(10);
    let d = decide(&scene, &mut config).unwrap();
    assert_eq!(
        choice(&d, "cameras"),
        "fixed, refinement suggested",
        "{:?}",
        d.lines()
    );
    assert!(!config.train.train_cameras);
    config.adapt.auto_cameras = true;
    let d = decide(&scene, &mut config).unwrap();
    assert_eq!(choice(&d, "cameras"), "refined");
    assert!(
        config.train.train_cameras,
        "--auto-cameras turns refinement on"
    );
}

#[test]
fn lambertian_views_drop_the_view_direction_and_view_dependent_ones_keep_it() {
    let scene = torus_scene(8);
    let mut config = small_config(10);
    assert_eq!(config.appearance.mode, AppearanceMode::Idr);
    let d = decide(&scene, &mut config).unwrap();
    assert_eq!(choice(&d, "appearance"), "no_view_dir", "{:?}", d.lines());
    assert_eq!(config.appearance.mode, AppearanceMode::NoViewDir);
    // Every other view sees the object 0.4 brighter (a highlight): colour depends on the view.
    let mut shiny = scene.clone();
    for (k, view) in shiny.views.iter_mut().enumerate() {
        let offset = 0.4 * (k % 2) as f32;
        view.image
            .data
            .iter_mut()
            .for_each(|c| *c = c.map(|v| (v + offset).min(1.0)));
    }
    let mut config = small_config(10);
    let d = decide(&shiny, &mut config).unwrap();
    assert_eq!(choice(&d, "appearance"), "idr", "{:?}", d.lines());
    assert_eq!(config.appearance.mode, AppearanceMode::Idr);
    // A mode the config set is kept.
    let mut config = small_config(10);
    config.appearance.mode = AppearanceMode::NoNormal;
    decide(&scene, &mut config).unwrap();
    assert_eq!(config.appearance.mode, AppearanceMode::NoNormal);
}

#[test]
fn backgrounds_black_white_varied_and_from_the_border_without_masks() {
    let scene = torus_scene(4);
    let mut config = small_config(10);
    assert_eq!(
        choice(&decide(&scene, &mut config).unwrap(), "background"),
        "black"
    );
    let paint = |scene: &Scene, colour: &dyn Fn(usize) -> [f32; 3]| {
        let mut s = scene.clone();
        for view in &mut s.views {
            let mask = view.mask.clone().unwrap();
            for (k, c) in view.image.data.iter_mut().enumerate() {
                if !mask.data[k] {
                    *c = colour(k);
                }
            }
        }
        s
    };
    let white = paint(&scene, &|_| [1.0; 3]);
    let (mean, spread) = background_colour(&white).unwrap();
    assert!((mean - DVec3::ONE).length() < 1e-6 && spread < 1e-6);
    let mut config = small_config(10);
    let d = decide(&white, &mut config).unwrap();
    assert_eq!(choice(&d, "background"), "white");
    assert_eq!(d.background_colour, Some([1.0; 3]));
    let varied = paint(&scene, &|k| [((k * 7919) % 5) as f32 / 4.0; 3]);
    let mut config = small_config(10);
    assert_eq!(
        choice(&decide(&varied, &mut config).unwrap(), "background"),
        "varied"
    );
    // Without masks: the image border (the torus does not reach it), so still black.
    let mut bare = white.clone();
    bare.views.iter_mut().for_each(|v| v.mask = None);
    let (mean, _) = background_colour(&bare).unwrap();
    assert!((mean - DVec3::ONE).length() < 1e-6, "{mean}");
}

#[test]
fn a_small_object_gets_more_pixels_per_step_and_an_empty_mask_is_guarded() {
    let scene = torus_scene(4);
    let c = object_coverage(&scene).unwrap();
    assert!(c > 0.05 && c < 0.9, "{c}");
    let mut config = small_config(10);
    config.train.pixels_per_step = 64;
    config.adapt.min_object_rays = 256;
    decide(&scene, &mut config).unwrap();
    let raised = config.train.pixels_per_step;
    assert!(
        raised as f64 * c >= 256.0 && raised.is_multiple_of(64) && (raised - 64) as f64 * c < 256.0,
        "{raised} px at coverage {c}"
    );
    // No object pixel at all (coverage 0): the division is guarded, the cap holds.
    let mut empty = scene.clone();
    empty
        .views
        .iter_mut()
        .for_each(|v| v.mask.as_mut().unwrap().data.fill(false));
    let mut config = small_config(10);
    config.adapt.max_pixels_per_step = 3000;
    config.adapt.appearance = false;
    config.adapt.cameras = false;
    decide(&empty, &mut config).unwrap();
    assert_eq!(config.train.pixels_per_step, 3000);
}

#[test]
fn the_extraction_grid_follows_the_pixel_size() {
    let scene = torus_scene(4);
    let footprint = pixel_footprint(&scene);
    let v = &scene.views[0].camera;
    let expected = v.pose.centre.length() / v.fx().max(v.fy());
    assert!((footprint - expected).abs() < 1e-12 * expected);
    let mut config = small_config(10);
    config.adapt.min_extraction = 8;
    let d = decide(&scene, &mut config).unwrap();
    let cells = (2.0 / footprint).ceil() as usize;
    assert_eq!(d.extraction_resolution, Some(cells.div_ceil(64) * 64));
    // No-adapt: nothing measured, the config as it was.
    let mut config = small_config(10);
    config.adapt = AdaptConfig::none();
    let before = config.clone();
    let d = decide(&scene, &mut config).unwrap();
    assert_eq!(config, before);
    assert_eq!(d.extraction_resolution, None);
    assert_eq!(d.background_colour, None);
}

#[test]
fn a_scene_where_every_decision_goes_the_other_way_still_trains() {
    // No masks, a rotated camera, view-dependent colour, a white border and a small object
    // (the torus seen from twice as far: its cameras pulled back).
    let mut scene = torus_scene(6);
    rotate_view(&mut scene, 2, 3.0);
    for (k, view) in scene.views.iter_mut().enumerate() {
        let mask = view.mask.take().unwrap();
        let gain = 0.5 + 0.2 * k as f32;
        for (i, c) in view.image.data.iter_mut().enumerate() {
            *c = if mask.data[i] {
                c.map(|v| (v * gain).min(1.0))
            } else {
                [1.0; 3]
            };
        }
    }
    let mut config: RunConfig = small_config(15);
    let decisions = decide(&scene, &mut config).unwrap();
    assert_eq!(choice(&decisions, "mask loss"), "off");
    assert_eq!(choice(&decisions, "background"), "white");
    let run = common::tempdir().unwrap();
    let summary = train(
        &scene,
        &LoadOptions::default(),
        &config,
        run.path(),
        RunStart::Fresh,
        &mut TrainOptions {
            decisions: Some(decisions.clone()),
            ..TrainOptions::default()
        },
        &device(),
    )
    .unwrap();
    assert_eq!(summary.end_step, 15);
    let info = RunInfo::read(run.path()).unwrap();
    assert_eq!(info.decisions, decisions.records);
    assert_eq!(info.background_colour, Some([1.0; 3]));
}

#[test]
fn a_mask_free_idr_folder_with_neus_cameras_takes_them_and_nothing_else_does() {
    use idr::config::RendererKind;
    use idr::train::decisions::camera_file_for;
    let dir = common::tempdir().unwrap();
    let root = dir.path();
    std::fs::create_dir(root.join("image")).unwrap();
    std::fs::write(root.join("cameras.npz"), b"").unwrap();
    let config = RunConfig::default();
    // Only IDR's camera file: nothing to choose.
    assert_eq!(camera_file_for(root, &config), None);
    std::fs::write(root.join("cameras_sphere.npz"), b"").unwrap();
    let (file, why) = camera_file_for(root, &config).expect("no masks: NeuS's cameras");
    assert_eq!(file, std::path::PathBuf::from("cameras_sphere.npz"));
    assert!(why.contains("no masks"), "{why}");
    // A new run: the decision with its reason; a given file as it is, with none.
    use idr::train::decisions::run_camera_file;
    assert_eq!(
        run_camera_file(root, None, None, &config).unwrap(),
        (Some(file.clone()), Some(why.clone()))
    );
    let idr_file = std::path::PathBuf::from("cameras.npz");
    assert_eq!(
        run_camera_file(root, Some(idr_file.clone()), None, &config).unwrap(),
        (Some(idr_file), None)
    );
    // Resumed, a run folder without run.json (an older version's): the layout's default or the
    // given file, never the decision (its checkpoint was trained in the layout's default).
    let old_run = common::tempdir().unwrap();
    assert_eq!(
        run_camera_file(root, None, Some(old_run.path()), &config).unwrap(),
        (None, None)
    );
    // The switch off, a surface renderer asked for, or a mask folder: the layout's default.
    let mut off = RunConfig::default();
    off.adapt.camera_file = false;
    assert_eq!(camera_file_for(root, &off), None);
    assert_eq!(
        camera_file_for(
            root,
            &RunConfig {
                adapt: AdaptConfig::none(),
                ..RunConfig::default()
            }
        ),
        None
    );
    let mut surface = RunConfig::default();
    surface.renderer.kind = RendererKind::Surface;
    assert_eq!(camera_file_for(root, &surface), None);
    std::fs::create_dir(root.join("mask")).unwrap();
    assert_eq!(camera_file_for(root, &config), None);
}
