//! Camera refinement in f64: the rotation increment, the pose tensors, the similarity alignment
//! and pose errors against known transforms, and d(loss)/d(pose) against finite differences of
//! re-traced losses.

mod common;

use burn::tensor::{Device, FloatDType};
use common::Rng;
use glam::{DMat3, DQuat, DVec2, DVec3};
use idr::camera::alignment::{pose_errors, similarity_alignment};
use idr::camera::pixel_rays;
use idr::camera::{
    rotation_angle_between, rotation_from_axis_angle, rotation_increment, Camera, Pose,
};
use idr::config::{RayTracerConfig, RunConfig};
use idr::field::device::cpu_device;
use idr::field::inference::SdfInference;
use idr::field::model::IdrModel;
use idr::trace::ray_points::{ray_points, RayPoint};
use idr::train::cameras::{corrected_pose, CameraRefinement};
use idr::train::sampling::PixelBatch;
use idr::train::step::{
    loss_at_points, uniform_points, LossSwitches, LossTotals, RayTensors, StepLoss,
};
use rand::SeedableRng;

fn device() -> Device {
    cpu_device(FloatDType::F64).expect("f64 CPU device")
}

fn close(a: &DMat3, b: &DMat3, tol: f64) -> bool {
    (a.to_cols_array().iter())
        .zip(b.to_cols_array().iter())
        .all(|(x, y)| (x - y).abs() <= tol)
}

#[test]
fn rotation_increment_is_the_quaternion_rotation_and_exp_to_second_order() {
    let mut rng = Rng::new(3);
    for _ in 0..20 {
        let omega = rng.vec3(-1.0, 1.0);
        let r = rotation_increment(omega);
        let q = DQuat::from_xyzw(omega.x / 2.0, omega.y / 2.0, omega.z / 2.0, 1.0).normalize();
        assert!(close(&r, &DMat3::from_quat(q), 1e-14));
        assert!(close(&(r.transpose() * r), &DMat3::IDENTITY, 1e-14));
        // The angle is 2·atan(|ω|/2) about ω.
        let angle = rotation_angle_between(&DMat3::IDENTITY, &r);
        assert!((angle - 2.0 * (omega.length() / 2.0).atan()).abs() < 1e-7);
        // exp([ω]×) agrees to O(|ω|³) (the W³ terms are 1/4 and 1/6: a difference of |ω|³/12).
        let small = omega * 1e-3;
        let d = rotation_increment(small) - rotation_from_axis_angle(small);
        let largest = d.to_cols_array().iter().fold(0.0f64, |m, x| m.max(x.abs()));
        assert!(largest < small.length().powi(3) / 6.0 + 1e-16, "{largest}");
    }
    assert_eq!(rotation_increment(DVec3::ZERO), DMat3::IDENTITY);
}

/// A camera looking at the origin from `centre`, 40 × 30 pixels.
fn test_camera(centre: DVec3) -> Camera {
    let pose = Pose::look_at(centre, DVec3::ZERO, DVec3::Y).unwrap();
    Camera::from_intrinsics(60.0, 60.0, 19.5, 14.5, 0.0, pose)
}

#[test]
fn ray_tensors_are_the_corrected_pose_rays() {
    let device = device();
    let camera = test_camera(DVec3::new(0.3, -0.2, 2.6));
    let p = [0.05, -0.02, 0.03, 0.01, 0.02, -0.03];
    let refinement = CameraRefinement::with_corrections(vec![camera.pose], &[p], &device);
    let pose = refinement.pose(0);
    assert_eq!(pose, corrected_pose(&camera.pose, &p));
    let moved = Camera { pose, ..camera };
    let pixels: Vec<usize> = (0..1200).step_by(37).collect();
    let (origins, dirs) = pixel_rays(&moved, 40, &pixels);
    let batch = PixelBatch {
        origins: origins.clone(),
        dirs: dirs.clone(),
        ..PixelBatch::default()
    };
    let rays = refinement.ray_tensors(0, &batch, &device);
    let values = |t: burn::tensor::Tensor<2>| -> Vec<f64> {
        t.into_data().convert::<f64>().try_to_vec().unwrap()
    };
    let (o, d) = (values(rays.origins), values(rays.dirs));
    for i in 0..pixels.len() {
        let oi = DVec3::new(o[3 * i], o[3 * i + 1], o[3 * i + 2]);
        let di = DVec3::new(d[3 * i], d[3 * i + 1], d[3 * i + 2]);
        assert!((oi - origins[i]).length() < 1e-13, "{oi} vs {}", origins[i]);
        assert!((di - dirs[i]).length() < 1e-13, "{di} vs {}", dirs[i]);
    }
}

