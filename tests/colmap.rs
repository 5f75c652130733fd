//! `idr import colmap`: a ray-cast sphere's known cameras written as COLMAP models (text and
//! binary, by the library's writers), imported, and checked: the imported cameras project
//! known 3-D points to the original pixels (1e-3 px), the object lands inside the unit sphere,
//! distorted cameras' images and masks are undistorted (a round trip through an independent
//! implementation of COLMAP's distortion), and bad models fail naming the file.

mod common;

use std::path::Path;

use glam::{DMat3, DVec2, DVec3};
use idr::camera::{Camera, Pose};
use idr::data::colmap::import::{import_colmap, ImportOptions};
use idr::data::colmap::{
    write_binary_model, write_text_model, CameraModel, ColmapCamera, ColmapImage, ColmapModel,
    ColmapPoint,
};
use idr::data::image::{read_png, write_mask_png, write_rgb_png};
use idr::data::{load_scene, Grid, LoadOptions, Scene};
use idr::synth::{synth_cameras, CameraLayout};
use idr::synth_sdf::{raycast_scene, AnalyticShape, RaycastSettings};

/// The sphere's radius in normalised space of the synthetic scene.
const RADIUS: f64 = 0.6;

/// World = SCALE · Q · normalised + OFFSET: a similarity that COLMAP's arbitrary frame could be.
const SCALE: f64 = 5.0;
const OFFSET: DVec3 = DVec3::new(10.0, -5.0, 2.0);

fn rotation() -> DMat3 {
    DMat3::from_axis_angle(DVec3::new(1.0, 2.0, 3.0).normalize(), 0.7)
}

fn to_world(x: DVec3) -> DVec3 {
    SCALE * (rotation() * x) + OFFSET
}

fn world_camera(c: &Camera) -> Camera {
    Camera {
        k: c.k,
        pose: Pose {
            rotation: rotation() * c.pose.rotation,
            centre: to_world(c.pose.centre),
        },
    }
}

/// Points on the sphere (world), spread by a Fibonacci lattice.
fn surface_points(n: usize) -> Vec<DVec3> {
    idr::synth::camera_directions(CameraLayout::Full, n)
        .into_iter()
        .map(|d| to_world(RADIUS * d))
        .collect()
}

/// The COLMAP camera of an `idr` camera (principal point +½ into the pixel-corner convention)
/// with `model`, extra distortion parameters appended.
fn colmap_camera(
    id: u32,
    c: &Camera,
    (w, h): (u32, u32),
    model: CameraModel,
    distortion: &[f64],
) -> ColmapCamera {
    let (cx, cy) = (c.principal_point().x + 0.5, c.principal_point().y + 0.5);
    let mut params = match model {
        CameraModel::Pinhole | CameraModel::OpenCv => vec![c.fx(), c.fy(), cx, cy],
        _ => vec![c.fx(), cx, cy],
    };
    params.extend(distortion);
    ColmapCamera {
        id,
        model,
        width: w as u64,
        height: h as u64,
        params,
    }
}

/// The ray-cast sphere (10 views of 48x36), its images and masks written to `dir/images` and
/// `dir/masks` (COLMAP's NAME.png mask names), and the COLMAP model of its world cameras:
/// PINHOLE and SIMPLE_PINHOLE in turn, 200 surface points plus 4 far outliers.
fn sphere_model(dir: &Path) -> (Scene, ColmapModel) {
    let settings = RaycastSettings {
        views: 10,
        width: 48,
        height: 36,
        ..RaycastSettings::default()
    };
    let scene = raycast_scene(AnalyticShape::Sphere { radius: RADIUS }, &settings);
    std::fs::create_dir_all(dir.join("images")).unwrap();
    std::fs::create_dir_all(dir.join("masks")).unwrap();
    let mut model = ColmapModel::default();
    for (i, v) in scene.views.iter().enumerate() {
        let name = format!("view_{i:02}.png");
        write_rgb_png(&dir.join("images").join(&name), &v.image).unwrap();
        write_mask_png(
            &dir.join("masks").join(format!("{name}.png")),
            v.mask.as_ref().unwrap(),
        )
        .unwrap();
        let id = i as u32 + 1;
        let models = [CameraModel::Pinhole, CameraModel::SimplePinhole];
        let world = world_camera(&v.camera);
        model
            .cameras
            .push(colmap_camera(id, &world, (48, 36), models[i % 2], &[]));
        model
            .images
            .push(ColmapImage::from_pose(id, id, &name, &world.pose));
    }
    let outliers = [DVec3::new(300.0, 0.0, 0.0), DVec3::new(0.0, -200.0, 50.0)];
    for (i, x) in surface_points(200)
        .into_iter()
        .chain(outliers.iter().flat_map(|&o| [OFFSET + o, OFFSET - o]))
        .enumerate()
    {
        model.points.push(ColmapPoint {
            id: i as u64 + 1,
            xyz: x,
            rgb: [200, 100, 50],
            error: 0.5,
        });
    }
    (scene, model)
}

