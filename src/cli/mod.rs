//! The commands of the `idr` binary, one file each: the glue from flags to library calls and
//! the lines printed. Shared here: how a scene is read from flags, the training device, the
//! `--views` list, and the check that keeps an existing result from being overwritten unasked.

pub mod bench;
pub mod demo;
pub mod eval;
pub mod extract;
pub mod fit;
pub mod import;
pub mod inspect;
pub mod render;
pub mod spectrum;
pub mod synth;
pub mod train;
pub mod watch;

use std::path::{Path, PathBuf};

use clap::Args;
use idr::data::{Background, Format, LoadOptions};
use idr::field::device::cpu_device;
use idr::Error;

/// How to read a scene (shared by every subcommand that reads one).
#[derive(Args)]
pub struct SceneArgs {
    /// Scene folder (IDR/DTU, NeuS or NeRF-synthetic layout).
    pub dataset: PathBuf,
    /// Camera file inside the folder (or a path): cameras.npz, cameras_sphere.npz,
    /// cameras_linear_init.npz, or a transforms_*.json.
    #[arg(long)]
    pub cameras: Option<PathBuf>,
    /// Layout; detected from the files when left out.
    #[arg(long, value_enum)]
    pub format: Option<Format>,
    /// Integer downscaling of images, masks and intrinsics.
    #[arg(long, default_value_t = 1)]
    pub downscale: u32,
    /// Background that transparent (RGBA) pixels are composited onto.
    #[arg(long, value_enum, default_value_t = Background::Black)]
    pub background: Background,
}

impl SceneArgs {
    pub fn options(&self) -> LoadOptions {
        LoadOptions {
            format: self.format,
            cameras: self.cameras.clone(),
            downscale: self.downscale,
            background: self.background,
        }
    }
}

/// Reads a ground-truth file and settles its Chamfer settings (`density` and `max_dist` where
/// given, else from its size; `flags` names them), printing the line that says which.
pub fn read_gt(
    path: &Path,
    density: Option<f64>,
    max_dist: Option<f64>,
    flags: [&str; 2],
) -> idr::Result<(idr::mesh::TriMesh, idr::eval::chamfer::ReferenceOptions)> {
    let mesh = idr::mesh::read_mesh(path, true)?;
    let derived =
        idr::eval::chamfer::ChamferOptions::for_reference(&mesh, density, max_dist, flags)
            .map_err(|msg| Error::data(path, msg))?;
    println!("{}", derived.summary);
    Ok((mesh, derived))
}

/// The scene in `dir` (with `cameras`, at full resolution) whose masks and views cull the
/// points of a Chamfer evaluation; warns when it has no masks.
pub fn culling_scene(dir: &Path, cameras: Option<PathBuf>) -> idr::Result<idr::data::Scene> {
    let scene = idr::data::load_scene(
        dir,
        &LoadOptions {
            cameras,
            ..Default::default()
        },
    )?;
    if !scene.has_masks() {
        eprintln!("warning: {} has no masks: no culling", dir.display());
    }
    Ok(scene)
}

/// The line that says how much of the reference the views observed.
pub fn observed_summary(observed: &idr::eval::observed::ObservedReference) -> String {
    let (seen, sampled) = (observed.points().len(), observed.sampled());
    format!(
        "Chamfer: observed parts only: {seen} of {sampled} reference points ({:.1}%) seen by a view; predicted points nearest to an unseen one are left out",
        100.0 * seen as f64 / sampled.max(1) as f64
    )
}

/// The f32 CPU training device.
pub fn training_device() -> idr::Result<burn::tensor::Device> {
    cpu_device(burn::tensor::FloatDType::F32).map_err(Error::Invalid)
}

/// Refuses to replace an existing `path` unless `overwrite`.
pub fn refuse_existing_file(path: &Path, overwrite: bool) -> idr::Result<()> {
    if path.exists() && !overwrite {
        return Err(Error::data(path, "exists; pass --overwrite to replace it"));
    }
    Ok(())
}

/// The view indices of `--views`: `train` or `all` (every view of `count`), or a comma list of
/// indices below `count`.
pub fn view_indices(spec: &str, count: usize) -> idr::Result<Vec<usize>> {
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
