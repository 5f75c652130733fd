//! Evaluation: nearest neighbours against brute force, the DTU Chamfer protocol on known
//! geometry, PSNR on known noise, mask IoU, and mask culling.

mod common;

use common::Rng;
use glam::DVec3;
use idr::data::Grid;
use idr::eval::chamfer::{
    chamfer, evaluation_points, mesh_chamfer, sample_mesh_dtu, ChamferOptions, Culling,
    DENSITY_PER_RADIUS, MAX_DIST_PER_RADIUS,
};
use idr::eval::ground_truth::GroundTruth;
use idr::eval::mask_culling::{dilate, MaskCulling};
use idr::eval::metrics::{mask_iou, masked_psnr, psnr_from_mse};
use idr::eval::nearest::PointIndex;
use idr::mesh::shapes::sphere;
use idr::mesh::subdivision::square_grid;
use idr::mesh::TriMesh;

#[test]
fn kd_tree_matches_brute_force() {
    let mut rng = Rng::new(31);
    let points: Vec<DVec3> = (0..3000).map(|_| rng.vec3(-1.0, 1.0)).collect();
    let index = PointIndex::new(&points).unwrap();
    for _ in 0..300 {
        let q = rng.vec3(-1.2, 1.2);
        let (bi, bd) = points
            .iter()
            .enumerate()
            .map(|(i, p)| (i, (*p - q).length()))
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .unwrap();
        let (i, d) = index.nearest(q);
        assert!((d - bd).abs() < 1e-12 && (i == bi || (points[i] - q).length() == bd));
        let r = 0.15;
        let mut within = index.within(q, r);
        within.sort_unstable();
        let brute: Vec<usize> = (0..points.len())
            .filter(|&i| (points[i] - q).length() <= r)
            .collect();
        assert_eq!(within, brute);
    }
    assert!(PointIndex::new(&[]).is_none());
}

/// A strip [−s, s] × [0, s w] (w = 0.01) in z = 0 whose middle line x = 0 is raised to z = s h:
/// two planes folded at x = 0, four triangles.
fn folded_strip(s: f64, h: f64) -> TriMesh {
    let w = 0.01;
    let positions = [
        (-1.0, 0.0, 0.0),
        (0.0, 0.0, h),
        (1.0, 0.0, 0.0),
        (-1.0, w, 0.0),
        (0.0, w, h),
        (1.0, w, 0.0),
    ]
    .map(|(x, y, z)| s * DVec3::new(x, y, z));
    TriMesh::new(
        positions.to_vec(),
        vec![[0, 1, 4], [0, 4, 3], [1, 2, 5], [1, 5, 4]],
    )
}

