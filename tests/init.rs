//! Starting the SDF network from a surface (`idr train --init hull|MESH`): the signed distance
//! to a closed mesh against closed forms, the visual hull of ray-cast scenes against the true
//! surface, the pre-fit of a torus mesh, a short training run from a mesh against one from the
//! sphere, resume, and the errors (no masks, an empty mask, an empty hull, an open mesh, a mesh
//! outside the bounding sphere); a scene made by the exact renderer (shadows on) trained from
//! the sphere to a Chamfer bound and from a MAP fit (`--init fit`).

mod common;

use std::sync::atomic::AtomicBool;

use common::training::{device, log_column, small_config};
use glam::{DMat4, DVec3};
use idr::camera::{Camera, Pose};
use idr::config::RunConfig;
use idr::data::{LoadOptions, Scene};
use idr::field::inference::SdfInference;
use idr::field::model::IdrModel;
use idr::fit::hull::visual_hull;
use idr::fit::light_file::DEFAULT_LIGHT;
use idr::mesh::fractal::{fractal_surface, FractalShape};
use idr::mesh::ply::{write_ply, PlyEncoding};
use idr::mesh::prior::FractalPrior;
use idr::mesh::sampling::sample_surface;
use idr::mesh::shapes;
use idr::mesh::signed_distance::SignedDistance;
use idr::mesh::topology::is_closed;
use idr::mesh::TriMesh;
use idr::run::checkpoint::{latest_checkpoint, load_model, load_returned};
use idr::run::folder::{RunInfo, RunStart};
use idr::stability::harness::{score, sphere_scene, torus_scene};
use idr::synth::{synthesize, AlbedoPattern, CameraLayout, SynthSettings};
use idr::synth_sdf::{raycast_views, AnalyticShape, RaycastSettings};
use idr::train::init::{fitted_surface, initial_surface, SurfaceInit};
use idr::train::prefit::prefit;
use idr::train::trainer::{train, TrainOptions};
use idr::train::update::Schedule;

/// Exact signed distance of the box [−h, h] (Quílez).
fn box_sdf(p: DVec3, h: DVec3) -> f64 {
    let q = p.abs() - h;
    q.max(DVec3::ZERO).length() + q.max_element().min(0.0)
}

#[test]
fn signed_distance_to_a_box_mesh_is_the_closed_form() {
    let half = DVec3::new(0.4, 0.3, 0.2);
    let mesh = shapes::cuboid(half, 3);
    assert!(is_closed(&mesh));
    let sd = SignedDistance::new(&mesh);
    // A lattice through the box and around it, including points on the mesh's own grid lines
    // (where the parity rays are most likely to meet edges).
    let mut worst = 0.0f64;
    let mut inside = 0;
    for i in 0..=20 {
        for j in 0..=20 {
            for k in 0..=20 {
                let p = DVec3::new(i as f64, j as f64, k as f64) / 20.0 * 1.2 - DVec3::splat(0.6);
                let d = sd.distance(p);
                worst = worst.max((d - box_sdf(p, half)).abs());
                inside += usize::from(d < 0.0);
            }
        }
    }
    assert!(worst < 1e-12, "largest |d − d_box| {worst}");
    assert!(inside > 100, "{inside} lattice points inside");
    // Orientation does not matter: the flipped mesh has the same signed distance.
    let flipped = SignedDistance::new(&mesh.flipped());
    let p = DVec3::new(0.1, -0.05, 0.02);
    assert_eq!(flipped.distance(p), sd.distance(p));
    assert!((sd.distance(p) - box_sdf(p, half)).abs() < 1e-12);
}

/// Largest signed distance from the hull to `truth`'s surface points (≤ 0: all inside) and the
/// mean distance of the hull's vertices to the true surface.
fn hull_against_truth(
    hull: &TriMesh,
    truth: &TriMesh,
    true_sdf: impl Fn(DVec3) -> f64,
) -> (f64, f64) {
    let to_hull = SignedDistance::new(hull);
    let outside = sample_surface(truth, 4000, 1)
        .into_iter()
        .map(|p| to_hull.distance(p))
        .fold(f64::NEG_INFINITY, f64::max);
    let excess = hull
        .positions
        .iter()
        .map(|&p| true_sdf(p).abs())
        .sum::<f64>()
        / hull.positions.len() as f64;
    (outside, excess)
}

