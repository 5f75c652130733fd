//! Rendering trained runs and the geometry/appearance swap: two tiny scenes of one shape in
//! different colours, two shapes, incompatible runs, and `idr render` against `idr eval`.

mod common;

use std::process::Command;

use common::training::{device, run_training, run_training_with, small_config};
use idr::data::writer::write_idr_scene;
use idr::data::{load_scene, LoadOptions, Scene};
use idr::eval::metrics::{mask_iou, masked_psnr};
use idr::field::inference::SdfInference;
use idr::render::{check_swap, render_view, RenderedView};
use idr::run::folder::RunStart;
use idr::run::loaded::{load_run, LoadedRun};
use idr::synth_sdf::{raycast_scene, AnalyticShape, RaycastSettings};

const TORUS: AnalyticShape = AnalyticShape::Torus {
    major: 0.5,
    minor: 0.2,
};
const REDDISH: [f64; 3] = [1.0, 0.35, 0.3];
const BLUISH: [f64; 3] = [0.3, 0.4, 1.0];

fn scene(shape: AnalyticShape, tint: [f64; 3]) -> Scene {
    raycast_scene(
        shape,
        &RaycastSettings {
            views: 8,
            width: 48,
            height: 36,
            tint,
            ..RaycastSettings::default()
        },
    )
}

fn trained(scene: &Scene, steps: usize, dir: &std::path::Path) -> LoadedRun {
    run_training(scene, &small_config(steps), dir, RunStart::Fresh).unwrap();
    load_run(dir, &device()).unwrap()
}

/// `geometry`'s SDF shaded by `appearance`'s network, from `scene`'s view `i`.
fn render(geometry: &LoadedRun, appearance: &LoadedRun, scene: &Scene, i: usize) -> RenderedView {
    let v = &scene.views[i];
    render_view(
        &SdfInference::from_network(&geometry.model.sdf),
        &appearance.model.appearance,
        &v.camera,
        v.image.width,
        v.image.height,
        &geometry.config.ray_tracer,
    )
}

/// Mean colour over a mask.
fn mean_colour(view: &RenderedView) -> [f64; 3] {
    let mut sum = [0.0; 3];
    let mut n = 0.0f64;
    for (c, &m) in view.rgb.data.iter().zip(&view.mask.data) {
        if m {
            (0..3).for_each(|k| sum[k] += f64::from(c[k]));
            n += 1.0;
        }
    }
    sum.map(|s| s / n.max(1.0))
}

fn distance(a: [f64; 3], b: [f64; 3]) -> f64 {
    (0..3).map(|k| (a[k] - b[k]).powi(2)).sum::<f64>().sqrt()
}

