//! Novel-view camera paths from training cameras (IDR's disentanglement videos):
//! - `orbit`: N cameras on a circle about the z axis at the training cameras' mean distance
//!   and mean elevation, looking at the origin;
//! - `spline`: through chosen training views in order, rotations by slerp of unit quaternions
//!   and centres by slerp of their directions and linear interpolation of their distances, each
//!   segment eased with smoothstep so the motion has no velocity jumps at the keys.
//!
//! Every frame keeps the first key view's intrinsics.

use glam::{DQuat, DVec3};

use crate::camera::{Camera, Pose};

/// Which path.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum PathKind {
    Orbit,
    Spline,
}

/// Spherical interpolation of unit vectors (linear when nearly parallel).
fn slerp_direction(a: DVec3, b: DVec3, u: f64) -> DVec3 {
    let cos = a.dot(b).clamp(-1.0, 1.0);
    let angle = cos.acos();
    if angle < 1e-9 {
        return a.lerp(b, u).normalize_or_zero();
    }
    let s = angle.sin();
    if s.abs() < 1e-9 {
        // Opposite directions: any great circle will do.
        return a.lerp(b, u).normalize_or(a);
    }
    (a * ((1.0 - u) * angle).sin() / s + b * (u * angle).sin() / s).normalize_or_zero()
}

/// `frames` cameras of `kind` from `keys` (at least one camera; two for a spline).
pub fn camera_path(kind: PathKind, keys: &[Camera], frames: usize) -> Vec<Camera> {
    let Some(first) = keys.first() else {
        return Vec::new();
    };
    match kind {
        PathKind::Orbit => {
            let n = keys.len() as f64;
            let distance = keys.iter().map(|c| c.pose.centre.length()).sum::<f64>() / n;
            let elevation = keys
                .iter()
                .map(|c| (c.pose.centre.z / c.pose.centre.length().max(1e-12)).asin())
                .sum::<f64>()
                / n;
            (0..frames)
                .map(|f| {
                    let a = f as f64 / frames as f64 * std::f64::consts::TAU;
                    let centre = distance
                        * DVec3::new(
                            elevation.cos() * a.cos(),
                            elevation.cos() * a.sin(),
                            elevation.sin(),
                        );
                    let pose = Pose::look_at(centre, DVec3::ZERO, DVec3::Z)
                        .or_else(|| Pose::look_at(centre, DVec3::ZERO, DVec3::Y))
                        .expect("camera off the centre");
                    Camera { k: first.k, pose }
                })
                .collect()
        }
        PathKind::Spline => {
            if keys.len() < 2 || frames < 2 {
                return keys.iter().take(frames).cloned().collect();
            }
            let segments = (keys.len() - 1) as f64;
            (0..frames)
                .map(|f| {
                    let s = f as f64 / (frames - 1) as f64 * segments;
                    let i = (s.floor() as usize).min(keys.len() - 2);
                    let u = s - i as f64;
                    let u = u * u * (3.0 - 2.0 * u);
                    let (a, b) = (&keys[i].pose, &keys[i + 1].pose);
                    let (qa, mut qb): (DQuat, DQuat) = (a.quaternion(), b.quaternion());
                    if qa.dot(qb) < 0.0 {
                        qb = -qb;
                    }
                    let rotation = glam::DMat3::from_quat(qa.slerp(qb, u).normalize());
                    let (da, db) = (a.centre.length(), b.centre.length());
                    let direction =
                        slerp_direction(a.centre / da.max(1e-12), b.centre / db.max(1e-12), u);
                    Camera {
                        k: first.k,
                        pose: Pose {
                            rotation,
                            centre: direction * (da + (db - da) * u),
                        },
                    }
                })
                .collect()
        }
    }
}