#[test]
fn similarity_alignment_recovers_a_known_transform() {
    let mut rng = Rng::new(11);
    let src: Vec<DVec3> = (0..12).map(|_| rng.vec3(-3.0, 3.0)).collect();
    let (scale, rotation, translation) = (1.7, rng.rotation(), DVec3::new(0.4, -2.0, 5.0));
    let dst: Vec<DVec3> = src
        .iter()
        .map(|&x| scale * (rotation * x) + translation)
        .collect();
    let s = similarity_alignment(&src, &dst).expect("12 points");
    assert!((s.scale - scale).abs() < 1e-12, "{}", s.scale);
    assert!(close(&s.rotation, &rotation, 1e-12));
    assert!((s.translation - translation).length() < 1e-11);
    // A reflection is not a rotation: the best rotation is returned, with residuals.
    let mirrored: Vec<DVec3> = src.iter().map(|x| DVec3::new(-x.x, x.y, x.z)).collect();
    let m = similarity_alignment(&src, &mirrored).unwrap();
    assert!((m.rotation.determinant() - 1.0).abs() < 1e-12);
    // Degenerate inputs have no alignment.
    assert!(similarity_alignment(&src[..2], &dst[..2]).is_none());
    assert!(similarity_alignment(&[DVec3::ONE; 5], &dst[..5]).is_none());
}

#[test]
fn pose_errors_measure_known_perturbations_after_a_similarity() {
    let mut rng = Rng::new(5);
    let reference: Vec<Pose> = (0..10)
        .map(|k| {
            let a = k as f64 * 0.6;
            Pose::look_at(
                DVec3::new(3.0 * a.cos(), 3.0 * a.sin(), 0.5 * k as f64 - 2.0),
                DVec3::ZERO,
                DVec3::Z,
            )
            .unwrap()
        })
        .collect();
    // The estimate: each camera turned about its own centre by a known angle, then the whole
    // rig mapped by a similarity (which the alignment must undo).
    let angles: Vec<f64> = (0..10).map(|k| 0.5 + 0.3 * k as f64).collect();
    let (scale, rotation, translation) = (0.4, rng.rotation(), DVec3::new(1.0, 2.0, -3.0));
    let estimated: Vec<Pose> = reference
        .iter()
        .zip(&angles)
        .map(|(p, deg)| {
            let turned = p.perturbed(
                rng.vec3(-1.0, 1.0).normalize() * deg.to_radians(),
                DVec3::ZERO,
            );
            Pose {
                rotation: rotation * turned.rotation,
                centre: scale * (rotation * turned.centre) + translation,
            }
        })
        .collect();
    let names: Vec<String> = (0..10).map(|k| format!("v{k}")).collect();
    let e = pose_errors(&estimated, &reference, &names).unwrap();
    for (v, deg) in e.views.iter().zip(&angles) {
        assert!(
            (v.rotation_deg - deg).abs() < 1e-6,
            "{} vs {deg}",
            v.rotation_deg
        );
        assert!(v.centre_error < 1e-10);
    }
    assert!((e.alignment_scale - 1.0 / scale).abs() < 1e-10);
    let mean = angles.iter().sum::<f64>() / 10.0;
    assert!((e.rotation_mean_deg - mean).abs() < 1e-6);
    assert!((e.rotation_median_deg - 0.5 * (angles[4] + angles[5])).abs() < 1e-6);
    assert_eq!(e.views[3].view, "v3");
}

/// A small model (sphere-initialised SDF, random appearance) in f64.
fn small_model(device: &Device) -> (IdrModel, RunConfig) {
    let config = common::tiny_config();
    (IdrModel::new(&config, device), config)
}

/// The loss of `pixels` of a camera with correction `p`, traced (or given) points.
struct PoseLoss<'a> {
    model: &'a IdrModel,
    config: RunConfig,
    camera: Camera,
    pixels: Vec<usize>,
    mask: Vec<bool>,
    rgb: Vec<[f32; 3]>,
    switches: LossSwitches,
    device: Device,
}

