//! Scene loading: the shared DTU and NeRF-synthetic scenes, the IDR writer round trip, PNG
//! variants, and every bad-input case giving an error that names the file and the problem.

mod common;

use std::path::Path;

use glam::{DMat4, DVec3};
use idr::data::image::{read_png, write_mask_png};
use idr::data::npz::write_camera_matrices;
use idr::data::writer::write_idr_scene;
use idr::data::{detect_format, load_scene, Background, Format, Grid, LoadOptions};
use idr::Error;

fn load(dir: &Path) -> idr::Result<idr::data::Scene> {
    load_scene(dir, &LoadOptions::default())
}

/// The message of a load that must fail.
fn load_error(dir: &Path) -> String {
    match load(dir) {
        Ok(_) => panic!("{} loaded but should not", dir.display()),
        Err(e) => e.to_string(),
    }
}

/// A tiny IDR scene written to a fresh temporary folder.
fn tiny_scene(n: usize) -> common::TempDir {
    let dir = common::tempdir().unwrap();
    let scale =
        DMat4::from_translation(DVec3::new(10.0, -5.0, 2.0)) * DMat4::from_scale(DVec3::splat(7.0));
    write_idr_scene(dir.path(), &common::ring_views(n, 40, 30), &scale, true).unwrap();
    dir
}

#[test]
fn dtu_loads_with_masks_and_paired_names() {
    let scene = load(&common::dtu()).unwrap();
    assert_eq!(scene.format, Format::Idr);
    assert_eq!(scene.views.len(), 49);
    assert!(scene.has_masks());
    assert_eq!(scene.views[12].name, "000012");
    for v in &scene.views {
        assert_eq!((v.image.width, v.image.height), (800, 600));
        assert!(v
            .image
            .data
            .iter()
            .flatten()
            .all(|c| (0.0..=1.0).contains(c)));
    }
    // The scene's normalisation is IDR's scale_mat: a uniform scale and a translation.
    let s = scene.scale_mat;
    assert!(
        s.x_axis.x > 0.0
            && (s.x_axis.x - s.y_axis.y).abs() < 1e-9
            && (s.x_axis.x - s.z_axis.z).abs() < 1e-9
    );
}

#[test]
fn neus_layout_is_detected_from_cameras_sphere() {
    let dir = tiny_scene(3);
    std::fs::rename(
        dir.path().join("cameras.npz"),
        dir.path().join("cameras_sphere.npz"),
    )
    .unwrap();
    assert_eq!(detect_format(dir.path()).unwrap(), Format::Neus);
    let scene = load(dir.path()).unwrap();
    assert_eq!(scene.format, Format::Neus);
    assert_eq!(scene.views.len(), 3);
}

#[test]
fn lego_loads_with_alpha_masks_on_either_background() {
    let black = load(&common::lego()).unwrap();
    assert_eq!(black.format, Format::Blender);
    assert_eq!(black.views.len(), 100);
    let white = load_scene(
        &common::lego(),
        &LoadOptions {
            background: Background::White,
            ..Default::default()
        },
    )
    .unwrap();
    let (b, w) = (&black.views[0], &white.views[0]);
    let mask = b.mask.as_ref().unwrap();
    let cov = mask.coverage();
    assert!(cov > 0.1 && cov < 0.6, "coverage {cov}");
    // Corner pixels are transparent: black on black, white on white.
    assert_eq!(b.image.get(0, 0), [0.0; 3]);
    assert_eq!(w.image.get(0, 0), [1.0; 3]);
    assert!(!mask.get(0, 0));
    // Every camera is outside the normalised unit sphere and the object centre projects into
    // every mask.
    for v in &black.views {
        assert!(v.camera.pose.centre.length() > 1.0);
        let (p, depth) = v.camera.project(DVec3::ZERO);
        assert!(depth > 0.0);
        assert!(
            v.mask
                .as_ref()
                .unwrap()
                .get(p.x.round() as u32, p.y.round() as u32),
            "{}",
            v.name
        );
    }
}

