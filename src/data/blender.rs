//! The NeRF-synthetic / nerfstudio layout: `transforms_*.json` with camera-to-world matrices in
//! OpenGL axes (x right, y up, looking along −z) and RGBA images whose alpha is the mask.
//!
//! Intrinsics: `camera_angle_x` (and optionally `camera_angle_y`) give
//! f = ½ W / tan(½ angle) with the principal point at the image centre; nerfstudio's `fl_x`,
//! `fl_y`, `cx`, `cy` are used when present (top level or per frame). Both conventions put
//! pixel centres at +½, so the principal point is shifted by −½ into `idr`'s integer-centre
//! convention (see [`crate::camera`]). `w`, `h` (top level or per frame), when given, must be
//! the image's size. nerfstudio's `camera_model`: PINHOLE or SIMPLE_PINHOLE, or OPENCV whose
//! `k1`, `k2`, `p1`, `p2` are undistorted at load ([`super::undistort`]: same K and size);
//! fisheye and the other models, and non-zero `k3`, `k4`, are refused.
//!
//! Normalisation (these files carry none, [`super::normalise`]): the centre is the point nearest
//! to all optical axes in the least-squares sense; the radius is that of the masks' visual hull
//! around it with a 10% margin, or without masks the largest ball that every camera sees whole.
//! `Scene::scale_mat` records the result.

use std::path::{Path, PathBuf};

use glam::{DMat3, DMat4};
use rayon::prelude::*;
use serde_json::Value;

use super::image::{composite, read_mask_png, read_png, Grid, Mask};
use super::normalise::{
    largest_visible_radius, masked_hull_radius, nearest_camera_distance, nearest_point_to_axes,
    scale_mat, to_normalised,
};
use super::undistort::{Distortion, Undistortion};
use super::{downscale_views, Format, LoadOptions, Scene, View};
use crate::camera::{nearest_rotation, Camera, Pose};
use crate::error::{Error, Result};

/// `transforms_train.json`, else `transforms.json`, else the first `transforms_*.json`.
pub fn default_transforms(dir: &Path) -> Option<PathBuf> {
    for name in ["transforms_train.json", "transforms.json"] {
        if dir.join(name).is_file() {
            return Some(dir.join(name));
        }
    }
    let mut others: Vec<PathBuf> = std::fs::read_dir(dir)
        .ok()?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            p.file_name()
                .and_then(|n| n.to_str())
                .is_some_and(|n| n.starts_with("transforms_") && n.ends_with(".json"))
        })
        .collect();
    others.sort();
    others.into_iter().next()
}

/// What one frame of the json says.
struct Frame {
    image: PathBuf,
    mask: Option<PathBuf>,
    pose: Pose,
    intrinsics: Intrinsics,
    /// The image size the intrinsics are for (`w`, `h`), when given.
    size: Option<(u32, u32)>,
    distortion: Distortion,
}

#[derive(Clone, Copy)]
enum Intrinsics {
    /// Horizontal (and optional vertical) field of view, radians.
    Angle { x: f64, y: Option<f64> },
    /// Focal lengths and optional principal point, pixels, pixel-corner convention.
    Focal {
        fx: f64,
        fy: f64,
        c: Option<(f64, f64)>,
    },
}

impl Intrinsics {
    fn camera(self, width: u32, height: u32, pose: Pose) -> Camera {
        let (w, h) = (width as f64, height as f64);
        match self {
            Intrinsics::Angle { x, y } => {
                let fx = 0.5 * w / (0.5 * x).tan();
                let fy = y.map_or(fx, |y| 0.5 * h / (0.5 * y).tan());
                Camera::from_intrinsics(fx, fy, 0.5 * w - 0.5, 0.5 * h - 0.5, 0.0, pose)
            }
            Intrinsics::Focal { fx, fy, c } => {
                let (cx, cy) = c.unwrap_or((0.5 * w, 0.5 * h));
                Camera::from_intrinsics(fx, fy, cx - 0.5, cy - 0.5, 0.0, pose)
            }
        }
    }
}

fn number(v: &Value, key: &str) -> Option<f64> {
    v.get(key).and_then(Value::as_f64)
}

/// Intrinsics from `obj` (a frame), falling back to `top` (the file's top level).
fn read_intrinsics(obj: &Value, top: &Value) -> Option<Intrinsics> {
    let get = |key: &str| number(obj, key).or_else(|| number(top, key));
    if let Some(fx) = get("fl_x") {
        let c = get("cx").zip(get("cy"));
        return Some(Intrinsics::Focal {
            fx,
            fy: get("fl_y").unwrap_or(fx),
            c,
        });
    }
    get("camera_angle_x").map(|x| Intrinsics::Angle {
        x,
        y: get("camera_angle_y"),
    })
}

