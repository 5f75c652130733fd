//! `idr import colmap`: a COLMAP sparse model and its photographs (and masks) written as an
//! IDR scene (`image/`, `mask/`, `cameras.npz` with `world_mat_i` and `scale_mat_i`), which
//! every command reads.
//!
//! - Views are the registered images sorted by name; each image (PNG or JPEG) must have its
//!   camera's size. Distorted cameras (SIMPLE_RADIAL, RADIAL, OPENCV) have their image and
//!   mask undistorted to the pinhole camera of the same K and size ([`super::super::undistort`]).
//! - Masks (optional): for image `NAME`, `MASKS/NAME.png` (COLMAP's convention), `MASKS/NAME`
//!   or `MASKS/STEM.png`; white (first channel > ½) is the object.
//! - Normalisation: with masks, the sparse points inside the masks of every view that sees
//!   them (at least [`MIN_POINTS`], else all points) give the centre, their component-wise
//!   median, and the masks' visual hull around it gives the radius (+10%,
//!   [`super::super::normalise`]); without masks the centre is the median of all points and
//!   the radius the 95th percentile of their distances to it, enlarged by 20% — robust to the
//!   few far outliers a sparse model has, but a background reconstructed with the object
//!   enlarges the sphere: give masks for such scenes.

use std::path::{Path, PathBuf};

use glam::DVec3;
use rayon::prelude::*;

use super::{read_model, ColmapCamera, ColmapModel};
use crate::camera::Camera;
use crate::data::image::{
    composite, image_size, read_mask_png, read_png, write_mask_png, write_rgb_png, Mask,
};
use crate::data::normalise::{
    masked_hull_radius, nearest_camera_distance, nearest_point_to_axes, scale_mat, to_normalised,
};
use crate::data::undistort::{Distortion, Undistortion};
use crate::data::writer::{create_idr_folders, image_path, mask_path, write_idr_cameras};
use crate::error::{Error, Result};

/// Fewest sparse points that a centre is taken from.
pub const MIN_POINTS: usize = 8;
/// Percentile of point distances that sets the radius without masks.
const RADIUS_PERCENTILE: f64 = 0.95;
/// Enlargement of that percentile.
const POINTS_MARGIN: f64 = 1.2;

/// Where the photographs and masks are, and whether `out` may be replaced.
#[derive(Clone, Debug)]
pub struct ImportOptions {
    /// The folder the model's image names are relative to.
    pub images: PathBuf,
    pub masks: Option<PathBuf>,
    pub overwrite: bool,
}

/// What an import did.
#[derive(Clone, Debug)]
pub struct ImportReport {
    /// The image names in view order (view i is `image/{i:06}.png`).
    pub names: Vec<String>,
    /// Views whose camera had distortion and whose image was undistorted.
    pub undistorted: usize,
    /// Sparse points in the model, and those the centre came from.
    pub points: usize,
    pub points_used: usize,
    /// The ball that became the unit sphere (world coordinates), and how it was found.
    pub centre: DVec3,
    pub radius: f64,
    pub method: &'static str,
}

/// One view before its image is read: the file, its pinhole camera (world) and distortion.
struct Source {
    name: String,
    image: PathBuf,
    camera: Camera,
    distortion: Distortion,
    size: (u32, u32),
}

/// Imports the model in `sparse` into the IDR scene folder `out`.
pub fn import_colmap(sparse: &Path, out: &Path, options: &ImportOptions) -> Result<ImportReport> {
    let model = read_model(sparse)?;
    let sources = sources(&model, &options.images)?;
    let masks = match &options.masks {
        Some(dir) => Some(read_masks(&sources, dir)?),
        None => None,
    };
    let world: Vec<Camera> = sources.iter().map(|s| s.camera).collect();
    let points: Vec<DVec3> = model
        .points
        .iter()
        .map(|p| p.xyz)
        .filter(|x| x.is_finite())
        .collect();
    let (centre, points_used, radius, method) =
        normalisation(&world, masks.as_deref(), &points).map_err(|m| Error::data(sparse, m))?;

    create_idr_folders(out, masks.is_some(), options.overwrite)?;
    sources
        .par_iter()
        .enumerate()
        .map(|(i, s)| {
            let png = read_png(&s.image)?;
            let image = match &png.alpha {
                Some(alpha) => composite(&png.rgb, alpha, [0.0; 3]),
                None => png.rgb,
            };
            let image = match undistortion(s) {
                Some(u) => u.image(&image),
                None => image,
            };
            write_rgb_png(&image_path(out, i), &image)?;
            match &masks {
                Some(masks) => write_mask_png(&mask_path(out, i), &masks[i]),
                None => Ok(()),
            }
        })
        .collect::<Result<()>>()?;
    let cameras: Vec<Camera> = world
        .iter()
        .map(|c| to_normalised(c, centre, radius))
        .collect();
    write_idr_cameras(out, &cameras, &scale_mat(centre, radius))?;
    Ok(ImportReport {
        undistorted: sources.iter().filter(|s| !s.distortion.is_zero()).count(),
        names: sources.into_iter().map(|s| s.name).collect(),
        points: points.len(),
        points_used,
        centre,
        radius,
        method,
    })
}

fn camera_of(model: &ColmapModel, id: u32) -> Option<&ColmapCamera> {
    model.cameras.iter().find(|c| c.id == id)
}

/// The undistortion map of a view, `None` for a pinhole camera.
fn undistortion(s: &Source) -> Option<Undistortion> {
    (!s.distortion.is_zero())
        .then(|| Undistortion::new(&s.camera.k, &s.distortion, s.size.0, s.size.1))
}

