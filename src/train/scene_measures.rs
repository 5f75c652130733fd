//! What a scene's data say about the settings a run needs (the measurements behind
//! [`super::decisions`]), as plain functions of the views and, where there are masks, their
//! visual hull (normalised space, bounding sphere of radius r):
//! - camera consistency: the fraction of each view's object pixels whose ray holds a point
//!   that every other view sees inside its mask (to a tolerance of a few pixels) — the visual
//!   hull's reprojection onto the masks, without a grid ([`mask_agreement`]);
//! - colour agreement (Lambertian or not): at points of the hull, the colours of the views that
//!   see them (the first hull crossing along the ray, inside the mask); the spread of a point
//!   is the RMS deviation of its colours from their mean, s = √(Σ_v ‖c_v − c̄‖² / (3 n)), and
//!   the scene's figure the median of s over the points seen by at least three views;
//! - object coverage and pixel footprint: the mean fraction of object pixels, and the size of
//!   a pixel at the object's centre, d / f (d the camera centre's distance to the origin, f the
//!   focal length in pixels);
//! - background: the mean and spread of the colours outside the masks (without masks: of the
//!   image border, a frame 2% of the image's size wide).

use glam::{DVec2, DVec3};
use rayon::prelude::*;

use crate::data::image::dilate;
use crate::data::{Mask, RgbImage, Scene, View};
use crate::mesh::bvh::Bvh;
use crate::mesh::TriMesh;
use crate::trace::sphere_tracing::sphere_chord;

/// The object pixels of `view` (at most about `budget`, evenly strided) as (col, row).
fn object_pixels(view: &View, budget: usize) -> Vec<(u32, u32)> {
    let Some(mask) = &view.mask else {
        return Vec::new();
    };
    let all: Vec<(u32, u32)> = (0..mask.height)
        .flat_map(|r| (0..mask.width).map(move |c| (c, r)))
        .filter(|&(c, r)| mask.get(c, r))
        .collect();
    let stride = all.len().div_ceil(budget.max(1)).max(1);
    all.into_iter().step_by(stride).collect()
}

/// The ray of pixel (col, row)'s centre: (origin, unit direction).
fn pixel_ray(view: &View, (col, row): (u32, u32)) -> (DVec3, DVec3) {
    let camera = &view.camera;
    // Camera::ray_direction is already of unit length.
    let dir = camera.ray_direction(DVec2::new(col as f64, row as f64));
    (camera.pose.centre, dir)
}

/// Per view (in order), the fraction of its object pixels (at most `budget`, strided) whose
/// ray holds a point x of the bounding sphere (radius `radius`) that every other view seeing x
/// has inside its mask dilated by `tolerance_px` pixels; 1 for a view without object pixels.
/// With consistent cameras and masks it is 1: the ray crosses the object, which every view sees
/// inside its mask. The ray is sampled at Δt = ½ `tolerance_px` · (the scene's pixel footprint),
/// so that the object's nearest sample projects within about half the tolerance of it (at most
/// 1024 samples per ray). No grid: thin parts count as much as thick ones.
pub fn mask_agreement(scene: &Scene, radius: f64, budget: usize, tolerance_px: u32) -> Vec<f64> {
    let dilated: Vec<Option<Mask>> = scene
        .views
        .par_iter()
        .map(|v| v.mask.as_ref().map(|m| dilate(m, tolerance_px)))
        .collect();
    let step =
        (0.5 * tolerance_px.max(1) as f64 * pixel_footprint(scene)).max(2.0 * radius / 1024.0);
    let agrees = |x: DVec3, own: usize| {
        scene
            .views
            .iter()
            .zip(&dilated)
            .enumerate()
            .all(|(k, (view, mask))| {
                let Some(mask) = mask.as_ref().filter(|_| k != own) else {
                    return true;
                };
                view.camera
                    .pixel_of(x, mask.width, mask.height)
                    .is_none_or(|(c, r)| mask.get(c, r))
            })
    };
    scene
        .views
        .par_iter()
        .enumerate()
        .map(|(i, view)| {
            let pixels = object_pixels(view, budget);
            if pixels.is_empty() {
                return 1.0;
            }
            let confirmed = pixels
                .iter()
                .filter(|&&p| {
                    let (o, d) = pixel_ray(view, p);
                    let Some((t0, t1)) = sphere_chord(o, d, radius) else {
                        return false;
                    };
                    let n = ((t1 - t0) / step).ceil().max(1.0) as usize;
                    (0..=n).any(|k| agrees(o + (t0 + (t1 - t0) * k as f64 / n as f64) * d, i))
                })
                .count();
            confirmed as f64 / pixels.len() as f64
        })
        .collect()
}

