//! The `idr` command line: one subcommand per job.

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;

use clap::{Args, Parser, Subcommand};
use glam::DVec3;

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

use glam::DMat4;
use idr::camera_path::{camera_path, PathKind};
use idr::config::RunConfig;
use idr::data::writer::ensure_writable_dir;
use idr::data::writer::write_idr_scene;
use idr::data::{inspect::inspect, load_scene, Background, Format, LoadOptions};
use idr::eval::chamfer::{chamfer, cull_by_masks, evaluation_points, ChamferOptions};
use idr::eval::run_eval::{
    extract_surface, load_run, mean_of, read_eval_csv, view_metrics, LoadedRun,
};
use idr::field::device::cpu_device;
use idr::field::inference::SdfInference;
use idr::mesh::fractal::{fractal_surface, FractalShape};
use idr::mesh::measure::bounding_sphere;
use idr::mesh::ply::{write_ply, PlyEncoding};
use idr::mesh::prior::FractalPrior;
use idr::mesh::read_mesh;
use idr::mesh::remesh::{remesh, Projection, Remeshed};
use idr::mesh::shapes;
use idr::mesh::spectrum::{spectrum, LevelSpectrum};
use idr::mesh::spectrum_report::{format_table, plot_spectra};
use idr::plot::plot_eval_curves;
use idr::raster::Light;
use idr::render::{check_swap, render_view, surface_colours, write_rendered};
use idr::synth::{synthesize, write_synth_scene, AlbedoPattern, CameraLayout, SynthSettings};
use idr::synth_sdf::{raycast_scene, AnalyticShape, RaycastSettings};
use idr::train::cameras::{matching_poses, perturbed_poses};
use idr::train::run::{read_run_config, CameraReference, RunStart};
use idr::train::trainer::{loss_switches, train, TrainOptions};
use idr::Error;

#[derive(Parser)]
#[command(
    name = "idr",
    version,
    about = "Multiview neural surface reconstruction (IDR) and Bayesian surface tools",
    long_about = "Reconstructs a watertight surface and its appearance from posed photographs with \
                  foreground masks (IDR, Yariv et al. 2020), and measures surfaces.",
    after_help = "Example:\n  idr inspect ../shared/data/dtu_scan65 --cameras cameras_sphere.npz"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Summarise a dataset: layout, views, resolution, masks, cameras, and what looks wrong.
    #[command(after_help = "Examples:\n  idr inspect ../shared/data/dtu_scan65\n  \
                            idr inspect ../shared/data/dtu_scan65 --cameras cameras_linear_init.npz --downscale 2\n  \
                            idr inspect ../shared/data/nerf_synthetic_lego --background white")]
    Inspect(SceneArgs),
    /// Wavelet detail spectrum of a closed genus-0 mesh (remeshed semi-regularly first): per
    /// level mean |normal detail| against scale, the fitted Hurst exponent, a PNG plot, and with
    /// --against the per-level ratio to a reference and the scale where detail is lost.
    #[command(
        after_help = "Examples:\n  idr spectrum ../shared/data/meshes/keenan_crane_spot/spot_triangulated.obj --plot spot.png\n  \
                            idr spectrum run/mesh.ply --against gt_mesh.ply --levels 6"
    )]
    Spectrum(SpectrumArgs),
    /// Makes a synthetic surface. For now: fractal asteroids and terrains sampled from the
    /// scale-invariant Gaussian prior on mesh wavelets, written as DIR/gt_mesh.ply.
    #[command(
        after_help = "Example:\n  idr synth --shape asteroid --hurst 0.8 --sigma 0.05 --levels 6 --seed 1 --out asteroid"
    )]
    Synth(SynthArgs),
    /// Chamfer distance of a mesh against a ground-truth mesh or point cloud, in the DTU
    /// protocol (sample at density d, thin to one point per d-ball, means of distances below
    /// max-dist), optionally culled by a scene's masks; prints and writes eval.json.
    #[command(after_help = "Example:\n  idr synth --shape torus --out torus\n  \
                            idr eval torus/gt_mesh.ply --gt torus/gt_points.ply --density 0.01 --max-dist 1 --data torus")]
    Eval(EvalArgs),
    /// Trains an IDR model (SDF + appearance networks) on posed images with masks and writes
    /// the run folder: config.toml, run.json, log.csv, checkpoints/, renders/.
    #[command(
        after_help = "Examples:\n  idr train --data ../shared/data/dtu_scan65 --downscale 4 --config configs/cpu.toml --out runs/scan65 --time-limit 1800\n  \
                            idr train --data ../shared/data/dtu_scan65 --out runs/scan65 --resume"
    )]
    Train(TrainArgs),
    /// Extracts a trained run's surface as a mesh (world coordinates): SDF on a grid in
    /// parallel chunks, marching cubes, largest component.
    #[command(
        after_help = "Example:\n  idr extract runs/scan65 --resolution 512 --color --out runs/scan65/mesh.ply"
    )]
    Extract(ExtractArgs),
    /// Generates a small synthetic scene (a ray-cast torus, 24 views at 96x72), trains on it for
    /// a few minutes with configs/demo.toml, and leaves the mesh, renders, logs and the
    /// error-against-time record in DIR/run.
    #[command(after_help = "Example:\n  idr demo --out demo --time-limit 180")]
    Demo(DemoArgs),
    /// Renders a trained run: rgb, normals (PNG + EXR), depth (EXR) and mask of training views
    /// or of a novel-view path (orbit, or a spline through chosen views).
    #[command(
        after_help = "Examples:\n  idr render runs/scan65 --views 0,12,24 --out renders\n  \
                            idr render runs/scan65 --views 0,8,16,24 --path spline --frames 90 --out video"
    )]
    Render(RenderArgs),
    /// Renders one run's geometry with another run's appearance network (IDR's disentanglement),
    /// over the geometry run's views or a novel path.
    #[command(
        after_help = "Example:\n  idr swap --geometry runs/a --appearance runs/b --path orbit --frames 60 --out swap"
    )]
    Swap(SwapArgs),
    /// Times the hot paths and prints what it measured.
    #[command(
        subcommand,
        after_help = "Examples:\n  idr bench load ../shared/data/dtu_scan65\n  idr bench wavelet --levels 7"
    )]
    Bench(BenchCommand),
}

