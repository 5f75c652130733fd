//! `idr demo`: a small synthetic scene (a ray-cast torus with masks and its exact mesh),
//! trained for a few minutes with configs/demo.toml; prints the final Chamfer distance, PSNR and
//! mask IoU and leaves the mesh, renders, logs and the error-against-time record.

use std::path::{Path, PathBuf};
use std::time::Instant;

use clap::Args;
use idr::config::RunConfig;
use idr::data::writer::write_idr_scene;
use idr::data::{load_scene, LoadOptions, Scene};
use idr::eval::chamfer::ChamferOptions;
use idr::eval::ground_truth::GroundTruth;
use idr::eval::periodic::PeriodicEval;
use idr::eval::view_metrics::{mean_of, view_metrics};
use idr::mesh::ply::{write_ply, PlyEncoding};
use idr::mesh::{shapes, TriMesh};
use idr::render::surface::{extract_surface, mesh_colours};
use idr::run::folder::RunStart;
use idr::run::loaded::load_run;
use idr::synth_sdf::{raycast_scene, AnalyticShape, RaycastSettings};
use idr::train::trainer::{train, TrainOptions, TrainSummary};
use idr::Error;

use super::training_device;

#[derive(Args)]
pub struct DemoArgs {
    /// Folder for the generated scene (DIR/scene) and the run (DIR/run).
    #[arg(long, default_value = "demo")]
    pub out: PathBuf,
    /// Training time, seconds.
    #[arg(long, default_value_t = 180.0)]
    pub time_limit: f64,
    /// Replace a previous demo in --out.
    #[arg(long)]
    pub overwrite: bool,
}

/// The demo's configuration (configs/demo.toml, built into the binary).
const DEMO_CONFIG: &str = include_str!("../../configs/demo.toml");

/// The torus of the demo: R 0.5, r 0.2.
const MAJOR: f64 = 0.5;
const MINOR: f64 = 0.2;

pub fn run(args: DemoArgs) -> idr::Result<()> {
    let (scene_dir, run_dir) = (args.out.join("scene"), args.out.join("run"));
    if args.out.exists()
        && !args.overwrite
        && std::fs::read_dir(&args.out)
            .map_err(|e| Error::io(&args.out, e))?
            .next()
            .is_some()
    {
        return Err(Error::data(
            &args.out,
            "demo folder is not empty; pass --overwrite to replace it",
        ));
    }
    let config = RunConfig::from_toml(DEMO_CONFIG).map_err(Error::Invalid)?;
    let gt_mesh = write_scene(&scene_dir, args.overwrite)?;
    let scene = load_scene(&scene_dir, &LoadOptions::default())?;
    let chamfer_options = ChamferOptions {
        density: 0.01,
        max_dist: 0.5,
        seed: 0,
    };
    let gt = GroundTruth::new(&gt_mesh, chamfer_options, None, None);
    let summary = train_demo(&args, &scene, &config, &run_dir, gt.clone())?;
    let run = load_run(&run_dir, &training_device()?)?;
    let mut mesh = extract_surface(&run.model, &run.config, &scene.scale_mat, 128, true);
    mesh.colors = Some(mesh_colours(&run.model, &mesh, &scene.scale_mat));
    write_ply(
        &run_dir.join("mesh.ply"),
        &mesh,
        PlyEncoding::BinaryLittleEndian,
    )?;
    let metrics = view_metrics(
        &run.model,
        &run.config,
        &scene,
        &(0..scene.views.len()).collect::<Vec<_>>(),
    );
    println!(
        "{} steps in {:.0} s; Chamfer {} (normalised units; torus tube radius {MINOR}), PSNR {:.2} dB, mask IoU {:.3} over the {} training views",
        summary.end_step,
        summary.seconds,
        gt.chamfer(&mesh).map_or("n/a".into(), |v| format!("{v:.4}")),
        mean_of(metrics.iter().map(|m| m.psnr)).unwrap_or(f64::NAN),
        mean_of(metrics.iter().map(|m| m.mask_iou)).unwrap_or(f64::NAN),
        metrics.len()
    );
    println!(
        "wrote {}: mesh.ply (coloured), renders/, log.csv, eval.csv + eval.png (error against time), checkpoints/",
        run_dir.display()
    );
    Ok(())
}

/// The ray-cast torus scene (IDR layout) and its exact mesh in `dir`; returns the mesh.
fn write_scene(dir: &Path, overwrite: bool) -> idr::Result<TriMesh> {
    let start = Instant::now();
    let shape = AnalyticShape::Torus {
        major: MAJOR,
        minor: MINOR,
    };
    let settings = RaycastSettings {
        views: 24,
        width: 96,
        height: 72,
        ..RaycastSettings::default()
    };
    let synthetic = raycast_scene(shape, &settings);
    write_idr_scene(dir, &synthetic.views, &synthetic.scale_mat, overwrite)?;
    let gt_mesh = shapes::torus(MAJOR, MINOR, 128, 64);
    write_ply(
        &dir.join("gt_mesh.ply"),
        &gt_mesh,
        PlyEncoding::BinaryLittleEndian,
    )?;
    println!(
        "scene: a torus (R {MAJOR}, r {MINOR}) ray-cast into {} views of {}x{} in {:.1} s -> {}",
        settings.views,
        settings.width,
        settings.height,
        start.elapsed().as_secs_f64(),
        dir.display()
    );
    Ok(gt_mesh)
}

/// Trains on the demo scene for `--time-limit` with periodic evaluation against `gt`.
fn train_demo(
    args: &DemoArgs,
    scene: &Scene,
    config: &RunConfig,
    run_dir: &Path,
    gt: GroundTruth,
) -> idr::Result<TrainSummary> {
    let mut options = TrainOptions {
        time_limit: Some(args.time_limit),
        progress_bar: true,
        evaluation: PeriodicEval::for_training(run_dir, scene, config, Some(gt), None),
        ..TrainOptions::default()
    };
    let start = if run_dir.exists() {
        RunStart::Overwrite
    } else {
        RunStart::Fresh
    };
    println!(
        "training for up to {:.0} s (configs/demo.toml) -> {}",
        args.time_limit,
        run_dir.display()
    );
    train(
        scene,
        &LoadOptions::default(),
        config,
        run_dir,
        start,
        &mut options,
        &training_device()?,
    )
}