#[test]
fn default_chamfer_settings_follow_the_reference_size() {
    // The folded strip (h = 0.05) against the flat one: accuracy h/2 (heights spread evenly
    // over [0, h]), completeness (h/2) cos θ with tan θ = h, over the bounding radius
    // r = √(1 + (w/2)²), the same at every world scale.
    let h: f64 = 0.05;
    let radius = (1.0f64 + 0.005 * 0.005).sqrt();
    let expected = 100.0 * 0.25 * h * (1.0 + 1.0 / (1.0 + h * h).sqrt()) / radius;
    let flags = ["--density", "--max-dist"];
    for scale in [1e-3, 1.0, 1e3] {
        let reference = folded_strip(scale, 0.0);
        let derived = ChamferOptions::for_reference(&reference, None, None, flags).unwrap();
        assert!((derived.radius / scale - radius).abs() < 1e-9 * radius);
        let per_radius = |v: f64| v / derived.radius;
        assert!((per_radius(derived.options.density) - DENSITY_PER_RADIUS).abs() < 1e-15);
        assert!((per_radius(derived.options.max_dist) - MAX_DIST_PER_RADIUS).abs() < 1e-15);
        assert!(
            derived.summary.contains("0.1% of r") && derived.summary.contains("10% of r"),
            "{}",
            derived.summary
        );
        let gt = GroundTruth::new(&reference, derived.options, None, None);
        let percent = 100.0 * gt.chamfer(&folded_strip(scale, h)).unwrap() / derived.radius;
        assert!(
            (percent - expected).abs() < 0.02 * expected,
            "scale {scale}: {percent} % of r, expected {expected}"
        );
    }
    // Given values are kept; a reference of radius 0 has no defaults.
    let strip = folded_strip(1.0, 0.0);
    let given = ChamferOptions::for_reference(&strip, Some(0.5), Some(2.0), flags).unwrap();
    assert_eq!((given.options.density, given.options.max_dist), (0.5, 2.0));
    assert!(
        given.summary.contains("(--density)") && given.summary.contains("(--max-dist)"),
        "{}",
        given.summary
    );
    let point = TriMesh::new(vec![DVec3::ONE], Vec::new());
    let err = ChamferOptions::for_reference(&point, None, None, flags).unwrap_err();
    assert!(err.contains("give --density"), "{err}");
    // A closed object: 0.1% of r would sample ~4π·10⁶ points; the default stops at ~10⁶,
    // d = √(A / 10⁶) (A = 4π r² for a sphere), whatever the scale.
    for scale in [1e-3, 1e3] {
        let ball = sphere(scale, 4);
        let d = ChamferOptions::for_reference(&ball, None, None, flags).unwrap();
        let area = idr::mesh::measure::surface_area(&ball);
        assert!((d.options.density - (area / 1e6).sqrt()).abs() < 1e-12 * scale);
        assert!((d.options.max_dist / d.radius - MAX_DIST_PER_RADIUS).abs() < 1e-15);
        assert!(
            d.summary.contains("0.1% of r would sample ~1e7 points"),
            "{}",
            d.summary
        );
        let points = evaluation_points(&ball, &d.options).len();
        assert!((500_000..1_000_000).contains(&points), "{points} points");
    }
    assert!(ChamferOptions::for_reference(&point, Some(0.1), Some(1.0), flags).is_ok());
    let err = ChamferOptions::for_reference(&strip, Some(0.0), None, flags).unwrap_err();
    assert!(
        err.contains("--density must be a finite number > 0"),
        "{err}"
    );
}

/// A flat square [0, s]² at z, subdivided into n × n cells.
fn plane(s: f64, n: u32, z: f64) -> TriMesh {
    let mut m = square_grid(n);
    m.positions
        .iter_mut()
        .for_each(|p| *p = DVec3::new(p.x * s, p.y * s, z));
    m
}

#[test]
fn sampling_reaches_the_density_and_thinning_keeps_one_per_ball() {
    let opts = ChamferOptions::default();
    let m = plane(20.0, 4, 0.0);
    let raw = sample_mesh_dtu(&m, opts.density);
    // A d-lattice on 400 mm²: about 400 / 0.04 / 2 per triangle pair… at least (20/0.2)² points.
    assert!(raw.len() >= 9000, "{}", raw.len());
    let thinned = evaluation_points(&m, &opts);
    let index = PointIndex::new(&thinned).unwrap();
    for &p in thinned.iter().step_by(50) {
        assert_eq!(
            index.within(p, 0.999 * opts.density).len(),
            1,
            "no two kept points closer than d"
        );
    }
    // Every raw point is within d of a kept one.
    assert!(raw
        .iter()
        .step_by(37)
        .all(|&p| index.nearest(p).1 <= opts.density + 1e-12));
}