#[derive(Args)]
struct EvalArgs {
    /// Predicted mesh (.ply or .obj, world coordinates), or a run folder of `idr train`
    /// (its surface is extracted and its views rendered for PSNR and mask IoU). With --curve:
    /// the run folders whose error-against-time curves to draw.
    #[arg(required = true, num_args = 1..)]
    inputs: Vec<PathBuf>,
    /// Ground truth: a mesh (sampled like the prediction) or a point cloud (used as is).
    #[arg(long)]
    gt: Option<PathBuf>,
    /// Draw RUN/eval.csv of each run (PSNR, mask IoU, Chamfer against seconds) into one PNG
    /// (--out, default curves.png).
    #[arg(long)]
    curve: bool,
    /// For a run: which views to render (`all` or `train`, or a comma list of indices); default every
    /// 8th.
    #[arg(long)]
    views: Option<String>,
    /// For a run: grid resolution of the extraction.
    #[arg(long, default_value_t = 256)]
    resolution: usize,
    /// For a run: the camera file (in the run's scene folder, or a path) to measure its poses
    /// against (default: the reference of a run that refined its cameras).
    #[arg(long)]
    cameras_ref: Option<PathBuf>,
    /// Scene whose masks cull the predicted points (a point seen outside a dilated mask is dropped).
    #[arg(long)]
    data: Option<PathBuf>,
    /// Camera file of --data.
    #[arg(long)]
    cameras: Option<PathBuf>,
    /// Mask dilation for culling, pixels.
    #[arg(long, default_value_t = 12)]
    dilation: u32,
    /// Sampling density and thinning radius d (world units; DTU: 0.2 mm).
    #[arg(long, default_value_t = 0.2)]
    density: f64,
    /// Distances at or above this are left out of the means (DTU: 20 mm).
    #[arg(long, default_value_t = 20.0)]
    max_dist: f64,
    /// Where to write the JSON result (or the PNG with --curve).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Replace an existing result file.
    #[arg(long)]
    overwrite: bool,
}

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
struct TrainArgs {
    /// Scene folder (IDR/DTU, NeuS or NeRF-synthetic layout).
    #[arg(long)]
    data: PathBuf,
    /// Camera file, relative to the scene folder or absolute. With camera refinement: the
    /// reference the pose errors are measured against.
    #[arg(long)]
    cameras: Option<PathBuf>,
    /// Refine the cameras (train.train_cameras = true) starting from this camera file's poses
    /// and intrinsics, e.g. cameras_linear_init.npz.
    #[arg(long)]
    init_cameras: Option<PathBuf>,
    /// Refine the cameras starting from the given ones perturbed: each rotated by ROT_DEG
    /// degrees about a random axis and its centre moved by TRANS (normalised units, object
    /// sphere radius 1) in a random direction, seeded by train.seed.
    #[arg(long, value_name = "ROT_DEG,TRANS", value_parser = parse_camera_noise)]
    camera_noise: Option<(f64, f64)>,
    /// Adam learning rate of the poses (sets train.camera_learning_rate; IDR: 1e-4 over its
    /// 2000 epochs, short runs need more).
    #[arg(long)]
    camera_lr: Option<f64>,
    /// Integer downscaling of images, masks and intrinsics.
    #[arg(long, default_value_t = 1)]
    downscale: u32,
    /// Background that transparent (RGBA) pixels are composited onto.
    #[arg(long, value_enum, default_value_t = Background::Black)]
    background: Background,
    /// Run configuration (TOML; keys left out keep IDR's settings). Ignored with --resume,
    /// which uses RUN/config.toml.
    #[arg(long)]
    config: Option<PathBuf>,
    /// Run folder.
    #[arg(long)]
    out: PathBuf,
    /// Length of training (sets train.steps; the schedules scale with it).
    #[arg(long)]
    steps: Option<usize>,
    /// Stop cleanly after this many seconds.
    #[arg(long)]
    time_limit: Option<f64>,
    /// Replace a previous run in --out.
    #[arg(long, conflicts_with = "resume")]
    overwrite: bool,
    /// Continue the run in --out from its newest checkpoint.
    #[arg(long)]
    resume: bool,
    /// No progress bar.
    #[arg(long)]
    quiet: bool,
    /// Ground truth (mesh or point cloud, world coordinates) for the Chamfer column of
    /// RUN/eval.csv.
    #[arg(long)]
    gt: Option<PathBuf>,
    /// Chamfer sampling density for --gt (world units; DTU: 0.2 mm).
    #[arg(long, default_value_t = 0.2)]
    gt_density: f64,
    /// Chamfer distance cut-off for --gt (DTU: 20 mm).
    #[arg(long, default_value_t = 20.0)]
    gt_max_dist: f64,
}

/// Extracts the surface of a trained run.
#[derive(Args)]
struct ExtractArgs {
    /// Run folder of `idr train`.
    run: PathBuf,
    /// Grid points per axis over the bounding cube.
    #[arg(long, default_value_t = 512)]
    resolution: usize,
    /// Vertex colours from the appearance network (view direction = −normal).
    #[arg(long)]
    color: bool,
    /// Keep every component (default: the largest only).
    #[arg(long)]
    all_components: bool,
    /// Output mesh (.ply).
    #[arg(long)]
    out: PathBuf,
    #[arg(long)]
    overwrite: bool,
}