fn options(dir: &Path, masks: bool) -> ImportOptions {
    ImportOptions {
        images: dir.join("images"),
        masks: masks.then(|| dir.join("masks")),
        overwrite: false,
    }
}

/// The largest pixel distance between the original world cameras' projections of `points`
/// and the imported scene's.
fn projection_error(original: &[Camera], imported: &Scene, points: &[DVec3]) -> f64 {
    let to_normalised = imported.scale_mat.inverse();
    let mut worst = 0.0f64;
    for (c, v) in original.iter().zip(&imported.views) {
        for &x in points {
            let (p, _) = c.project(x);
            let (q, _) = v.camera.project(to_normalised.transform_point3(x));
            worst = worst.max((p - q).length());
        }
    }
    worst
}

/// The radii of the surface points in the imported scene's normalised space: (min, max).
fn normalised_radii(imported: &Scene, points: &[DVec3]) -> (f64, f64) {
    let to_normalised = imported.scale_mat.inverse();
    points
        .iter()
        .map(|&x| to_normalised.transform_point3(x).length())
        .fold((f64::INFINITY, 0.0f64), |(lo, hi), r| {
            (lo.min(r), hi.max(r))
        })
}

/// The imported scene in `dir`, checked: its cameras project `points` (world) as `original`
/// do within 1e-3 px, and the points lie in the unit sphere, at radii above `min_radius`.
fn checked_import(dir: &Path, original: &[Camera], points: &[DVec3], min_radius: f64) -> Scene {
    let scene = load_scene(dir, &LoadOptions::default()).unwrap();
    let error = projection_error(original, &scene, points);
    assert!(error < 1e-3, "projection error {error} px");
    let (lo, hi) = normalised_radii(&scene, points);
    assert!(
        hi < 1.0 && lo > min_radius,
        "sphere radii {lo}..{hi} in normalised space"
    );
    scene
}

#[test]
fn text_and_binary_models_import_to_the_same_projections() {
    let dir = common::tempdir().unwrap();
    let (scene, model) = sphere_model(dir.path());
    write_text_model(&dir.path().join("sparse_txt"), &model).unwrap();
    write_binary_model(&dir.path().join("sparse_bin"), &model).unwrap();
    let original: Vec<Camera> = scene
        .views
        .iter()
        .map(|v| world_camera(&v.camera))
        .collect();
    let points = surface_points(50);

    // Text model with masks, through the command line.
    let out_txt = dir.path().join("scene_txt");
    let (ok, stdout, stderr) = common::idr(&[
        "import",
        "colmap",
        dir.path().join("sparse_txt").to_str().unwrap(),
        "--images",
        dir.path().join("images").to_str().unwrap(),
        "--masks",
        dir.path().join("masks").to_str().unwrap(),
        "--out",
        out_txt.to_str().unwrap(),
    ]);
    assert!(ok, "{stderr}");
    assert!(stdout.contains("visual hull"), "{stdout}");
    // The masks' hull: the sphere fills the unit sphere but stays inside it.
    let with_masks = checked_import(&out_txt, &original, &points, 0.6);
    assert_eq!(with_masks.views.len(), 10);
    assert!(with_masks.has_masks());
    // Images and masks are the originals, in name order.
    for (a, b) in scene.views.iter().zip(&with_masks.views) {
        assert_eq!(a.mask, b.mask);
        let diff = a
            .image
            .data
            .iter()
            .flatten()
            .zip(b.image.data.iter().flatten())
            .fold(0.0f32, |m, (x, y)| m.max((x - y).abs()));
        assert!(diff <= 0.5 / 255.0 + 1e-6, "image differs by {diff}");
    }

    // Binary model without masks: sized from the sparse points despite the outliers.
    let out_bin = dir.path().join("scene_bin");
    let report = import_colmap(
        &dir.path().join("sparse_bin"),
        &out_bin,
        &options(dir.path(), false),
    )
    .unwrap();
    assert_eq!((report.points, report.undistorted), (204, 0));
    assert!(report.method.contains("sparse points"));
    let from_points = checked_import(&out_bin, &original, &points, 0.7);
    assert!(!from_points.has_masks());

    // An existing scene is not replaced unasked.
    let again = import_colmap(
        &dir.path().join("sparse_bin"),
        &out_bin,
        &options(dir.path(), false),
    );
    assert!(again.unwrap_err().to_string().contains("--overwrite"));
}

