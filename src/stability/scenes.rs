//! Stability cases: scenes at the edges of what the loaders and the trainer assume. The same
//! scene written at world scales 1e-3 … 1e3 and far from the origin (the loaders' f64
//! normalisation must absorb it), an object tiny in or touching its bounding sphere, cameras
//! inside the sphere, very far away, straight below, and only two of them.

use glam::{DMat4, DVec3};

use super::harness::{relative_difference, scratch, torus_scene, train_and_score, Scores};
use super::{Budget, Case, Observed};
use crate::camera::{Camera, Pose};
use crate::data::writer::write_idr_scene;
use crate::data::{load_scene, LoadOptions, Scene};
use crate::error::Result;
use crate::mesh::shapes;
use crate::synth::{camera_directions, CameraLayout};
use crate::synth_sdf::{raycast_views, AnalyticShape, RaycastSettings};

/// The scene cases.
pub fn cases() -> Vec<Case> {
    vec![
        Case {
            name: "scene_scale_and_offset",
            extreme: "one scene written at world scales 1e-3, 1, 1e3 and offset by 1e4",
            expected:
                "normalised cameras equal to 1e-9; Chamfer and PSNR after the same steps within 5%",
            check: scene_scale_and_offset,
        },
        Case {
            name: "object_small_in_bounding_sphere",
            extreme: "a sphere of radius 0.05 in the unit bounding sphere (views zoomed on it)",
            expected: "sound run; found, not resolved (IDR's scales: init radius 0.6, softplus β 100): Chamfer ≤ 25% of the radius, mask IoU ≥ 0.5",
            check: |b| sphere_case(b, 0.05, |_| 0.25 * 0.05, 0.5),
        },
        Case {
            name: "object_touching_bounding_sphere",
            extreme: "a sphere of radius 0.97 in the unit bounding sphere",
            expected: "sound run; Chamfer ≤ half a pixel's footprint, mask IoU ≥ 0.8",
            check: |b| sphere_case(b, 0.97, |half_pixel| half_pixel, 0.8),
        },
        Case {
            name: "cameras_inside_bounding_sphere",
            extreme: "camera centres at distance 0.8 (bounding sphere 1), object radius 0.3",
            expected: "sound run; mask IoU ≥ 0.8",
            check: |b| camera_case(b, 0.8, &ring(b)),
        },
        Case {
            name: "cameras_far_narrow_field",
            extreme: "cameras 10× farther (distance 30) with 10× the focal length",
            expected: "sound run; mask IoU ≥ 0.8",
            check: |b| camera_case(b, 30.0, &ring(b)),
        },
        Case {
            name: "camera_straight_below",
            extreme: "DTU-like views plus one from straight below (look-at up vector degenerate)",
            expected: "valid rotation (RᵀR = I, det 1); sound run; mask IoU ≥ 0.8",
            check: camera_straight_below,
        },
        Case {
            name: "two_views_only",
            extreme: "two views, 100° apart in azimuth",
            expected: "sound run; training-view mask IoU ≥ 0.8",
            check: |b| camera_case(b, 3.0, &camera_directions(CameraLayout::Dtu, 2)),
        },
    ]
}

/// Rendering settings of a budget.
fn settings(budget: Budget) -> RaycastSettings {
    RaycastSettings {
        views: budget.pick(8, 16),
        width: budget.pick(32, 64),
        height: budget.pick(24, 48),
        ..RaycastSettings::default()
    }
}

/// Steps of the training runs of a budget.
fn steps(budget: Budget) -> usize {
    budget.pick(100, 600)
}

/// Largest difference between two scenes' cameras, relative to the size of K (intrinsics)
/// and in normalised units (centres, rotations).
fn camera_difference(a: &Scene, b: &Scene) -> f64 {
    a.views
        .iter()
        .zip(&b.views)
        .map(|(u, v)| {
            let (cu, cv) = (&u.camera, &v.camera);
            let k = (cu.k - cv.k)
                .abs()
                .to_cols_array()
                .into_iter()
                .fold(0.0, f64::max)
                / cu.k.abs().to_cols_array().into_iter().fold(0.0, f64::max);
            let c = (cu.pose.centre - cv.pose.centre).abs().max_element();
            let r = (cu.pose.rotation - cv.pose.rotation)
                .abs()
                .to_cols_array()
                .into_iter()
                .fold(0.0, f64::max);
            k.max(c).max(r)
        })
        .fold(0.0, f64::max)
}

fn scene_scale_and_offset(budget: Budget) -> Result<Observed> {
    let (scene, truth) = torus_scene(budget.pick(4, 16), budget.pick(32, 64), budget.pick(24, 48));
    let placements = [(1.0, 0.0), (1e-3, 0.0), (1e3, 0.0), (1.0, 1e4)];
    let dir = scratch()?;
    let mut runs: Vec<(f64, f64, f64, Scores)> = Vec::new();
    let mut sound = true;
    for (k, &(scale, offset)) in placements.iter().enumerate() {
        let scale_mat =
            DMat4::from_translation(DVec3::splat(offset)) * DMat4::from_scale(DVec3::splat(scale));
        let path = dir.path().join(format!("scene{k}"));
        write_idr_scene(&path, &scene.views, &scale_mat, false)?;
        let loaded = load_scene(&path, &LoadOptions::default())?;
        let (ok, _, scores) =
            train_and_score(&loaded, &truth, steps(budget), budget.pick(64, 128))?;
        sound &= ok;
        runs.push((scale, offset, camera_difference(&loaded, &scene), scores));
    }
    let reference = runs[0].3;
    let mut pass = sound;
    let mut text = Vec::new();
    for &(scale, offset, cameras, scores) in &runs {
        let dc = relative_difference(
            scores.chamfer.unwrap_or(f64::NAN),
            reference.chamfer.unwrap_or(f64::NAN),
        );
        let dp = relative_difference(
            scores.psnr.unwrap_or(f64::NAN),
            reference.psnr.unwrap_or(f64::NAN),
        );
        pass &= cameras <= 1e-9 && dc <= 0.05 && dp <= 0.05;
        text.push(format!(
            "scale {scale:e} offset {offset:e}: cameras Δ {cameras:.1e}, {scores} (Δ {:.2}%, {:.2}%)",
            100.0 * dc,
            100.0 * dp
        ));
    }
    Ok(Observed::new(pass, text.join("; ")))
}