/// Which cameras to render.
#[derive(Args)]
struct FrameArgs {
    /// Views: `train` or `all` (every view of the run's scene) or a comma list of indices; with
    /// --path, the key views of the path.
    #[arg(long, default_value = "train")]
    views: String,
    /// A novel-view path through/around the chosen views instead of the views themselves.
    #[arg(long, value_enum)]
    path: Option<PathKind>,
    /// Frames of the path.
    #[arg(long, default_value_t = 60)]
    frames: usize,
    /// Integer downscaling of the run's image size.
    #[arg(long, default_value_t = 1)]
    downscale: u32,
    /// Output folder.
    #[arg(long)]
    out: PathBuf,
    /// Replace the contents of a non-empty --out.
    #[arg(long)]
    overwrite: bool,
}

#[derive(Args)]
struct RenderArgs {
    /// Run folder of `idr train`.
    run: PathBuf,
    #[command(flatten)]
    frames: FrameArgs,
}

#[derive(Args)]
struct SwapArgs {
    /// Run whose geometry (SDF network and its feature) and cameras are used.
    #[arg(long)]
    geometry: PathBuf,
    /// Run whose appearance network shades it.
    #[arg(long)]
    appearance: PathBuf,
    #[command(flatten)]
    frames: FrameArgs,
}

#[derive(Args)]
struct DemoArgs {
    /// Folder for the generated scene (DIR/scene) and the run (DIR/run).
    #[arg(long, default_value = "demo")]
    out: PathBuf,
    /// Training time, seconds.
    #[arg(long, default_value_t = 180.0)]
    time_limit: f64,
    /// Replace a previous demo in --out.
    #[arg(long)]
    overwrite: bool,
}

#[derive(Subcommand)]
enum BenchCommand {
    /// Loading a scene (PNG decode in parallel, masks, camera decomposition).
    Load {
        #[command(flatten)]
        scene: SceneArgs,
        #[arg(long, default_value_t = 3)]
        repeats: usize,
    },
    /// Chamfer distance of 10^6 against 10^6 points.
    Chamfer,
    /// The analytic renderer: a 20k-triangle asteroid at 400x300, with and without shadows.
    Render {
        #[arg(long, default_value_t = 3)]
        repeats: usize,
    },
    /// Training steps (tracing, forward, backward, Adam) on a scene with a config: seconds per
    /// step and peak memory.
    Step {
        #[command(flatten)]
        scene: SceneArgs,
        /// Run configuration (default: IDR's settings).
        #[arg(long)]
        config: Option<PathBuf>,
        /// Timed steps (after one warm-up step).
        #[arg(long, default_value_t = 5)]
        steps: usize,
        /// Pixels per step (default: the config's).
        #[arg(long)]
        pixels: Option<usize>,
    },
    /// Subdivision, wavelet transform and spectrum of an icosphere.
    Wavelet {
        #[arg(long, default_value_t = 7)]
        levels: usize,
        #[arg(long, default_value_t = 5)]
        repeats: usize,
    },
}

#[derive(Args)]
struct SpectrumArgs {
    /// Mesh (.ply or .obj): closed, one component, genus 0.
    mesh: PathBuf,
    /// Reference mesh (e.g. the ground truth) to compare level by level.
    #[arg(long)]
    against: Option<PathBuf>,
    /// Subdivision levels of the semi-regular remesh.
    #[arg(long, default_value_t = 6)]
    levels: usize,
    /// How the subdivided sphere is put onto the mesh.
    #[arg(long, value_enum, default_value_t = Projection::Auto)]
    projection: Projection,
    /// Keep OBJ vertices split along UV seams (by default they are merged to close the mesh).
    #[arg(long)]
    keep_seams: bool,
    /// Where to write the log-log plot.
    #[arg(long, default_value = "spectrum.png")]
    plot: PathBuf,
    /// Replace an existing plot file.
    #[arg(long)]
    overwrite: bool,
}

/// Built-in shapes for `idr synth`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
enum SynthShape {
    Sphere,
    Torus,
    Box,
    /// Fractal asteroid sampled from the wavelet prior (--hurst, --sigma, --levels).
    Asteroid,
    /// Fractal terrain (height field over a square) sampled from the wavelet prior.
    Terrain,
}

#[derive(Args)]
struct SynthArgs {
    /// Built-in shape to render.
    #[arg(
        long,
        value_enum,
        required_unless_present = "mesh",
        conflicts_with = "mesh"
    )]
    shape: Option<SynthShape>,
    /// Mesh to render instead (.ply or .obj; OBJ seams are merged), in its own coordinates.
    #[arg(long)]
    mesh: Option<PathBuf>,
    /// Number of views.
    #[arg(long, default_value_t = 49)]
    views: usize,
    /// Camera layout.
    #[arg(long, value_enum, default_value_t = CameraLayout::Dtu)]
    layout: CameraLayout,
    /// Image size WIDTHxHEIGHT.
    #[arg(long, default_value = "400x300", value_parser = parse_resolution)]
    res: (u32, u32),
    /// Per-vertex albedo pattern.
    #[arg(long, value_enum, default_value_t = AlbedoPattern::Waves)]
    albedo: AlbedoPattern,
    /// Direction towards the light, X,Y,Z (world, z up).
    #[arg(long, default_value = "0.3,-0.5,0.8", value_parser = parse_vec3)]
    light: DVec3,
    #[arg(long, default_value_t = 0.3)]
    ambient: f64,
    #[arg(long, default_value_t = 0.7)]
    direct: f64,
    /// Render without cast shadows.
    #[arg(long)]
    no_shadows: bool,
    /// Gaussian PSF standard deviation in pixels (0 = none).
    #[arg(long, default_value_t = 0.0)]
    psf: f64,
    /// Gaussian noise standard deviation on [0, 1] intensities (0 = none).
    #[arg(long, default_value_t = 0.0)]
    noise: f64,
    /// Hurst exponent H of the fractal prior (asteroid, terrain; 0 < H < 1, rougher as H falls).
    #[arg(long, default_value_t = 0.8)]
    hurst: f64,
    /// Roughness sigma: standard deviation of the normal details at local scale 1.
    #[arg(long, default_value_t = 0.05)]
    sigma: f64,
    /// Parallel (tangential) detail, relative to the local scale.
    #[arg(long, default_value_t = 0.0)]
    tau: f64,
    /// Subdivision levels of the fractal shapes.
    #[arg(long, default_value_t = 6)]
    levels: usize,
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Write only DIR/gt_mesh.ply (no rendering).
    #[arg(long)]
    mesh_only: bool,
    /// Output folder.
    #[arg(long)]
    out: PathBuf,
    /// Write into a non-empty output folder.
    #[arg(long)]
    overwrite: bool,
}