impl PoseLoss<'_> {
    fn setup(&self, p: [f64; 6]) -> (CameraRefinement, PixelBatch) {
        let refinement =
            CameraRefinement::with_corrections(vec![self.camera.pose], &[p], &self.device);
        let moved = Camera {
            pose: refinement.pose(0),
            ..self.camera
        };
        let (origins, dirs) = pixel_rays(&moved, 40, &self.pixels);
        let batch = PixelBatch {
            origins,
            dirs,
            rgb: self.rgb.clone(),
            mask: self.mask.clone(),
            weights: vec![1.0; self.pixels.len()],
        };
        (refinement, batch)
    }

    /// Points traced tightly with the f64 network (so re-tracing measures the true
    /// intersection), and the batch they belong to.
    fn trace(&self, batch: &PixelBatch) -> Vec<RayPoint> {
        let tracer = RayTracerConfig {
            sdf_threshold: 1e-13,
            sphere_tracing_iters: 80,
            n_steps: 200,
            n_secant_steps: 60,
            ..self.config.ray_tracer.clone()
        };
        let f = |x: &[DVec3]| {
            let values: Vec<f64> = x.iter().flat_map(|p| p.to_array()).collect();
            let t = burn::tensor::Tensor::<2>::from_data(
                burn::tensor::TensorData::new(values, [x.len(), 3]),
                &self.device,
            );
            self.model
                .sdf
                .forward(t)
                .sdf
                .into_data()
                .convert::<f64>()
                .try_to_vec()
                .unwrap()
        };
        ray_points(&f, &batch.origins, &batch.dirs, &batch.mask, &tracer, None)
    }

    /// The loss at correction `p`; `points`: fixed points instead of re-tracing.
    fn loss(&self, p: [f64; 6], points: Option<&[RayPoint]>) -> (f64, Option<[f64; 6]>) {
        let (refinement, batch) = self.setup(p);
        let traced;
        let points = match points {
            Some(p) => p,
            None => {
                traced = self.trace(&batch);
                &traced
            }
        };
        let rays = refinement.ray_tensors(0, &batch, &self.device);
        let loss = seeded_loss(
            self.model,
            &batch,
            rays,
            points,
            &self.config,
            self.switches,
        );
        let value = loss.total.clone().into_scalar::<f64>();
        let grads = loss.total.backward();
        (value, refinement.gradient(0, &grads))
    }
}

/// The whole-batch loss at traced `points` (α = 50), its uniform Eikonal points drawn with
/// seed 0.
fn seeded_loss(
    model: &IdrModel,
    batch: &PixelBatch,
    rays: RayTensors,
    points: &[RayPoint],
    config: &RunConfig,
    switches: LossSwitches,
) -> StepLoss {
    let n = batch.origins.len();
    let mut rng = rand::rngs::StdRng::seed_from_u64(0);
    let uniform = uniform_points(n, config, switches, &mut rng);
    let totals = LossTotals::of_surface_batch(batch, points, uniform.len() / 3);
    loss_at_points(
        model,
        &SdfInference::from_network(&model.sdf),
        batch,
        rays,
        points,
        &uniform,
        totals,
        config,
        switches,
        50.0,
        &device(),
    )
}

/// Compares the analytic gradient at `p0` with central differences (step h).
fn check_pose_gradient(problem: &PoseLoss, p0: [f64; 6], fixed: bool, h: f64, tol: f64) {
    let (_, points) = problem.setup(p0);
    let points = fixed.then(|| problem.trace(&points));
    let (_, gradient) = problem.loss(p0, points.as_deref());
    let gradient = gradient.expect("the loss reaches the pose");
    let scale = gradient.iter().fold(0.0f64, |m, g| m.max(g.abs()));
    assert!(scale > 1e-3, "a non-trivial gradient: {gradient:?}");
    for k in 0..6 {
        let mut plus = p0;
        let mut minus = p0;
        plus[k] += h;
        minus[k] -= h;
        let fd = (problem.loss(plus, points.as_deref()).0
            - problem.loss(minus, points.as_deref()).0)
            / (2.0 * h);
        assert!(
            (fd - gradient[k]).abs() <= tol * scale,
            "component {k}: analytic {} vs finite differences {fd} (scale {scale})",
            gradient[k]
        );
    }
}

/// The rgb-loss problem: pixels near the image centre, all hitting the sphere-initialised
/// model, with random colours.
fn rgb_problem(model: &IdrModel, config: RunConfig, device: Device) -> PoseLoss<'_> {
    let camera = test_camera(DVec3::new(0.3, -0.2, 2.6));
    // Pixels within 6 px of the image centre hit the sphere (its image radius is ~14 px).
    let pixels: Vec<usize> = (0..1200)
        .filter(|&i| {
            let d = DVec2::new((i % 40) as f64 - 19.5, (i / 40) as f64 - 14.5);
            d.length() < 6.0
        })
        .step_by(3)
        .collect();
    let mut rng = Rng::new(9);
    let rgb = pixels
        .iter()
        .map(|_| std::array::from_fn(|_| rng.uniform(0.0, 1.0) as f32))
        .collect();
    PoseLoss {
        model,
        config,
        camera,
        mask: vec![true; pixels.len()],
        pixels,
        rgb,
        switches: LossSwitches {
            rgb: true,
            mask: false,
            eikonal: false,
            sparseness: false,
            curvature: false,
            renderer: idr::config::RendererKind::Surface,
        },
        device,
    }
}

