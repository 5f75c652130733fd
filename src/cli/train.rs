//! `idr train`: reads the scene and the run configuration, sets up camera refinement (initial
//! poses from another camera file or perturbed, the reference the pose errors are measured
//! against), says what the run leaves out, and trains with periodic evaluation into RUN,
//! starting the SDF network from IDR's sphere or, with `--init hull|fit|MESH`, from a surface;
//! the renderer (surface, or volume for a scene without masks) is said at the start.

use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

use clap::Args;
use idr::camera::Pose;
use idr::config::{AdaptConfig, RendererKind, RunConfig};
use idr::data::{load_scene, Background, LoadOptions, Scene};
use idr::eval::chamfer::ChamferOptions;
use idr::eval::ground_truth::GroundTruth;
use idr::eval::mask_culling::{MaskCulling, DEFAULT_DILATION};
use idr::eval::observed::Observation;
use idr::eval::periodic::PeriodicEval;
use idr::mesh::TriMesh;
use idr::run::folder::{
    read_run_config, CameraReference, GroundTruthRecord, RunInfo, RunStart, RUN_INFO,
};
use idr::train::cameras::{perturb_views, reference_poses};
use idr::train::decisions::{decide, run_camera_file, CAMERA_FILE};
use idr::train::init::SurfaceInit;
use idr::train::loss::LossTerm;
use idr::train::step::{loss_switches, renderer_for};
use idr::train::trainer::{fit_grid_to_images, train, TrainOptions};
use idr::Error;

use super::{culling_scene, observed_summary, read_gt, training_device};

/// `ROT_DEG,TRANS` of --camera-noise.
fn parse_camera_noise(text: &str) -> Result<(f64, f64), String> {
    let parts: Vec<Option<f64>> = text.split(',').map(|p| p.trim().parse().ok()).collect();
    match parts.as_slice() {
        [Some(r), Some(t)] if *r >= 0.0 && *t >= 0.0 && r.is_finite() && t.is_finite() => {
            Ok((*r, *t))
        }
        _ => Err(format!(
            "expected ROT_DEG,TRANS (two numbers >= 0, e.g. 3,0.03), got `{text}`"
        )),
    }
}