/// The colour of `image` at pixel (col, row).
fn colour(image: &RgbImage, (col, row): (u32, u32)) -> DVec3 {
    let [r, g, b] = image.get(col, row);
    DVec3::new(r as f64, g as f64, b as f64)
}

/// The median of the per-point colour spreads s (module doc) over points of `hull` seen by at
/// least three views, with the number of such points; None when no point is. Points: the first
/// hull crossings of each view's object-pixel rays (at most `budget` per view), each looked up
/// in the other views that see it first along their own ray (within `tolerance`) inside their
/// mask.
pub fn colour_spread(
    scene: &Scene,
    hull: &TriMesh,
    budget: usize,
    tolerance: f64,
) -> Option<(f64, usize)> {
    let bvh = Bvh::new(hull);
    let per_view = (budget / scene.views.len().max(1)).max(16);
    let points: Vec<DVec3> = scene
        .views
        .iter()
        .flat_map(|view| {
            object_pixels(view, per_view)
                .into_iter()
                .filter_map(|p| {
                    let (o, d) = pixel_ray(view, p);
                    bvh.first_hit(o, d, f64::INFINITY).map(|h| o + h.t * d)
                })
                .collect::<Vec<_>>()
        })
        .collect();
    let mut spreads: Vec<f64> = points
        .par_iter()
        .filter_map(|&x| {
            let colours: Vec<DVec3> = scene
                .views
                .iter()
                .filter_map(|view| {
                    let mask = view.mask.as_ref()?;
                    let pixel = view.camera.pixel_of(x, mask.width, mask.height)?;
                    let centre = view.camera.pose.centre;
                    let distance = (x - centre).length();
                    let first = bvh.first_hit(centre, (x - centre) / distance, f64::INFINITY)?;
                    (mask.get(pixel.0, pixel.1) && (first.t - distance).abs() <= tolerance)
                        .then(|| colour(&view.image, pixel))
                })
                .collect();
            (colours.len() >= 3).then(|| rms_spread(&colours))
        })
        .collect();
    if spreads.is_empty() {
        return None;
    }
    spreads.sort_by(f64::total_cmp);
    Some((spreads[spreads.len() / 2], spreads.len()))
}

/// s = √(Σ_v ‖c_v − c̄‖² / (3 n)) of n ≥ 1 colours.
pub fn rms_spread(colours: &[DVec3]) -> f64 {
    let n = colours.len().max(1) as f64;
    let mean = colours.iter().copied().sum::<DVec3>() / n;
    let sum: f64 = colours.iter().map(|c| (*c - mean).length_squared()).sum();
    (sum / (3.0 * n)).sqrt()
}

/// The mean fraction of object pixels over the views with masks (None without masks).
pub fn object_coverage(scene: &Scene) -> Option<f64> {
    let masks: Vec<f64> = scene
        .views
        .iter()
        .filter_map(|v| v.mask.as_ref().map(|m| m.coverage()))
        .collect();
    (!masks.is_empty()).then(|| masks.iter().sum::<f64>() / masks.len() as f64)
}

/// The smallest over the views of a pixel's size at the origin, d / f (normalised units).
pub fn pixel_footprint(scene: &Scene) -> f64 {
    scene
        .views
        .iter()
        .map(|v| {
            let f = v.camera.fx().abs().max(v.camera.fy().abs()).max(1e-12);
            v.camera.pose.centre.length() / f
        })
        .fold(f64::INFINITY, f64::min)
}

/// Mean colour and RMS spread (as [`rms_spread`]) of the background pixels: outside the masks,
/// or without masks the image border; None when there are none.
pub fn background_colour(scene: &Scene) -> Option<(DVec3, f64)> {
    let colours: Vec<DVec3> = scene
        .views
        .iter()
        .flat_map(|view| {
            let image = &view.image;
            let (w, h) = (image.width, image.height);
            let frame = ((w.min(h) as f64 * 0.02).ceil() as u32).max(1);
            let background = |c: u32, r: u32| match &view.mask {
                Some(mask) => !mask.get(c, r),
                None => c < frame || r < frame || c + frame >= w || r + frame >= h,
            };
            // Every fourth pixel each way is plenty for a mean.
            (0..h)
                .step_by(4)
                .flat_map(move |r| (0..w).step_by(4).map(move |c| (c, r)))
                .filter(|&(c, r)| background(c, r))
                .map(|p| colour(image, p))
                .collect::<Vec<_>>()
        })
        .collect();
    if colours.is_empty() {
        return None;
    }
    let n = colours.len() as f64;
    Some((
        colours.iter().copied().sum::<DVec3>() / n,
        rms_spread(&colours),
    ))
}
