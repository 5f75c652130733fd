//! The `idr` command line: parses the flags and hands each subcommand to its module in
//! `src/cli/` (one file per command).

mod cli;

use std::process::ExitCode;

use clap::{Parser, Subcommand};

use cli::bench::BenchCommand;
use cli::demo::DemoArgs;
use cli::eval::EvalArgs;
use cli::extract::ExtractArgs;
use cli::fit::FitArgs;
use cli::import::ImportCommand;
use cli::render::{RenderArgs, SwapArgs};
use cli::spectrum::SpectrumArgs;
use cli::synth::SynthArgs;
use cli::train::TrainArgs;
use cli::watch::WatchArgs;
use cli::SceneArgs;

/// mimalloc instead of glibc's malloc: the derivative renderer's sparse dual numbers allocate
/// a small vector per arithmetic operation, from both threads, and spent ~40% of `idr bench fit`
/// in glibc's malloc/free.
#[global_allocator]
static ALLOCATOR: mimalloc::MiMalloc = mimalloc::MiMalloc;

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
    /// Seed 000's MAP surface from posed images: a sphere sized to the masks (or a given mesh)
    /// fitted coarse to fine by Gauss-Newton + conjugate gradient with the exact renderer and the
    /// fractal wavelet prior, optional light calibration, and the posterior σ per vertex.
    #[command(
        after_help = "Example:\n  idr synth --shape asteroid --levels 4 --views 12 --res 96x72 --albedo constant --out ast\n  \
                            idr fit --data ast --levels 2..4 --gt ast/gt_mesh.ply --out ast_fit"
    )]
    Fit(FitArgs),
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
    /// Writes another tool's cameras and photographs as an IDR scene (image/, mask/,
    /// cameras.npz) that every command reads.
    #[command(
        subcommand,
        after_help = "Example:\n  idr import colmap colmap/sparse/0 --images colmap/images --masks colmap/masks --out scene"
    )]
    Import(ImportCommand),
    /// Follows a training run: prints RUN/eval.csv's rows as they arrive and redraws
    /// RUN/eval.png, until the run has evaluated its last step.
    #[command(after_help = "Example:\n  idr watch runs/scan65 --interval 30")]
    Watch(WatchArgs),
    /// Times the hot paths and prints what it measured.
    #[command(
        subcommand,
        after_help = "Examples:\n  idr bench load ../shared/data/dtu_scan65\n  idr bench wavelet --levels 7"
    )]
    Bench(BenchCommand),
}

fn run(cli: Cli) -> idr::Result<()> {
    match cli.command {
        Command::Inspect(args) => cli::inspect::run(args),
        Command::Spectrum(args) => cli::spectrum::run(args),
        Command::Synth(args) => cli::synth::run(args),
        Command::Eval(args) => cli::eval::run(args),
        Command::Fit(args) => cli::fit::run(args),
        Command::Train(args) => cli::train::run(args),
        Command::Extract(args) => cli::extract::run(args),
        Command::Demo(args) => cli::demo::run(args),
        Command::Render(args) => cli::render::render(args),
        Command::Swap(args) => cli::render::swap(args),
        Command::Import(command) => cli::import::run(command),
        Command::Watch(args) => cli::watch::run(args),
        Command::Bench(command) => cli::bench::run(command),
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
