//! Posed image sets: the [`Scene`] type every job works on, and its loaders.
//!
//! A scene lives in a *normalised* space in which the object fits inside the unit sphere
//! (IDR's convention); `Scene::scale_mat` maps normalised coordinates to world coordinates, and
//! every [`View`]'s camera is expressed in normalised space.
//!
//! Layouts read:
//! - IDR / DTU ([`idr`]): `image/*.png`, `mask/*.png`, `cameras.npz`;
//! - NeuS: the same with `cameras_sphere.npz`;
//! - NeRF-synthetic / nerfstudio ([`blender`]): `transforms_*.json`.
//!
//! COLMAP sparse models are not read as scenes but imported into the IDR layout ([`colmap`]).
//!
//! Two scenes of the same photographs read with different camera files are matched view by
//! view by name ([`matching_poses`]).

pub mod blender;
pub mod colmap;
pub mod idr;
pub mod image;
pub mod inspect;
pub mod normalise;
pub mod npz;
pub mod undistort;
pub mod writer;

use std::fmt;
use std::path::{Path, PathBuf};

use glam::{DMat4, DVec3};

use crate::camera::{Camera, Pose};
use crate::error::{Error, Result};
pub use image::{Grid, Mask, RgbImage};

/// The on-disk layout a scene was read from.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Format {
    /// IDR / DTU: image/, mask/, cameras.npz.
    Idr,
    /// NeuS: image/, mask/, cameras_sphere.npz.
    Neus,
    /// NeRF-synthetic / nerfstudio: transforms_*.json, RGBA images.
    Blender,
}

impl fmt::Display for Format {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Format::Idr => "IDR/DTU (cameras npz)",
            Format::Neus => "NeuS (cameras_sphere.npz)",
            Format::Blender => "NeRF-synthetic/nerfstudio (transforms json)",
        })
    }
}

/// Colour that transparent pixels of RGBA images are composited onto.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, clap::ValueEnum)]
pub enum Background {
    #[default]
    Black,
    White,
}

impl Background {
    pub fn rgb(self) -> [f32; 3] {
        match self {
            Background::Black => [0.0; 3],
            Background::White => [1.0; 3],
        }
    }
}

/// How to read a scene.
#[derive(Clone, Debug)]
pub struct LoadOptions {
    /// Layout; `None` detects it from the folder's files.
    pub format: Option<Format>,
    /// Camera file (npz for IDR/NeuS, json for Blender), relative to the scene folder or
    /// absolute; `None` uses the layout's default.
    pub cameras: Option<PathBuf>,
    /// Integer downscaling factor (1 = full resolution).
    pub downscale: u32,
    /// Background for RGBA images.
    pub background: Background,
}

impl Default for LoadOptions {
    fn default() -> Self {
        LoadOptions {
            format: None,
            cameras: None,
            downscale: 1,
            background: Background::Black,
        }
    }
}

/// One posed photograph.
#[derive(Clone, Debug)]
pub struct View {
    /// File stem of the image, e.g. `000012`.
    pub name: String,
    pub image: RgbImage,
    /// Foreground mask; `None` when the scene has no masks (then no mask loss applies).
    pub mask: Option<Mask>,
    /// Camera in normalised (unit-sphere) coordinates.
    pub camera: Camera,
}

/// A set of posed views of one object.
#[derive(Clone, Debug)]
pub struct Scene {
    pub format: Format,
    pub root: PathBuf,
    /// The camera file read.
    pub camera_file: PathBuf,
    pub views: Vec<View>,
    /// Normalised → world (IDR's `scale_mat`): X_world = scale_mat · X_normalised.
    pub scale_mat: DMat4,
    /// Things that are not errors but a user should know (printed by `idr inspect`).
    pub warnings: Vec<String>,
}

impl Scene {
    /// Maps a point of normalised space to world coordinates.
    pub fn to_world(&self, x: DVec3) -> DVec3 {
        self.scale_mat.transform_point3(x)
    }

    /// Whether every view has a mask.
    pub fn has_masks(&self) -> bool {
        self.views.iter().all(|v| v.mask.is_some())
    }
}

/// The layout of `dir`, from the files it holds: a `transforms*.json` means Blender, a
/// `cameras.npz` IDR, a `cameras_sphere.npz` alone NeuS.
pub fn detect_format(dir: &Path) -> Result<Format> {
    if !dir.is_dir() {
        return Err(Error::data(dir, "not a folder"));
    }
    if blender::default_transforms(dir).is_some() {
        Ok(Format::Blender)
    } else if dir.join(idr::IDR_CAMERAS).is_file() {
        Ok(Format::Idr)
    } else if dir.join(idr::NEUS_CAMERAS).is_file() {
        Ok(Format::Neus)
    } else {
        Err(Error::data(
            dir,
            format!(
                "cannot tell the layout: no {}, {} or transforms_*.json here",
                idr::IDR_CAMERAS,
                idr::NEUS_CAMERAS
            ),
        ))
    }
}

/// Reads a scene. The format comes from `options.format` or [`detect_format`]; a given camera
/// file that ends in `.json` selects the Blender reader.
pub fn load_scene(dir: &Path, options: &LoadOptions) -> Result<Scene> {
    if options.downscale == 0 {
        return Err(Error::Invalid("--downscale must be at least 1".into()));
    }
    let from_cameras = options.cameras.as_ref().and_then(|c| {
        let ext = c.extension()?.to_str()?;
        Some(if ext.eq_ignore_ascii_case("json") {
            Format::Blender
        } else {
            Format::Idr
        })
    });
    let format = match options.format.or(from_cameras) {
        Some(f) => f,
        None => detect_format(dir)?,
    };
    let cameras = options.cameras.as_ref().map(|c| dir.join(c));
    match format {
        Format::Idr | Format::Neus => idr::load(dir, format, cameras, options),
        Format::Blender => blender::load(dir, cameras, options),
    }
}

/// Downscales every view's image, mask and camera by `factor` (no-op for 1).
pub fn downscale_views(views: &mut [View], factor: u32) {
    if factor == 1 {
        return;
    }
    for v in views {
        v.image = v.image.downscaled(factor);
        v.mask = v.mask.as_ref().map(|m| m.downscaled(factor));
        v.camera = v.camera.downscaled(factor);
    }
}

/// The poses of `reference`'s views for the views of `scene`, matched by name (the reference
/// camera file must describe the same photographs).
pub fn matching_poses(scene: &Scene, reference: &Scene) -> Result<Vec<Pose>> {
    scene
        .views
        .iter()
        .map(|view| {
            reference
                .views
                .iter()
                .find(|r| r.name == view.name)
                .map(|r| r.camera.pose)
                .ok_or_else(|| {
                    Error::data(
                        &reference.root,
                        format!("the reference cameras have no view `{}`", view.name),
                    )
                })
        })
        .collect()
}