#[test]
fn chamfer_of_known_geometry() {
    let opts = ChamferOptions::default();
    // Against itself (two independent thinnings): below the sampling density.
    let s = sphere(10.0, 4);
    let a = evaluation_points(&s, &opts);
    let b = evaluation_points(&s, &ChamferOptions { seed: 1, ..opts });
    let r = chamfer(&a, &b, opts.max_dist);
    assert!(r.overall.unwrap() < opts.density, "{r:?}");
    // A plane shifted along its normal by δ.
    let delta = 1.0;
    let p0 = evaluation_points(&plane(30.0, 6, 0.0), &opts);
    let p1 = evaluation_points(&plane(30.0, 6, delta), &opts);
    let r = chamfer(&p0, &p1, opts.max_dist);
    for v in [
        r.accuracy.unwrap(),
        r.completeness.unwrap(),
        r.overall.unwrap(),
    ] {
        assert!((v - delta).abs() < 0.02 * delta, "{r:?}");
    }
    // Concentric spheres r and r + δ.
    let outer = evaluation_points(&sphere(10.0 + delta, 5), &opts);
    let inner = evaluation_points(&sphere(10.0, 5), &opts);
    let r = chamfer(&inner, &outer, opts.max_dist);
    assert!((r.overall.unwrap() - delta).abs() < 0.03 * delta, "{r:?}");
    // max_dist: nothing below it gives no mean, part below it averages only that part.
    assert_eq!(chamfer(&p0, &p1, 0.5 * delta).overall, None);
    let mut far = p1.clone();
    far.extend(p1.iter().map(|p| *p + DVec3::new(0.0, 0.0, 100.0)));
    let r = chamfer(&far, &p0, opts.max_dist);
    assert!(
        (r.accuracy.unwrap() - delta).abs() < 0.02 * delta,
        "outliers beyond max_dist are left out: {r:?}"
    );
    assert_eq!(chamfer(&[], &p0, 20.0).accuracy, None);
}

#[test]
fn psnr_of_known_noise_and_iou_of_known_masks() {
    let (w, h) = (200u32, 150u32);
    let clean = Grid::filled(w, h, [0.5f32; 3]);
    let mut noisy_px: Vec<[f64; 3]> = vec![[0.5; 3]; (w * h) as usize];
    idr::raster::formation::add_noise(&mut noisy_px, 0.05, 3);
    let noisy = Grid {
        width: w,
        height: h,
        data: noisy_px.iter().map(|p| p.map(|v| v as f32)).collect(),
    };
    let all = Grid::filled(w, h, true);
    let psnr = masked_psnr(&noisy, &clean, &all).unwrap();
    let expected = -10.0 * (0.05f64 * 0.05).log10();
    assert!((psnr - expected).abs() < 0.2, "{psnr} vs {expected}");
    // Only masked pixels count: corrupt the unmasked half.
    let mut half = Grid::filled(w, h, false);
    let mut damaged = noisy.clone();
    for (i, m) in half.data.iter_mut().enumerate() {
        *m = (i as u32 % w) < w / 2;
        if !*m {
            damaged.data[i] = [1.0; 3];
        }
    }
    assert!((masked_psnr(&damaged, &clean, &half).unwrap() - expected).abs() < 0.3);
    assert_eq!(masked_psnr(&clean, &clean, &all), Some(f64::INFINITY));
    assert_eq!(
        masked_psnr(&clean, &clean, &Grid::filled(w, h, false)),
        None,
        "empty mask"
    );
    assert_eq!(
        masked_psnr(&clean, &Grid::filled(w, h + 1, [0.5f32; 3]), &all),
        None
    );
    assert_eq!(psnr_from_mse(0.01), 20.0);

    // Rectangles [0,100)×[0,50) and [50,150)×[0,50): intersection 2500, union 7500.
    let rect = |x0: u32, x1: u32| Grid {
        width: w,
        height: h,
        data: (0..w * h)
            .map(|i| (x0..x1).contains(&(i % w)) && i / w < 50)
            .collect(),
    };
    assert!((mask_iou(&rect(0, 100), &rect(50, 150)).unwrap() - 1.0 / 3.0).abs() < 1e-12);
    assert_eq!(
        mask_iou(&Grid::filled(3, 3, false), &Grid::filled(3, 3, false)),
        Some(1.0)
    );
    assert_eq!(
        mask_iou(&Grid::filled(3, 3, false), &Grid::filled(3, 4, false)),
        None
    );
}

