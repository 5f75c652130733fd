//! `idr render RUN` and `idr swap --geometry A --appearance B`: a run's training views or a
//! novel-view path rendered into a folder — with the run's own appearance network, or with
//! another run's (IDR's disentanglement of geometry and appearance).

use std::path::PathBuf;

use clap::Args;
use idr::camera_path::PathKind;
use idr::data::writer::ensure_writable_dir;
use idr::field::appearance::AppearanceNetwork;
use idr::field::inference::SdfInference;
use idr::render::check_swap;
use idr::render::frames::{frame_cameras, render_frames};
use idr::run::loaded::{load_run, LoadedRun};
use idr::Error;

use super::{training_device, view_indices};

/// Which cameras to render.
#[derive(Args)]
pub struct FrameArgs {
    /// Views: `train` or `all` (every view of the run's scene) or a comma list of indices; with
    /// --path, the key views of the path.
    #[arg(long, default_value = "train")]
    pub views: String,
    /// A novel-view path through/around the chosen views instead of the views themselves.
    #[arg(long, value_enum)]
    pub path: Option<PathKind>,
    /// Frames of the path.
    #[arg(long, default_value_t = 60)]
    pub frames: usize,
    /// Integer downscaling of the run's image size.
    #[arg(long, default_value_t = 1)]
    pub downscale: u32,
    /// Output folder.
    #[arg(long)]
    pub out: PathBuf,
    /// Replace the contents of a non-empty --out.
    #[arg(long)]
    pub overwrite: bool,
}

#[derive(Args)]
pub struct RenderArgs {
    /// Run folder of `idr train`.
    pub run: PathBuf,
    #[command(flatten)]
    pub frames: FrameArgs,
}

#[derive(Args)]
pub struct SwapArgs {
    /// Run whose geometry (SDF network and its feature) and cameras are used.
    #[arg(long)]
    pub geometry: PathBuf,
    /// Run whose appearance network shades it.
    #[arg(long)]
    pub appearance: PathBuf,
    #[command(flatten)]
    pub frames: FrameArgs,
}

pub fn render(args: RenderArgs) -> idr::Result<()> {
    let device = training_device()?;
    let run = load_run(&args.run, &device)?;
    frames(&run, &run.model.appearance, &args.frames)
}

pub fn swap(args: SwapArgs) -> idr::Result<()> {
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
    frames(&geometry, &appearance.model.appearance, &args.frames)
}

/// Renders the cameras `args` selects of `run`'s scene with `run`'s geometry and `appearance`
/// into `args.out`, printing the time per frame.
fn frames(run: &LoadedRun, appearance: &AppearanceNetwork, args: &FrameArgs) -> idr::Result<()> {
    if args.downscale == 0 || args.frames == 0 {
        return Err(Error::Invalid(
            "--downscale and --frames must be >= 1".into(),
        ));
    }
    let scene = run.scene(None)?;
    let indices = view_indices(&args.views, scene.views.len())?;
    if args.path == Some(PathKind::Spline) && indices.len() < 2 {
        return Err(Error::Invalid(
            "--path spline needs at least two --views".into(),
        ));
    }
    let cameras = frame_cameras(&scene, &indices, args.path, args.frames)?;
    ensure_writable_dir(&args.out, args.overwrite)?;
    let size = (scene.views[0].image.width, scene.views[0].image.height);
    let done = render_frames(
        &SdfInference::from_network(&run.model.sdf),
        appearance,
        &cameras,
        size,
        args.downscale,
        &run.config.ray_tracer,
        &args.out,
    )?;
    println!(
        "{} frames of {}x{} in {:.2} s ({:.3} s per frame, rendering and writing) -> {}",
        done.frames,
        done.width,
        done.height,
        done.seconds,
        done.seconds / done.frames.max(1) as f64,
        args.out.display()
    );
    Ok(())
}