/// A sphere of `radius` seen from the usual directions at distance 3, each view zoomed on it
/// ([`cameras_at`]); passes with a sound run, a Chamfer distance ≤ `chamfer_bound(half a
/// pixel's footprint at the object's centre, d / 2f)` and mask IoU ≥ `min_iou`.
fn sphere_case(
    budget: Budget,
    radius: f64,
    chamfer_bound: fn(f64) -> f64,
    min_iou: f64,
) -> Result<Observed> {
    let settings = settings(budget);
    let cameras = cameras_at(&ring(budget), 3.0, radius, settings.width, settings.height);
    let bound = chamfer_bound(3.0 / (2.0 * cameras[0].k.x_axis.x));
    let scene = raycast_views(AnalyticShape::Sphere { radius }, &cameras, &settings);
    let (sound, text, scores) = train_and_score(
        &scene,
        &shapes::sphere(radius, 4),
        steps(budget),
        budget.pick(64, 128),
    )?;
    let chamfer_ok = scores.chamfer.is_some_and(|c| c <= bound);
    let iou_ok = scores.mask_iou.is_some_and(|i| i >= min_iou);
    Ok(Observed::new(
        sound && chamfer_ok && iou_ok,
        format!("{text} (Chamfer bound {bound:.4})"),
    ))
}

/// The radius of the sphere the camera cases look at.
const CAMERA_CASE_RADIUS: f64 = 0.3;

/// Cameras at `distance` from the origin in `directions`, looking at it, the focal length
/// chosen so that a sphere of `radius` fills 90% of the image's half-height
/// (f = 0.9 h / tan(asin(r / d))): 10× the distance is 10× the focal length.
fn cameras_at(
    directions: &[DVec3],
    distance: f64,
    radius: f64,
    width: u32,
    height: u32,
) -> Vec<Camera> {
    let half = 0.5 * width.min(height) as f64 - 1.0;
    let f = 0.9 * half / (radius / distance).asin().tan();
    directions
        .iter()
        .map(|&d| {
            let centre = distance * d.normalize();
            let pose = Pose::look_at(centre, DVec3::ZERO, DVec3::Z)
                .or_else(|| Pose::look_at(centre, DVec3::ZERO, DVec3::Y))
                .expect("camera off the centre");
            let (cx, cy) = ((width as f64 - 1.0) / 2.0, (height as f64 - 1.0) / 2.0);
            Camera::from_intrinsics(f, f, cx, cy, 0.0, pose)
        })
        .collect()
}

/// The sphere of [`CAMERA_CASE_RADIUS`] seen from `directions` at `distance`; passes with a
/// sound run and mask IoU ≥ 0.8.
fn camera_case(budget: Budget, distance: f64, directions: &[DVec3]) -> Result<Observed> {
    let settings = settings(budget);
    let cameras = cameras_at(
        directions,
        distance,
        CAMERA_CASE_RADIUS,
        settings.width,
        settings.height,
    );
    let scene = raycast_views(
        AnalyticShape::Sphere {
            radius: CAMERA_CASE_RADIUS,
        },
        &cameras,
        &settings,
    );
    let truth = shapes::sphere(CAMERA_CASE_RADIUS, 4);
    let (sound, text, scores) =
        train_and_score(&scene, &truth, steps(budget), budget.pick(64, 128))?;
    let iou_ok = scores.mask_iou.is_some_and(|i| i >= 0.8);
    Ok(Observed::new(sound && iou_ok, text))
}

/// The usual camera directions of a budget.
fn ring(budget: Budget) -> Vec<DVec3> {
    camera_directions(CameraLayout::Full, settings(budget).views)
}

fn camera_straight_below(budget: Budget) -> Result<Observed> {
    let mut directions = camera_directions(CameraLayout::Dtu, settings(budget).views - 1);
    directions.push(-DVec3::Z);
    let s = settings(budget);
    let below = cameras_at(&[-DVec3::Z], 3.0, CAMERA_CASE_RADIUS, s.width, s.height)[0]
        .pose
        .rotation;
    let orthonormality = (below.transpose() * below - glam::DMat3::IDENTITY)
        .abs()
        .to_cols_array()
        .into_iter()
        .fold(0.0, f64::max);
    let det = below.determinant();
    let observed = camera_case(budget, 3.0, &directions)?;
    Ok(Observed::new(
        observed.pass && orthonormality < 1e-12 && (det - 1.0).abs() < 1e-12,
        format!(
            "|RᵀR − I| {orthonormality:.1e}, det {det:.12}; {}",
            observed.text
        ),
    ))
}
