//! The light of a scene, as `idr synth` writes it beside the images (`light.json`: the
//! direction towards the light, ambient and direct intensities, and the frame the direction is
//! fixed in — `"world"` (normalised coordinates; the default when the key is absent) or
//! `"camera"` (each view's camera frame, [`LightFrame::Camera`])) and `idr fit` and
//! `idr train --init fit` read it; without the file, `idr synth`'s defaults.

use std::path::Path;

use glam::DVec3;

use super::likelihood::{fix_light_to_cameras, Observation};
use crate::error::{Error, Result};
use crate::raster::{Light, LightFrame};

/// The light file `idr synth` writes beside a scene.
pub const LIGHT_FILE: &str = "light.json";

/// `idr synth`'s default light (what a scene without `light.json` is fitted with).
pub const DEFAULT_LIGHT: Light = Light {
    direction: DVec3::new(0.3, -0.5, 0.8),
    ambient: 0.3,
    direct: 0.7,
};

/// `idr synth`'s default direction for a light fixed in the camera frame (camera frame: from the
/// upper left, behind the camera, 35° from the viewing direction).
pub const CAMERA_FRAME_DIRECTION: DVec3 = DVec3::new(-0.4, -0.4, -0.82);

/// A scene's light and the frame its direction is fixed in.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SceneLight {
    pub light: Light,
    pub frame: LightFrame,
}

impl Default for SceneLight {
    fn default() -> Self {
        SceneLight {
            light: DEFAULT_LIGHT,
            frame: LightFrame::World,
        }
    }
}

impl SceneLight {
    /// `idr synth`'s default light in `frame` ([`DEFAULT_LIGHT`]'s intensities; its direction,
    /// or [`CAMERA_FRAME_DIRECTION`] in the camera frame).
    pub fn default_in(frame: LightFrame) -> SceneLight {
        let direction = match frame {
            LightFrame::World => DEFAULT_LIGHT.direction,
            LightFrame::Camera => CAMERA_FRAME_DIRECTION,
        };
        SceneLight {
            light: Light {
                direction,
                ..DEFAULT_LIGHT
            },
            frame,
        }
    }

    /// Gives every observation its own light direction when the light is fixed in the camera
    /// frame ([`fix_light_to_cameras`]); nothing otherwise.
    pub fn fix_in(&self, observations: &mut [Observation]) {
        if self.frame == LightFrame::Camera {
            fix_light_to_cameras(observations, &self.light);
        }
    }
}

/// The light of the scene in `dir`: its `light.json` when there is one (`None` otherwise);
/// a malformed file is an error naming it.
pub fn read_light_file(dir: &Path) -> Result<Option<SceneLight>> {
    let path = dir.join(LIGHT_FILE);
    if !path.is_file() {
        return Ok(None);
    }
    let text = std::fs::read_to_string(&path).map_err(|e| Error::io(&path, e))?;
    let v: serde_json::Value =
        serde_json::from_str(&text).map_err(|e| Error::data(&path, e.to_string()))?;
    let num = |key: &str| {
        v[key]
            .as_f64()
            .ok_or_else(|| Error::data(&path, format!("`{key}` is missing or not a number")))
    };
    let bad_direction = || Error::data(&path, "`direction` must be an array of 3 numbers");
    let d = v["direction"]
        .as_array()
        .filter(|a| a.len() == 3)
        .ok_or_else(bad_direction)?;
    let c = |k: usize| d[k].as_f64().ok_or_else(bad_direction);
    let light = Light {
        direction: DVec3::new(c(0)?, c(1)?, c(2)?),
        ambient: num("ambient")?,
        direct: num("direct")?,
    };
    if !(light.direction.length() > 0.0 && light.direction.is_finite()) {
        return Err(Error::data(
            &path,
            "the light direction must be finite and non-zero",
        ));
    }
    let frame = match v.get("frame").map(|f| f.as_str()) {
        None | Some(Some("world")) => LightFrame::World,
        Some(Some("camera")) => LightFrame::Camera,
        Some(_) => {
            return Err(Error::data(
                &path,
                "`frame` must be \"world\" or \"camera\"",
            ))
        }
    };
    Ok(Some(SceneLight { light, frame }))
}

/// Writes `scene` as `dir/light.json`.
pub fn write_light_file(dir: &Path, scene: &SceneLight) -> Result<()> {
    let path = dir.join(LIGHT_FILE);
    let json = serde_json::json!({
        "direction": scene.light.direction.to_array(),
        "ambient": scene.light.ambient,
        "direct": scene.light.direct,
        "frame": scene.frame.name(),
    });
    std::fs::write(&path, serde_json::to_string_pretty(&json).expect("json"))
        .map_err(|e| Error::io(&path, e))
}
