//! Normalisation of scenes whose files carry none (NeRF-synthetic / nerfstudio, COLMAP): the
//! ball (centre c, radius r) that becomes the unit sphere, `scale_mat` = T(c) · S(r) (normalised
//! → world, IDR's convention), and the cameras moved into it (centre' = (C − c)/r; rotation and
//! intrinsics unchanged).
//!
//! Pieces: the point nearest to all optical axes (a centre when nothing better is known); the
//! radius of the masks' visual hull around a centre — a 48³ grid over the cube of half-size =
//! distance to the nearest camera, keeping points that at least half of the views see and that
//! fall inside the mask of every view that sees them, two passes (the second over the first's
//! result), plus one cell diagonal and a 10% margin, kept below the nearest camera's distance;
//! and the largest ball that every camera sees whole.

use glam::{DMat3, DMat4, DVec3};
use rayon::prelude::*;

use super::image::Mask;
use crate::camera::Camera;

/// Cells per side of the visual-hull grid used for the normalisation radius.
const HULL_GRID: usize = 48;
/// Margin applied to the visual-hull radius.
const HULL_MARGIN: f64 = 1.1;

/// Normalised → world for the ball (centre, radius): X_world = centre + radius · X.
pub fn scale_mat(centre: DVec3, radius: f64) -> DMat4 {
    DMat4::from_translation(centre) * DMat4::from_scale(DVec3::splat(radius))
}

/// `camera` (world) in the normalised space of the ball (centre, radius).
pub fn to_normalised(camera: &Camera, centre: DVec3, radius: f64) -> Camera {
    let mut c = *camera;
    c.pose.centre = (c.pose.centre - centre) / radius;
    c
}

/// The distance from `centre` to the nearest camera centre; `None` when a camera sits at the
/// centre or a distance is not finite.
pub fn nearest_camera_distance(cameras: &[Camera], centre: DVec3) -> Option<f64> {
    let nearest = cameras
        .iter()
        .map(|c| (c.pose.centre - centre).length())
        .fold(f64::INFINITY, f64::min);
    (nearest > 0.0 && nearest.is_finite()).then_some(nearest)
}

/// The normalisation radius from the masks: the visual hull's radius around `centre` with the
/// margin, below 0.99 · `nearest` (the nearest camera's distance); `None` if no grid point
/// survives.
pub fn masked_hull_radius(views: &[(Camera, &Mask)], centre: DVec3, nearest: f64) -> Option<f64> {
    visual_hull_radius(views, centre, nearest).map(|r| (r * HULL_MARGIN).min(0.99 * nearest))
}

/// argmin_x Σᵢ ‖(I − dᵢdᵢᵀ)(x − Cᵢ)‖²: the point nearest to all optical axes; `None` when the
/// axes are (nearly) parallel.
pub fn nearest_point_to_axes(cameras: &[Camera]) -> Option<DVec3> {
    let mut a = DMat3::ZERO;
    let mut b = DVec3::ZERO;
    for cam in cameras {
        let d = cam.pose.forward();
        let p = DMat3::IDENTITY - DMat3::from_cols(d * d.x, d * d.y, d * d.z);
        a += p;
        b += p * cam.pose.centre;
    }
    let scale = (a.x_axis.x + a.y_axis.y + a.z_axis.z) / 3.0;
    if a.determinant().abs() <= 1e-6 * scale.powi(3) {
        return None;
    }
    Some(a.inverse() * b)
}

/// Radius around `centre` of the visual hull of the masks (see the module doc), or `None` if no
/// grid point survives. Two passes: over the cube of half-size `half_size`, then over the cube
/// bounding the first pass's result, so the cell is 1/48 of the object's size.
pub fn visual_hull_radius(views: &[(Camera, &Mask)], centre: DVec3, half_size: f64) -> Option<f64> {
    let coarse = hull_radius_on_grid(views, centre, half_size)?;
    hull_radius_on_grid(views, centre, coarse.min(half_size)).or(Some(coarse))
}

/// One pass of [`visual_hull_radius`]: the farthest surviving cell centre of a HULL_GRID³
/// grid over the cube, plus a cell diagonal.
fn hull_radius_on_grid(views: &[(Camera, &Mask)], centre: DVec3, half_size: f64) -> Option<f64> {
    let n = HULL_GRID;
    let cell = 2.0 * half_size / n as f64;
    let inside = |x: DVec3| {
        let mut seen = 0;
        for (cam, mask) in views {
            if let Some((col, row)) = cam.pixel_of(x, mask.width, mask.height) {
                if !mask.get(col, row) {
                    return false;
                }
                seen += 1;
            }
        }
        2 * seen >= views.len()
    };
    (0..n * n * n)
        .into_par_iter()
        .filter_map(|idx| {
            let (i, j, k) = (idx % n, (idx / n) % n, idx / (n * n));
            let offset = DVec3::new(i as f64, j as f64, k as f64) * cell
                + DVec3::splat(0.5 * cell - half_size);
            inside(centre + offset).then(|| offset.length())
        })
        .reduce_with(f64::max)
        .map(|r| r + cell * 3f64.sqrt())
}

/// The radius of the largest ball around `centre` that every camera sees whole, by bisection
/// on [`Camera::sees_ball`].
pub fn largest_visible_radius(cameras: &[(Camera, (u32, u32))], centre: DVec3, upper: f64) -> f64 {
    let (mut lo, mut hi) = (0.0, upper);
    for _ in 0..50 {
        let mid = 0.5 * (lo + hi);
        if cameras
            .iter()
            .all(|(c, (w, h))| c.sees_ball(centre, mid, *w, *h))
        {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    lo
}
