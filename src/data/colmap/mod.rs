//! COLMAP sparse models: cameras, registered images and 3-D points, read from (and written to)
//! the text (`cameras.txt`, `images.txt`, `points3D.txt`, [`text`]) and binary (`*.bin`,
//! [`binary`]) forms, and their import into the IDR layout ([`import`]).
//!
//! Conventions (COLMAP's documentation, "Output format" and "Camera models"):
//! - an image's `qvec` = (w, x, y, z) and `tvec` are world → camera: x_cam = R(q) X + t, with
//!   OpenCV axes (x right, y down, z forward) — `idr`'s;
//! - pixel coordinates put the upper-left pixel's centre at (0.5, 0.5), so the principal point
//!   moves by −½ into `idr`'s integer-centre convention ([`crate::camera`]);
//! - camera models read: SIMPLE_PINHOLE (f, cx, cy), PINHOLE (fx, fy, cx, cy), SIMPLE_RADIAL
//!   (f, cx, cy, k), RADIAL (f, cx, cy, k1, k2), OPENCV (fx, fy, cx, cy, k1, k2, p1, p2); the
//!   distortion is that of [`super::undistort`]. Fisheye and the other models are refused.

pub mod binary;
pub mod import;
pub mod text;

use std::path::{Path, PathBuf};

use glam::{DMat3, DQuat, DVec3};

use super::undistort::Distortion;
use crate::camera::{Camera, Pose};
use crate::error::{Error, Result};

/// The camera models `idr` reads, with COLMAP's ids and names.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum CameraModel {
    SimplePinhole,
    Pinhole,
    SimpleRadial,
    Radial,
    OpenCv,
}

/// COLMAP's models in id order (0 … 10); those after OPENCV are not supported.
const MODEL_NAMES: [&str; 11] = [
    "SIMPLE_PINHOLE",
    "PINHOLE",
    "SIMPLE_RADIAL",
    "RADIAL",
    "OPENCV",
    "OPENCV_FISHEYE",
    "FULL_OPENCV",
    "FOV",
    "SIMPLE_RADIAL_FISHEYE",
    "RADIAL_FISHEYE",
    "THIN_PRISM_FISHEYE",
];

const SUPPORTED: [CameraModel; 5] = [
    CameraModel::SimplePinhole,
    CameraModel::Pinhole,
    CameraModel::SimpleRadial,
    CameraModel::Radial,
    CameraModel::OpenCv,
];

impl CameraModel {
    /// COLMAP's numeric id (the binary form's `model_id`).
    pub fn id(self) -> i32 {
        SUPPORTED.iter().position(|&m| m == self).unwrap_or(0) as i32
    }

    pub fn name(self) -> &'static str {
        MODEL_NAMES[self.id() as usize]
    }

    /// How many parameters the model has.
    pub fn param_count(self) -> usize {
        match self {
            CameraModel::SimplePinhole => 3,
            CameraModel::Pinhole | CameraModel::SimpleRadial => 4,
            CameraModel::Radial => 5,
            CameraModel::OpenCv => 8,
        }
    }

    fn unsupported(what: &str) -> String {
        format!(
            "camera model {what} is not supported (supported: {}; undistort the images with `colmap image_undistorter` first)",
            MODEL_NAMES[..SUPPORTED.len()].join(", ")
        )
    }

    /// The model of a name in cameras.txt.
    pub fn from_name(name: &str) -> std::result::Result<Self, String> {
        match MODEL_NAMES.iter().position(|&n| n == name) {
            Some(i) if i < SUPPORTED.len() => Ok(SUPPORTED[i]),
            _ => Err(Self::unsupported(name)),
        }
    }

    /// The model of an id in cameras.bin.
    pub fn from_id(id: i32) -> std::result::Result<Self, String> {
        match usize::try_from(id) {
            Ok(i) if i < SUPPORTED.len() => Ok(SUPPORTED[i]),
            Ok(i) if i < MODEL_NAMES.len() => Err(Self::unsupported(MODEL_NAMES[i])),
            _ => Err(Self::unsupported(&format!("id {id}"))),
        }
    }
}

/// One entry of cameras.txt / cameras.bin.
#[derive(Clone, Debug, PartialEq)]
pub struct ColmapCamera {
    pub id: u32,
    pub model: CameraModel,
    pub width: u64,
    pub height: u64,
    /// The model's parameters in COLMAP's order (pixel-corner principal point).
    pub params: Vec<f64>,
}

impl ColmapCamera {
    /// A camera of `model` and size [width, height] whose parameters `param(i)` reads in
    /// order.
    fn with_params(
        id: u32,
        model: CameraModel,
        [width, height]: [u64; 2],
        param: impl FnMut(usize) -> Result<f64>,
    ) -> Result<Self> {
        Ok(ColmapCamera {
            id,
            model,
            width,
            height,
            params: (0..model.param_count()).map(param).collect::<Result<_>>()?,
        })
    }

    /// Fails unless the size is positive, the parameter count is the model's, every parameter
    /// is finite and the focal lengths are positive.
    fn validate(&self) -> std::result::Result<(), String> {
        let id = self.id;
        if self.width == 0 || self.height == 0 || self.width > u32::MAX as u64 {
            return Err(format!(
                "camera {id}: impossible size {}x{}",
                self.width, self.height
            ));
        }
        if self.params.len() != self.model.param_count() {
            return Err(format!(
                "camera {id}: {} takes {} parameters, got {}",
                self.model.name(),
                self.model.param_count(),
                self.params.len()
            ));
        }
        if self.params.iter().any(|p| !p.is_finite()) {
            return Err(format!("camera {id}: a parameter is not finite"));
        }
        let (fx, fy, _, _) = self.focal_and_centre();
        if fx <= 0.0 || fy <= 0.0 {
            return Err(format!("camera {id}: focal length must be positive"));
        }
        Ok(())
    }

