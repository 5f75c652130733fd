//! The `idr` command line: one subcommand per job.

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;

use clap::{Args, Parser, Subcommand};

use idr::data::{inspect::inspect, load_scene, Background, Format, LoadOptions};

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
