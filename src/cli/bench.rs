//! `idr bench …`: timed runs of the hot paths ([`idr::bench`]), printed.

use std::path::PathBuf;

use clap::Subcommand;
use idr::config::{RendererKind, RunConfig};
use idr::data::load_scene;
use idr::run::folder::{read_run_config, RunInfo};
use idr::train::decisions::{background_model_for, resumed_background_model, run_camera_file};
use idr::Error;

use super::{refuse_existing_file, training_device, SceneArgs};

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
    /// The exact renderer per view, plain and with derivatives, without and with shadows (and
    /// with the camera-pose derivatives), on a fractal asteroid of 20·4^level triangles.
    Raster {
        #[arg(long, default_value_t = 80)]
        width: u32,
        #[arg(long, default_value_t = 60)]
        height: u32,
        /// Subdivision level of the asteroid (5: 20 480 triangles).
        #[arg(long, default_value_t = 5)]
        level: usize,
        #[arg(long, default_value_t = 1)]
        repeats: usize,
    },
    /// Training steps (tracing, forward, backward, Adam) on a scene with a config: seconds per
    /// step, CPU seconds per wall second and peak memory.
    Step {
        #[command(flatten)]
        scene: SceneArgs,
        /// Run configuration (default: with --run the run's own RUN/config.toml, else IDR's
        /// settings).
        #[arg(long)]
        config: Option<PathBuf>,
        /// Timed steps (after one warm-up step).
        #[arg(long, default_value_t = 5)]
        steps: usize,
        /// Pixels per step (default: the config's).
        #[arg(long)]
        pixels: Option<usize>,
        /// Data-parallel parts of the step (sets train.parallel_parts; 1: one autodiff graph).
        #[arg(long)]
        parts: Option<usize>,
        /// Start from this run's latest checkpoint — its training networks, Adam state and
        /// learning rate at its progress (the networks must fit the config) — instead of new
        /// networks: a trained network's tracing cost.
        #[arg(long)]
        run: Option<PathBuf>,
        /// The renderer (sets renderer.kind; auto: volume for a scene without masks).
        #[arg(long, value_parser = RendererKind::parse)]
        renderer: Option<RendererKind>,
    },
    /// The stiff and extreme cases (idr::stability): prints the table case | extreme | expected
    /// | observed | pass, and writes it as Markdown with --out. Exit status 1 if a case fails.
    Stability {
        /// Write the table here (Markdown).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Replace an existing --out file.
        #[arg(long)]
        overwrite: bool,
        /// The test suite's sizes instead of the published ones.
        #[arg(long)]
        quick: bool,
        /// Only the cases whose name contains this.
        #[arg(long)]
        only: Option<String>,
    },
    /// One Gauss-Newton iteration of `idr fit` (renders, Jacobian, CG) on a synthetic asteroid.
    Fit {
        #[arg(long, default_value_t = 16)]
        views: usize,
        /// Image size WIDTHxHEIGHT.
        #[arg(long, default_value = "200x150", value_parser = super::synth::parse_resolution)]
        res: (u32, u32),
        /// Subdivision level of the mesh (5: 20 480 faces).
        #[arg(long, default_value_t = 5)]
        level: usize,
        /// Linearise at the asteroid itself (its cast shadows, as late in a fit) instead of the
        /// convex starting sphere.
        #[arg(long)]
        from_truth: bool,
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
        BenchCommand::Fit {
            views,
            res,
            level,
            from_truth,
        } => idr::bench::bench_fit(views, res, level, from_truth)?,
        BenchCommand::Render { repeats } => idr::bench::bench_render(repeats),
        BenchCommand::Raster {
            width,
            height,
            level,
            repeats,
        } => {
            if width == 0 || height == 0 || level > 7 {
                return Err(Error::Invalid(
                    "--width and --height must be > 0 and --level at most 7".into(),
                ));
            }
            idr::bench::bench_raster(width, height, level, repeats)
        }
        BenchCommand::Step {
            scene,
            config,
            steps,
            pixels,
            parts,
            run,
            renderer,
        } => {
            let mut config = match (config, &run) {
                (Some(path), _) => RunConfig::load(&path)?,
                (None, Some(run)) => read_run_config(run)?,
                (None, None) => RunConfig::default(),
            };
            if let Some(p) = pixels {
                config.train.pixels_per_step = p;
            }
            if let Some(p) = parts {
                config.train.parallel_parts = p;
            }
            config.validate().map_err(Error::Invalid)?;
            if let Some(kind) = renderer {
                config.renderer.kind = kind;
            }
            // The camera file and background model as `idr train` takes them: a new run's
            // decisions, or with --run the run's own (its checkpoint holds that model).
            let mut options = scene.options();
            if options.format.is_none() {
                let (cameras, why) =
                    run_camera_file(&scene.dataset, options.cameras, run.as_deref(), &config)?;
                if let (Some(file), Some(why)) = (&cameras, why) {
                    println!("adapt: camera file: {} ({why})", file.display());
                }
                options.cameras = cameras;
            }
            let scene = load_scene(&scene.dataset, &options)?;
            idr::train::trainer::fit_grid_to_images(&mut config, &scene);
            config.volume.background_model = match &run {
                Some(run) => resumed_background_model(
                    read_run_config(run)?.volume.background_model,
                    RunInfo::read_if_present(run)?.as_ref(),
                ),
                None => background_model_for(&config, &scene).0,
            };
            let device = training_device()?;
            let start = match run {
                Some(run) => {
                    use idr::run::checkpoint::{
                        latest_checkpoint, load_model, load_optimizer, load_state,
                    };
                    let dir = latest_checkpoint(&run)?
                        .ok_or_else(|| Error::data(&run, "the run has no checkpoint yet"))?;
                    let progress = load_state(&dir)?.step as f64 / config.train.steps as f64;
                    Some(idr::bench::StepStart {
                        model: load_model(&dir, &config, &device)?,
                        optimizer: load_optimizer(
                            &dir,
                            idr::train::update::network_optimizer(&config),
                        )?,
                        learning_rate: config.learning_rate_at(progress),
                    })
                }
                None => None,
            };
            idr::bench::bench_step(&scene, &config, start, steps, &device)?
        }
        BenchCommand::Stability {
            out,
            overwrite,
            quick,
            only,
        } => return stability(out, overwrite, quick, only),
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

/// `idr bench stability`: each case in turn (one line as it finishes), then the table.
fn stability(
    out: Option<PathBuf>,
    overwrite: bool,
    quick: bool,
    only: Option<String>,
) -> idr::Result<()> {
    use idr::stability::{cases, run_case, table, Budget};
    if let Some(path) = &out {
        refuse_existing_file(path, overwrite)?;
    }
    let budget = if quick { Budget::Quick } else { Budget::Full };
    let selected: Vec<_> = cases()
        .into_iter()
        .filter(|c| only.as_ref().is_none_or(|s| c.name.contains(s.as_str())))
        .collect();
    if selected.is_empty() {
        return Err(Error::Invalid(format!(
            "no stability case matches --only {}",
            only.unwrap_or_default()
        )));
    }
    let rows: Vec<_> = selected
        .iter()
        .map(|case| {
            let row = run_case(case, budget);
            eprintln!("{row}");
            row
        })
        .collect();
    let markdown = table(&rows);
    println!("{markdown}");
    if let Some(path) = &out {
        std::fs::write(path, &markdown).map_err(|e| Error::io(path, e))?;
    }
    let failed = rows.iter().filter(|r| !r.pass).count();
    if failed > 0 {
        return Err(Error::Invalid(format!(
            "{failed} of {} stability cases failed",
            rows.len()
        )));
    }
    Ok(())
}