/// `idr synth`'s settings for `views` views of 80×60 in `layout`: constant albedo, light from
/// +z, no shadows, blur or noise.
fn plain_synth_settings(
    views: usize,
    layout: idr::synth::CameraLayout,
) -> idr::synth::SynthSettings {
    idr::synth::SynthSettings {
        views,
        layout,
        width: 80,
        height: 60,
        albedo: idr::synth::AlbedoPattern::Constant,
        light: idr::raster::Light {
            direction: DVec3::Z,
            ambient: 0.5,
            direct: 0.5,
        },
        light_frame: idr::raster::LightFrame::World,
        shadows: false,
        psf: 0.0,
        noise: 0.0,
        seed: 0,
    }
}

#[test]
fn mask_culling_keeps_the_object_and_drops_what_the_masks_exclude() {
    let mesh = sphere(1.0, 4);
    let synth = idr::synth::synthesize(
        &mesh,
        &plain_synth_settings(6, idr::synth::CameraLayout::Full),
    )
    .unwrap();
    let scene = idr::data::Scene {
        format: idr::data::Format::Idr,
        root: ".".into(),
        camera_file: "cameras.npz".into(),
        views: synth.views,
        scale_mat: synth.scale_mat,
        warnings: Vec::new(),
    };
    let on_surface = idr::mesh::sampling::sample_surface(&mesh, 2000, 1);
    let culling = MaskCulling::new(&scene, 1);
    assert_eq!(culling.cull(&on_surface).len(), on_surface.len());
    let outside: Vec<DVec3> = on_surface.iter().map(|p| *p * 1.3).collect();
    assert!(culling.cull(&outside).len() < outside.len() / 10);
    let m = Grid {
        width: 5,
        height: 5,
        data: (0..25).map(|i| i == 12).collect(),
    };
    assert_eq!(dilate(&m, 1).data.iter().filter(|&&v| v).count(), 9);
}

#[test]
fn eval_command_writes_json_and_refuses_to_overwrite() {
    let dir = common::tempdir().unwrap();
    let run = |args: &[&str]| {
        std::process::Command::new(env!("CARGO_BIN_EXE_idr"))
            .args(args)
            .output()
            .unwrap()
    };
    let (a, b) = (dir.path().join("a.ply"), dir.path().join("b.ply"));
    idr::mesh::ply::write_ply(
        &a,
        &sphere(10.0, 4),
        idr::mesh::ply::PlyEncoding::BinaryLittleEndian,
    )
    .unwrap();
    idr::mesh::ply::write_ply(&b, &sphere(10.5, 4), idr::mesh::ply::PlyEncoding::Ascii).unwrap();
    let out = dir.path().join("eval.json");
    // Millimetre-like spheres at DTU's 0.2 (the default, 0.1% of r, would sample ~10⁷ points).
    let args = [
        "eval",
        a.to_str().unwrap(),
        "--gt",
        b.to_str().unwrap(),
        "--density",
        "0.2",
        "--out",
        out.to_str().unwrap(),
    ];
    let o = run(&args);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&out).unwrap()).unwrap();
    let overall = json["chamfer"]["overall"].as_f64().unwrap();
    assert!((overall - 0.5).abs() < 0.02, "{overall}");
    let o = run(&args);
    assert!(!o.status.success() && String::from_utf8_lossy(&o.stderr).contains("--overwrite"));
    let o = run(&[
        "eval",
        a.to_str().unwrap(),
        "--gt",
        dir.path().join("missing.ply").to_str().unwrap(),
        "--out",
        dir.path().join("e2.json").to_str().unwrap(),
    ]);
    assert!(!o.status.success() && String::from_utf8_lossy(&o.stderr).contains("missing.ply"));
}

