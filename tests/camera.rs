//! Cameras: projection-matrix decomposition, rays, projection, downscaling, on random cameras
//! and on the shared DTU and NeRF-synthetic scenes.

mod common;

use common::Rng;
use glam::{DMat3, DMat4, DVec2, DVec3};
use idr::camera::{rotation_angle_between, Camera, DecomposeError, Pose};
use idr::data::{load_scene, LoadOptions};

fn random_camera(rng: &mut Rng) -> Camera {
    let pose = Pose {
        rotation: rng.rotation(),
        centre: rng.vec3(-5.0, 5.0),
    };
    Camera::from_intrinsics(
        rng.uniform(100.0, 3000.0),
        rng.uniform(100.0, 3000.0),
        rng.uniform(-50.0, 900.0),
        rng.uniform(-50.0, 700.0),
        rng.uniform(-20.0, 20.0),
        pose,
    )
}

fn max_abs_diff3(a: &DMat3, b: &DMat3) -> f64 {
    a.to_cols_array()
        .iter()
        .zip(b.to_cols_array())
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max)
}

#[test]
fn decomposition_recovers_random_k_r_t() {
    let mut rng = Rng::new(1);
    for i in 0..200 {
        let cam = random_camera(&mut rng);
        // P is projective: any non-zero scale, negative included, is the same camera.
        let lambda = if i % 2 == 0 {
            rng.uniform(0.01, 100.0)
        } else {
            -rng.uniform(0.01, 100.0)
        };
        let p = cam.projection() * lambda;
        let back = Camera::from_projection(&p).expect("decomposes");
        let k_scale = cam
            .k
            .to_cols_array()
            .iter()
            .fold(0.0f64, |m, v| m.max(v.abs()));
        assert!(
            max_abs_diff3(&back.k, &cam.k) <= 1e-9 * k_scale,
            "K: {:?} vs {:?}",
            back.k,
            cam.k
        );
        assert!(max_abs_diff3(&back.pose.rotation, &cam.pose.rotation) <= 1e-9);
        assert!((back.pose.translation() - cam.pose.translation()).length() <= 1e-9);
        assert!((back.pose.centre - cam.pose.centre).length() <= 1e-9);
        assert!((back.pose.rotation.determinant() - 1.0).abs() < 1e-12);
        assert!(back.fx() > 0.0 && back.fy() > 0.0);
        assert_eq!(back.k.z_axis.z, 1.0);
    }
}

#[test]
fn decomposition_refuses_singular_and_non_finite() {
    let mut rank2 = DMat4::IDENTITY;
    rank2.z_axis = glam::DVec4::new(1.0, 1.0, 0.0, 0.0); // third column = first + second
    rank2.x_axis = glam::DVec4::new(1.0, 0.0, 0.0, 0.0);
    rank2.y_axis = glam::DVec4::new(0.0, 1.0, 0.0, 0.0);
    assert_eq!(
        Camera::from_projection(&rank2),
        Err(DecomposeError::Singular)
    );
    assert_eq!(
        Camera::from_projection(&DMat4::ZERO),
        Err(DecomposeError::Singular)
    );
    let mut nan = DMat4::IDENTITY;
    nan.w_axis.x = f64::NAN;
    assert_eq!(
        Camera::from_projection(&nan),
        Err(DecomposeError::NonFinite)
    );
    let mut inf = DMat4::IDENTITY;
    inf.x_axis.y = f64::INFINITY;
    assert_eq!(
        Camera::from_projection(&inf),
        Err(DecomposeError::NonFinite)
    );
}

#[test]
fn ray_points_project_back_to_their_pixel() {
    let mut rng = Rng::new(2);
    for _ in 0..100 {
        let cam = random_camera(&mut rng);
        let pixel = DVec2::new(rng.uniform(-0.5, 799.5), rng.uniform(-0.5, 599.5));
        let d = cam.ray_direction(pixel);
        assert!((d.length() - 1.0).abs() < 1e-12);
        let (back, depth) = cam.project(cam.pose.centre + rng.uniform(0.1, 10.0) * d);
        assert!(depth > 0.0);
        assert!((back - pixel).length() < 1e-6, "{back} vs {pixel}");
    }
}

#[test]
fn downscaled_camera_maps_pixel_centres_exactly() {
    let mut rng = Rng::new(3);
    for factor in [2u32, 3, 4, 8] {
        let cam = random_camera(&mut rng);
        let small = cam.downscaled(factor);
        let n = factor as f64;
        for _ in 0..20 {
            let x = cam.pose.centre + cam.pose.forward() * 3.0 + rng.vec3(-1.0, 1.0);
            let (p, _) = cam.project(x);
            let (q, _) = small.project(x);
            let expected = (p + DVec2::splat(0.5)) / n - DVec2::splat(0.5);
            assert!(
                (q - expected).length() < 1e-6,
                "factor {factor}: {q} vs {expected}"
            );
        }
    }
}