#[derive(Args)]
pub struct TrainArgs {
    /// Scene folder (IDR/DTU, NeuS or NeRF-synthetic layout).
    #[arg(long)]
    pub data: PathBuf,
    /// Camera file, relative to the scene folder or absolute. With camera refinement: the
    /// reference the pose errors are measured against. Without it: the layout's default, but
    /// cameras_sphere.npz for a new volume-rendered run of a folder without masks that holds
    /// one (adapt.camera_file), and a resumed run's own.
    #[arg(long)]
    pub cameras: Option<PathBuf>,
    /// Refine the cameras (train.train_cameras = true) starting from this camera file's poses
    /// and intrinsics, e.g. cameras_linear_init.npz.
    #[arg(long)]
    pub init_cameras: Option<PathBuf>,
    /// Refine the cameras starting from the given ones perturbed: each rotated by ROT_DEG
    /// degrees about a random axis and its centre moved by TRANS (normalised units, object
    /// sphere radius 1) in a random direction, seeded by train.seed.
    #[arg(long, value_name = "ROT_DEG,TRANS", value_parser = parse_camera_noise)]
    pub camera_noise: Option<(f64, f64)>,
    /// Adam learning rate of the poses (sets train.camera_learning_rate; IDR: 1e-4 over its
    /// 2000 epochs, short runs need more).
    #[arg(long)]
    pub camera_lr: Option<f64>,
    /// Integer downscaling of images, masks and intrinsics.
    #[arg(long, default_value_t = 1)]
    pub downscale: u32,
    /// Background that transparent (RGBA) pixels are composited onto.
    #[arg(long, value_enum, default_value_t = Background::Black)]
    pub background: Background,
    /// Run configuration (TOML; keys left out keep IDR's settings). Ignored with --resume,
    /// which uses RUN/config.toml.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Run folder.
    #[arg(long)]
    pub out: PathBuf,
    /// Length of training (sets train.steps; the schedules scale with it).
    #[arg(long)]
    pub steps: Option<usize>,
    /// Stop cleanly after this many seconds.
    #[arg(long)]
    pub time_limit: Option<f64>,
    /// Replace a previous run in --out.
    #[arg(long, conflicts_with = "resume")]
    pub overwrite: bool,
    /// Continue the run in --out from its newest checkpoint.
    #[arg(long)]
    pub resume: bool,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
    /// Ground truth (mesh or point cloud, world coordinates) for the Chamfer column of
    /// RUN/eval.csv; the predicted points are culled by the scene's masks (full resolution,
    /// dilated 12 pixels) as `idr eval RUN --gt GT --data DATA` does. A resumed run keeps
    /// the GT settings it started with (run.json) when --gt is left out, and refuses others.
    #[arg(long)]
    pub gt: Option<PathBuf>,
    /// Chamfer sampling density for --gt (world units); default 0.1% of the GT's bounding
    /// radius (DTU: 0.2 mm).
    #[arg(long, requires = "gt")]
    pub gt_density: Option<f64>,
    /// Chamfer distance cut-off for --gt (world units); default 10% of the GT's bounding
    /// radius (DTU: 20 mm).
    #[arg(long, requires = "gt")]
    pub gt_max_dist: Option<f64>,
    /// Score only what the views observed (DTU's observation masks): GT points no camera sees
    /// are left out, and so are predicted points whose nearest GT point is one of them; needs a
    /// GT mesh (README "Chamfer of the observed parts").
    #[arg(long, requires = "gt")]
    pub gt_observed: bool,
    /// What the SDF network starts from: `sphere` (IDR's geometric initialisation), `hull`
    /// (the masks' visual hull), `fit` (a MAP fit from the hull, run first: [init] fit_* of the
    /// config) or a closed mesh file in world coordinates (e.g. FIT_DIR or FIT_DIR/mesh.ply of
    /// an `idr fit`), which the network is pre-fitted to first ([init] of the config).
    #[arg(long, value_name = "sphere|hull|fit|MESH", default_value = "sphere", value_parser = SurfaceInit::parse)]
    pub init: SurfaceInit,
    /// Refine the cameras when the masks say they are inconsistent (adapt.auto_cameras).
    #[arg(long)]
    pub auto_cameras: bool,
    /// Take no setting from the data: the config's values as they are (every adapt.* off).
    #[arg(long, conflicts_with = "auto_cameras")]
    pub no_adapt: bool,
    /// The renderer that trains the networks (sets renderer.kind): `surface` (IDR's sphere
    /// tracing, needs masks), `volume` (NeuS's volume rendering, no masks needed) or `auto`
    /// (volume when the scene has no masks). Ignored with --resume.
    #[arg(long, value_name = "auto|surface|volume", value_parser = RendererKind::parse)]
    pub renderer: Option<RendererKind>,
}

pub fn run(args: TrainArgs) -> idr::Result<()> {
    let mut config = run_config(&args)?;
    // The camera file: the given one; a resumed run's own; or, for a new run, the decision.
    let (cameras, camera_reason) = run_camera_file(
        &args.data,
        args.init_cameras.clone().or(args.cameras.clone()),
        args.resume.then_some(&*args.out),
        &config,
    )?;
    let load = LoadOptions {
        format: None,
        cameras: cameras.clone(),
        downscale: args.downscale,
        background: args.background,
    };
    let start = if args.resume {
        RunStart::Resume
    } else if args.overwrite {
        RunStart::Overwrite
    } else {
        RunStart::Fresh
    };
    let mut scene = load_scene(&args.data, &load)?;
    for w in &scene.warnings {
        eprintln!("warning: {w}");
    }
    // A resumed run keeps the settings it took at its start (RUN/config.toml, run.json).
    let decisions = if args.resume {
        None
    } else {
        let began = std::time::Instant::now();
        let mut decisions = decide(&scene, &mut config)?;
        if let (Some(file), Some(why)) = (&cameras, camera_reason) {
            decisions.record(CAMERA_FILE, file.display().to_string(), why);
        }
        for line in decisions.lines() {
            println!("adapt: {line}");
        }
        println!(
            "adapt: {} settings from the data in {:.1} s",
            decisions.records.len(),
            began.elapsed().as_secs_f64()
        );
        fit_grid_to_images(&mut config, &scene);
        Some(decisions)
    };
    let (reference, camera_reference) = if config.train.train_cameras {
        let (poses, reference) = camera_refinement(&args, &mut scene, &load, &config)?;
        (Some(poses), Some(reference))
    } else {
        (None, None)
    };
    describe(&args, &config, &scene);
    if args.resume && args.init != SurfaceInit::Sphere {
        println!("note: --init is ignored on resume: the run continues from its checkpoint (run.json records how it started)");
    }
    let stop = stop_on_ctrl_c();
    let (gt, gt_record) = session_ground_truth(&args)?.unzip();
    let mut options = TrainOptions {
        time_limit: args.time_limit,
        stop,
        progress_bar: !args.quiet,
        evaluation: PeriodicEval::for_training(&args.out, &scene, &config, gt, reference.clone()),
        reference_poses: reference,
        camera_reference,
        init: args.init.clone(),
        decisions,
        ground_truth: gt_record,
    };
    let device = training_device()?;
    let summary = train(
        &scene,
        &load,
        &config,
        &args.out,
        start,
        &mut options,
        &device,
    )?;
    println!(
        "{:?} at step {} (this session: steps {}..{}), {:.1} s of training in all{}; checkpoint {}",
        summary.reason,
        summary.end_step,
        summary.start_step,
        summary.end_step,
        summary.seconds,
        if summary.bad_steps > 0 {
            format!(", {} steps skipped for NaN/Inf", summary.bad_steps)
        } else {
            String::new()
        },
        summary.final_checkpoint.display()
    );
    Ok(())
}