#[test]
fn the_visual_hull_of_a_ray_cast_sphere_and_torus_holds_them_closely() {
    let settings = RaycastSettings::default();
    let (scene, truth) = sphere_scene(0.5, &settings);
    let hull = visual_hull(&scene, 1.0, 64).unwrap();
    let cell = 2.0 / 63.0;
    // A pixel's footprint at the object (cameras at distance 3): masks are sampled at pixel
    // centres, so the silhouette is known to half a pixel.
    let pixel = 3.0 / scene.views[0].camera.fx();
    let slack = 0.5 * cell + 0.5 * pixel;
    assert!(is_closed(&hull.mesh));
    let (outside, excess) = hull_against_truth(&hull.mesh, &truth, |p| p.length() - 0.5);
    eprintln!(
        "sphere hull: {} cells kept, {} faces, truth at most {outside:.4} outside it, vertices {excess:.4} from the truth on average",
        hull.kept,
        hull.mesh.faces.len()
    );
    // The hull holds the sphere (to the half cell of the midpoint surface and half a pixel),
    // and 16 views carve it to within a few cells.
    assert!(
        outside < slack,
        "truth {outside} outside the hull ({slack})"
    );
    assert!(
        excess < 2.0 * cell,
        "hull vertices {excess} from the sphere"
    );
    // The kept volume is about the ball's (pixel-centre masks carve up to half a pixel).
    let volume = hull.kept as f64 * cell.powi(3);
    let ball = 4.0 / 3.0 * std::f64::consts::PI * 0.125;
    assert!(
        volume > 0.9 * ball && volume < 1.6 * ball,
        "{volume} against {ball}"
    );

    let (scene, truth) = torus_scene(16, 64, 48);
    let shape = AnalyticShape::Torus {
        major: 0.5,
        minor: 0.2,
    };
    let hull = visual_hull(&scene, 1.0, 64).unwrap();
    let (outside, excess) = hull_against_truth(&hull.mesh, &truth, |p| shape.sdf(p));
    eprintln!(
        "torus hull: {} cells, truth at most {outside:.4} outside, vertices {excess:.4} from it",
        hull.kept
    );
    assert!(
        outside < slack,
        "truth {outside} outside the hull ({slack})"
    );
    assert!(excess < 3.0 * cell, "hull vertices {excess} from the torus");
    // The hole is carved: the torus's centre is outside the hull.
    assert!(SignedDistance::new(&hull.mesh).distance(DVec3::ZERO) > 0.1);
}

/// Two cameras at ±3 x looking at the origin (z up), 48×48, seeing a sphere of radius 0.5.
fn two_view_scene() -> Scene {
    let cameras: Vec<Camera> = [3.0, -3.0]
        .iter()
        .map(|&x| {
            let pose = Pose::look_at(DVec3::new(x, 0.0, 0.0), DVec3::ZERO, DVec3::Z).unwrap();
            Camera::from_intrinsics(60.0, 60.0, 23.5, 23.5, 0.0, pose)
        })
        .collect();
    let settings = RaycastSettings {
        width: 48,
        height: 48,
        ..RaycastSettings::default()
    };
    raycast_views(AnalyticShape::Sphere { radius: 0.5 }, &cameras, &settings)
}

