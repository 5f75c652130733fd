//! A step in data-parallel parts (`train.parallel_parts`, `idr::train::parallel`) is the same
//! step: in f64, its loss values and every gradient — both networks, the volume parameters and
//! the refined poses — agree with the one-graph step's to rounding, for the surface and the
//! volume renderer (also with NeRF++'s background field), also with no uniform Eikonal point or no
//! Eikonal term; and the helpers' edge cases.

mod common;

use burn::module::{Module, ModuleVisitor, Param, ParamId};
use burn::optim::GradientsParams;
use burn::tensor::{Device, FloatDType, Tensor};
use rand::SeedableRng;

use idr::config::{BackgroundModel, RendererKind, RunConfig};
use idr::field::device::cpu_device;
use idr::field::model::IdrModel;
use idr::synth_sdf::{raycast_scene, AnalyticShape, RaycastSettings};
use idr::train::cameras::CameraRefinement;
use idr::train::loss::LossTerm;
use idr::train::parallel::{fresh_leaves, shares, Share};
use idr::train::sampling::PixelSampler;
use idr::train::step::{step_gradients, LossSwitches, StepCameras, StepSchedule};

fn device() -> Device {
    cpu_device(FloatDType::F64).expect("f64 CPU device")
}

/// Every gradient of `grads` for the float parameters of `module`, in visiting order, with the
/// parameters that have none.
fn gradients_of<M: Module>(module: &M, grads: &GradientsParams) -> (Vec<f64>, usize) {
    struct Collect<'a> {
        grads: &'a GradientsParams,
        values: Vec<f64>,
        without: usize,
    }
    impl ModuleVisitor for Collect<'_> {
        fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
            match self.grads.get::<D>(param.id) {
                Some(g) => self
                    .values
                    .extend(g.into_data().convert::<f64>().try_to_vec::<f64>().unwrap()),
                None => self.without += 1,
            }
        }
    }
    let mut c = Collect {
        grads,
        values: Vec::new(),
        without: 0,
    };
    module.visit(&mut c);
    (c.values, c.without)
}

/// A small model and config on a ray-cast torus scene, the renderer `renderer`.
fn setup(renderer: RendererKind) -> (idr::data::Scene, RunConfig, IdrModel, Device) {
    let device = device();
    let mut config = common::tiny_config();
    config.renderer.kind = renderer;
    config.volume.rays = 96;
    config.volume.n_samples = 8;
    config.volume.n_importance = 8;
    config.volume.up_sample_steps = 1;
    config.validate().unwrap();
    let scene = raycast_scene(
        AnalyticShape::Torus {
            major: 0.5,
            minor: 0.2,
        },
        &RaycastSettings {
            views: 4,
            width: 32,
            height: 24,
            ..RaycastSettings::default()
        },
    );
    let model = IdrModel::new(&config, &device);
    (scene, config, model, device)
}

/// A step's values and gradients.
struct Step {
    total: f64,
    terms: Vec<(LossTerm, f64)>,
    network: Vec<f64>,
    pose: Vec<f64>,
    surface_rays: usize,
}

/// A step's setting: the renderer, refined cameras, and a change to the config and switches.
#[derive(Clone, Copy)]
struct Case {
    renderer: RendererKind,
    refine: bool,
    tweak: fn(&mut RunConfig, &mut LossSwitches),
}

/// The step's values and gradients with `parts` parts.
fn step_with(parts: usize, case: Case) -> Step {
    let Case {
        renderer, refine, ..
    } = case;
    let (scene, mut config, _, device) = setup(renderer);
    config.train.parallel_parts = parts;
    let mut switches = LossSwitches {
        rgb: true,
        mask: renderer == RendererKind::Surface,
        eikonal: true,
        sparseness: false,
        curvature: false,
        renderer,
    };
    (case.tweak)(&mut config, &mut switches);
    // The model of the tweaked config (the same weights as setup's unless the tweak adds a
    // module).
    let model = IdrModel::new(&config, &device);
    let view = 1;
    let poses: Vec<_> = scene.views.iter().map(|v| v.camera.pose).collect();
    let corrections: Vec<[f64; 6]> = (0..poses.len())
        .map(|v| [0.01, -0.02, 0.005 * v as f64, 0.01, 0.0, -0.01])
        .collect();
    let refinement = CameraRefinement::with_corrections(poses, &corrections, &device);
    let mut camera = scene.views[view].camera;
    camera.pose = refinement.pose(view);
    let sampler = PixelSampler::new(&scene.views, 0.0, 4);
    let mut rng = rand::rngs::StdRng::seed_from_u64(3);
    let rays = switches.rays_per_step(&config).min(300);
    let batch = sampler.sample(&scene.views, view, &camera, rays, &mut rng);
    let cameras = refine.then_some(StepCameras {
        refinement: &refinement,
        view,
    });
    let step = step_gradients(
        &model,
        &batch,
        cameras,
        None,
        &config,
        switches,
        StepSchedule {
            alpha: 50.0,
            cos_anneal_ratio: 0.5,
        },
        &mut rng,
        &device,
    );
    let g = step.gradients;
    let (network, without) = gradients_of(&model, &g.grads);
    // Every parameter has a gradient but the volume renderer's two (variance, background)
    // under surface rendering, and the constant background colour when the background field
    // takes its place.
    let unused = match (renderer, config.volume.background_model) {
        (RendererKind::Surface, _) => 2,
        (_, BackgroundModel::Field) => 1,
        _ => 0,
    };
    assert_eq!(without, unused, "parameters without a gradient");
    let pose = match (&g.camera_grads, refine) {
        (Some(c), true) => gradients_of(&refinement, c).0,
        (None, false) => Vec::new(),
        _ => panic!("pose gradients exactly when cameras are refined"),
    };
    Step {
        total: g.total,
        terms: g.terms,
        network,
        pose,
        surface_rays: g.surface_rays,
    }
}

