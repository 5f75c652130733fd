//! The IDR / DTU and NeuS layouts: `image/*.png` and `mask/*.png` paired by sorted name (the
//! names may differ, as DTU's `000000.png` and `000.png`), and a camera npz with `world_mat_i`
//! and `scale_mat_i` ([`super::npz`]). The camera of view i in normalised space is the
//! decomposition of P = world_mat_i · scale_mat_i. Images and masks decode in parallel.

use std::path::{Path, PathBuf};

use glam::DMat4;
use rayon::prelude::*;

use super::image::{composite, read_mask_png, read_png};
use super::npz::CameraMatrices;
use super::{downscale_views, Format, LoadOptions, Scene, View};
use crate::camera::Camera;
use crate::error::{Error, Result};

/// Default camera file of the IDR layout.
pub const IDR_CAMERAS: &str = "cameras.npz";
/// Default camera file of the NeuS layout.
pub const NEUS_CAMERAS: &str = "cameras_sphere.npz";
/// The mask folder of both layouts, beside `image/`.
pub const MASK_DIR: &str = "mask";

/// The `*.png` files of `dir`, sorted by name.
pub fn list_pngs(dir: &Path) -> Result<Vec<PathBuf>> {
    let entries = std::fs::read_dir(dir).map_err(|e| Error::io(dir, e))?;
    let mut files = Vec::new();
    for entry in entries {
        let path = entry.map_err(|e| Error::io(dir, e))?.path();
        let is_png = path
            .extension()
            .and_then(|e| e.to_str())
            .is_some_and(|e| e.eq_ignore_ascii_case("png"));
        if is_png && path.is_file() {
            files.push(path);
        }
    }
    files.sort();
    Ok(files)
}

fn stem(path: &Path) -> String {
    path.file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default()
}

/// Relative difference between two matrices (max abs entry difference / max abs entry).
fn relative_difference(a: &DMat4, b: &DMat4) -> f64 {
    let (a, b) = (a.to_cols_array(), b.to_cols_array());
    let scale = a.iter().fold(0.0f64, |m, v| m.max(v.abs())).max(1e-300);
    a.iter()
        .zip(&b)
        .fold(0.0f64, |m, (x, y)| m.max((x - y).abs()))
        / scale
}

/// Reads an IDR or NeuS scene; `cameras` overrides the layout's default camera file.
pub fn load(
    dir: &Path,
    format: Format,
    cameras: Option<PathBuf>,
    options: &LoadOptions,
) -> Result<Scene> {
    if !dir.is_dir() {
        return Err(Error::data(dir, "scene folder not found"));
    }
    let default = if format == Format::Neus {
        NEUS_CAMERAS
    } else {
        IDR_CAMERAS
    };
    let camera_file = cameras.unwrap_or_else(|| dir.join(default));
    let mut warnings = Vec::new();
    let (image_paths, mask_paths) = pair_images_and_masks(dir, &mut warnings)?;
    let matrices = read_camera_file(&camera_file, image_paths.len(), &mut warnings)?;
    let scale_mats = scale_mats(&matrices, &camera_file, &mut warnings);
    let cameras = decompose_cameras(&matrices.world_mats, &scale_mats, &camera_file)?;
    let background = options.background.rgb();
    let mut views: Vec<View> = (0..image_paths.len())
        .into_par_iter()
        .map(|i| {
            let mask_path = mask_paths.as_ref().map(|paths| paths[i].as_path());
            read_view(&image_paths[i], mask_path, cameras[i], background)
        })
        .collect::<Result<_>>()?;
    downscale_views(&mut views, options.downscale);

    Ok(Scene {
        format,
        root: dir.to_path_buf(),
        camera_file,
        views,
        scale_mat: scale_mats[0],
        warnings,
    })
}

