//! Writes a scene in the IDR layout (`image/NNNNNN.png`, `mask/NNN.png`, `cameras.npz` with
//! `world_mat_i` = P · scale_mat⁻¹ and `scale_mat_i`), so that every reader of the project —
//! and IDR's and NeuS's own code — reads it as it reads DTU.

use std::path::{Path, PathBuf};

use glam::DMat4;

use super::idr::IDR_CAMERAS;
use super::image::{write_mask_png, write_rgb_png};
use super::npz::write_camera_matrices;
use super::View;
use crate::camera::Camera;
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
    let with_masks = views.iter().all(|v| v.mask.is_some());
    create_idr_folders(dir, with_masks, overwrite)?;
    for (i, v) in views.iter().enumerate() {
        write_rgb_png(&image_path(dir, i), &v.image)?;
        if let Some(mask) = v.mask.as_ref().filter(|_| with_masks) {
            write_mask_png(&mask_path(dir, i), mask)?;
        }
    }
    let cameras: Vec<Camera> = views.iter().map(|v| v.camera).collect();
    write_idr_cameras(dir, &cameras, scale_mat)
}

/// Makes `dir` (see [`ensure_writable_dir`]) with its `image/` and, if `with_masks`, `mask/`
/// folders, for writers that stream views one at a time.
pub fn create_idr_folders(dir: &Path, with_masks: bool, overwrite: bool) -> Result<()> {
    ensure_writable_dir(dir, overwrite)?;
    let mut folders = vec![dir.join("image")];
    if with_masks {
        folders.push(dir.join("mask"));
    }
    for folder in folders {
        std::fs::create_dir_all(&folder).map_err(|e| Error::io(&folder, e))?;
    }
    Ok(())
}

/// Where view `i`'s image goes: `image/NNNNNN.png`.
pub fn image_path(dir: &Path, i: usize) -> PathBuf {
    dir.join("image").join(format!("{i:06}.png"))
}

/// Where view `i`'s mask goes: `mask/NNN.png` (DTU's names).
pub fn mask_path(dir: &Path, i: usize) -> PathBuf {
    dir.join("mask").join(format!("{i:03}.png"))
}

/// Writes `cameras.npz`: `world_mat_i` = P_i · scale_mat⁻¹ for the normalised-space cameras,
/// and `scale_mat_i` = `scale_mat`.
pub fn write_idr_cameras(dir: &Path, cameras: &[Camera], scale_mat: &DMat4) -> Result<()> {
    let to_normalised = scale_mat.inverse();
    let world_mats: Vec<DMat4> = cameras
        .iter()
        .map(|c| c.projection() * to_normalised)
        .collect();
    let scale_mats = vec![*scale_mat; cameras.len()];
    write_camera_matrices(&dir.join(IDR_CAMERAS), &world_mats, &scale_mats)
}
