//! Frames of a trained model: its training views, or a novel-view path through or around
//! chosen views ([`crate::camera_path`]: an orbit, or a spline through the views — IDR's
//! disentanglement videos), rendered and written into a folder, each as rgb, normals, depth and
//! mask ([`super::write_rendered`]).

use std::path::Path;
use std::time::Instant;

use super::{render_view, write_rendered};
use crate::camera::Camera;
use crate::camera_path::{camera_path, PathKind};
use crate::config::RayTracerConfig;
use crate::data::Scene;
use crate::error::{Error, Result};
use crate::field::appearance::AppearanceNetwork;
use crate::field::inference::SdfInference;

/// Named cameras to render: views `indices` of `scene` (named after their images), or with
/// `path` a path of `frames` cameras through them (named `frame_NNNN`).
pub fn frame_cameras(
    scene: &Scene,
    indices: &[usize],
    path: Option<PathKind>,
    frames: usize,
) -> Result<Vec<(String, Camera)>> {
    if path == Some(PathKind::Spline) && indices.len() < 2 {
        return Err(Error::Invalid(
            "a spline path needs at least two key views".into(),
        ));
    }
    if let Some(&bad) = indices.iter().find(|&&i| i >= scene.views.len()) {
        return Err(Error::Invalid(format!(
            "view {bad} does not exist: the scene has {} views",
            scene.views.len()
        )));
    }
    Ok(match path {
        None => indices
            .iter()
            .map(|&i| (scene.views[i].name.clone(), scene.views[i].camera))
            .collect(),
        Some(kind) => {
            let keys: Vec<_> = indices.iter().map(|&i| scene.views[i].camera).collect();
            camera_path(kind, &keys, frames)
                .into_iter()
                .enumerate()
                .map(|(f, c)| (format!("frame_{f:04}"), c))
                .collect()
        }
    })
}

/// What [`render_frames`] did.
#[derive(Clone, Copy, Debug)]
pub struct FramesRendered {
    pub frames: usize,
    pub width: u32,
    pub height: u32,
    /// Wall-clock seconds, rendering and writing.
    pub seconds: f64,
}

/// Renders `cameras` (for `width` × `height` images, downscaled by `downscale`) with geometry
/// `sdf` and `appearance` into `out`.
pub fn render_frames(
    sdf: &SdfInference,
    appearance: &AppearanceNetwork,
    cameras: &[(String, Camera)],
    (width, height): (u32, u32),
    downscale: u32,
    tracer: &RayTracerConfig,
    out: &Path,
) -> Result<FramesRendered> {
    if downscale == 0 {
        return Err(Error::Invalid("the downscaling factor must be >= 1".into()));
    }
    let (w, h) = ((width / downscale).max(1), (height / downscale).max(1));
    let start = Instant::now();
    for (name, camera) in cameras {
        let camera = camera.downscaled(downscale);
        let rendered = render_view(sdf, appearance, &camera, w, h, tracer);
        write_rendered(out, name, &rendered)?;
    }
    Ok(FramesRendered {
        frames: cameras.len(),
        width: w,
        height: h,
        seconds: start.elapsed().as_secs_f64(),
    })
}