#[test]
fn visual_hull_errors_name_the_view_or_the_scene() {
    let scene = two_view_scene();
    assert!(visual_hull(&scene, 1.0, 32).is_ok());
    // No masks.
    let mut no_masks = scene.clone();
    no_masks.views[1].mask = None;
    let e = visual_hull(&no_masks, 1.0, 32).unwrap_err().to_string();
    assert!(e.contains("view `000001` has no mask"), "{e}");
    // A view whose mask is empty rejects everything.
    let mut empty = scene.clone();
    empty.views[1].mask.as_mut().unwrap().data.fill(false);
    let e = visual_hull(&empty, 1.0, 32).unwrap_err().to_string();
    assert!(
        e.contains("view `000001`") && e.contains("holds no point"),
        "{e}"
    );
    // Masks that disagree: the top rows in one view (points above the cameras' height, z > 0)
    // and the bottom rows in the other (z < 0) have no point in common.
    let mut disjoint = scene.clone();
    for (v, keep_top) in [(0, true), (1, false)] {
        let mask = disjoint.views[v].mask.as_mut().unwrap();
        let w = mask.width as usize;
        for (k, m) in mask.data.iter_mut().enumerate() {
            let row = k / w;
            *m &= if keep_top { row < 18 } else { row >= 30 };
        }
    }
    let e = visual_hull(&disjoint, 1.0, 32).unwrap_err().to_string();
    assert!(e.contains("the visual hull is empty"), "{e}");
}

/// The small config with a pre-fit sized for tests.
fn init_config(steps: usize) -> RunConfig {
    let mut config = small_config(steps);
    config.init.prefit_steps = 250;
    config.init.prefit_points = 1024;
    config.init.sample_pool = 32_768;
    config.init.validation_points = 4096;
    config.init.learning_rate = 1e-3;
    config.init.tolerance = 0.005;
    config.init.check_every = 25;
    config
}

#[test]
fn the_prefit_of_a_torus_mesh_reaches_a_small_error() {
    let config = init_config(10);
    let d = device();
    let mesh = shapes::torus(0.5, 0.2, 96, 48);
    let model = IdrModel::new(&config, &d);
    let shape = AnalyticShape::Torus {
        major: 0.5,
        minor: 0.2,
    };
    // Near the torus (within 0.05 of it): IDR's sphere is far off.
    let probes: Vec<DVec3> = sample_surface(&mesh, 2000, 7)
        .into_iter()
        .enumerate()
        .map(|(k, p)| p * (1.0 + 0.1 * ((k % 11) as f64 / 10.0 - 0.5)))
        .filter(|p| shape.sdf(*p).abs() < 0.05)
        .collect();
    let error = |net: &SdfInference| {
        let f = net.sdf(&probes);
        f.iter()
            .zip(&probes)
            .map(|(f, p)| (f - shape.sdf(*p)).abs())
            .sum::<f64>()
            / probes.len() as f64
    };
    let before = error(&SdfInference::from_network(&model.sdf));
    let (sdf, report) = prefit(model.sdf, &mesh, &config, &AtomicBool::new(false), &d);
    let after = error(&SdfInference::from_network(&sdf));
    eprintln!(
        "pre-fit: {} steps, {:.1} s, mean |f − d| {:.4} near / {:.4} uniform; against the exact torus {before:.4} -> {after:.4} ({} probes)",
        report.steps,
        report.seconds,
        report.mean_error_near,
        report.mean_error_uniform,
        probes.len()
    );
    assert!(report.reached, "{report:?}");
    assert!(report.mean_error_near < 0.005);
    assert!(report.mean_error_uniform < 0.03, "{report:?}");
    assert!(after < 0.01 && after < 0.1 * before, "{before} -> {after}");
}