/// The `--gt` flags: the GT file, density, cut-off and `--gt-observed`.
struct GroundTruthSettings {
    path: PathBuf,
    density: Option<f64>,
    max_dist: Option<f64>,
    observed: bool,
}

/// The ground truth of this session and its record for run.json: `--gt` with its flags, or
/// on `--resume` without `--gt` the settings the run started with (RUN/run.json), said in one
/// line. A resume whose run.json recorded other settings is refused, before anything is
/// written (RUN/eval.csv's column would change its meaning); the trainer records this
/// session's in a run.json that had none (an older version's run, or one started without
/// `--gt`), or the new path of the same file.
fn session_ground_truth(args: &TrainArgs) -> idr::Result<Option<(GroundTruth, GroundTruthRecord)>> {
    let recorded = if args.resume {
        RunInfo::read_if_present(&args.out)?.and_then(|i| i.ground_truth)
    } else {
        None
    };
    let settings = match (&args.gt, &recorded) {
        (Some(path), _) => GroundTruthSettings {
            path: path.clone(),
            density: args.gt_density,
            max_dist: args.gt_max_dist,
            observed: args.gt_observed,
        },
        (None, Some(r)) if !r.path.is_file() => {
            eprintln!(
                "warning: {} (the ground truth in {}) is missing: no Chamfer this session; give --gt with its new place (the same file and settings) to keep the column",
                r.path.display(),
                args.out.join(RUN_INFO).display()
            );
            return Ok(None);
        }
        (None, Some(r)) => {
            println!(
                "Chamfer: against {} as the run started (run.json): density {}, cut-off {}{}",
                r.path.display(),
                r.density,
                r.max_dist,
                if r.observed {
                    ", observed parts only"
                } else {
                    ""
                }
            );
            GroundTruthSettings {
                path: r.path.clone(),
                density: Some(r.density),
                max_dist: Some(r.max_dist),
                observed: r.observed,
            }
        }
        (None, None) => return Ok(None),
    };
    let flags = if args.gt.is_some() {
        ["--gt-density", "--gt-max-dist"]
    } else {
        ["run.json's density", "run.json's cut-off"]
    };
    let (mesh, derived) = read_gt(&settings.path, settings.density, settings.max_dist, flags)?;
    let record = GroundTruthRecord::of_file(
        &settings.path,
        derived.options.density,
        derived.options.max_dist,
        settings.observed,
    )?;
    if let Some(changes) = recorded.and_then(|r| r.changes(&record)) {
        return Err(Error::data(
            args.out.join(RUN_INFO),
            format!("the run's eval.csv measures its Chamfer with other settings; this session's would be {changes}: resume with the run's --gt file and flags (or without --gt while its file is where it was), or start a new run"),
        ));
    }
    let gt = ground_truth(&settings, mesh, derived.options, args)?;
    Ok(Some((gt, record)))
}

/// The ground truth of `settings` with its Chamfer `options`, culled by the masks of `--data`
/// with its reference `--cameras`, at full resolution, as `idr eval --data` culls.
fn ground_truth(
    settings: &GroundTruthSettings,
    mesh: TriMesh,
    options: ChamferOptions,
    args: &TrainArgs,
) -> idr::Result<GroundTruth> {
    let scene = culling_scene(&args.data, args.cameras.clone())?;
    let observed = settings
        .observed
        .then(|| {
            Observation::of_scene(&scene, &mesh).map_err(|msg| Error::data(&settings.path, msg))
        })
        .transpose()?;
    let gt = GroundTruth::new(
        &mesh,
        options,
        Some(MaskCulling::new(&scene, DEFAULT_DILATION)),
        observed,
    );
    if let Some(o) = &gt.observed {
        println!("{}", observed_summary(o));
    }
    Ok(gt)
}