#[test]
fn lego_normalisation_holds_the_visual_hull() {
    // Every mask pixel's ray must pass through the unit sphere (the object lies inside it).
    let scene = load_scene(
        &common::lego(),
        &LoadOptions {
            downscale: 8,
            ..Default::default()
        },
    )
    .unwrap();
    for v in scene.views.iter().step_by(9) {
        let mask = v.mask.as_ref().unwrap();
        for row in 0..mask.height {
            for col in 0..mask.width {
                if !mask.get(col, row) {
                    continue;
                }
                let d = v
                    .camera
                    .ray_direction(glam::DVec2::new(col as f64, row as f64));
                let c = v.camera.pose.centre;
                let closest = (c - c.dot(d) * d).length();
                assert!(
                    closest < 1.0,
                    "{} pixel ({col},{row}) misses the unit sphere",
                    v.name
                );
            }
        }
    }
}

#[test]
fn writer_round_trip_preserves_cameras_images_masks() {
    let views = common::ring_views(4, 40, 30);
    let scale =
        DMat4::from_translation(DVec3::new(1.0, 2.0, 3.0)) * DMat4::from_scale(DVec3::splat(0.5));
    let dir = common::tempdir().unwrap();
    write_idr_scene(dir.path(), &views, &scale, true).unwrap();
    let scene = load(dir.path()).unwrap();
    assert_eq!(scene.views.len(), 4);
    assert!((scene.scale_mat - scale)
        .to_cols_array()
        .iter()
        .all(|v| v.abs() < 1e-12));
    for (a, b) in views.iter().zip(&scene.views) {
        assert!((a.camera.k - b.camera.k)
            .to_cols_array()
            .iter()
            .all(|v| v.abs() < 1e-9));
        assert!((a.camera.pose.centre - b.camera.pose.centre).length() < 1e-12);
        assert_eq!(a.mask, b.mask);
        for (p, q) in a.image.data.iter().zip(&b.image.data) {
            for c in 0..3 {
                assert!((p[c] - q[c]).abs() <= 0.5 / 255.0 + 1e-6);
            }
        }
    }
    // A second write into the same folder is refused without --overwrite.
    let err = write_idr_scene(dir.path(), &views, &scale, false)
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("not empty") && err.contains("--overwrite"),
        "{err}"
    );
}

#[test]
fn downscale_of_zero_is_refused() {
    let err = load_scene(
        &common::dtu(),
        &LoadOptions {
            downscale: 0,
            ..Default::default()
        },
    )
    .unwrap_err();
    assert!(matches!(err, Error::Invalid(_)) && err.to_string().contains("downscale"));
}

#[test]
fn missing_cameras_file_is_named() {
    let dir = tiny_scene(2);
    std::fs::remove_file(dir.path().join("cameras.npz")).unwrap();
    let err = load_scene(
        dir.path(),
        &LoadOptions {
            format: Some(Format::Idr),
            ..Default::default()
        },
    )
    .unwrap_err()
    .to_string();
    assert!(
        err.contains("cameras.npz") && err.contains("not found"),
        "{err}"
    );
    // Without the file the layout cannot be detected either.
    let err = load_error(dir.path());
    assert!(err.contains("cannot tell the layout"), "{err}");
}

#[test]
fn view_without_world_mat_is_named() {
    let dir = tiny_scene(3);
    let world: Vec<DMat4> = vec![DMat4::IDENTITY; 2];
    write_camera_matrices(&dir.path().join("cameras.npz"), &world, &world).unwrap();
    let err = load_error(dir.path());
    assert!(
        err.contains("cameras.npz") && err.contains("view 2") && err.contains("world_mat_2"),
        "{err}"
    );
}

#[test]
fn image_and_mask_counts_must_agree() {
    let dir = tiny_scene(3);
    std::fs::remove_file(dir.path().join("mask/001.png")).unwrap();
    let err = load_error(dir.path());
    assert!(
        err.contains("mask") && err.contains("2 masks for 3 images"),
        "{err}"
    );
}

#[test]
fn image_and_mask_sizes_must_agree() {
    let dir = tiny_scene(2);
    write_mask_png(
        &dir.path().join("mask/001.png"),
        &Grid::filled(20, 15, true),
    )
    .unwrap();
    let err = load_error(dir.path());
    assert!(
        err.contains("001.png") && err.contains("mask is 20x15") && err.contains("40x30"),
        "{err}"
    );
}

