//! `idr import`: camera models of other tools written as IDR scenes. For now COLMAP sparse
//! models (text or binary), with the images undistorted to pinhole cameras and the scene
//! normalised into the unit sphere (`idr::data::colmap::import`).

use std::path::PathBuf;
use std::time::Instant;

use clap::Subcommand;
use idr::data::colmap::import::{import_colmap, ImportOptions};

#[derive(Subcommand)]
pub enum ImportCommand {
    /// A COLMAP sparse model (cameras, images, points3D as .txt or .bin) and its photographs:
    /// SIMPLE_PINHOLE, PINHOLE, SIMPLE_RADIAL, RADIAL and OPENCV cameras (distorted images
    /// are undistorted), normalised into the unit sphere from the masks' visual hull or the
    /// sparse points, written as an IDR scene (image/, mask/, cameras.npz).
    Colmap {
        /// The model folder (e.g. sparse/0).
        sparse: PathBuf,
        /// The folder the model's image names are relative to.
        #[arg(long)]
        images: PathBuf,
        /// Foreground masks: MASKS/NAME.png (COLMAP's convention), MASKS/NAME or MASKS/STEM.png.
        #[arg(long)]
        masks: Option<PathBuf>,
        /// The IDR scene folder to write.
        #[arg(long)]
        out: PathBuf,
        /// Replace a non-empty output folder.
        #[arg(long)]
        overwrite: bool,
    },
}

pub fn run(command: ImportCommand) -> idr::Result<()> {
    match command {
        ImportCommand::Colmap {
            sparse,
            images,
            masks,
            out,
            overwrite,
        } => {
            let start = Instant::now();
            let options = ImportOptions {
                images,
                masks,
                overwrite,
            };
            let report = import_colmap(&sparse, &out, &options)?;
            let c = report.centre;
            println!("views            {}", report.names.len());
            println!("undistorted      {}", report.undistorted);
            println!(
                "sparse points    {} ({} used for the centre)",
                report.points, report.points_used
            );
            println!(
                "unit sphere      centre ({:.4}, {:.4}, {:.4}), radius {:.4} (world units), from {}",
                c.x, c.y, c.z, report.radius, report.method
            );
            println!(
                "wrote {} in {:.2} s (view i is image/NNNNNN.png; first: {})",
                out.display(),
                start.elapsed().as_secs_f64(),
                report.names.first().map_or("", String::as_str)
            );
            Ok(())
        }
    }
}