#[test]
fn a_mesh_that_is_open_or_outside_the_bounding_sphere_is_refused_by_name() {
    let (scene, _) = sphere_scene(0.5, &RaycastSettings::default());
    let config = init_config(10);
    let dir = common::tempdir().unwrap();
    let write = |name: &str, mesh: &TriMesh| {
        let path = dir.path().join(name);
        write_ply(&path, mesh, PlyEncoding::Ascii).unwrap();
        path
    };
    let mut open = shapes::sphere(0.5, 2);
    open.faces.pop();
    let path = write("open.ply", &open);
    let e = initial_surface(&SurfaceInit::Mesh(path), &scene, &config)
        .err()
        .unwrap()
        .to_string();
    assert!(e.contains("open.ply") && e.contains("not closed"), "{e}");
    let path = write("big.ply", &shapes::sphere(1.5, 2));
    let e = initial_surface(&SurfaceInit::Mesh(path), &scene, &config)
        .err()
        .unwrap()
        .to_string();
    assert!(
        e.contains("big.ply") && e.contains("outside the bounding sphere"),
        "{e}"
    );
    // The same mesh fits once the scene's normalisation scales the world by 2: it is mapped
    // into normalised space (radius 0.75 there).
    let mut scaled = scene.clone();
    scaled.scale_mat = DMat4::from_scale(DVec3::splat(2.0));
    let surface = initial_surface(
        &SurfaceInit::Mesh(dir.path().join("big.ply")),
        &scaled,
        &config,
    )
    .unwrap()
    .unwrap();
    let r = surface.mesh.positions[0].length();
    assert!((r - 0.75).abs() < 1e-12, "{r}");
    // Spellings of --init.
    assert_eq!(SurfaceInit::parse("sphere"), Ok(SurfaceInit::Sphere));
    assert_eq!(SurfaceInit::parse("hull"), Ok(SurfaceInit::Hull));
    assert_eq!(SurfaceInit::parse("fit"), Ok(SurfaceInit::Fit));
    assert!(matches!(
        SurfaceInit::parse("./hull"),
        Ok(SurfaceInit::Mesh(_))
    ));
}

/// Trains `scene` for the config's steps from `init` into `run`.
fn train_from(
    scene: &Scene,
    config: &RunConfig,
    run: &std::path::Path,
    start: RunStart,
    init: SurfaceInit,
) -> idr::train::trainer::TrainSummary {
    train(
        scene,
        &LoadOptions::default(),
        config,
        run,
        start,
        &mut TrainOptions {
            init,
            ..TrainOptions::default()
        },
        &device(),
    )
    .unwrap()
}

/// Chamfer distance (normalised units) of the newest checkpoint of `run` to `truth`.
fn chamfer_of(run: &std::path::Path, config: &RunConfig, scene: &Scene, truth: &TriMesh) -> f64 {
    let checkpoint = latest_checkpoint(run).unwrap().unwrap();
    let model = load_returned(&checkpoint, config, &device()).unwrap();
    score(&model, config, scene, truth, 48).chamfer.unwrap()
}

/// The torus scene, its mesh, and the 20-step config of the run tests.
fn run_setup() -> (Scene, TriMesh, RunConfig) {
    let (scene, truth) = torus_scene(16, 48, 36);
    let mut config = init_config(20);
    config.train.eval_seconds = 0.0;
    (scene, truth, config)
}

/// Chamfer of the 20-step run from the sphere, trained into `dir/sphere` (which records no
/// init).
fn from_the_sphere(
    dir: &std::path::Path,
    scene: &Scene,
    truth: &TriMesh,
    config: &RunConfig,
) -> f64 {
    let run = dir.join("sphere");
    let summary = train_from(scene, config, &run, RunStart::Fresh, SurfaceInit::Sphere);
    assert!(summary.init.is_none());
    assert!(RunInfo::read(&run).unwrap().init.is_none());
    chamfer_of(&run, config, scene, truth)
}