/// A fractal asteroid of 5 levels (seeded), the mesh as `idr synth` writes it, and the same
/// surface with the details of levels 4 and 5 removed.
fn asteroid_and_smoothed() -> (TriMesh, TriMesh) {
    use idr::mesh::fractal::{fractal_surface, FractalShape};
    use idr::mesh::prior::FractalPrior;
    use idr::mesh::wavelet::{forward, inverse};
    let prior = FractalPrior {
        hurst: 0.7,
        sigma: 0.05,
        tau: 0.0,
    };
    let (srm, p) = fractal_surface(FractalShape::Asteroid, &prior, 5, 1);
    let mut details = forward(&srm, &p);
    for level in details.levels.iter_mut().skip(3) {
        level.fill(DVec3::ZERO);
    }
    (srm.mesh(&p), srm.mesh(&inverse(&srm, &details)))
}

#[test]
fn resolved_scale_is_where_the_prediction_keeps_less_than_half_the_detail() {
    use idr::eval::resolved_scale::{multiscale, reference_spectrum, Multiscale};
    use idr::mesh::mesh_spectrum::SpectrumSource;
    let (gt, smooth) = asteroid_and_smoothed();
    let reference = reference_spectrum(&gt, 5).unwrap();
    assert!(matches!(reference.source, SpectrumSource::Native { .. }));
    assert_eq!(reference.trusted, 5);
    let Multiscale::Compared { test, comparison } = multiscale(&smooth, &reference, 5) else {
        panic!("a genus-0 prediction is compared");
    };
    assert!(matches!(test.source, SpectrumSource::Native { .. }));
    // Levels 1-3 are the same surface; levels 4 and 5 have no detail left.
    for j in 0..3 {
        assert!(
            (comparison.ratio[j] - 1.0).abs() < 1e-9,
            "{:?}",
            comparison.ratio
        );
    }
    assert!(comparison.ratio[3] < 1e-9 && comparison.ratio[4] < 1e-9);
    assert_eq!(comparison.lost_from, Some(4));
    assert_eq!(
        comparison.resolved_scale,
        Some(reference.levels[3].mean_scale)
    );
    // Against itself nothing is lost: the resolved scale is at most the finest level's.
    let same = multiscale(&gt, &reference, 5);
    let Multiscale::Compared { comparison, .. } = &same else {
        panic!("compared")
    };
    assert_eq!(comparison.lost_from, None);
    assert_eq!(same.resolved_scale(), Some(reference.levels[4].mean_scale));
    // A torus, and a point cloud, have no spectrum: not available, not an error.
    let torus = idr::mesh::shapes::torus(1.0, 0.4, 32, 16);
    assert_eq!(
        multiscale(&torus, &reference, 3),
        Multiscale::NotAvailable("genus 1".into())
    );
    assert_eq!(reference_spectrum(&torus, 3).unwrap_err(), "genus 1");
    let cloud = TriMesh::new(gt.positions.clone(), Vec::new());
    assert!(reference_spectrum(&cloud, 3)
        .unwrap_err()
        .contains("point cloud"));
}

#[test]
fn eval_csv_of_the_older_header_is_read_and_upgraded() {
    use idr::eval::eval_csv::{read_eval_csv, upgrade_eval_csv, EVAL_HEADER};
    let dir = common::tempdir().unwrap();
    let path = dir.path().join("eval.csv");
    std::fs::write(
        &path,
        "seconds,step,psnr,mask_iou,chamfer,rotation_mean_deg,rotation_median_deg,centre_mean,eval_seconds\n\
         1.500,10,20.00000,0.90000,0.01000,,,,0.250\n",
    )
    .unwrap();
    let before = read_eval_csv(&path).unwrap();
    assert_eq!(before.len(), 1);
    assert_eq!((before[0].step, before[0].chamfer), (10, Some(0.01)));
    assert_eq!(before[0].resolved_scale, None);
    upgrade_eval_csv(&path).unwrap();
    let text = std::fs::read_to_string(&path).unwrap();
    assert_eq!(text.lines().next(), Some(EVAL_HEADER));
    assert_eq!(read_eval_csv(&path).unwrap(), before);
    // A malformed row is refused with its line number.
    std::fs::write(&path, format!("{EVAL_HEADER}\n1.0,2,3\n")).unwrap();
    let err = read_eval_csv(&path).unwrap_err().to_string();
    assert!(err.contains("line 2"), "{err}");
}