/// COLMAP's distortion (SIMPLE_RADIAL: k; OPENCV: k1, k2, p1, p2) of normalised coordinates,
/// written out again from COLMAP's `OpenCVCameraModel::Distortion`.
fn colmap_distort(k1: f64, k2: f64, p1: f64, p2: f64, n: DVec2) -> DVec2 {
    let (u2, v2, uv) = (n.x * n.x, n.y * n.y, n.x * n.y);
    let r2 = u2 + v2;
    let radial = k1 * r2 + k2 * r2 * r2;
    n + DVec2::new(
        n.x * radial + 2.0 * p1 * uv + p2 * (r2 + 2.0 * u2),
        n.y * radial + 2.0 * p2 * uv + p1 * (r2 + 2.0 * v2),
    )
}

#[test]
fn distorted_cameras_are_undistorted_to_pinhole() {
    let dir = common::tempdir().unwrap();
    let (w, h) = (96u32, 72u32);
    let cameras: Vec<Camera> = synth_cameras(CameraLayout::Full, 12, w, h)
        .iter()
        .map(world_camera)
        .collect();
    // (model, distortion parameters, k1, k2, p1, p2)
    let lenses = [
        (
            CameraModel::SimpleRadial,
            vec![-0.15],
            [-0.15, 0.0, 0.0, 0.0],
        ),
        (
            CameraModel::OpenCv,
            vec![0.1, -0.05, 0.003, -0.002],
            [0.1, -0.05, 0.003, -0.002],
        ),
    ];
    std::fs::create_dir_all(dir.path().join("images")).unwrap();
    std::fs::create_dir_all(dir.path().join("masks")).unwrap();
    // The photographs: a 16-bit ramp over the distorted pixel grid, R = col / W, G = row / H;
    // the masks: the left half.
    let ramp = image::ImageBuffer::<image::Rgb<u16>, _>::from_fn(w, h, |col, row| {
        let v = |x: u32, n: u32| (x as f64 / n as f64 * 65535.0).round() as u16;
        image::Rgb([v(col, w), v(row, h), 30000])
    });
    let half = Grid {
        width: w,
        height: h,
        data: (0..w * h).map(|k| (k % w) < w / 2).collect(),
    };
    let mut model = ColmapModel::default();
    for (i, c) in cameras.iter().enumerate() {
        let name = format!("{i:02}.png");
        ramp.save(dir.path().join("images").join(&name)).unwrap();
        write_mask_png(&dir.path().join("masks").join(&name), &half).unwrap();
        let id = i as u32 + 1;
        let (model_kind, params, _) = &lenses[i % 2];
        model
            .cameras
            .push(colmap_camera(id, c, (w, h), *model_kind, params));
        model
            .images
            .push(ColmapImage::from_pose(id, id, &name, &c.pose));
    }
    model.points = surface_points(100)
        .into_iter()
        .enumerate()
        .map(|(i, xyz)| ColmapPoint {
            id: i as u64,
            xyz,
            rgb: [0; 3],
            error: 0.0,
        })
        .collect();
    write_text_model(&dir.path().join("sparse"), &model).unwrap();
    let out = dir.path().join("scene");
    let report =
        import_colmap(&dir.path().join("sparse"), &out, &options(dir.path(), true)).unwrap();
    assert_eq!(report.undistorted, 12);
    let scene = load_scene(&out, &LoadOptions::default()).unwrap();

    let (mut worst, mut worst_naive, mut mask_errors, mut checked) = (0.0f64, 0.0f64, 0, 0);
    for (i, (c, v)) in cameras.iter().zip(&scene.views).enumerate() {
        let [k1, k2, p1, p2] = lenses[i % 2].2;
        let image = read_png(&out.join("image").join(format!("{i:06}.png")))
            .unwrap()
            .rgb;
        let mask = v.mask.as_ref().unwrap();
        for row in (0..h).step_by(5) {
            for col in (0..w).step_by(5) {
                // A world point on the imported camera's ray through this pixel ...
                let p = DVec2::new(col as f64, row as f64);
                let x_normalised = v.camera.pose.centre + 0.7 * v.camera.ray_direction(p);
                let x = scene.scale_mat.transform_point3(x_normalised);
                // ... projects with the original pinhole part to the same pixel ...
                let (pinhole, _) = c.project(x);
                assert!((pinhole - p).length() < 1e-3, "{pinhole} vs {p}");
                // ... and the original lens puts it at q in the photograph.
                let n = (pinhole - c.principal_point()) / DVec2::new(c.fx(), c.fy());
                let d = colmap_distort(k1, k2, p1, p2, n);
                let q = c.principal_point() + d * DVec2::new(c.fx(), c.fy());
                if q.x < 0.0 || q.y < 0.0 || q.x > (w - 1) as f64 || q.y > (h - 1) as f64 {
                    continue;
                }
                checked += 1;
                let value = image.get(col, row);
                let seen = DVec2::new(value[0] as f64 * w as f64, value[1] as f64 * h as f64);
                worst = worst.max((seen - q).length());
                worst_naive = worst_naive.max((seen - p).length());
                let boundary = (w / 2) as f64 - 0.5;
                if (q.x - boundary).abs() > 1.0 && mask.get(col, row) != (q.x < boundary) {
                    mask_errors += 1;
                }
            }
        }
    }
    assert!(checked > 1000, "{checked} pixels checked");
    // 8-bit output: ½ level is 0.19 px of R·W and 0.14 px of G·H (0.24 px together); the
    // lenses move pixels by more than 1 px.
    assert!(worst < 0.3, "undistorted image off by {worst} px");
    assert!(
        worst_naive > 1.0,
        "the lenses barely distort ({worst_naive} px)"
    );
    assert_eq!(mask_errors, 0);
}