/// `a` and `b` agree to `tol` of the largest |a|, which is not trivially small.
fn assert_close(a: &[f64], b: &[f64], tol: f64, what: &str) {
    assert_eq!(a.len(), b.len(), "{what}: lengths");
    let scale = a.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    assert!(scale > 1e-8, "{what}: a non-trivial gradient ({scale})");
    let worst = a
        .iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0f64, f64::max);
    assert!(
        worst <= tol * scale,
        "{what}: worst difference {worst} of scale {scale}"
    );
}

/// `case`'s step in 2 and 3 parts has the values and gradients of its one-graph step, which
/// has `expected_terms` loss terms.
fn check_parts_add_up(case: Case, expected_terms: usize) {
    let one = step_with(1, case);
    assert_eq!(one.terms.len(), expected_terms, "{:?}", one.terms);
    assert!(
        one.surface_rays > 20,
        "{} rays reach the surface or the sphere",
        one.surface_rays
    );
    for parts in [2, 3] {
        let split = step_with(parts, case);
        assert_eq!(
            split.surface_rays, one.surface_rays,
            "{parts} parts: surface rays"
        );
        let (a, b) = (one.total, split.total);
        assert!(
            (a - b).abs() <= 1e-12 * a.abs(),
            "{parts} parts: total {b} vs {a}"
        );
        for ((name, a), (other, b)) in one.terms.iter().zip(&split.terms) {
            assert_eq!(name, other);
            assert!(
                (a - b).abs() <= 1e-12 * a.abs(),
                "{parts} parts, {name}: {a} vs {b}"
            );
        }
        let what = format!("{parts} parts");
        assert_close(
            &one.network,
            &split.network,
            1e-10,
            &format!("{what}, networks"),
        );
        if case.refine {
            assert_close(&one.pose, &split.pose, 1e-10, &format!("{what}, poses"));
        }
    }
}

fn unchanged(_: &mut RunConfig, _: &mut LossSwitches) {}

#[test]
fn a_surface_step_in_parts_has_the_loss_and_gradients_of_one_graph() {
    let case = Case {
        renderer: RendererKind::Surface,
        refine: false,
        tweak: unchanged,
    };
    check_parts_add_up(case, 3);
}

#[test]
fn a_surface_step_in_parts_with_refined_cameras_has_the_pose_gradients_of_one_graph() {
    let case = Case {
        renderer: RendererKind::Surface,
        refine: true,
        tweak: unchanged,
    };
    check_parts_add_up(case, 3);
}

#[test]
fn a_step_in_parts_without_uniform_eikonal_points_or_without_the_eikonal_term() {
    // Fewer uniform points than parts (none): every part still gets its (empty) share.
    for renderer in [RendererKind::Surface, RendererKind::Volume] {
        let no_uniform = Case {
            renderer,
            refine: false,
            tweak: |config, _| config.loss.eikonal_uniform_fraction = 0.0,
        };
        let terms = if renderer == RendererKind::Surface {
            3
        } else {
            2
        };
        check_parts_add_up(no_uniform, terms);
        let no_eikonal = Case {
            renderer,
            refine: false,
            tweak: |_, switches| switches.eikonal = false,
        };
        check_parts_add_up(no_eikonal, terms - 1);
    }
}

#[test]
fn a_volume_step_in_parts_has_the_loss_and_gradients_of_one_graph() {
    let case = Case {
        renderer: RendererKind::Volume,
        refine: true,
        tweak: unchanged,
    };
    check_parts_add_up(case, 2);
}

#[test]
fn a_volume_step_with_the_background_field_in_parts_has_the_gradients_of_one_graph() {
    let case = Case {
        renderer: RendererKind::Volume,
        refine: true,
        tweak: |config, _| {
            config.volume.background_model = BackgroundModel::Field;
            config.volume.background_field.hidden = vec![16, 16];
            config.volume.background_field.samples = 6;
        },
    };
    check_parts_add_up(case, 2);
}