/// The lens of `obj` (a frame), falling back to `top`: `camera_model` (nerfstudio's; absent
/// means pinhole) and OPENCV's k1, k2, p1, p2. Fisheye and other models, and non-zero k3, k4
/// (FULL_OPENCV), are refused.
fn read_lens(obj: &Value, top: &Value) -> std::result::Result<Distortion, String> {
    let get = |key: &str| number(obj, key).or_else(|| number(top, key)).unwrap_or(0.0);
    let model = obj
        .get("camera_model")
        .or_else(|| top.get("camera_model"))
        .and_then(Value::as_str)
        .unwrap_or("PINHOLE");
    match model {
        "PINHOLE" | "SIMPLE_PINHOLE" | "OPENCV" => {}
        other => {
            return Err(format!(
                "camera_model `{other}` is not supported (PINHOLE, SIMPLE_PINHOLE or OPENCV)"
            ))
        }
    }
    if let Some(key) = ["k3", "k4"].into_iter().find(|&k| get(k) != 0.0) {
        return Err(format!(
            "`{key}` is not zero: only OPENCV's k1, k2, p1, p2 are undistorted"
        ));
    }
    Ok(Distortion {
        k1: get("k1"),
        k2: get("k2"),
        p1: get("p1"),
        p2: get("p2"),
    })
}

/// The image size of `obj` (a frame), falling back to `top`: `w` and `h`, when both are given.
fn read_size(obj: &Value, top: &Value) -> Option<(u32, u32)> {
    // Some writers store them as floats (800.0).
    let get = |key: &str| {
        number(obj, key)
            .or_else(|| number(top, key))
            .filter(|v| v.fract() == 0.0 && *v >= 0.0 && *v <= u32::MAX as f64)
            .map(|v| v as u32)
    };
    get("w").zip(get("h"))
}

fn read_matrix4(v: &Value) -> Option<DMat4> {
    let rows = v.as_array()?;
    if rows.len() != 4 {
        return None;
    }
    let mut m = [[0.0; 4]; 4];
    for (r, row) in rows.iter().enumerate() {
        let row = row.as_array()?;
        if row.len() != 4 {
            return None;
        }
        for (c, x) in row.iter().enumerate() {
            m[r][c] = x.as_f64()?;
        }
    }
    Some(DMat4::from_cols_array_2d(&m).transpose())
}

/// A frame's `file_path`, relative to the json's folder; `.png` is appended when the path has
/// no extension (NeRF-synthetic writes `./train/r_0`).
fn resolve_image(base: &Path, file_path: &str) -> PathBuf {
    let path = base.join(file_path);
    if path.extension().is_none() {
        path.with_extension("png")
    } else {
        path
    }
}

fn read_frames(json_path: &Path) -> Result<Vec<Frame>> {
    let text = std::fs::read_to_string(json_path).map_err(|e| Error::io(json_path, e))?;
    let top: Value = serde_json::from_str(&text)
        .map_err(|e| Error::data(json_path, format!("invalid JSON: {e}")))?;
    let frames = top
        .get("frames")
        .and_then(Value::as_array)
        .ok_or_else(|| Error::data(json_path, "missing key `frames` (an array)"))?;
    if frames.is_empty() {
        return Err(Error::data(json_path, "`frames` is empty"));
    }
    let base = json_path.parent().unwrap_or(Path::new("."));
    frames
        .iter()
        .enumerate()
        .map(|(i, f)| {
            let missing =
                |key: &str| Error::data(json_path, format!("frames[{i}]: missing key `{key}`"));
            let file_path = f
                .get("file_path")
                .and_then(Value::as_str)
                .ok_or_else(|| missing("file_path"))?;
            let matrix = f
                .get("transform_matrix")
                .ok_or_else(|| missing("transform_matrix"))?;
            let pose =
                read_matrix4(matrix)
                    .and_then(|m| pose_from_opengl(&m))
                    .ok_or_else(|| {
                        Error::data(
                    json_path,
                    format!("frames[{i}]: `transform_matrix` is not a finite 4x4 rigid transform"),
                )
                    })?;
            let intrinsics = read_intrinsics(f, &top).ok_or_else(|| {
                Error::data(
                    json_path,
                    format!("frames[{i}]: missing key `camera_angle_x` (or `fl_x`)"),
                )
            })?;
            let distortion = read_lens(f, &top)
                .map_err(|m| Error::data(json_path, format!("frames[{i}]: {m}")))?;
            let mask = f
                .get("mask_path")
                .and_then(Value::as_str)
                .map(|m| base.join(m));
            Ok(Frame {
                image: resolve_image(base, file_path),
                mask,
                pose,
                intrinsics,
                size: read_size(f, &top),
                distortion,
            })
        })
        .collect()
}