/// `idr synth`'s DTU layout sees one side of a sphere: a prediction that is wrong only where no
/// camera looks scores (nearly) as the true surface with `--observed`, and much worse without.
#[test]
fn the_observed_chamfer_leaves_out_what_no_camera_saw() {
    use idr::eval::observed::{Observation, ObservedReference};
    let truth = sphere(1.0, 4);
    let synth = idr::synth::synthesize(
        &truth,
        &plain_synth_settings(8, idr::synth::CameraLayout::Dtu),
    )
    .unwrap();
    let views = synth
        .views
        .iter()
        .map(|v| (v.camera, v.image.width, v.image.height))
        .collect();
    let observation = Observation::new(views, synth.scale_mat, &truth).unwrap();
    let options = ChamferOptions {
        density: 0.02,
        max_dist: 0.2,
        seed: 0,
    };
    // The prediction: the sphere with every vertex that no view sees pushed 10% inwards.
    let mut wrong_back = truth.clone();
    let mut unseen = 0;
    for p in &mut wrong_back.positions {
        if !observation.sees(*p, 1e-9) {
            *p *= 0.9;
            unseen += 1;
        }
    }
    let n = truth.positions.len();
    assert!(
        unseen > n / 10 && unseen < n * 9 / 10,
        "{unseen} of {n} vertices unseen"
    );
    let all = evaluation_points(&truth, &options);
    let observed = ObservedReference::new(&observation, &all, options.density).unwrap();
    let seen = observed.points();
    assert!(seen.len() > all.len() / 10 && seen.len() < all.len() * 9 / 10);
    let only_observed = Culling {
        masks: None,
        observed: Some(&observed),
    };
    let score = |mesh: &TriMesh, culling: Culling, reference: &[DVec3]| {
        mesh_chamfer(mesh, reference, &options, culling)
            .result
            .overall
            .unwrap()
    };
    let full = score(&wrong_back, Culling::default(), &all);
    let observed_score = score(&wrong_back, only_observed, seen);
    assert!(full > 0.01, "the wrong back counts: {full}");
    assert!(
        observed_score < 0.2 * full,
        "observed {observed_score} against {full}"
    );
    // One rule for both sets: the true surface keeps exactly the observed reference points
    // (the same samples) and scores 0, no worse than the wrong back.
    assert_eq!(score(&truth, only_observed, seen), 0.0);
}

#[test]
fn the_spacing_rule_bounds_each_part_of_the_evaluation_by_its_own_duration() {
    use idr::eval::periodic::Spacing;
    // A 20-s cadence; the first evaluation (at 3 s) takes 3.5 s, 2.7 of them in the multiscale
    // comparison: the next is due 20 s after it ends (9 × 0.8 = 7.2 s is less), the
    // multiscale comparison 9 × 2.7 = 24.3 s after it ends.
    let mut spacing = Spacing::new(20.0);
    assert!(spacing.multiscale_due(0.0));
    spacing.after(3.0, 3.5, Some(2.7));
    assert!((spacing.next_at - 26.5).abs() < 1e-12, "{spacing:?}");
    assert!(
        (spacing.next_multiscale_at - 30.8).abs() < 1e-12,
        "{spacing:?}"
    );
    // So the second evaluation, at 26.5 s, goes without it; the third, at 47.4 s, has it.
    assert!(!spacing.multiscale_due(26.5));
    spacing.after(26.5, 0.9, None);
    assert!((spacing.next_at - 47.4).abs() < 1e-12, "{spacing:?}");
    assert!((spacing.next_multiscale_at - 30.8).abs() < 1e-12);
    assert!(spacing.multiscale_due(47.4));
    // A slow evaluation (5 s without the comparison) waits 9× its duration, not the cadence.
    spacing.after(47.4, 5.0, Some(0.0));
    assert!((spacing.next_at - 97.4).abs() < 1e-12, "{spacing:?}");
    assert!((spacing.next_multiscale_at - 52.4).abs() < 1e-12);
}