#[test]
fn a_run_from_a_mesh_starts_far_closer_than_from_the_sphere_and_resumes_without_prefit() {
    let (scene, truth, mut config) = run_setup();
    let dir = common::tempdir().unwrap();
    let from_sphere = from_the_sphere(dir.path(), &scene, &truth, &config);

    let mesh_path = dir.path().join("torus.ply");
    write_ply(&mesh_path, &truth, PlyEncoding::BinaryLittleEndian).unwrap();
    let mesh_run = dir.path().join("mesh");
    let init = SurfaceInit::Mesh(mesh_path);
    let summary = train_from(&scene, &config, &mesh_run, RunStart::Fresh, init.clone());
    let record = summary.init.expect("a pre-fit");
    // The pre-fit is part of the run's time, and run.json records it.
    assert!(
        summary.seconds > record.prefit_seconds,
        "{} s",
        summary.seconds
    );
    assert_eq!(
        RunInfo::read(&mesh_run).unwrap().init.as_ref(),
        Some(&record)
    );
    let from_mesh = chamfer_of(&mesh_run, &config, &scene, &truth);
    eprintln!(
        "Chamfer after 20 steps: sphere {from_sphere:.4}, mesh {from_mesh:.4} (pre-fit {:.1} s, {} steps)",
        record.prefit_seconds, record.prefit_steps
    );
    assert!(
        from_mesh < 0.25 * from_sphere,
        "{from_mesh} against {from_sphere}"
    );
    // The learning rate warmed up: (step + 1)/100 of the config's at step 10.
    let lr: f64 = log_column(&mesh_run, "learning_rate")[0].parse().unwrap();
    assert!((lr - 1e-3 * 10.0 / 100.0).abs() < 1e-12, "{lr}");

    // Resume: no second pre-fit, run.json keeps the first.
    config.train.steps = 25;
    let summary = train_from(&scene, &config, &mesh_run, RunStart::Resume, init);
    assert_eq!((summary.start_step, summary.end_step), (20, 25));
    assert!(summary.init.is_none());
    assert_eq!(RunInfo::read(&mesh_run).unwrap().init, Some(record));
    // The mask loss's α on resume: at least init.alpha for the run from a surface (run.json
    // says so), IDR's schedule alone (1600 at the end) for the run from the sphere.
    config.train.steps = 30;
    config.init.alpha = 5000.0;
    let sphere_run = dir.path().join("sphere");
    for (run, alpha) in [(&mesh_run, "5000"), (&sphere_run, "1600")] {
        train_from(&scene, &config, run, RunStart::Resume, SurfaceInit::Sphere);
        let last = log_column(run, "alpha").pop();
        assert_eq!(last.as_deref(), Some(alpha), "{}", run.display());
    }
}

#[test]
fn a_run_from_the_visual_hull_starts_closer_than_from_the_sphere() {
    let (scene, truth, mut config) = run_setup();
    config.init.hull_resolution = 64;
    config.init.prefit_steps = 120;
    let dir = common::tempdir().unwrap();
    let from_sphere = from_the_sphere(dir.path(), &scene, &truth, &config);
    let hull_run = dir.path().join("hull");
    let summary = train_from(
        &scene,
        &config,
        &hull_run,
        RunStart::Fresh,
        SurfaceInit::Hull,
    );
    let record = summary.init.expect("a pre-fit");
    assert!(record
        .hull_cells
        .is_some_and(|(kept, n)| kept > 0 && n == 64));
    let from_hull = chamfer_of(&hull_run, &config, &scene, &truth);
    eprintln!("Chamfer after 20 steps: sphere {from_sphere:.4}, hull {from_hull:.4}; {record:?}");
    assert!(
        from_hull < 0.5 * from_sphere,
        "{from_hull} against {from_sphere}"
    );
}

#[test]
fn the_warmup_factor_rises_linearly_to_one() {
    let mut init = RunConfig::default().init;
    init.lr_warmup_steps = 4;
    let factors: Vec<f64> = (0..6).map(|s| init.warmup_factor(s)).collect();
    assert_eq!(factors, [0.25, 0.5, 0.75, 1.0, 1.0, 1.0]);
    // After A = 2 appearance-only steps (at the full rate: only the appearance moves).
    init.appearance_steps = 2;
    let factors: Vec<f64> = (0..7).map(|s| init.warmup_factor(s)).collect();
    assert_eq!(factors, [1.0, 1.0, 0.25, 0.5, 0.75, 1.0, 1.0]);
    let frozen: Vec<bool> = (0..3).map(|s| init.geometry_frozen(s)).collect();
    assert_eq!(frozen, [true, true, false]);
    init.lr_warmup_steps = 0;
    assert_eq!(init.warmup_factor(0), 1.0);
}