/// World pose of an OpenGL camera-to-world matrix: the y and z axes flip to OpenCV's, and the
/// stored (f32-rounded) rotation is replaced by the nearest exact rotation; `None` if the 3×3
/// block is no rotation or the matrix is not finite.
fn pose_from_opengl(c2w: &DMat4) -> Option<Pose> {
    let r = DMat3::from_mat4(*c2w);
    let rotation = nearest_rotation(DMat3::from_cols(r.x_axis, -r.y_axis, -r.z_axis))?;
    let centre = c2w.w_axis.truncate();
    centre.is_finite().then_some(Pose { rotation, centre })
}

/// Reads a NeRF-synthetic / nerfstudio scene; `cameras` names the json (default:
/// [`default_transforms`]).
pub fn load(dir: &Path, cameras: Option<PathBuf>, options: &LoadOptions) -> Result<Scene> {
    let json_path = match cameras {
        Some(p) => p,
        None => default_transforms(dir)
            .ok_or_else(|| Error::data(dir, "no transforms_*.json in this folder"))?,
    };
    if !json_path.is_file() {
        return Err(Error::data(&json_path, "camera file not found"));
    }
    let frames = read_frames(&json_path)?;
    let background = options.background.rgb();
    let mut views: Vec<View> = frames
        .par_iter()
        .map(|f| {
            let png = read_png(&f.image)?;
            let mask = match (&png.alpha, &f.mask) {
                (Some(alpha), _) => Some(Grid {
                    width: alpha.width,
                    height: alpha.height,
                    data: alpha.data.iter().map(|&a| a > 0.5).collect(),
                }),
                (None, Some(path)) => Some(read_mask_png(path)?),
                (None, None) => None,
            };
            let image = match &png.alpha {
                Some(alpha) => composite(&png.rgb, alpha, background),
                None => png.rgb,
            };
            if let Some(m) = &mask {
                if (m.width, m.height) != (image.width, image.height) {
                    return Err(Error::data(
                        f.mask.as_deref().unwrap_or(&f.image),
                        format!(
                            "mask is {}x{} but its image {} is {}x{}",
                            m.width,
                            m.height,
                            f.image.display(),
                            image.width,
                            image.height
                        ),
                    ));
                }
            }
            if let Some((w, h)) = f.size.filter(|&s| s != (image.width, image.height)) {
                return Err(Error::data(
                    &f.image,
                    format!(
                        "image is {}x{} but its frame's `w`, `h` say {w}x{h} (a downscaled copy?)",
                        image.width, image.height
                    ),
                ));
            }
            let camera = f.intrinsics.camera(image.width, image.height, f.pose);
            let (image, mask) = if f.distortion.is_zero() {
                (image, mask)
            } else {
                let u = Undistortion::new(&camera.k, &f.distortion, image.width, image.height);
                (u.image(&image), mask.map(|m| u.mask(&m)))
            };
            let name = f
                .image
                .file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_default();
            Ok(View {
                name,
                image,
                mask,
                camera,
            })
        })
        .collect::<Result<_>>()?;

    let mut warnings = Vec::new();
    let world_cameras: Vec<Camera> = views.iter().map(|v| v.camera).collect();
    let centre = nearest_point_to_axes(&world_cameras).ok_or_else(|| {
        Error::data(
            &json_path,
            "the optical axes are (nearly) parallel: no common region the cameras look at, so no normalisation (IDR needs inward-facing views)",
        )
    })?;
    let nearest = nearest_camera_distance(&world_cameras, centre).ok_or_else(|| {
        Error::data(
            &json_path,
            "a camera sits at the normalisation centre: cannot normalise",
        )
    })?;
    let masked: Option<Vec<(Camera, &Mask)>> = views
        .iter()
        .map(|v| v.mask.as_ref().map(|m| (v.camera, m)))
        .collect();
    let radius = match masked.and_then(|m| masked_hull_radius(&m, centre, nearest)) {
        Some(r) => r,
        None => {
            warnings.push(
                "no usable masks: the unit sphere is the largest ball every camera sees".into(),
            );
            let sized: Vec<(Camera, (u32, u32))> = views
                .iter()
                .map(|v| (v.camera, (v.image.width, v.image.height)))
                .collect();
            largest_visible_radius(&sized, centre, nearest)
        }
    };
    if radius <= 0.0 {
        return Err(Error::data(
            &json_path,
            "the cameras leave no region that all of them see",
        ));
    }
    for v in &mut views {
        v.camera = to_normalised(&v.camera, centre, radius);
    }
    downscale_views(&mut views, options.downscale);
    Ok(Scene {
        format: Format::Blender,
        root: dir.to_path_buf(),
        camera_file: json_path,
        views,
        scale_mat: scale_mat(centre, radius),
        warnings,
    })
}