    /// (fx, fy, cx, cy) in COLMAP's pixel-corner convention.
    fn focal_and_centre(&self) -> (f64, f64, f64, f64) {
        let p = &self.params;
        match self.model {
            CameraModel::Pinhole | CameraModel::OpenCv => (p[0], p[1], p[2], p[3]),
            _ => (p[0], p[0], p[1], p[2]),
        }
    }

    /// The lens distortion (zero for the pinhole models).
    pub fn distortion(&self) -> Distortion {
        let p = &self.params;
        match self.model {
            CameraModel::SimplePinhole | CameraModel::Pinhole => Distortion::default(),
            CameraModel::SimpleRadial => Distortion {
                k1: p[3],
                ..Default::default()
            },
            CameraModel::Radial => Distortion {
                k1: p[3],
                k2: p[4],
                ..Default::default()
            },
            CameraModel::OpenCv => Distortion {
                k1: p[4],
                k2: p[5],
                p1: p[6],
                p2: p[7],
            },
        }
    }

    /// The pinhole part as an `idr` camera at `pose` (principal point shifted by −½).
    pub fn pinhole(&self, pose: Pose) -> Camera {
        let (fx, fy, cx, cy) = self.focal_and_centre();
        Camera::from_intrinsics(fx, fy, cx - 0.5, cy - 0.5, 0.0, pose)
    }
}

/// One registered image of images.txt / images.bin (its 2-D points are not kept).
#[derive(Clone, Debug, PartialEq)]
pub struct ColmapImage {
    pub id: u32,
    /// World → camera rotation as a quaternion (w, x, y, z).
    pub qvec: [f64; 4],
    /// World → camera translation.
    pub tvec: [f64; 3],
    pub camera_id: u32,
    /// File name relative to the image folder.
    pub name: String,
}

impl ColmapImage {
    /// The pose: R = R(q) normalised, camera-to-world Rᵀ, centre −Rᵀ t; `None` for a zero or
    /// non-finite quaternion or translation.
    pub fn pose(&self) -> Option<Pose> {
        let [w, x, y, z] = self.qvec;
        let q = DQuat::from_xyzw(x, y, z, w);
        let t = DVec3::from_array(self.tvec);
        if !q.is_finite() || !t.is_finite() || q.length() < 1e-12 {
            return None;
        }
        let world_to_camera = DMat3::from_quat(q.normalize());
        let rotation = world_to_camera.transpose();
        Some(Pose {
            rotation,
            centre: -(rotation * t),
        })
    }

    /// The COLMAP pose of an `idr` pose: q of R = rotationᵀ, t = −R C.
    pub fn from_pose(id: u32, camera_id: u32, name: &str, pose: &Pose) -> Self {
        let q = DQuat::from_mat3(&pose.world_to_camera()).normalize();
        ColmapImage {
            id,
            qvec: [q.w, q.x, q.y, q.z],
            tvec: pose.translation().to_array(),
            camera_id,
            name: name.to_string(),
        }
    }
}

/// One 3-D point of points3D.txt / points3D.bin (its track is not kept).
#[derive(Clone, Debug, PartialEq)]
pub struct ColmapPoint {
    pub id: u64,
    pub xyz: DVec3,
    pub rgb: [u8; 3],
    /// Mean reprojection error, pixels.
    pub error: f64,
}

/// A sparse model.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ColmapModel {
    pub cameras: Vec<ColmapCamera>,
    pub images: Vec<ColmapImage>,
    pub points: Vec<ColmapPoint>,
}

/// The three files of one form of a model in `dir`.
fn model_files(dir: &Path, ext: &str) -> [PathBuf; 3] {
    ["cameras", "images", "points3D"].map(|n| dir.join(format!("{n}.{ext}")))
}

/// Reads the model in `dir`: the binary form when `cameras.bin` is there, else the text form;
/// then checks that every camera is valid and every image names an existing camera.
pub fn read_model(dir: &Path) -> Result<ColmapModel> {
    if !dir.is_dir() {
        return Err(Error::data(dir, "COLMAP model folder not found"));
    }
    let binary = model_files(dir, "bin");
    let text = model_files(dir, "txt");
    let (model, files) = if binary[0].is_file() {
        (binary::read(&binary)?, binary)
    } else if text[0].is_file() {
        (text::read(&text)?, text)
    } else {
        return Err(Error::data(
            dir,
            "no cameras.bin or cameras.txt here (expected a COLMAP sparse model, e.g. sparse/0)",
        ));
    };
    for camera in &model.cameras {
        camera.validate().map_err(|m| Error::data(&files[0], m))?;
    }
    if model.images.is_empty() {
        return Err(Error::data(&files[1], "no registered images"));
    }
    for image in &model.images {
        if !model.cameras.iter().any(|c| c.id == image.camera_id) {
            return Err(Error::data(
                &files[1],
                format!(
                    "image {} ({}) names camera {}, which {} does not have",
                    image.id,
                    image.name,
                    image.camera_id,
                    files[0].display()
                ),
            ));
        }
        if image.pose().is_none() {
            return Err(Error::data(
                &files[1],
                format!(
                    "image {} ({}): qvec or tvec is zero or not finite",
                    image.id, image.name
                ),
            ));
        }
    }
    Ok(model)
}

/// Writes `model` in text form into `dir` (created).
pub fn write_text_model(dir: &Path, model: &ColmapModel) -> Result<()> {
    std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
    text::write(&model_files(dir, "txt"), model)
}

/// Writes `model` in binary form into `dir` (created).
pub fn write_binary_model(dir: &Path, model: &ColmapModel) -> Result<()> {
    std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
    binary::write(&model_files(dir, "bin"), model)
}