/// The views, sorted by name, with their image files checked to exist and have the camera's
/// size.
fn sources(model: &ColmapModel, images: &Path) -> Result<Vec<Source>> {
    if !images.is_dir() {
        return Err(Error::data(images, "image folder not found"));
    }
    let mut registered: Vec<_> = model.images.iter().collect();
    registered.sort_by(|a, b| a.name.cmp(&b.name));
    registered
        .par_iter()
        .map(|image| {
            // read_model checked the camera and the pose.
            let camera = camera_of(model, image.camera_id)
                .ok_or_else(|| Error::data(images, format!("no camera for {}", image.name)))?;
            let pose = image
                .pose()
                .ok_or_else(|| Error::data(images, format!("no pose for {}", image.name)))?;
            let path = images.join(&image.name);
            if !path.is_file() {
                return Err(Error::data(
                    &path,
                    format!("image `{}` of the COLMAP model not found", image.name),
                ));
            }
            let size = image_size(&path)?;
            let expected = (camera.width as u32, camera.height as u32);
            if size != expected {
                return Err(Error::data(
                    &path,
                    format!(
                        "image is {}x{} but its COLMAP camera {} is {}x{} (resized after reconstruction?)",
                        size.0, size.1, camera.id, expected.0, expected.1
                    ),
                ));
            }
            Ok(Source {
                name: image.name.clone(),
                image: path,
                camera: camera.pinhole(pose),
                distortion: camera.distortion(),
                size,
            })
        })
        .collect()
}

/// Each view's mask from `dir` (names as in the module doc), checked against the image size
/// and undistorted with it.
fn read_masks(sources: &[Source], dir: &Path) -> Result<Vec<Mask>> {
    if !dir.is_dir() {
        return Err(Error::data(dir, "mask folder not found"));
    }
    sources
        .par_iter()
        .map(|s| {
            let stem = Path::new(&s.name).with_extension("png");
            let candidates = [
                dir.join(format!("{}.png", s.name)),
                dir.join(&s.name),
                dir.join(stem),
            ];
            let path = candidates.iter().find(|p| p.is_file()).ok_or_else(|| {
                Error::data(
                    dir,
                    format!(
                        "no mask for image `{}` (looked for {}.png, {} and its .png stem)",
                        s.name, s.name, s.name
                    ),
                )
            })?;
            let mask = read_mask_png(path)?;
            if (mask.width, mask.height) != s.size {
                return Err(Error::data(
                    path,
                    format!(
                        "mask is {}x{} but image `{}` is {}x{}",
                        mask.width, mask.height, s.name, s.size.0, s.size.1
                    ),
                ));
            }
            Ok(match undistortion(s) {
                Some(u) => u.mask(&mask),
                None => mask,
            })
        })
        .collect()
}

/// Component-wise median.
fn median(points: &[DVec3]) -> DVec3 {
    let axis = |f: fn(&DVec3) -> f64| {
        let mut v: Vec<f64> = points.iter().map(f).collect();
        let mid = v.len() / 2;
        *v.select_nth_unstable_by(mid, f64::total_cmp).1
    };
    DVec3::new(axis(|p| p.x), axis(|p| p.y), axis(|p| p.z))
}

/// The sparse points that no mask rejects and at least one view sees.
fn inside_masks(points: &[DVec3], cameras: &[Camera], masks: &[Mask]) -> Vec<DVec3> {
    points
        .par_iter()
        .copied()
        .filter(|&x| {
            let mut seen = false;
            for (camera, mask) in cameras.iter().zip(masks) {
                if let Some((col, row)) = camera.pixel_of(x, mask.width, mask.height) {
                    if !mask.get(col, row) {
                        return false;
                    }
                    seen = true;
                }
            }
            seen
        })
        .collect()
}

/// The ball of the module doc: (centre, points it came from, radius, method).
fn normalisation(
    cameras: &[Camera],
    masks: Option<&[Mask]>,
    points: &[DVec3],
) -> std::result::Result<(DVec3, usize, f64, &'static str), String> {
    let kept = masks.map(|m| inside_masks(points, cameras, m));
    let used: &[DVec3] = match &kept {
        Some(k) if k.len() >= MIN_POINTS => k,
        _ => points,
    };
    let (centre, count) = if used.len() >= MIN_POINTS {
        (median(used), used.len())
    } else {
        let centre = nearest_point_to_axes(cameras).ok_or(
            "fewer than 8 sparse points and the optical axes are (nearly) parallel: no centre to normalise around",
        )?;
        (centre, 0)
    };
    let nearest = nearest_camera_distance(cameras, centre)
        .ok_or("a camera sits at the normalisation centre: cannot normalise")?;
    if let Some(masks) = masks {
        let views: Vec<(Camera, &Mask)> = cameras.iter().copied().zip(masks).collect();
        if let Some(r) = masked_hull_radius(&views, centre, nearest) {
            return Ok((
                centre,
                count,
                r,
                "the masks' visual hull around the median of the sparse points inside them",
            ));
        }
    }
    if count == 0 {
        return Err("fewer than 8 sparse points and no usable masks: cannot size the scene".into());
    }
    let mut distances: Vec<f64> = used.iter().map(|p| (*p - centre).length()).collect();
    distances.sort_by(f64::total_cmp);
    let at =
        ((RADIUS_PERCENTILE * distances.len() as f64).ceil() as usize).clamp(1, distances.len());
    let radius = (POINTS_MARGIN * distances[at - 1]).min(0.99 * nearest);
    if radius <= 0.0 {
        return Err("the sparse points all coincide: cannot size the scene".into());
    }
    Ok((
        centre,
        count,
        radius,
        "the sparse points: median centre, 1.2 x their 95th-percentile distance",
    ))
}