#[test]
fn pose_gradient_of_the_rgb_loss_matches_finite_differences_of_retracing() {
    let device = device();
    let (model, config) = small_model(&device);
    let problem = rgb_problem(&model, config, device);
    let (_, batch) = problem.setup([0.0; 6]);
    assert!(
        problem.trace(&batch).iter().all(|p| p.hit),
        "every ray hits"
    );
    // At the initial pose and at a corrected one; re-tracing is exact to ~1e-12.
    check_pose_gradient(&problem, [0.0; 6], false, 1e-5, 1e-4);
    check_pose_gradient(
        &problem,
        [0.02, -0.01, 0.015, 0.01, 0.02, -0.01],
        false,
        1e-5,
        1e-4,
    );
}

#[test]
fn the_eikonal_term_does_not_reach_the_poses() {
    // IDR's Eikonal points are constants (the surface rays' points detached): adding the term
    // adds to the loss but not to its pose gradient.
    let device = device();
    let (model, config) = small_model(&device);
    let rgb_only = rgb_problem(&model, config.clone(), device.clone());
    let mut with_eikonal = rgb_problem(&model, config, device);
    with_eikonal.switches.eikonal = true;
    let p = [0.02, -0.01, 0.015, 0.01, 0.02, -0.01];
    let (_, batch) = rgb_only.setup(p);
    let points = rgb_only.trace(&batch);
    let (a, ga) = rgb_only.loss(p, Some(&points));
    let (b, gb) = with_eikonal.loss(p, Some(&points));
    assert!(b > a, "the Eikonal term is in the loss: {a} vs {b}");
    let (ga, gb) = (ga.unwrap(), gb.unwrap());
    for k in 0..6 {
        assert!(
            (ga[k] - gb[k]).abs() <= 1e-12 * (1.0 + ga[k].abs()),
            "component {k}: rgb only {} vs with the Eikonal term {}",
            ga[k],
            gb[k]
        );
    }
}

/// The mask-loss problem: rays that miss (outer pixels) and rays that hit outside the GT mask
/// (IDR's mask-loss points) of a camera looking at the sphere-initialised model.
fn mask_problem(model: &IdrModel, config: RunConfig, device: Device) -> PoseLoss<'_> {
    let camera = test_camera(DVec3::new(-0.4, 0.3, 2.5));
    let pixels: Vec<usize> = (0..1200).step_by(7).collect();
    let hits_sphere =
        |i: usize| DVec2::new((i % 40) as f64 - 19.5, (i / 40) as f64 - 14.5).length() < 12.0;
    let mask: Vec<bool> = pixels
        .iter()
        .map(|&i| !hits_sphere(i) && i % 2 == 0)
        .collect();
    PoseLoss {
        model,
        config,
        camera,
        rgb: vec![[0.5; 3]; pixels.len()],
        mask,
        pixels,
        switches: LossSwitches {
            rgb: false,
            mask: true,
            eikonal: false,
            sparseness: false,
            curvature: false,
            renderer: idr::config::RendererKind::Surface,
        },
        device,
    }
}

#[test]
fn pose_gradient_of_the_mask_loss_matches_finite_differences() {
    let device = device();
    let (model, config) = small_model(&device);
    // The depths t of the mask-loss points are held fixed (detached in IDR as here).
    let problem = mask_problem(&model, config, device);
    check_pose_gradient(
        &problem,
        [0.01, 0.02, -0.01, -0.02, 0.01, 0.03],
        true,
        1e-5,
        1e-5,
    );
}

#[test]
fn the_mask_loss_from_the_gradient_pass_equals_its_own_pass() {
    // With fixed cameras the mask loss takes f from the ∇ₓf pass (the Eikonal points include
    // the same points); with pose-dependent rays it has a pass of its own. Same rays, same
    // uniform samples: the same terms.
    use idr::train::loss::LossTerm;
    let device = device();
    let (model, config) = small_model(&device);
    let mut problem = mask_problem(&model, config, device.clone());
    problem.switches.eikonal = true;
    let (refinement, batch) = problem.setup([0.0; 6]);
    let points = problem.trace(&batch);
    assert!(points.iter().filter(|p| !p.hit).count() > 20);
    let terms = |rays: RayTensors| -> Vec<(LossTerm, f64)> {
        let loss = seeded_loss(
            &model,
            &batch,
            rays,
            &points,
            &problem.config,
            problem.switches,
        );
        loss.terms
            .into_iter()
            .map(|(name, t)| (name, t.into_scalar::<f64>()))
            .collect()
    };
    let constant = RayTensors::constant(&batch, &device);
    assert!(!constant.pose_dependent);
    let shared = terms(constant);
    let own = terms(refinement.ray_tensors(0, &batch, &device));
    assert_eq!(shared.len(), 2, "{shared:?}");
    for ((name, a), (other, b)) in shared.iter().zip(&own) {
        assert_eq!(name, other);
        assert!(*a > 0.0 && (a - b).abs() <= 1e-12 * a, "{name}: {a} vs {b}");
    }
}