#[test]
fn a_run_from_a_surface_keeps_the_mask_alpha_at_least_init_alpha() {
    let mut config = RunConfig::default();
    let alpha = |config: &RunConfig, progress: f64, warm_up: bool| {
        Schedule::at(config, progress, 0, 0, warm_up).alpha
    };
    // IDR's schedule: 50 at the start, ×2 at each of the five milestones.
    assert_eq!(alpha(&config, 0.0, false), 50.0);
    assert_eq!(alpha(&config, 0.3, false), 200.0);
    assert_eq!(alpha(&config, 0.0, true), 400.0);
    assert_eq!(alpha(&config, 0.3, true), 400.0);
    assert_eq!(alpha(&config, 0.9, true), 1600.0);
    config.init.alpha = 0.0;
    assert_eq!(alpha(&config, 0.0, true), 50.0);
}

#[test]
fn appearance_steps_keep_the_prefitted_geometry_bit_for_bit() {
    let (scene, truth, mut config) = run_setup();
    config.init.prefit_steps = 30;
    config.init.appearance_steps = 4;
    config.train.checkpoint_every = 1;
    let dir = common::tempdir().unwrap();
    let mesh_path = dir.path().join("torus.ply");
    write_ply(&mesh_path, &truth, PlyEncoding::BinaryLittleEndian).unwrap();
    let run = dir.path().join("run");
    // No step within the time limit: the step-0 checkpoint holds the pre-fitted weights.
    train(
        &scene,
        &LoadOptions::default(),
        &config,
        &run,
        RunStart::Fresh,
        &mut TrainOptions {
            init: SurfaceInit::Mesh(mesh_path),
            time_limit: Some(0.0),
            ..TrainOptions::default()
        },
        &device(),
    )
    .unwrap();
    let points = sample_surface(&truth, 500, 3);
    let sdf_at = |steps: usize| -> Vec<f64> {
        let mut config = config.clone();
        config.train.steps = steps;
        let summary = train_from(&scene, &config, &run, RunStart::Resume, SurfaceInit::Sphere);
        assert_eq!(summary.end_step, steps);
        let model = load_model(&summary.final_checkpoint, &config, &device()).unwrap();
        SdfInference::from_network(&model.sdf).sdf(&points)
    };
    let prefitted = {
        let checkpoint = latest_checkpoint(&run).unwrap().unwrap();
        let model = load_model(&checkpoint, &config, &device()).unwrap();
        SdfInference::from_network(&model.sdf).sdf(&points)
    };
    assert_eq!(sdf_at(4), prefitted, "4 appearance-only steps");
    assert_ne!(sdf_at(5), prefitted, "the fifth step moves the geometry");
}

/// A fractal asteroid (level 3 of the wavelet prior) rendered by the exact renderer with cast
/// shadows and colour waves — `idr synth --shape asteroid`'s scene, in memory (no light.json:
/// the default light, which `--init fit` assumes too) — and the truth in normalised space.
fn exact_render_scene() -> (Scene, TriMesh) {
    let (srm, positions) = fractal_surface(FractalShape::Asteroid, &FractalPrior::default(), 3, 11);
    let mesh = srm.mesh(&positions);
    let settings = SynthSettings {
        views: 16,
        layout: CameraLayout::Full,
        width: 48,
        height: 36,
        albedo: AlbedoPattern::Waves,
        light: DEFAULT_LIGHT,
        light_frame: idr::raster::LightFrame::World,
        shadows: true,
        psf: 0.0,
        noise: 0.0,
        seed: 0,
    };
    let synth = synthesize(&mesh, &settings).unwrap();
    let truth = mesh.transformed(&synth.scale_mat.inverse());
    let scene = Scene {
        format: idr::data::Format::Idr,
        root: "<exact-render scene>".into(),
        camera_file: "<exact-render scene>".into(),
        views: synth.views,
        scale_mat: synth.scale_mat,
        warnings: Vec::new(),
    };
    (scene, truth)
}