#[test]
fn singular_and_non_finite_projections_are_named() {
    let dir = tiny_scene(2);
    let mut world = vec![DMat4::IDENTITY; 2];
    world[1] = DMat4::ZERO;
    let scale = vec![DMat4::IDENTITY; 2];
    write_camera_matrices(&dir.path().join("cameras.npz"), &world, &scale).unwrap();
    let err = load_error(dir.path());
    assert!(
        err.contains("cameras.npz") && err.contains("view 1") && err.contains("singular"),
        "{err}"
    );
    world[1] = DMat4::IDENTITY;
    world[1].w_axis.x = f64::NAN;
    write_camera_matrices(&dir.path().join("cameras.npz"), &world, &scale).unwrap();
    let err = load_error(dir.path());
    assert!(err.contains("view 1") && err.contains("NaN"), "{err}");
}

#[test]
fn truncated_png_is_named() {
    let dir = tiny_scene(2);
    let path = dir.path().join("image/000001.png");
    let bytes = std::fs::read(&path).unwrap();
    std::fs::write(&path, &bytes[..bytes.len() / 2]).unwrap();
    let err = load_error(dir.path());
    assert!(
        err.contains("000001.png") && err.contains("cannot decode"),
        "{err}"
    );
}

#[test]
fn empty_folders_are_refused() {
    let dir = common::tempdir().unwrap();
    let err = load_error(dir.path());
    assert!(err.contains("cannot tell the layout"), "{err}");
    let dir = tiny_scene(2);
    for f in ["000000.png", "000001.png"] {
        std::fs::remove_file(dir.path().join("image").join(f)).unwrap();
    }
    let err = load_error(dir.path());
    assert!(
        err.contains("image") && err.contains("no .png images"),
        "{err}"
    );
    let err = load_error(&dir.path().join("nowhere"));
    assert!(
        err.contains("nowhere") && err.contains("not a folder"),
        "{err}"
    );
}

/// Writes a transforms.json with two frames (both looking at the origin) and the image they name; `edit` changes the JSON.
fn blender_scene(edit: impl FnOnce(&mut serde_json::Value)) -> common::TempDir {
    let dir = common::tempdir().unwrap();
    std::fs::create_dir(dir.path().join("train")).unwrap();
    let rgba = image::RgbaImage::from_fn(16, 12, |x, y| {
        image::Rgba([x as u8 * 10, y as u8 * 10, 50, if x > 4 { 255 } else { 0 }])
    });
    rgba.save(dir.path().join("train/r_0.png")).unwrap();
    let mut json = serde_json::json!({
        "camera_angle_x": 0.7,
        "frames": [{
            "file_path": "./train/r_0",
            "transform_matrix": [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 4], [0, 0, 0, 1]]
        }, {
            "file_path": "train/r_0.png",
            "transform_matrix": [[0, 0, 1, 4], [0, 1, 0, 0], [-1, 0, 0, 0], [0, 0, 0, 1]]
        }]
    });
    edit(&mut json);
    std::fs::write(dir.path().join("transforms_train.json"), json.to_string()).unwrap();
    dir
}

#[test]
fn json_with_missing_keys_is_named() {
    let ok = blender_scene(|_| {});
    let scene = load(ok.path()).unwrap();
    assert_eq!(scene.views.len(), 2);
    // Both cameras look at the origin from distance 4: it is the normalisation centre.
    assert!(scene.scale_mat.w_axis.truncate().length() < 1e-9);
    let m = scene.views[0].mask.as_ref().unwrap();
    assert!(!m.get(4, 0) && m.get(5, 0), "alpha is the mask");
    type JsonEdit = Box<dyn FnOnce(&mut serde_json::Value)>;
    let cases: [(&str, JsonEdit); 5] = [
        (
            "missing key `transform_matrix`",
            Box::new(|j| {
                j["frames"][0]
                    .as_object_mut()
                    .unwrap()
                    .remove("transform_matrix");
            }),
        ),
        (
            "missing key `camera_angle_x` (or `fl_x`)",
            Box::new(|j| {
                j.as_object_mut().unwrap().remove("camera_angle_x");
            }),
        ),
        (
            "missing key `frames`",
            Box::new(|j| {
                j.as_object_mut().unwrap().remove("frames");
            }),
        ),
        (
            "not a finite 4x4 rigid transform",
            Box::new(|j| {
                j["frames"][0]["transform_matrix"][0][0] = serde_json::json!(-1.0);
            }),
        ),
        (
            "optical axes are (nearly) parallel",
            Box::new(|j| {
                j["frames"][1]["transform_matrix"] = j["frames"][0]["transform_matrix"].clone();
            }),
        ),
    ];
    for (expected, edit) in cases {
        let dir = blender_scene(edit);
        let err = load_error(dir.path());
        assert!(
            err.contains("transforms_train.json") && err.contains(expected),
            "{err}"
        );
    }
    let dir = blender_scene(|_| {});
    std::fs::write(dir.path().join("transforms_train.json"), "{ not json").unwrap();
    let err = load_error(dir.path());
    assert!(
        err.contains("transforms_train.json") && err.contains("invalid JSON"),
        "{err}"
    );
}