fn parse_resolution(s: &str) -> Result<(u32, u32), String> {
    let (w, h) = s
        .split_once('x')
        .ok_or_else(|| format!("expected WIDTHxHEIGHT, got `{s}`"))?;
    let parse = |v: &str| {
        v.trim()
            .parse::<u32>()
            .ok()
            .filter(|&n| n > 0)
            .ok_or_else(|| format!("bad image size `{s}`"))
    };
    Ok((parse(w)?, parse(h)?))
}

fn parse_vec3(s: &str) -> Result<DVec3, String> {
    let v: Vec<f64> = s
        .split(',')
        .map(|t| t.trim().parse::<f64>())
        .collect::<Result<_, _>>()
        .map_err(|_| format!("expected X,Y,Z, got `{s}`"))?;
    match v.as_slice() {
        [x, y, z] if (x * x + y * y + z * z) > 0.0 => Ok(DVec3::new(*x, *y, *z)),
        _ => Err(format!("expected a non-zero X,Y,Z, got `{s}`")),
    }
}

/// How to read a scene (shared by every subcommand that reads one).
#[derive(Args)]
struct SceneArgs {
    /// Scene folder (IDR/DTU, NeuS or NeRF-synthetic layout).
    dataset: PathBuf,
    /// Camera file inside the folder (or a path): cameras.npz, cameras_sphere.npz,
    /// cameras_linear_init.npz, or a transforms_*.json.
    #[arg(long)]
    cameras: Option<PathBuf>,
    /// Layout; detected from the files when left out.
    #[arg(long, value_enum)]
    format: Option<Format>,
    /// Integer downscaling of images, masks and intrinsics.
    #[arg(long, default_value_t = 1)]
    downscale: u32,
    /// Background that transparent (RGBA) pixels are composited onto.
    #[arg(long, value_enum, default_value_t = Background::Black)]
    background: Background,
}

impl SceneArgs {
    fn options(&self) -> LoadOptions {
        LoadOptions {
            format: self.format,
            cameras: self.cameras.clone(),
            downscale: self.downscale,
            background: self.background,
        }
    }
}

/// Reads and remeshes a mesh for its spectrum, warning about folds.
fn remeshed_spectrum(
    path: &std::path::Path,
    args: &SpectrumArgs,
) -> idr::Result<Vec<LevelSpectrum>> {
    let mesh = read_mesh(path, !args.keep_seams)?;
    let Remeshed {
        mesh: srm,
        positions,
        projection,
        folded_faces,
    } = remesh(&mesh, args.levels, args.projection).map_err(|msg| Error::data(path, msg))?;
    println!(
        "{}: {} vertices, {} faces; remeshed to level {} by {:?} projection ({} vertices)",
        path.display(),
        mesh.positions.len(),
        mesh.faces.len(),
        args.levels,
        projection,
        positions.len()
    );
    if folded_faces > 0 {
        eprintln!("warning: {}: the remesh folds {folded_faces} triangles; finer levels are less reliable", path.display());
    }
    Ok(spectrum(&srm, &positions))
}