/// The images of `dir/image` and, if `dir/mask` exists, as many masks, paired by sorted name
/// (without a mask folder, a warning: no mask loss).
fn pair_images_and_masks(
    dir: &Path,
    warnings: &mut Vec<String>,
) -> Result<(Vec<PathBuf>, Option<Vec<PathBuf>>)> {
    let image_dir = dir.join("image");
    if !image_dir.is_dir() {
        return Err(Error::data(&image_dir, "image folder not found"));
    }
    let image_paths = list_pngs(&image_dir)?;
    if image_paths.is_empty() {
        return Err(Error::data(&image_dir, "no .png images in this folder"));
    }
    let mask_dir = dir.join(MASK_DIR);
    if !mask_dir.is_dir() {
        warnings.push(format!(
            "no mask folder ({}): the mask loss will be off",
            mask_dir.display()
        ));
        return Ok((image_paths, None));
    }
    let masks = list_pngs(&mask_dir)?;
    if masks.len() != image_paths.len() {
        return Err(Error::data(
            &mask_dir,
            format!(
                "{} masks for {} images in {}",
                masks.len(),
                image_paths.len(),
                image_dir.display()
            ),
        ));
    }
    Ok((image_paths, Some(masks)))
}

/// The matrices of the `n` views from the camera file (a warning if it holds more).
fn read_camera_file(
    camera_file: &Path,
    n: usize,
    warnings: &mut Vec<String>,
) -> Result<CameraMatrices> {
    let matrices = super::npz::read_camera_matrices(camera_file, n)?;
    if matrices.extra_views > 0 {
        warnings.push(format!(
            "{} holds {} more world matrices than there are images; they are ignored",
            camera_file.display(),
            matrices.extra_views
        ));
    }
    Ok(matrices)
}

/// Each view's scale_mat_i, the identity where the file has none; a warning for missing ones
/// and for any that differs from view 0's (whose normalisation the scene uses).
fn scale_mats(
    matrices: &CameraMatrices,
    camera_file: &Path,
    warnings: &mut Vec<String>,
) -> Vec<DMat4> {
    let missing_scale = matrices.scale_mats.iter().filter(|s| s.is_none()).count();
    if missing_scale > 0 {
        warnings.push(format!(
            "{missing_scale} views have no scale_mat_i in {}: identity used (world = normalised space)",
            camera_file.display()
        ));
    }
    let scale_mats: Vec<DMat4> = matrices
        .scale_mats
        .iter()
        .map(|s| s.unwrap_or(DMat4::IDENTITY))
        .collect();
    if let Some(i) = scale_mats
        .iter()
        .position(|s| relative_difference(s, &scale_mats[0]) > 1e-9)
    {
        warnings.push(format!(
            "scale_mat_{i} differs from scale_mat_0; view 0's normalisation is used for the scene"
        ));
    }
    scale_mats
}

/// The camera of each view i in normalised space: the decomposition of
/// P = world_mat_i · scale_mat_i.
fn decompose_cameras(
    world_mats: &[DMat4],
    scale_mats: &[DMat4],
    camera_file: &Path,
) -> Result<Vec<Camera>> {
    world_mats
        .iter()
        .zip(scale_mats)
        .enumerate()
        .map(|(i, (w, s))| {
            Camera::from_projection(&(*w * *s)).map_err(|e| {
                Error::data(
                    camera_file,
                    format!("view {i} (world_mat_{i} · scale_mat_{i}): {e}"),
                )
            })
        })
        .collect()
}

/// One view: its image (composited onto `background` where it has alpha) and its mask, which
/// must have the image's size.
fn read_view(
    image_path: &Path,
    mask_path: Option<&Path>,
    camera: Camera,
    background: [f32; 3],
) -> Result<View> {
    let png = read_png(image_path)?;
    let image = match &png.alpha {
        Some(alpha) => composite(&png.rgb, alpha, background),
        None => png.rgb,
    };
    let mask = match mask_path {
        Some(path) => {
            let mask = read_mask_png(path)?;
            if (mask.width, mask.height) != (image.width, image.height) {
                return Err(Error::data(
                    path,
                    format!(
                        "mask is {}x{} but its image {} is {}x{}",
                        mask.width,
                        mask.height,
                        image_path.display(),
                        image.width,
                        image.height
                    ),
                ));
            }
            Some(mask)
        }
        None => None,
    };
    Ok(View {
        name: stem(image_path),
        image,
        mask,
        camera,
    })
}
