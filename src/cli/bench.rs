//! `idr bench …`: timed runs of the hot paths ([`idr::bench`]), printed.

use std::path::PathBuf;

use clap::Subcommand;
use idr::config::RunConfig;
use idr::data::load_scene;
use idr::Error;

use super::{training_device, SceneArgs};

#[derive(Subcommand)]
pub enum BenchCommand {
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

pub fn run(command: BenchCommand) -> idr::Result<()> {
    let report = match command {
        BenchCommand::Load { scene, repeats } => {
            idr::bench::bench_load(&scene.dataset, &scene.options(), repeats)?
        }
        BenchCommand::Chamfer => idr::bench::bench_chamfer(),
        BenchCommand::Render { repeats } => idr::bench::bench_render(repeats),
        BenchCommand::Step {
            scene,
            config,
            steps,
            pixels,
        } => {
            let mut config = match config {
                Some(path) => RunConfig::load(&path)?,
                None => RunConfig::default(),
            };
            if let Some(p) = pixels {
                config.train.pixels_per_step = p;
                config.validate().map_err(Error::Invalid)?;
            }
            let scene = load_scene(&scene.dataset, &scene.options())?;
            idr::bench::bench_step(&scene, &config, steps, &training_device()?)
        }
        BenchCommand::Wavelet { levels, repeats } => {
            if levels == 0 || levels > 9 {
                return Err(Error::Invalid("--levels must be between 1 and 9".into()));
            }
            idr::bench::bench_wavelet(levels, repeats)
        }
    };
    println!("{report}");
    Ok(())
}