#[test]
fn pose_perturbation_rotates_by_the_given_angle() {
    let mut rng = Rng::new(4);
    let pose = Pose {
        rotation: rng.rotation(),
        centre: rng.vec3(-1.0, 1.0),
    };
    let omega = DVec3::new(0.01, -0.02, 0.015);
    let moved = pose.perturbed(omega, DVec3::new(0.1, 0.0, 0.0));
    assert!(
        (rotation_angle_between(&pose.rotation, &moved.rotation) - omega.length()).abs() < 1e-12
    );
    assert!((moved.centre - pose.centre - DVec3::new(0.1, 0.0, 0.0)).length() < 1e-15);
    assert!((moved.rotation.determinant() - 1.0).abs() < 1e-12);
    let q = pose.quaternion();
    assert!(max_abs_diff3(&DMat3::from_quat(q), &pose.rotation) < 1e-12);
}

#[test]
fn sees_ball_matches_geometry() {
    // A camera at distance d looking at the origin with half field of view atan(W/2 / f)
    // sees a ball of radius r whole iff r <= d sin(half fov) (the narrower axis).
    let f = 500.0;
    let (w, h) = (400u32, 300u32);
    let d = 5.0;
    let pose = Pose {
        rotation: DMat3::IDENTITY,
        centre: DVec3::new(0.0, 0.0, -d),
    };
    let cam = Camera::from_intrinsics(
        f,
        f,
        (w as f64 - 1.0) / 2.0,
        (h as f64 - 1.0) / 2.0,
        0.0,
        pose,
    );
    let half = (h as f64 / 2.0 / f).atan();
    let limit = d * half.sin();
    assert!(cam.sees_ball(DVec3::ZERO, limit * 0.999, w, h));
    assert!(!cam.sees_ball(DVec3::ZERO, limit * 1.001, w, h));
    assert!(
        !cam.sees_ball(DVec3::new(0.0, 0.0, -10.0), 0.1, w, h),
        "behind the camera"
    );
}

#[test]
fn dtu_cameras_are_proper_and_see_the_object() {
    for file in [
        "cameras.npz",
        "cameras_sphere.npz",
        "cameras_linear_init.npz",
        "cameras_large.npz",
    ] {
        let opts = LoadOptions {
            cameras: Some(file.into()),
            ..Default::default()
        };
        let scene = load_scene(&common::dtu(), &opts).expect("dtu_scan65 loads");
        assert_eq!(scene.views.len(), 49);
        for v in &scene.views {
            let r = v.camera.pose.rotation;
            assert!(
                max_abs_diff3(&(r.transpose() * r), &DMat3::IDENTITY) < 1e-9,
                "{file} {}",
                v.name
            );
            assert!((r.determinant() - 1.0).abs() < 1e-9);
            // The centre is P's null vector: it projects nowhere (h.z = 0) in its own view.
            let h = v.camera.projection() * v.camera.pose.centre.extend(1.0);
            assert!(
                h.truncate().length() < 1e-9 * v.camera.fx(),
                "{file} {}: P C = {h}",
                v.name
            );
            // The object centre lies in front of every camera, inside its mask.
            let (p, depth) = v.camera.project(DVec3::ZERO);
            assert!(depth > 0.0, "{file} {}: object behind the camera", v.name);
            let mask = v.mask.as_ref().expect("dtu has masks");
            let (col, row) = (p.x.round(), p.y.round());
            assert!(
                col >= 0.0 && row >= 0.0 && col < mask.width as f64 && row < mask.height as f64
            );
            assert!(
                mask.get(col as u32, row as u32),
                "{file} {}: centre at {p} outside the mask",
                v.name
            );
        }
    }
}

#[test]
fn rays_of_real_scenes_project_back() {
    for dir in [common::dtu(), common::lego()] {
        let scene = load_scene(&dir, &LoadOptions::default()).expect("scene loads");
        let mut rng = Rng::new(5);
        for v in scene.views.iter().step_by(7) {
            for _ in 0..10 {
                let pixel = DVec2::new(
                    rng.uniform(-0.5, v.image.width as f64 - 0.5),
                    rng.uniform(-0.5, v.image.height as f64 - 0.5),
                );
                let x =
                    v.camera.pose.centre + rng.uniform(0.5, 5.0) * v.camera.ray_direction(pixel);
                let (back, depth) = v.camera.project(x);
                assert!(depth > 0.0);
                assert!(
                    (back - pixel).length() < 1e-6,
                    "{}: {back} vs {pixel}",
                    dir.display()
                );
            }
        }
    }
}