/// Chamfer (normalised units) of `mesh` to `truth`, sampled as [`score`] does.
fn mesh_chamfer(mesh: &TriMesh, truth: &TriMesh) -> f64 {
    use idr::eval::chamfer::{chamfer, evaluation_points, ChamferOptions};
    let options = ChamferOptions {
        density: 0.01,
        max_dist: 0.5,
        seed: 0,
    };
    chamfer(
        &evaluation_points(mesh, &options),
        &evaluation_points(truth, &options),
        options.max_dist,
    )
    .overall
    .unwrap()
}

#[test]
fn training_on_an_exact_render_scene_with_shadows_reaches_a_chamfer_bound() {
    let (scene, truth) = exact_render_scene();
    let mut config = small_config(300);
    config.train.eval_seconds = 0.0;
    let dir = common::tempdir().unwrap();
    let summary = train_from(
        &scene,
        &config,
        dir.path(),
        RunStart::Fresh,
        SurfaceInit::Sphere,
    );
    assert_eq!((summary.end_step, summary.bad_steps), (300, 0));
    let model = load_model(&summary.final_checkpoint, &config, &device()).unwrap();
    let scores = score(&model, &config, &scene, &truth, 48);
    let start = mesh_chamfer(&shapes::sphere(config.sdf.init_radius, 4), &truth);
    let (chamfer, iou) = (scores.chamfer.unwrap(), scores.mask_iou.unwrap());
    eprintln!(
        "exact-render asteroid, 300 steps: Chamfer {chamfer:.4} (IDR's starting sphere {start:.4}), mask IoU {iou:.3}, PSNR {:.2} dB",
        scores.psnr.unwrap()
    );
    assert!(chamfer < 0.03, "Chamfer {chamfer}");
    assert!(
        chamfer < 0.3 * start,
        "{chamfer} against the sphere's {start}"
    );
    assert!(iou > 0.9, "mask IoU {iou}");
}

#[test]
fn a_run_from_a_map_fit_starts_closer_than_from_the_sphere() {
    let (scene, truth) = exact_render_scene();
    let mut config = init_config(20);
    config.train.eval_seconds = 0.0;
    config.init.hull_resolution = 48;
    config.init.fit_levels = [1, 2];
    config.init.fit_width = 48;
    config.init.fit_iterations = 3;
    config.init.fit_seconds = 60.0;
    // The fit alone: far closer to the truth than the sphere it may start from.
    let (fitted, name) = fitted_surface(&scene, &config).unwrap();
    assert!(name.starts_with("MAP fit (levels 1..2"), "{name}");
    assert_eq!(fitted.faces.len(), 20 * 4usize.pow(2));
    let fit_error = mesh_chamfer(&fitted, &truth);
    let sphere_error = mesh_chamfer(&shapes::sphere(config.sdf.init_radius, 4), &truth);
    eprintln!("{name}: Chamfer {fit_error:.4} (IDR's sphere {sphere_error:.4})");
    assert!(
        fit_error < 0.25 * sphere_error,
        "{fit_error} against {sphere_error}"
    );

    let dir = common::tempdir().unwrap();
    let from_sphere = from_the_sphere(dir.path(), &scene, &truth, &config);
    let run = dir.path().join("fit");
    let summary = train_from(&scene, &config, &run, RunStart::Fresh, SurfaceInit::Fit);
    let record = summary.init.expect("a pre-fit");
    assert!(record.surface.starts_with("MAP fit"), "{}", record.surface);
    // The fit is part of the run's time.
    assert!(summary.seconds > record.surface_seconds + record.prefit_seconds);
    let from_fit = chamfer_of(&run, &config, &scene, &truth);
    eprintln!("Chamfer after 20 steps: sphere {from_sphere:.4}, fit {from_fit:.4}; {record:?}");
    assert!(
        from_fit < 0.5 * from_sphere,
        "{from_fit} against {from_sphere}"
    );
}

#[test]
fn init_fit_without_masks_is_refused_by_name() {
    let (mut scene, _) = exact_render_scene();
    scene.views.iter_mut().for_each(|v| v.mask = None);
    let e = fitted_surface(&scene, &init_config(1))
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("<exact-render scene>") && e.contains("no masks"),
        "{e}"
    );
}