/// Intrinsics given as nerfstudio's `fl_x`, `fl_y`, `cx`, `cy` at the top level of the json.
fn nerfstudio_intrinsics(j: &mut serde_json::Value) {
    for (key, value) in [("fl_x", 20.0), ("fl_y", 22.0), ("cx", 8.5), ("cy", 6.0)] {
        j[key] = serde_json::json!(value);
    }
}

#[test]
fn nerfstudio_intrinsics_sizes_and_lenses() {
    // Per-frame values override the file's; `w`, `h` may be floats.
    let dir = blender_scene(|j| {
        nerfstudio_intrinsics(j);
        j["w"] = serde_json::json!(16);
        j["h"] = serde_json::json!(12.0);
        j["frames"][1]["fl_x"] = serde_json::json!(30.0);
        j["frames"][1]["cx"] = serde_json::json!(7.0);
        j["frames"][1]["cy"] = serde_json::json!(5.0);
    });
    let pinhole = load(dir.path()).unwrap();
    let (a, b) = (&pinhole.views[0].camera, &pinhole.views[1].camera);
    assert_eq!((a.fx(), a.fy()), (20.0, 22.0));
    assert_eq!(a.principal_point(), glam::DVec2::new(8.0, 5.5));
    assert_eq!((b.fx(), b.fy()), (30.0, 22.0));
    assert_eq!(b.principal_point(), glam::DVec2::new(6.5, 4.5));

    let dir = blender_scene(|j| {
        nerfstudio_intrinsics(j);
        j["frames"][0]["w"] = serde_json::json!(32);
        j["frames"][0]["h"] = serde_json::json!(12);
    });
    let err = load_error(dir.path());
    assert!(
        err.contains("r_0.png") && err.contains("16x12") && err.contains("32x12"),
        "{err}"
    );

    // OPENCV with zero coefficients is a pinhole; with k1, k2, p1, p2 the image and its alpha
    // mask are undistorted with the view's K (the map itself is checked in tests/colmap.rs).
    let lens = |k1: f64| {
        move |j: &mut serde_json::Value| {
            nerfstudio_intrinsics(j);
            j["camera_model"] = serde_json::json!("OPENCV");
            for (key, value) in [("k1", k1), ("k2", 0.2), ("p1", 0.01), ("p2", -0.02)] {
                j[key] = serde_json::json!(if k1 == 0.0 { 0.0 } else { value });
            }
        }
    };
    let plain = load(blender_scene(nerfstudio_intrinsics).path()).unwrap();
    let zero = load(blender_scene(lens(0.0)).path()).unwrap();
    assert_eq!(zero.views[0].image, plain.views[0].image);
    let distorted = load(blender_scene(lens(1.0)).path()).unwrap();
    let distortion = idr::data::undistort::Distortion {
        k1: 1.0,
        k2: 0.2,
        p1: 0.01,
        p2: -0.02,
    };
    for (d, p) in distorted.views.iter().zip(&plain.views) {
        assert_eq!(d.camera.k, p.camera.k);
        let u = idr::data::undistort::Undistortion::new(&p.camera.k, &distortion, 16, 12);
        assert_eq!(d.image, u.image(&p.image));
        assert_eq!(d.mask, p.mask.as_ref().map(|m| u.mask(m)));
        assert_ne!(d.image, p.image);
    }

    type JsonEdit = Box<dyn FnOnce(&mut serde_json::Value)>;
    let refused: [(&str, JsonEdit); 2] = [
        (
            "camera_model `OPENCV_FISHEYE` is not supported",
            Box::new(|j| j["camera_model"] = serde_json::json!("OPENCV_FISHEYE")),
        ),
        (
            "`k3` is not zero",
            Box::new(|j| {
                j["camera_model"] = serde_json::json!("OPENCV");
                j["frames"][1]["k3"] = serde_json::json!(0.1);
            }),
        ),
    ];
    for (expected, edit) in refused {
        let err = load_error(blender_scene(edit).path());
        assert!(
            err.contains("transforms_train.json") && err.contains(expected),
            "{err}"
        );
    }
}

