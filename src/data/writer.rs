//! Writes a scene in the IDR layout (`image/NNNNNN.png`, `mask/NNN.png`, `cameras.npz` with
//! `world_mat_i` = P · scale_mat⁻¹ and `scale_mat_i`), so that every reader of the project —
//! and IDR's and NeuS's own code — reads it as it reads DTU.

use std::path::Path;

use glam::DMat4;

use super::idr::IDR_CAMERAS;
use super::image::{write_mask_png, write_rgb_png};
use super::npz::write_camera_matrices;
use super::View;
use crate::error::{Error, Result};

/// Fails unless `dir` is absent or empty, or `overwrite` is set: results are never replaced
/// without being asked.
pub fn ensure_writable_dir(dir: &Path, overwrite: bool) -> Result<()> {
    if dir.exists() {
        let mut entries = std::fs::read_dir(dir).map_err(|e| Error::io(dir, e))?;
        if entries.next().is_some() && !overwrite {
            return Err(Error::data(
                dir,
                "output folder is not empty; pass --overwrite to replace its contents",
            ));
        }
    }
    std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))
}

/// Writes `views` (cameras in normalised space) with the normalisation `scale_mat` into `dir`.
/// Masks are written when every view has one.
pub fn write_idr_scene(
    dir: &Path,
    views: &[View],
    scale_mat: &DMat4,
    overwrite: bool,
) -> Result<()> {
    ensure_writable_dir(dir, overwrite)?;
    let image_dir = dir.join("image");
    std::fs::create_dir_all(&image_dir).map_err(|e| Error::io(&image_dir, e))?;
    let with_masks = views.iter().all(|v| v.mask.is_some());
    let mask_dir = dir.join("mask");
    if with_masks {
        std::fs::create_dir_all(&mask_dir).map_err(|e| Error::io(&mask_dir, e))?;
    }
    let to_normalised = scale_mat.inverse();
    let mut world_mats = Vec::with_capacity(views.len());
    for (i, v) in views.iter().enumerate() {
        write_rgb_png(&image_dir.join(format!("{i:06}.png")), &v.image)?;
        if let Some(mask) = v.mask.as_ref().filter(|_| with_masks) {
            write_mask_png(&mask_dir.join(format!("{i:03}.png")), mask)?;
        }
        world_mats.push(v.camera.projection() * to_normalised);
    }
    let scale_mats = vec![*scale_mat; views.len()];
    write_camera_matrices(&dir.join(IDR_CAMERAS), &world_mats, &scale_mats)
}