/// The error message of an import that must fail.
fn import_error(sparse: &Path, dir: &Path) -> String {
    let out = dir.join("out").join(sparse.file_name().unwrap());
    match import_colmap(sparse, &out, &options(dir, false)) {
        Ok(_) => panic!("{} imported but should not", sparse.display()),
        Err(e) => e.to_string(),
    }
}

#[test]
fn bad_models_fail_naming_the_file() {
    let dir = common::tempdir().unwrap();
    let (_, model) = sphere_model(dir.path());
    let sparse = |name: &str| dir.path().join(name);

    let err = import_error(&sparse("nowhere"), dir.path());
    assert!(
        err.contains("nowhere") && err.contains("not found"),
        "{err}"
    );
    std::fs::create_dir(sparse("empty")).unwrap();
    let err = import_error(&sparse("empty"), dir.path());
    assert!(err.contains("no cameras.bin or cameras.txt"), "{err}");

    write_text_model(&sparse("no_images"), &model).unwrap();
    std::fs::remove_file(sparse("no_images").join("images.txt")).unwrap();
    let err = import_error(&sparse("no_images"), dir.path());
    assert!(err.contains("images.txt"), "{err}");

    write_text_model(&sparse("fisheye"), &model).unwrap();
    std::fs::write(
        sparse("fisheye").join("cameras.txt"),
        "# c\n1 OPENCV_FISHEYE 48 36 1 2 3 4 5 6 7 8\n",
    )
    .unwrap();
    let err = import_error(&sparse("fisheye"), dir.path());
    assert!(
        err.contains("cameras.txt")
            && err.contains("line 2")
            && err.contains("OPENCV_FISHEYE is not supported"),
        "{err}"
    );
    std::fs::write(
        sparse("fisheye").join("cameras.txt"),
        "1 PINHOLE 48 36 50 50 24\n",
    )
    .unwrap();
    let err = import_error(&sparse("fisheye"), dir.path());
    assert!(
        err.contains("cameras.txt") && err.contains("missing parameter 4"),
        "{err}"
    );

    let mut unknown = model.clone();
    unknown.images[3].camera_id = 99;
    write_text_model(&sparse("unknown_camera"), &unknown).unwrap();
    let err = import_error(&sparse("unknown_camera"), dir.path());
    assert!(
        err.contains("images.txt") && err.contains("camera 99"),
        "{err}"
    );

    write_binary_model(&sparse("truncated"), &model).unwrap();
    let images_bin = sparse("truncated").join("images.bin");
    let bytes = std::fs::read(&images_bin).unwrap();
    std::fs::write(&images_bin, &bytes[..bytes.len() - 30]).unwrap();
    let err = import_error(&sparse("truncated"), dir.path());
    assert!(
        err.contains("images.bin") && err.contains("truncated"),
        "{err}"
    );

    let mut bytes = std::fs::read(sparse("truncated").join("cameras.bin")).unwrap();
    bytes[12..16].copy_from_slice(&5i32.to_le_bytes());
    std::fs::write(sparse("truncated").join("cameras.bin"), bytes).unwrap();
    let err = import_error(&sparse("truncated"), dir.path());
    assert!(
        err.contains("cameras.bin") && err.contains("OPENCV_FISHEYE"),
        "{err}"
    );

    let mut missing = model.clone();
    missing.images[2].name = "absent.jpg".into();
    write_binary_model(&sparse("missing_image"), &missing).unwrap();
    let err = import_error(&sparse("missing_image"), dir.path());
    assert!(
        err.contains("absent.jpg") && err.contains("not found"),
        "{err}"
    );
}