#[test]
fn png_variants_decode_to_the_same_values() {
    let dir = common::tempdir().unwrap();
    let p16 = dir.path().join("rgb16.png");
    image::ImageBuffer::<image::Rgb<u16>, _>::from_fn(4, 3, |x, y| {
        image::Rgb([x as u16 * 16384, y as u16 * 30000, 65535])
    })
    .save(&p16)
    .unwrap();
    let img = read_png(&p16).unwrap();
    assert!(img.alpha.is_none());
    assert!((img.rgb.get(3, 0)[0] - 49152.0 / 65535.0).abs() < 1e-6);
    assert!((img.rgb.get(0, 2)[1] - 60000.0 / 65535.0).abs() < 1e-6);
    assert_eq!(img.rgb.get(1, 1)[2], 1.0);

    let grey = dir.path().join("grey.png");
    image::GrayImage::from_fn(4, 3, |x, _| image::Luma([x as u8 * 60]))
        .save(&grey)
        .unwrap();
    let img = read_png(&grey).unwrap();
    let v = img.rgb.get(2, 1);
    assert!(v[0] == v[1] && v[1] == v[2] && (v[0] - 120.0 / 255.0).abs() < 1e-6);

    let grey16 = dir.path().join("grey16.png");
    image::ImageBuffer::<image::Luma<u16>, _>::from_fn(2, 2, |_, _| image::Luma([65535u16 / 4]))
        .save(&grey16)
        .unwrap();
    assert!(
        (read_png(&grey16).unwrap().rgb.get(1, 1)[1] - (65535 / 4) as f32 / 65535.0).abs() < 1e-6
    );

    let rgba = dir.path().join("rgba.png");
    image::RgbaImage::from_fn(2, 1, |x, _| {
        image::Rgba([200, 100, 0, if x == 0 { 0 } else { 255 }])
    })
    .save(&rgba)
    .unwrap();
    let img = read_png(&rgba).unwrap();
    let alpha = img.alpha.expect("alpha kept");
    assert_eq!(alpha.data, vec![0.0, 1.0]);
    assert!((img.rgb.get(1, 0)[0] - 200.0 / 255.0).abs() < 1e-6);
}

#[test]
fn dtu_images_downscale_by_area_average() {
    let full = load(&common::dtu()).unwrap();
    let small = load_scene(
        &common::dtu(),
        &LoadOptions {
            downscale: 2,
            ..Default::default()
        },
    )
    .unwrap();
    let (a, b) = (&full.views[5], &small.views[5]);
    for (col, row) in [(0u32, 0u32), (100, 77), (399, 299)] {
        let mut mean = [0.0f32; 3];
        for (dx, dy) in [(0, 0), (1, 0), (0, 1), (1, 1)] {
            let p = a.image.get(2 * col + dx, 2 * row + dy);
            for c in 0..3 {
                mean[c] += p[c] / 4.0;
            }
        }
        let q = b.image.get(col, row);
        for c in 0..3 {
            assert!((mean[c] - q[c]).abs() < 1e-6);
        }
    }
    let (ma, mb) = (a.mask.as_ref().unwrap(), b.mask.as_ref().unwrap());
    assert!((ma.coverage() - mb.coverage()).abs() < 0.01);
}

#[test]
fn the_test_data_folder_comes_from_idr_data_and_a_missing_one_says_so() {
    let missing = common::data_folder(Some("/nonexistent/idr-data".into())).unwrap_err();
    assert!(
        missing.contains("/nonexistent/idr-data")
            && missing.contains("set IDR_DATA")
            && !missing.contains('\n'),
        "{missing}"
    );
    let here = common::tempdir().unwrap();
    let found = common::data_folder(Some(here.path().as_os_str().to_owned())).unwrap();
    assert_eq!(found, here.path());
}