/// The run's configuration: RUN/config.toml on resume, else --config or IDR's settings; with
/// the flags that override it.
fn run_config(args: &TrainArgs) -> idr::Result<RunConfig> {
    let mut config = match (&args.config, args.resume) {
        (_, true) => read_run_config(&args.out)?,
        (Some(path), false) => RunConfig::load(path)?,
        (None, false) => RunConfig::default(),
    };
    if let Some(steps) = args.steps {
        config.train.steps = steps;
    }
    if let Some(lr) = args.camera_lr {
        config.train.camera_learning_rate = lr;
    }
    if args.no_adapt {
        config.adapt = AdaptConfig::none();
    }
    if args.auto_cameras {
        config.adapt.auto_cameras = true;
    }
    match (args.renderer, args.resume) {
        (Some(_), true) => {
            println!("note: --renderer is ignored on resume: the run continues with RUN/config.toml's renderer")
        }
        (Some(kind), false) => config.renderer.kind = kind,
        (None, _) => {}
    }
    config.validate().map_err(Error::Invalid)?;
    if (args.init_cameras.is_some() || args.camera_noise.is_some()) && !config.train.train_cameras {
        println!("note: --init-cameras/--camera-noise: camera refinement on (train.train_cameras = true)");
        config.train.train_cameras = true;
    }
    Ok(config)
}

/// Camera refinement's start: the reference poses (of --cameras when the scene was read from
/// --init-cameras, else the scene's own) and, with --camera-noise on a new run, the scene's
/// poses perturbed.
fn camera_refinement(
    args: &TrainArgs,
    scene: &mut Scene,
    load: &LoadOptions,
    config: &RunConfig,
) -> idr::Result<(Vec<Pose>, CameraReference)> {
    let reference = match &args.init_cameras {
        Some(_) => reference_poses(scene, load, args.cameras.clone())?,
        None => scene.views.iter().map(|v| v.camera.pose).collect(),
    };
    if let (Some((degrees, shift)), false) = (args.camera_noise, args.resume) {
        perturb_views(scene, degrees, shift, config.train.seed);
    }
    let file = |p: Option<&PathBuf>| {
        p.map_or("the layout's camera file".into(), |p| {
            p.display().to_string()
        })
    };
    println!(
        "camera refinement: initial poses from {}{}, pose errors against {}",
        file(args.init_cameras.as_ref().or(args.cameras.as_ref())),
        args.camera_noise.map_or(String::new(), |(r, t)| format!(
            " perturbed by {r}° and {t}"
        )),
        file(args.cameras.as_ref()),
    );
    Ok((
        reference,
        CameraReference {
            cameras: args.cameras.clone(),
        },
    ))
}

/// What the run trains on and which loss terms it uses (saying when the scene leaves one out).
fn describe(args: &TrainArgs, config: &RunConfig, scene: &Scene) {
    let switches = loss_switches(config, scene);
    let (renderer, _) = renderer_for(config, scene);
    if renderer == RendererKind::Volume && scene.has_masks() {
        println!("note: the volume renderer uses no mask loss: the scene's masks are not used");
    }
    if config.loss.mask && !scene.has_masks() && renderer == RendererKind::Surface {
        eprintln!("note: the scene has no masks: the mask loss is off (rgb loss on the network's own hits)");
    }
    let (w, h) = (scene.views[0].image.width, scene.views[0].image.height);
    println!(
        "training {} views of {w}x{h} from {} ({}): sdf {:?}, appearance {:?} ({:?}), {} rays/step, {} steps; losses: {}",
        scene.views.len(),
        args.data.display(),
        scene.camera_file.display(),
        config.sdf.hidden,
        config.appearance.hidden,
        config.appearance.mode,
        switches.rays_per_step(config),
        config.train.steps,
        LossTerm::ALL
            .iter()
            .filter(|t| switches.uses(**t))
            .map(|t| t.name())
            .collect::<Vec<_>>()
            .join(" + ")
    );
}

/// A flag that Ctrl-C sets (training then ends cleanly after the current step).
fn stop_on_ctrl_c() -> Arc<AtomicBool> {
    let stop = Arc::new(AtomicBool::new(false));
    let flag = stop.clone();
    // A second handler cannot be set in one process; failing to set one only loses Ctrl-C.
    if let Err(e) = ctrlc::set_handler(move || flag.store(true, Ordering::Relaxed)) {
        eprintln!("warning: Ctrl-C will not stop training cleanly: {e}");
    }
    stop
}