/// The sparseness term on (weight 0.5, σ = 0.2 r: most points near enough to count).
fn with_sparseness(config: &mut RunConfig, switches: &mut LossSwitches) {
    config.loss.sparseness_weight = 0.5;
    config.loss.sparseness_scale = 0.2;
    switches.sparseness = true;
}

/// A small hash-grid field (4 levels, all active) with the curvature term on (weight 0.1).
fn with_curvature(config: &mut RunConfig, switches: &mut LossSwitches) {
    config.sdf.encoding = idr::config::SdfEncoding::Hashgrid;
    (config.sdf.hidden, config.sdf.skip_in) = (vec![32, 32], vec![]);
    let h = &mut config.sdf.hashgrid;
    (
        h.levels,
        h.log2_table_size,
        h.max_resolution,
        h.start_levels,
    ) = (4, 10, 32, 4);
    config.loss.curvature_weight = 0.1;
    switches.curvature = true;
}

#[test]
fn a_step_with_the_curvature_term_in_parts_has_the_gradients_of_one_graph() {
    // The term is a mean over the whole batch's surface points (volume rendering: its Eikonal
    // points), alone or sharing its pass with the numerical Eikonal ∇ₓf: each part divides its
    // share by that count, not by its own.
    for (renderer, terms) in [(RendererKind::Surface, 4), (RendererKind::Volume, 3)] {
        let curvature = Case {
            renderer,
            refine: false,
            tweak: with_curvature,
        };
        check_parts_add_up(curvature, terms);
        let numerical = Case {
            renderer,
            refine: false,
            tweak: |config, switches| {
                with_curvature(config, switches);
                config.sdf.hashgrid.numerical_eikonal = true;
            },
        };
        check_parts_add_up(numerical, terms);
    }
}

#[test]
fn a_volume_step_with_the_sparseness_term_in_parts_has_the_gradients_of_one_graph() {
    // The term is a mean over the whole batch's uniform points: each part divides its share
    // by that count, not by its own.
    let case = Case {
        renderer: RendererKind::Volume,
        refine: false,
        tweak: with_sparseness,
    };
    check_parts_add_up(case, 3);
    // Without uniform points the term has no rows: the ray samples' rows are never taken.
    let no_uniform = Case {
        renderer: RendererKind::Volume,
        refine: false,
        tweak: |config, switches| {
            with_sparseness(config, switches);
            config.loss.eikonal_uniform_fraction = 0.0;
        },
    };
    check_parts_add_up(no_uniform, 2);
}

#[test]
fn shares_cover_every_ray_and_point_once_with_no_more_parts_than_rays() {
    let share =
        |rays: std::ops::Range<usize>, points: std::ops::Range<usize>| Share { rays, points };
    assert_eq!(
        shares(10, 5, 3),
        vec![share(0..3, 0..1), share(3..6, 1..3), share(6..10, 3..5)]
    );
    // Fewer points than parts: some parts get none.
    assert_eq!(shares(4, 1, 2), vec![share(0..2, 0..0), share(2..4, 0..1)]);
    assert_eq!(shares(2, 6, 5), vec![share(0..1, 0..3), share(1..2, 3..6)]);
    assert_eq!(shares(0, 3, 2), vec![share(0..0, 0..3)]);
    assert_eq!(shares(7, 0, 0), vec![share(0..7, 0..0)]);
    let coordinates: Vec<f32> = (0..15).map(|v| v as f32).collect();
    assert_eq!(
        share(0..2, 3..5).coordinates(&coordinates),
        &coordinates[9..15]
    );
}

#[test]
fn fresh_leaves_keep_values_and_ids_in_a_new_graph() {
    let (_, _, model, _) = setup(RendererKind::Surface);
    let copy = fresh_leaves(model.clone());
    let ids = |m: &IdrModel| {
        struct Ids(Vec<ParamId>);
        impl ModuleVisitor for Ids {
            fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
                self.0.push(param.id);
            }
        }
        let mut v = Ids(Vec::new());
        m.visit(&mut v);
        v.0
    };
    assert_eq!(ids(&model), ids(&copy));
    let (a, b) = (
        model.sdf.layers()[0].effective_values(),
        copy.sdf.layers()[0].effective_values(),
    );
    assert_eq!(a, b);
    // A loss on the copy gives gradients to the copy's leaves, none to the original's.
    let x = Tensor::<2>::from_data(
        burn::tensor::TensorData::new(vec![0.1f64, 0.2, 0.3], [1, 3]),
        &device(),
    );
    let mut grads = copy.sdf.forward(x).sdf.sum().backward();
    assert!(GradientsParams::from_module(&mut grads, &model).is_empty());
    assert!(!GradientsParams::from_module(&mut grads, &copy).is_empty());
}
