//! Synthetic scenes: written in the IDR layout, loaded back by the scene loader, cameras and
//! masks consistent with the ground-truth mesh, exact depth maps, and the `synth` command.

mod common;

use glam::{DVec2, DVec3};
use idr::data::{load_scene, LoadOptions};
use idr::mesh::bvh::Bvh;
use idr::mesh::ply::read_ply;
use idr::mesh::shapes::{cuboid, sphere, torus};
use idr::mesh::topology::is_closed;
use idr::raster::Light;
use idr::synth::{
    synthesize, write_synth_scene, AlbedoPattern, CameraLayout, SynthSettings, GT_POINTS,
};

fn settings(layout: CameraLayout) -> SynthSettings {
    SynthSettings {
        views: 8,
        layout,
        width: 80,
        height: 60,
        albedo: AlbedoPattern::Checker,
        light: Light {
            direction: DVec3::new(0.3, -0.5, 0.8),
            ambient: 0.3,
            direct: 0.7,
        },
        light_frame: idr::raster::LightFrame::World,
        shadows: true,
        psf: 0.5,
        noise: 0.01,
        seed: 4,
    }
}

#[test]
fn shapes_are_closed_and_outward() {
    for mesh in [
        sphere(1.0, 3),
        torus(1.0, 0.4, 32, 16),
        cuboid(DVec3::new(0.8, 0.6, 0.4), 4),
    ] {
        assert!(is_closed(&mesh));
        assert!(idr::mesh::measure::signed_volume(&mesh) > 0.0);
    }
    let b = cuboid(DVec3::new(0.8, 0.6, 0.4), 4);
    assert!((idr::mesh::measure::signed_volume(&b) - 1.6 * 1.2 * 0.8).abs() < 1e-12);
    let t = torus(1.0, 0.4, 200, 100);
    let exact = 2.0 * std::f64::consts::PI.powi(2) * 1.0 * 0.4 * 0.4;
    assert!((idr::mesh::measure::signed_volume(&t) - exact).abs() < 2e-3 * exact);
}

#[test]
fn synthesised_scene_loads_back_and_masks_hold_the_mesh() {
    // A mesh away from the origin and not unit-sized: the normalisation must handle it.
    let mut mesh = torus(10.0, 4.0, 48, 24);
    mesh.positions
        .iter_mut()
        .for_each(|p| *p += DVec3::new(100.0, -50.0, 20.0));
    for layout in [CameraLayout::Dtu, CameraLayout::Full] {
        let s = settings(layout);
        let scene = synthesize(&mesh, &s).unwrap();
        let dir = common::tempdir().unwrap();
        write_synth_scene(dir.path(), &mesh, &scene, 1, true).unwrap();
        let loaded = load_scene(dir.path(), &LoadOptions::default()).unwrap();
        assert_eq!(loaded.views.len(), 8);
        assert!(loaded.has_masks());
        let inv = loaded.scale_mat.inverse();
        for (v, original) in loaded.views.iter().zip(&scene.views) {
            assert!((v.camera.pose.centre - original.camera.pose.centre).length() < 1e-9);
            assert!(v.camera.sees_ball(DVec3::ZERO, 1.0, 80, 60), "{}", v.name);
            let mask = v.mask.as_ref().unwrap();
            assert!(mask.coverage() > 0.02);
            for p in mesh.positions.iter().step_by(7) {
                let (px, depth) = v.camera.project(inv.transform_point3(*p));
                assert!(depth > 0.0);
                let (c, r) = (px.x.round() as i64, px.y.round() as i64);
                let near_mask = (-1..=1).any(|dy| {
                    (-1..=1).any(|dx| {
                        let (x, y) = (c + dx, r + dy);
                        x >= 0 && y >= 0 && x < 80 && y < 60 && mask.get(x as u32, y as u32)
                    })
                });
                assert!(
                    near_mask,
                    "{layout:?} view {}: vertex {p} projects to {px} outside the mask",
                    v.name
                );
            }
        }
        let gt = read_ply(&dir.path().join("gt_mesh.ply")).unwrap();
        assert_eq!(
            gt.positions, mesh.positions,
            "ground truth in world coordinates"
        );
        let pts = read_ply(&dir.path().join("gt_points.ply")).unwrap();
        assert_eq!(pts.positions.len(), GT_POINTS);
        let bvh = Bvh::new(&mesh);
        assert!(pts
            .positions
            .iter()
            .step_by(997)
            .all(|&p| bvh.closest_point(p).unwrap().distance < 1e-9));
        for sub in ["depth", "normal", "coverage"] {
            assert_eq!(
                std::fs::read_dir(dir.path().join(sub)).unwrap().count(),
                8,
                "{sub}/"
            );
        }
    }
}

#[test]
fn depth_maps_match_ray_casting() {
    let mesh = sphere(1.0, 5);
    let mut s = settings(CameraLayout::Dtu);
    s.views = 2;
    let scene = synthesize(&mesh, &s).unwrap();
    // Normalised space: the sphere of radius 1/1.1 at the origin.
    let r = 1.0 / 1.1;
    for (v, render) in scene.views.iter().zip(&scene.renders) {
        let (col, row) = (40u32, 30u32);
        let p = (row * 80 + col) as usize;
        assert!(
            (render.coverage[p] - 1.0).abs() < 1e-9,
            "centre pixel covered"
        );
        // Ray through the pixel centre against the exact sphere: the polyhedral depth is
        // within the tessellation's sagitta (≤ 1e-3 of the radius at level 5).
        let d = v.camera.ray_direction(DVec2::new(col as f64, row as f64));
        let c = v.camera.pose.centre;
        let b = c.dot(d);
        let t = -b - (b * b - c.length_squared() + r * r).sqrt();
        let z = t * d.dot(v.camera.pose.forward());
        assert!(
            (render.depth[p] - z).abs() < 2e-3,
            "depth {} vs {z}",
            render.depth[p]
        );
        let n = (c + t * d).normalize();
        assert!(
            render.normal[p].dot(n) > 0.99,
            "normal {} vs {n}",
            render.normal[p]
        );
    }
}

#[test]
fn synth_command_writes_a_scene() {
    let dir = common::tempdir().unwrap();
    let out = dir.path().join("box");
    let run = |args: &[&str]| {
        std::process::Command::new(env!("CARGO_BIN_EXE_idr"))
            .args(args)
            .output()
            .unwrap()
    };
    let o = run(&[
        "synth",
        "--shape",
        "box",
        "--views",
        "5",
        "--res",
        "64x48",
        "--noise",
        "0.02",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(String::from_utf8_lossy(&o.stdout).contains("per view"));
    let scene = load_scene(&out, &LoadOptions::default()).unwrap();
    assert_eq!(scene.views.len(), 5);
    assert_eq!(
        (scene.views[0].image.width, scene.views[0].image.height),
        (64, 48)
    );
    let o = run(&["synth", "--shape", "box", "--out", out.to_str().unwrap()]);
    assert!(!o.status.success() && String::from_utf8_lossy(&o.stderr).contains("--overwrite"));
    let o = run(&[
        "synth",
        "--shape",
        "box",
        "--res",
        "64by48",
        "--out",
        dir.path().join("x").to_str().unwrap(),
    ]);
    assert!(!o.status.success() && String::from_utf8_lossy(&o.stderr).contains("WIDTHxHEIGHT"));
}