fn train_command(args: TrainArgs) -> idr::Result<()> {
    let load = LoadOptions {
        format: None,
        cameras: args.init_cameras.clone().or(args.cameras.clone()),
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
    config.validate().map_err(Error::Invalid)?;
    if (args.init_cameras.is_some() || args.camera_noise.is_some()) && !config.train.train_cameras {
        println!("note: --init-cameras/--camera-noise: camera refinement on (train.train_cameras = true)");
        config.train.train_cameras = true;
    }
    let mut scene = load_scene(&args.data, &load)?;
    for w in &scene.warnings {
        eprintln!("warning: {w}");
    }
    let (reference_poses, camera_reference) = if config.train.train_cameras {
        let reference = match &args.init_cameras {
            Some(_) => matching_poses(
                &scene,
                &load_scene(
                    &args.data,
                    &LoadOptions {
                        cameras: args.cameras.clone(),
                        ..load.clone()
                    },
                )?,
            )?,
            None => scene.views.iter().map(|v| v.camera.pose).collect(),
        };
        if let (Some((degrees, shift)), false) = (args.camera_noise, args.resume) {
            let poses: Vec<_> = scene.views.iter().map(|v| v.camera.pose).collect();
            let noisy = perturbed_poses(&poses, degrees, shift, config.train.seed);
            for (view, pose) in scene.views.iter_mut().zip(noisy) {
                view.camera.pose = pose;
            }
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
        (
            Some(reference),
            Some(CameraReference {
                cameras: args.cameras.clone(),
            }),
        )
    } else {
        (None, None)
    };
    let switches = loss_switches(&config, &scene);
    if config.loss.mask && !switches.mask {
        eprintln!("note: the scene has no masks: the mask loss is off (rgb loss on the network's own hits)");
    }
    let (w, h) = (scene.views[0].image.width, scene.views[0].image.height);
    println!(
        "training {} views of {w}x{h} from {}: sdf {:?}, appearance {:?} ({:?}), {} px/step, {} steps; losses: {}",
        scene.views.len(),
        args.data.display(),
        config.sdf.hidden,
        config.appearance.hidden,
        config.appearance.mode,
        config.train.pixels_per_step,
        config.train.steps,
        [("rgb", switches.rgb), ("mask", switches.mask), ("eikonal", switches.eikonal)]
            .iter()
            .filter(|(_, on)| *on)
            .map(|(n, _)| *n)
            .collect::<Vec<_>>()
            .join(" + ")
    );
    let stop = Arc::new(AtomicBool::new(false));
    let flag = stop.clone();
    // A second handler cannot be set in one process; failing to set one only loses Ctrl-C.
    if let Err(e) = ctrlc::set_handler(move || flag.store(true, Ordering::Relaxed)) {
        eprintln!("warning: Ctrl-C will not stop training cleanly: {e}");
    }
    let gt = match &args.gt {
        Some(path) => {
            let chamfer_options = ChamferOptions {
                density: args.gt_density,
                max_dist: args.gt_max_dist,
                seed: 0,
            };
            let mesh = read_mesh(path, true)?;
            Some((evaluation_points(&mesh, &chamfer_options), chamfer_options))
        }
        None => None,
    };
    let options = TrainOptions {
        time_limit: args.time_limit,
        stop,
        progress_bar: !args.quiet,
        gt,
        reference_poses,
        camera_reference,
    };
    let device = training_device()?;
    let summary = train(&scene, &load, &config, &args.out, start, &options, &device)?;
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

/// Chamfer of a mesh against a GT file in the DTU protocol, culled by `data`'s masks if given;
/// prints the figures and returns them as JSON.
fn chamfer_report(
    predicted: &idr::mesh::TriMesh,
    gt: &std::path::Path,
    args: &EvalArgs,
) -> idr::Result<serde_json::Value> {
    let options = ChamferOptions {
        density: args.density,
        max_dist: args.max_dist,
        seed: 0,
    };
    let reference = read_mesh(gt, true)?;
    let mut points = evaluation_points(predicted, &options);
    let sampled = points.len();
    if let Some(dir) = &args.data {
        let scene = load_scene(
            dir,
            &LoadOptions {
                cameras: args.cameras.clone(),
                ..Default::default()
            },
        )?;
        if !scene.has_masks() {
            eprintln!("warning: {} has no masks: no culling", dir.display());
        }
        points = cull_by_masks(&points, &scene, args.dilation);
    }
    let gt_points = evaluation_points(&reference, &options);
    let result = chamfer(&points, &gt_points, args.max_dist);
    let radius = bounding_sphere(&gt_points).radius;
    let percent = |v: Option<f64>| v.filter(|_| radius > 0.0).map(|v| 100.0 * v / radius);
    let fmt = |v: Option<f64>| {
        v.map_or_else(
            || "n/a (no distance below max-dist)".to_string(),
            |v| format!("{v:.4}"),
        )
    };
    println!(
        "predicted points {} (of {sampled} after thinning{}), reference points {}",
        points.len(),
        if args.data.is_some() {
            " and culling"
        } else {
            ""
        },
        gt_points.len()
    );
    println!("accuracy      {}", fmt(result.accuracy));
    println!("completeness  {}", fmt(result.completeness));
    println!(
        "overall       {}  ({} % of the reference's bounding radius {radius:.4})",
        fmt(result.overall),
        fmt(percent(result.overall))
    );
    Ok(serde_json::json!({
        "gt": gt.display().to_string(),
        "density": args.density,
        "max_dist": args.max_dist,
        "culled_by": args.data.as_ref().map(|d| d.display().to_string()),
        "chamfer": result,
        "overall_percent_of_radius": percent(result.overall),
    }))
}

fn eval_command(args: EvalArgs) -> idr::Result<()> {
    let start = Instant::now();
    if args.curve {
        let out = args
            .out
            .clone()
            .unwrap_or_else(|| PathBuf::from("curves.png"));
        refuse_existing_file(&out, args.overwrite)?;
        let mut runs = Vec::new();
        for run in &args.inputs {
            let rows = read_eval_csv(&run.join("eval.csv"))?;
            let name = run.file_name().map_or_else(
                || run.display().to_string(),
                |n| n.to_string_lossy().into_owned(),
            );
            if let Some(last) = rows.last() {
                let opt = |v: Option<f64>| v.map_or("-".into(), |v| format!("{v:.4}"));
                println!(
                    "{name}: {} evaluations; last at {:.0} s (step {}): PSNR {}, mask IoU {}, Chamfer {}",
                    rows.len(),
                    last.seconds,
                    last.step,
                    opt(last.psnr),
                    opt(last.mask_iou),
                    opt(last.chamfer)
                );
            }
            runs.push((name, rows));
        }
        plot_eval_curves(&out, &runs)?;
        println!("written {}", out.display());
        return Ok(());
    }
    let [input] = args.inputs.as_slice() else {
        return Err(Error::Invalid(
            "give one mesh or run folder (several only with --curve)".into(),
        ));
    };
    if !(args.density > 0.0 && args.max_dist > 0.0) {
        return Err(Error::Invalid(
            "--density and --max-dist must be > 0".into(),
        ));
    }
    let is_run = input.join("run.json").is_file();
    let out = args.out.clone().unwrap_or_else(|| {
        if is_run {
            input.join("eval.json")
        } else {
            PathBuf::from("eval.json")
        }
    });
    refuse_existing_file(&out, args.overwrite)?;
    let mut json = serde_json::json!({ "input": input.display().to_string() });
    let mesh = if is_run {
        let device = training_device()?;
        let run = load_run(input, &device)?;
        let scene = run.scene(None)?;
        let views: Vec<usize> = match args.views.as_deref() {
            None => (0..scene.views.len()).step_by(8).collect(),
            Some(spec) => view_indices(spec, scene.views.len())?,
        };
        let metrics = view_metrics(&run.model, &run.config, &scene, &views);
        for m in &metrics {
            let opt = |v: Option<f64>| v.map_or("-".into(), |v| format!("{v:.3}"));
            println!(
                "view {}: PSNR {} dB, mask IoU {}",
                m.view,
                opt(m.psnr),
                opt(m.mask_iou)
            );
        }
        let (psnr, iou) = (
            mean_of(metrics.iter().map(|m| m.psnr)),
            mean_of(metrics.iter().map(|m| m.mask_iou)),
        );
        println!(
            "{} (step {}): mean PSNR {:.3} dB, mean mask IoU {:.4} over {} views",
            run.checkpoint.display(),
            run.state.step,
            psnr.unwrap_or(f64::NAN),
            iou.unwrap_or(f64::NAN),
            metrics.len()
        );
        json["step"] = run.state.step.into();
        json["views"] = serde_json::to_value(&metrics).expect("plain data");
        if let Some(errors) = run_pose_errors(&run, &scene, args.cameras_ref.as_deref())? {
            json["pose_errors"] = serde_json::to_value(&errors).expect("plain data");
        }
        json["psnr"] = psnr.into();
        json["mask_iou"] = iou.into();
        args.gt.as_ref().map(|_| {
            extract_surface(
                &run.model,
                &run.config,
                &scene.scale_mat,
                args.resolution,
                true,
            )
        })
    } else {
        Some(read_mesh(input, true)?)
    };
    match (&args.gt, mesh) {
        (Some(gt), Some(mesh)) => {
            if let serde_json::Value::Object(fields) = chamfer_report(&mesh, gt, &args)? {
                for (key, value) in fields {
                    json[key] = value;
                }
            }
        }
        (None, _) if !is_run => {
            return Err(Error::Invalid("a mesh is evaluated against --gt GT".into()))
        }
        _ => {}
    }
    json["seconds"] = start.elapsed().as_secs_f64().into();
    std::fs::write(
        &out,
        serde_json::to_string_pretty(&json).expect("plain JSON") + "\n",
    )
    .map_err(|e| Error::io(&out, e))?;
    println!(
        "written {}  ({:.2} s)",
        out.display(),
        start.elapsed().as_secs_f64()
    );
    Ok(())
}

/// The pose errors of `run`'s cameras (refined, or the fixed ones it used) against `reference`
/// (a camera file of the run's scene) or the run's own reference; printed per view and overall.
fn run_pose_errors(
    run: &LoadedRun,
    scene: &idr::data::Scene,
    reference: Option<&std::path::Path>,
) -> idr::Result<Option<idr::eval::pose::PoseErrors>> {
    let reference_scene = match reference {
        Some(file) => Some(run.info.load_scene_with_cameras(Some(file.to_path_buf()))?),
        None => run.info.load_reference_scene()?,
    };
    let Some(reference_scene) = reference_scene else {
        return Ok(None);
    };
    let poses: Vec<_> = scene.views.iter().map(|v| v.camera.pose).collect();
    let names: Vec<String> = scene.views.iter().map(|v| v.name.clone()).collect();
    let reference_poses = matching_poses(scene, &reference_scene)?;
    let Some(errors) = idr::eval::pose::pose_errors(&poses, &reference_poses, &names) else {
        eprintln!("warning: no pose errors: the alignment needs 3 or more distinct camera centres");
        return Ok(None);
    };
    for v in &errors.views {
        println!(
            "view {}: rotation error {:.3}°, centre error {:.4}",
            v.view, v.rotation_deg, v.centre_error
        );
    }
    println!(
        "cameras ({}) against {}: {}",
        if run.poses.is_some() {
            "refined"
        } else {
            "fixed"
        },
        reference_scene.camera_file.display(),
        errors.summary()
    );
    Ok(Some(errors))
}

/// The view indices of `--views`: `train` or `all` (every view of `count`), or a comma list of
/// indices below `count`.
fn view_indices(spec: &str, count: usize) -> idr::Result<Vec<usize>> {
    match spec {
        "train" | "all" => Ok((0..count).collect()),
        list => list
            .split(',')
            .map(|v| v.trim().parse::<usize>().ok().filter(|&i| i < count))
            .collect::<Option<Vec<_>>>()
            .ok_or_else(|| {
                Error::Invalid(format!(
                    "--views: expected train, all or indices below {count}, got `{list}`"
                ))
            }),
    }
}

/// Renders the cameras `args` selects of `run`'s scene with `run`'s geometry and `appearance`
/// into `args.out`, printing the time per frame.
fn render_frames(
    run: &LoadedRun,
    appearance: &idr::field::appearance::AppearanceNetwork,
    args: &FrameArgs,
) -> idr::Result<()> {
    if args.downscale == 0 || args.frames == 0 {
        return Err(Error::Invalid(
            "--downscale and --frames must be >= 1".into(),
        ));
    }
    let scene = run.scene(None)?;
    let count = scene.views.len();
    let indices = view_indices(&args.views, count)?;
    if args.path == Some(PathKind::Spline) && indices.len() < 2 {
        return Err(Error::Invalid(
            "--path spline needs at least two --views".into(),
        ));
    }
    ensure_writable_dir(&args.out, args.overwrite)?;
    let (w, h) = (scene.views[0].image.width, scene.views[0].image.height);
    let cameras: Vec<(String, idr::camera::Camera)> = match args.path {
        None => indices
            .iter()
            .map(|&i| (scene.views[i].name.clone(), scene.views[i].camera))
            .collect(),
        Some(kind) => {
            let keys: Vec<_> = indices.iter().map(|&i| scene.views[i].camera).collect();
            camera_path(kind, &keys, args.frames)
                .into_iter()
                .enumerate()
                .map(|(f, c)| (format!("frame_{f:04}"), c))
                .collect()
        }
    };
    let sdf = SdfInference::from_network(&run.model.sdf);
    let start = Instant::now();
    for (name, camera) in &cameras {
        let camera = camera.downscaled(args.downscale);
        let rendered = render_view(
            &sdf,
            appearance,
            &camera,
            (w / args.downscale).max(1),
            (h / args.downscale).max(1),
            &run.config.ray_tracer,
        );
        write_rendered(&args.out, name, &rendered)?;
    }
    let seconds = start.elapsed().as_secs_f64();
    println!(
        "{} frames of {}x{} in {seconds:.2} s ({:.3} s per frame, rendering and writing) -> {}",
        cameras.len(),
        (w / args.downscale).max(1),
        (h / args.downscale).max(1),
        seconds / cameras.len().max(1) as f64,
        args.out.display()
    );
    Ok(())
}

/// Vertex colours of a world-space mesh from a run's appearance network.
fn vertex_colours(run: &LoadedRun, mesh: &idr::mesh::TriMesh, scale_mat: &DMat4) -> Vec<[u8; 3]> {
    let to_normalised = scale_mat.inverse();
    let points: Vec<DVec3> = mesh
        .positions
        .iter()
        .map(|&p| to_normalised.transform_point3(p))
        .collect();
    surface_colours(
        &SdfInference::from_network(&run.model.sdf),
        &run.model.appearance,
        &points,
    )
}

/// The demo's configuration (configs/demo.toml, built into the binary).
const DEMO_CONFIG: &str = include_str!("../configs/demo.toml");

fn demo_command(args: DemoArgs) -> idr::Result<()> {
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
    let start = Instant::now();
    let shape = AnalyticShape::Torus {
        major: 0.5,
        minor: 0.2,
    };
    let settings = RaycastSettings {
        views: 24,
        width: 96,
        height: 72,
        ..RaycastSettings::default()
    };
    let synthetic = raycast_scene(shape, &settings);
    write_idr_scene(
        &scene_dir,
        &synthetic.views,
        &synthetic.scale_mat,
        args.overwrite,
    )?;
    let gt_mesh = shapes::torus(0.5, 0.2, 128, 64);
    write_ply(
        &scene_dir.join("gt_mesh.ply"),
        &gt_mesh,
        PlyEncoding::BinaryLittleEndian,
    )?;
    println!(
        "scene: a torus (R 0.5, r 0.2) ray-cast into {} views of {}x{} in {:.1} s -> {}",
        settings.views,
        settings.width,
        settings.height,
        start.elapsed().as_secs_f64(),
        scene_dir.display()
    );
    let load = LoadOptions::default();
    let scene = load_scene(&scene_dir, &load)?;
    let chamfer_options = ChamferOptions {
        density: 0.01,
        max_dist: 0.5,
        seed: 0,
    };
    let gt_points = evaluation_points(&gt_mesh, &chamfer_options);
    let options = TrainOptions {
        time_limit: Some(args.time_limit),
        progress_bar: true,
        gt: Some((gt_points.clone(), chamfer_options)),
        ..TrainOptions::default()
    };
    let device = training_device()?;
    let start_kind = if run_dir.exists() {
        RunStart::Overwrite
    } else {
        RunStart::Fresh
    };
    println!(
        "training for up to {:.0} s (configs/demo.toml) -> {}",
        args.time_limit,
        run_dir.display()
    );
    let summary = train(
        &scene, &load, &config, &run_dir, start_kind, &options, &device,
    )?;
    let run = load_run(&run_dir, &device)?;
    let mut mesh = extract_surface(&run.model, &run.config, &scene.scale_mat, 128, true);
    mesh.colors = Some(vertex_colours(&run, &mesh, &scene.scale_mat));
    write_ply(
        &run_dir.join("mesh.ply"),
        &mesh,
        PlyEncoding::BinaryLittleEndian,
    )?;
    let points = evaluation_points(&mesh, &chamfer_options);
    let result = chamfer(&points, &gt_points, chamfer_options.max_dist);
    let metrics = view_metrics(
        &run.model,
        &run.config,
        &scene,
        &(0..scene.views.len()).collect::<Vec<_>>(),
    );
    println!(
        "{} steps in {:.0} s; Chamfer {} (normalised units; torus tube radius 0.2), PSNR {:.2} dB, mask IoU {:.3} over the {} training views",
        summary.end_step,
        summary.seconds,
        result.overall.map_or("n/a".into(), |v| format!("{v:.4}")),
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

/// The f32 CPU training device.
fn training_device() -> idr::Result<burn::tensor::Device> {
    cpu_device(burn::tensor::FloatDType::F32).map_err(Error::Invalid)
}

fn refuse_existing_file(path: &std::path::Path, overwrite: bool) -> idr::Result<()> {
    if path.exists() && !overwrite {
        return Err(Error::data(path, "exists; pass --overwrite to replace it"));
    }
    Ok(())
}

fn run(cli: Cli) -> idr::Result<()> {
    match cli.command {
        Command::Inspect(args) => {
            let start = Instant::now();
            let scene = load_scene(&args.dataset, &args.options())?;
            let loaded = start.elapsed();
            print!("{}", inspect(&scene));
            println!("loaded in       {:.2} s", loaded.as_secs_f64());
            Ok(())
        }
        Command::Spectrum(args) => {
            if args.levels == 0 || args.levels > 9 {
                return Err(Error::Invalid("--levels must be between 1 and 9".into()));
            }
            refuse_existing_file(&args.plot, args.overwrite)?;
            let start = Instant::now();
            let test = remeshed_spectrum(&args.mesh, &args)?;
            let reference = args
                .against
                .as_ref()
                .map(|r| remeshed_spectrum(r, &args))
                .transpose()?;
            print!("{}", format_table(&test, reference.as_deref()));
            let name = |p: &std::path::Path| {
                p.file_name()
                    .map_or_else(String::new, |n| n.to_string_lossy().into_owned())
            };
            let test_name = name(&args.mesh);
            let reference_name = args.against.as_deref().map(name).unwrap_or_default();
            let mut curves: Vec<(&str, &[LevelSpectrum])> = vec![(&test_name, &test)];
            if let Some(r) = &reference {
                curves.push((&reference_name, r));
            }
            plot_spectra(&args.plot, &curves)?;
            println!(
                "plot: {}  ({:.2} s)",
                args.plot.display(),
                start.elapsed().as_secs_f64()
            );
            Ok(())
        }
        Command::Bench(BenchCommand::Load { scene, repeats }) => {
            println!(
                "{}",
                idr::bench::bench_load(&scene.dataset, &scene.options(), repeats)?
            );
            Ok(())
        }
        Command::Train(args) => train_command(args),
        Command::Extract(args) => {
            refuse_existing_file(&args.out, args.overwrite)?;
            let device = training_device()?;
            let run = load_run(&args.run, &device)?;
            let start = Instant::now();
            let scale_mat = DMat4::from_cols_array(&run.info.scale_mat);
            let mut mesh = extract_surface(
                &run.model,
                &run.config,
                &scale_mat,
                args.resolution,
                !args.all_components,
            );
            let extracted = start.elapsed().as_secs_f64();
            if mesh.faces.is_empty() {
                return Err(Error::data(
                    &args.run,
                    "the SDF has no zero level set inside the bounding sphere",
                ));
            }
            if args.color {
                mesh.colors = Some(vertex_colours(&run, &mesh, &scale_mat));
            }
            write_ply(&args.out, &mesh, PlyEncoding::BinaryLittleEndian)?;
            println!(
                "{}: step {}, {}^3 grid: {} vertices, {} faces in {extracted:.2} s; written {}",
                run.checkpoint.display(),
                run.state.step,
                args.resolution,
                mesh.positions.len(),
                mesh.faces.len(),
                args.out.display()
            );
            Ok(())
        }
        Command::Demo(args) => demo_command(args),
        Command::Render(args) => {
            let device = training_device()?;
            let run = load_run(&args.run, &device)?;
            render_frames(&run, &run.model.appearance, &args.frames)
        }
        Command::Swap(args) => {
            let device = training_device()?;
            let geometry = load_run(&args.geometry, &device)?;
            let appearance = load_run(&args.appearance, &device)?;
            check_swap(&geometry.config, &appearance.config).map_err(|msg| {
                Error::Invalid(format!(
                    "{} cannot be shaded by {}: {msg}",
                    args.geometry.display(),
                    args.appearance.display()
                ))
            })?;
            render_frames(&geometry, &appearance.model.appearance, &args.frames)
        }
        Command::Bench(BenchCommand::Step {
            scene,
            config,
            steps,
            pixels,
        }) => {
            let mut config = match config {
                Some(path) => RunConfig::load(&path)?,
                None => RunConfig::default(),
            };
            if let Some(p) = pixels {
                config.train.pixels_per_step = p;
                config.validate().map_err(Error::Invalid)?;
            }
            let scene = load_scene(&scene.dataset, &scene.options())?;
            let device = training_device()?;
            println!(
                "{}",
                idr::bench::bench_step(&scene, &config, steps, &device)
            );
            Ok(())
        }
        Command::Bench(BenchCommand::Chamfer) => {
            println!("{}", idr::bench::bench_chamfer());
            Ok(())
        }
        Command::Eval(args) => eval_command(args),
        Command::Bench(BenchCommand::Render { repeats }) => {
            println!("{}", idr::bench::bench_render(repeats));
            Ok(())
        }
        Command::Bench(BenchCommand::Wavelet { levels, repeats }) => {
            if levels == 0 || levels > 9 {
                return Err(Error::Invalid("--levels must be between 1 and 9".into()));
            }
            println!("{}", idr::bench::bench_wavelet(levels, repeats));
            Ok(())
        }
        Command::Synth(args) => {
            if !(args.sigma >= 0.0 && args.tau >= 0.0 && args.hurst.is_finite()) {
                return Err(Error::Invalid(
                    "--sigma and --tau must be >= 0 and --hurst finite".into(),
                ));
            }
            if args.levels > 9 || args.views == 0 {
                return Err(Error::Invalid(
                    "--levels must be at most 9 and --views at least 1".into(),
                ));
            }
            if !(args.psf >= 0.0 && args.noise >= 0.0) {
                return Err(Error::Invalid("--psf and --noise must be >= 0".into()));
            }
            ensure_writable_dir(&args.out, args.overwrite)?;
            let start = Instant::now();
            let prior = FractalPrior {
                hurst: args.hurst,
                sigma: args.sigma,
                tau: args.tau,
            };
            let mesh = match (&args.mesh, args.shape) {
                (Some(path), _) => read_mesh(path, true)?,
                (None, Some(SynthShape::Sphere)) => shapes::sphere(1.0, 5),
                (None, Some(SynthShape::Torus)) => shapes::torus(1.0, 0.4, 96, 48),
                (None, Some(SynthShape::Box)) => shapes::cuboid(DVec3::new(0.8, 0.6, 0.4), 24),
                (None, Some(shape)) => {
                    let fractal = if shape == SynthShape::Asteroid {
                        FractalShape::Asteroid
                    } else {
                        FractalShape::Terrain
                    };
                    let (srm, positions) = fractal_surface(fractal, &prior, args.levels, args.seed);
                    print!("{}", format_table(&spectrum(&srm, &positions), None));
                    srm.mesh(&positions)
                }
                (None, None) => unreachable!("clap requires --shape or --mesh"),
            };
            if args.mesh_only {
                let path = args.out.join("gt_mesh.ply");
                write_ply(&path, &mesh, PlyEncoding::BinaryLittleEndian)?;
                println!(
                    "{} vertices, {} faces -> {}",
                    mesh.positions.len(),
                    mesh.faces.len(),
                    path.display()
                );
                return Ok(());
            }
            let settings = SynthSettings {
                views: args.views,
                layout: args.layout,
                width: args.res.0,
                height: args.res.1,
                albedo: args.albedo,
                light: Light {
                    direction: args.light,
                    ambient: args.ambient,
                    direct: args.direct,
                },
                shadows: !args.no_shadows,
                psf: args.psf,
                noise: args.noise,
                seed: args.seed,
            };
            let scene = synthesize(&mesh, &settings)?;
            write_synth_scene(&args.out, &mesh, &scene, args.seed, true)?;
            let seconds = start.elapsed().as_secs_f64();
            println!(
                "{} views of {}x{} of a {}-triangle mesh -> {} ({:.2} s, {:.3} s per view)",
                args.views,
                args.res.0,
                args.res.1,
                mesh.faces.len(),
                args.out.display(),
                seconds,
                seconds / args.views as f64
            );
            Ok(())
        }
    }
}

fn main() -> ExitCode {
    match run(Cli::parse()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}