#[test]
fn loading_downscaled_keeps_projections_consistent() {
    let full = load_scene(&common::dtu(), &LoadOptions::default()).unwrap();
    let half = load_scene(
        &common::dtu(),
        &LoadOptions {
            downscale: 3,
            ..Default::default()
        },
    )
    .unwrap();
    assert_eq!(
        (half.views[0].image.width, half.views[0].image.height),
        (266, 200)
    );
    let mut rng = Rng::new(6);
    for (a, b) in full.views.iter().zip(&half.views) {
        let x = rng.vec3(-0.5, 0.5);
        let (p, _) = a.camera.project(x);
        let (q, _) = b.camera.project(x);
        let expected = (p + DVec2::splat(0.5)) / 3.0 - DVec2::splat(0.5);
        assert!((q - expected).length() < 1e-6);
    }
}

/// A camera at `centre` looking at the origin, with pinhole intrinsics.
fn looking_at_origin(centre: DVec3) -> Camera {
    let pose = Pose::look_at(centre, DVec3::ZERO, DVec3::Z).unwrap();
    Camera::from_intrinsics(100.0, 100.0, 50.0, 40.0, 0.0, pose)
}

/// Three key cameras at different distances and elevations.
fn path_keys() -> [Camera; 3] {
    [
        looking_at_origin(DVec3::new(2.0, 0.0, 0.5)),
        looking_at_origin(DVec3::new(0.0, 3.0, 1.0)),
        looking_at_origin(DVec3::new(-2.5, -1.0, 1.5)),
    ]
}

/// A camera-to-world rotation is orthonormal with determinant +1.
fn assert_rotation(r: &DMat3) {
    let err = max_abs_diff3(&(r.transpose() * *r), &DMat3::IDENTITY);
    assert!(
        err < 1e-12 && (r.determinant() - 1.0).abs() < 1e-12,
        "{r:?}"
    );
}

#[test]
fn orbit_circles_at_the_mean_distance_and_elevation_looking_at_the_origin() {
    use idr::camera_path::{camera_path, PathKind};
    let keys = path_keys();
    let distance = keys.iter().map(|c| c.pose.centre.length()).sum::<f64>() / 3.0;
    let elevation = keys
        .iter()
        .map(|c| (c.pose.centre.z / c.pose.centre.length()).asin())
        .sum::<f64>()
        / 3.0;
    let path = camera_path(PathKind::Orbit, &keys, 12);
    assert_eq!(path.len(), 12);
    for (f, camera) in path.iter().enumerate() {
        let c = camera.pose.centre;
        assert!((c.length() - distance).abs() < 1e-12, "frame {f}: {c}");
        assert!((c.z / c.length() - elevation.sin()).abs() < 1e-12);
        let azimuth = c.y.atan2(c.x).rem_euclid(std::f64::consts::TAU);
        let expected = f as f64 * std::f64::consts::TAU / 12.0;
        assert!(
            (azimuth - expected).abs() < 1e-9,
            "frame {f}: {azimuth} vs {expected}"
        );
        assert!((camera.pose.forward() + c / c.length()).length() < 1e-12);
        assert_rotation(&camera.pose.rotation);
        assert_eq!(camera.k, keys[0].k, "the first key's intrinsics");
    }
}

#[test]
fn spline_passes_through_the_keys_with_interpolated_distance() {
    use idr::camera_path::{camera_path, PathKind};
    let keys = path_keys();
    // 9 frames over 2 segments: frames 0, 4 and 8 are the keys.
    let path = camera_path(PathKind::Spline, &keys, 9);
    assert_eq!(path.len(), 9);
    for (f, key) in [(0, &keys[0]), (4, &keys[1]), (8, &keys[2])] {
        let pose = &path[f].pose;
        assert!(
            (pose.centre - key.pose.centre).length() < 1e-12,
            "frame {f}"
        );
        assert!(
            max_abs_diff3(&pose.rotation, &key.pose.rotation) < 1e-12,
            "frame {f}"
        );
    }
    for (f, camera) in path.iter().enumerate() {
        assert_rotation(&camera.pose.rotation);
        // Within a segment the distance moves monotonically between the keys' distances.
        let segment = (f / 4).min(1);
        let (da, db) = (
            keys[segment].pose.centre.length(),
            keys[segment + 1].pose.centre.length(),
        );
        let d = camera.pose.centre.length();
        assert!(
            d >= da.min(db) - 1e-12 && d <= da.max(db) + 1e-12,
            "frame {f}: {d}"
        );
    }
    // Eased: the first step of a segment is shorter than its middle step.
    let step = |f: usize| (path[f + 1].pose.centre - path[f].pose.centre).length();
    assert!(step(0) < step(1) && step(3) < step(2));
}