#[test]
fn swapping_appearance_takes_the_colour_of_b_and_the_shape_of_a() {
    let (scene_a, scene_b) = (scene(TORUS, REDDISH), scene(TORUS, BLUISH));
    // A is trained from disk, so that the command line can reload it below.
    let data = common::tempdir().unwrap();
    write_idr_scene(data.path(), &scene_a.views, &scene_a.scale_mat, false).unwrap();
    let load = LoadOptions::default();
    let disk_a = load_scene(data.path(), &load).unwrap();
    let (dir_a, dir_b) = (common::tempdir().unwrap(), common::tempdir().unwrap());
    run_training_with(
        &disk_a,
        &load,
        &small_config(250),
        dir_a.path(),
        RunStart::Fresh,
    )
    .unwrap();
    let a = load_run(dir_a.path(), &device()).unwrap();
    let b = trained(&scene_b, 250, dir_b.path());
    check_swap(&a.config, &b.config).unwrap();
    let (mut closer_to_b, mut ious) = (0, Vec::new());
    for i in [0, 3, 6] {
        let own_a = render(&a, &a, &scene_a, i);
        let own_b = render(&b, &b, &scene_a, i);
        let swap = render(&a, &b, &scene_a, i);
        let (ca, cb, cs) = (mean_colour(&own_a), mean_colour(&own_b), mean_colour(&swap));
        eprintln!("view {i}: A {ca:.3?}, B {cb:.3?}, swap {cs:.3?}");
        if distance(cs, cb) < distance(cs, ca) {
            closer_to_b += 1;
        }
        ious.push(mask_iou(&swap.mask, &own_a.mask).unwrap());
    }
    assert_eq!(closer_to_b, 3, "the swap's colour is B's in every view");
    assert!(ious.iter().all(|&iou| iou >= 0.95), "{ious:?}");

    // `idr render` of a training view reproduces the PSNR `idr eval` reports for it.
    let out = common::tempdir().unwrap();
    let exe = env!("CARGO_BIN_EXE_idr");
    let run = |args: &[&str]| {
        let o = Command::new(exe).args(args).output().unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        String::from_utf8_lossy(&o.stdout).into_owned()
    };
    let run_a = dir_a.path().to_str().unwrap();
    let frames = out.path().join("frames");
    run(&[
        "render",
        run_a,
        "--views",
        "2",
        "--out",
        frames.to_str().unwrap(),
    ]);
    let json = out.path().join("eval.json");
    run(&[
        "eval",
        run_a,
        "--views",
        "2",
        "--out",
        json.to_str().unwrap(),
    ]);
    let reported: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    let reported = reported["views"][0]["psnr"].as_f64().unwrap();
    let png = idr::data::image::read_png(&frames.join(format!("{}_rgb.png", disk_a.views[2].name)))
        .unwrap()
        .rgb;
    let view = &disk_a.views[2];
    let from_png = masked_psnr(&png, &view.image, view.mask.as_ref().unwrap()).unwrap();
    assert!(
        (from_png - reported).abs() < 0.05,
        "render {from_png} dB vs eval {reported} dB (8-bit PNG rounding only)"
    );
}

#[test]
fn swapping_keeps_the_silhouette_and_refuses_incompatible_runs() {
    let (sphere, torus) = (
        scene(AnalyticShape::Sphere { radius: 0.5 }, REDDISH),
        scene(TORUS, BLUISH),
    );
    let (dir_a, dir_b, dir_c) = (
        common::tempdir().unwrap(),
        common::tempdir().unwrap(),
        common::tempdir().unwrap(),
    );
    let a = trained(&sphere, 150, dir_a.path());
    let b = trained(&torus, 150, dir_b.path());
    for i in [1, 5] {
        let own_a = render(&a, &a, &sphere, i);
        let swap = render(&a, &b, &sphere, i);
        let gt = sphere.views[i].mask.as_ref().unwrap();
        let (iou_own, iou_gt) = (
            mask_iou(&swap.mask, &own_a.mask).unwrap(),
            mask_iou(&swap.mask, gt).unwrap(),
        );
        let iou_torus = mask_iou(&swap.mask, torus.views[i].mask.as_ref().unwrap()).unwrap();
        eprintln!("view {i}: swap vs A {iou_own:.3}, vs sphere GT {iou_gt:.3}, vs torus GT {iou_torus:.3}");
        assert!(iou_own >= 0.95 && iou_gt > 0.9 && iou_gt > iou_torus + 0.2);
    }
    // A run with another feature size cannot be shaded by these appearance networks.
    let mut other = small_config(2);
    other.feature_size = 8;
    run_training(&torus, &other, dir_c.path(), RunStart::Fresh).unwrap();
    let c = load_run(dir_c.path(), &device()).unwrap();
    let err = check_swap(&c.config, &b.config).unwrap_err();
    assert!(
        err.contains("feature_size") && err.contains('8') && err.contains("16"),
        "{err}"
    );
    let o = Command::new(env!("CARGO_BIN_EXE_idr"))
        .args(["swap", "--geometry"])
        .arg(dir_c.path())
        .arg("--appearance")
        .arg(dir_b.path())
        .arg("--out")
        .arg(dir_c.path().join("swap"))
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success() && stderr.contains("feature_size differs"),
        "{stderr}"
    );
}
