//! NeuS's volume rendering (src/render/volume.rs) in f64: α for known Φ values, the weights of
//! a plane against the closed form, the tensor compositing against the plain functions and its
//! gradients against finite differences, the up-sampler on a sphere, the guards, the renderer
//! choice, and a checkpoint written before the volume parameters existed.

mod common;

use common::{t2, values};

use burn::module::{Module, ModuleVisitor, ParamId};
use burn::optim::GradientsParams;
use burn::tensor::{Device, Tensor};
use glam::DVec3;
use idr::config::{RendererKind, RunConfig, VolumeConfig};
use idr::field::appearance::AppearanceNetwork;
use idr::field::device::cpu_device;
use idr::field::model::IdrModel;
use idr::field::sdf::SdfNetwork;
use idr::field::volume_params::{logit, VolumeParams};
use idr::render::volume::{
    annealed_slope, composite, logistic_cdf, sample_pdf, sample_rays, sample_section_alphas,
    section_alpha, sphere_chord, weights, ALPHA_EPSILON,
};
use idr::run::checkpoint::load_model;
use rand::SeedableRng;

fn device() -> Device {
    cpu_device(burn::tensor::FloatDType::F64).expect("f64 CPU device")
}

#[test]
fn alpha_for_known_logistic_values() {
    let s = 8.0;
    // Φ_s(0) = ½, Φ_s(−ln 3 / s) = ¼: α = (½ − ¼ + ε)/(½ + ε).
    let f_next = -(3f64.ln()) / s;
    assert!((logistic_cdf(f_next, s) - 0.25).abs() < 1e-12);
    let expected = (0.25 + ALPHA_EPSILON) / (0.5 + ALPHA_EPSILON);
    assert!((section_alpha(0.0, f_next, s) - expected).abs() < 1e-12);
    // Leaving the surface (f rising) is transparent: the clamp at 0.
    assert_eq!(section_alpha(f_next, 0.0, s), 0.0);
    // Deep inside (Φ(prev) → 0) the ε keeps α finite and in [0, 1].
    let deep = section_alpha(-50.0, -51.0, 100.0);
    assert!(deep.is_finite() && (0.0..=1.0).contains(&deep), "{deep}");
    // w = α Π (1 − α + 1e-7): the closed form for three sections.
    let w = weights(&[0.5, 0.5, 1.0]);
    let keep = 0.5 + 1e-7;
    assert!((w[0] - 0.5).abs() < 1e-15 && (w[1] - 0.5 * keep).abs() < 1e-15);
    assert!((w[2] - keep * keep).abs() < 1e-15);
}

#[test]
fn a_plane_gets_unit_weight_at_its_crossing() {
    // f = d − t along the ray, the plane at depth d = 1.3; 256 samples of [0, 3].
    let d = 1.3;
    let z: Vec<f64> = (0..=256).map(|i| 3.0 * i as f64 / 256.0).collect();
    let f: Vec<f64> = z.iter().map(|t| d - t).collect();
    for s in [200.0, 2000.0] {
        let w = weights(&sample_section_alphas(&z, &f, s));
        let total: f64 = w.iter().sum();
        let peak = (0..w.len()).max_by(|&a, &b| w[a].total_cmp(&w[b])).unwrap();
        let peak_depth = 0.5 * (z[peak] + z[peak + 1]);
        assert!((total - 1.0).abs() < 1e-3, "s = {s}: Σw = {total}");
        assert!(
            (peak_depth - d).abs() <= 3.0 / 256.0,
            "peak at {peak_depth}"
        );
        // The expected depth Σ w t is the crossing (symmetric logistic density).
        let mean: f64 = (0..w.len()).map(|i| w[i] * 0.5 * (z[i] + z[i + 1])).sum();
        // (The discrete sections bias it by less than one sample spacing.)
        assert!(
            (mean / total - d).abs() < 3.0 / 256.0,
            "E[t] = {}",
            mean / total
        );
    }
    // A soft s spreads the weight: the peak is lower.
    let soft = weights(&sample_section_alphas(&z, &f, 10.0));
    let sharp = weights(&sample_section_alphas(&z, &f, 2000.0));
    let max = |w: &[f64]| w.iter().cloned().fold(0.0, f64::max);
    assert!(max(&soft) < 0.5 * max(&sharp));
}

/// The plain-function colour of a ray with samples (f, ∇f·v, δ) and constant colours.
fn plain_colour(
    f: &[f64],
    cos: &[f64],
    dist: &[f64],
    s: f64,
    ratio: f64,
    c: &[f64],
    bg: f64,
) -> f64 {
    let alphas: Vec<f64> = (0..f.len())
        .map(|i| {
            let half = 0.5 * annealed_slope(cos[i], ratio) * dist[i];
            section_alpha(f[i] - half, f[i] + half, s)
        })
        .collect();
    let w = weights(&alphas);
    let total: f64 = w.iter().sum();
    w.iter().zip(c).map(|(w, c)| w * c).sum::<f64>() + (1.0 - total) * bg
}

/// The ids of the module's float parameters, in the order it visits them.
fn param_ids<M: Module>(module: &M) -> Vec<ParamId> {
    struct Ids(Vec<ParamId>);
    impl ModuleVisitor for Ids {
        fn visit_float<const D: usize>(&mut self, param: &burn::module::Param<Tensor<D>>) {
            self.0.push(param.id);
        }
    }
    let mut ids = Ids(Vec::new());
    module.visit(&mut ids);
    ids.0
}

#[test]
fn compositing_matches_the_plain_form_and_its_gradients_finite_differences() {
    let dev = device();
    // Two rays of four samples: f, ∇f·v, δ, one grey level per sample (all three channels).
    let f = vec![0.3, 0.1, -0.05, -0.2, 0.4, 0.35, 0.3, 0.32];
    let cos = vec![-0.9, -1.0, -0.7, -0.2, -0.3, -0.1, 0.4, 0.8];
    let dist = vec![0.1, 0.12, 0.1, 0.15, 0.1, 0.1, 0.2, 0.1];
    let grey = [0.2, 0.9, 0.4, 0.6, 0.1, 0.3, 0.8, 0.5];
    let (ratio, scale, bg) = (0.4, 10.0, 0.25);
    let config = |variance: f64| VolumeConfig {
        init_variance: variance,
        background: [bg; 3],
        ..VolumeConfig::default()
    };
    let colour_of = |params: &VolumeParams, f: Tensor<2>, cos: Tensor<2>| {
        let colours = t2(grey.iter().flat_map(|&g| [g; 3]).collect(), 3, &dev).reshape([2, 4, 3]);
        composite(
            f,
            cos,
            t2(dist.clone(), 4, &dev),
            params.sharpness(scale),
            ratio,
            colours,
            params.background(true),
        )
    };
    let v0 = 0.25;
    let params = VolumeParams::new(&config(v0), &dev);
    let f_leaf = t2(f.clone(), 4, &dev).require_grad();
    let cos_leaf = t2(cos.clone(), 4, &dev).require_grad();
    let out = colour_of(&params, f_leaf.clone(), cos_leaf.clone());
    let colour = values(out.colour.clone());
    let s = (scale * v0).exp();
    for ray in 0..2 {
        let r = ray * 4..ray * 4 + 4;
        let plain = plain_colour(
            &f[r.clone()],
            &cos[r.clone()],
            &dist[r.clone()],
            s,
            ratio,
            &grey[r],
            bg,
        );
        assert!(
            (colour[3 * ray] - plain).abs() < 1e-9,
            "ray {ray}: {} vs {plain}",
            colour[3 * ray]
        );
    }
    // L = Σ C (all channels of both rays): dL/dv, dL/dfᵢ, dL/d(∇f·v)ᵢ by central differences.
    let loss = |c: Tensor<2>| c.sum();
    let mut grads = loss(out.colour).backward();
    let dv = values(
        GradientsParams::from_module(&mut grads, &params)
            .get::<1>(param_ids(&params)[0])
            .unwrap(),
    )[0];
    let df = values(f_leaf.grad(&grads).unwrap());
    let dcos = values(cos_leaf.grad(&grads).unwrap());
    let h = 1e-6;
    let at = |v: f64, f: &[f64], cos: &[f64]| {
        let p = VolumeParams::new(&config(v), &dev);
        values(loss(
            colour_of(&p, t2(f.to_vec(), 4, &dev), t2(cos.to_vec(), 4, &dev)).colour,
        ))[0]
    };
    let fd_v = (at(v0 + h, &f, &cos) - at(v0 - h, &f, &cos)) / (2.0 * h);
    assert!(
        (dv - fd_v).abs() < 1e-6 * (1.0 + fd_v.abs()),
        "dL/dv {dv} vs {fd_v}"
    );
    assert!(dv.abs() > 1e-3, "the variance matters here: {dv}");
    // Central differences in entry i of f (`which` = 0) or of ∇f·v (1).
    let fd = |which: usize, i: usize| {
        let shifted = |delta: f64| {
            let (mut f, mut cos) = (f.clone(), cos.clone());
            [&mut f, &mut cos][which][i] += delta;
            at(v0, &f, &cos)
        };
        (shifted(h) - shifted(-h)) / (2.0 * h)
    };
    for i in 0..8 {
        for (which, name, analytic) in [(0, "f", &df), (1, "cos", &dcos)] {
            let numeric = fd(which, i);
            assert!(
                (analytic[i] - numeric).abs() < 1e-5 * (1.0 + numeric.abs()),
                "dL/d{name}[{i}] {} vs {numeric}",
                analytic[i]
            );
        }
    }
}

#[test]
fn the_up_sampler_puts_samples_at_the_surface() {
    // A sphere of radius 0.5; rays from (0, 0, −3) towards points of the disc of radius 0.3.
    let sdf = |p: &[DVec3]| p.iter().map(|x| x.length() - 0.5).collect::<Vec<f64>>();
    let origin = DVec3::new(0.0, 0.0, -3.0);
    let targets = [
        DVec3::ZERO,
        DVec3::new(0.3, 0.0, 0.0),
        DVec3::new(0.0, -0.2, 0.1),
    ];
    let dirs: Vec<DVec3> = targets.iter().map(|t| (*t - origin).normalize()).collect();
    // A ray that misses the bounding sphere gets no samples.
    let mut all_dirs = dirs.clone();
    all_dirs.push(DVec3::X);
    let origins = vec![origin; all_dirs.len()];
    let config = VolumeConfig {
        n_samples: 32,
        n_importance: 32,
        up_sample_steps: 4,
        ..VolumeConfig::default()
    };
    let mut rng = rand::rngs::StdRng::seed_from_u64(3);
    let samples = sample_rays(&sdf, &origins, &all_dirs, 1.0, &config, &mut rng);
    assert_eq!(samples.rays, vec![0, 1, 2]);
    assert_eq!(samples.per_ray, 64);
    assert_eq!(samples.depths.len(), 3 * 64);
    for (k, &i) in samples.rays.iter().enumerate() {
        let row = &samples.depths[k * 64..(k + 1) * 64];
        let (near, far) = sphere_chord(origins[i], all_dirs[i], 1.0).unwrap();
        assert!(row.windows(2).all(|w| w[0] <= w[1]), "sorted");
        assert!(row[0] >= near && row[62] <= far, "inside the chord");
        // Where the ray enters the sphere of radius 0.5.
        let (hit, _) = sphere_chord(origins[i], all_dirs[i], 0.5).unwrap();
        let close = row.iter().filter(|&&t| (t - hit).abs() < 0.05).count();
        // Coarse spacing ~0.06: about one coarse sample within 0.05; most of the 32 new ones are.
        assert!(
            close >= 20,
            "ray {i}: {close} samples within 0.05 of the surface at {hit}"
        );
    }
}

#[test]
fn chord_and_inverse_cdf_guards() {
    // A ray through the centre from distance 3: chord [2, 4]; from inside: near = 0.
    let (near, far) = sphere_chord(DVec3::new(0.0, 0.0, -3.0), DVec3::Z, 1.0).unwrap();
    assert!((near - 2.0).abs() < 1e-12 && (far - 4.0).abs() < 1e-12);
    let (near, far) = sphere_chord(DVec3::ZERO, DVec3::X, 1.0).unwrap();
    assert!(near == 0.0 && (far - 1.0).abs() < 1e-12);
    assert!(
        sphere_chord(DVec3::new(0.0, 2.0, -3.0), DVec3::Z, 1.0).is_none(),
        "miss"
    );
    assert!(
        sphere_chord(DVec3::new(0.0, 1.0, -3.0), DVec3::Z, 1.0).is_none(),
        "tangent"
    );
    assert!(
        sphere_chord(DVec3::ZERO, DVec3::ZERO, 1.0).is_none(),
        "zero direction"
    );
    // All weight in bin [1, 2]: the samples fall in it, evenly.
    let bins = [0.0, 1.0, 2.0, 3.0];
    let z = sample_pdf(&bins, &[0.0, 1.0, 0.0], 4);
    assert!(z.iter().all(|&t| (1.0..=2.0).contains(&t)), "{z:?}");
    assert!(
        (z[0] - 1.125).abs() < 1e-4 && (z[3] - 1.875).abs() < 1e-4,
        "{z:?}"
    );
    // Zero weights (the guard): uniform over the bins, finite.
    let z = sample_pdf(&bins, &[0.0, 0.0, 0.0], 3);
    assert!(
        z.iter()
            .zip([0.5, 1.5, 2.5])
            .all(|(a, b)| (a - b).abs() < 1e-9),
        "{z:?}"
    );
    // A zero-length bin (two equal depths) stays finite.
    let z = sample_pdf(&[0.0, 1.0, 1.0, 2.0], &[1.0, 0.0, 1.0], 5);
    assert!(
        z.iter().all(|t| t.is_finite() && (0.0..=2.0).contains(t)),
        "{z:?}"
    );
    // The logit of a black or white start is finite (the guard), and exact inside it.
    assert!(logit(0.0).is_finite() && logit(1.0).is_finite());
    assert!((logit(0.25) - (1.0f64 / 3.0).ln()).abs() < 1e-12);
}

#[test]
fn the_renderer_is_chosen_by_the_masks_and_the_flag() {
    let dir = std::path::Path::new("SCENE");
    let (kind, why) = RendererKind::Auto.resolve(false, dir);
    assert_eq!(
        (kind, why.as_str()),
        (RendererKind::Volume, "no masks in SCENE")
    );
    assert_eq!(
        RendererKind::Auto.resolve(true, dir).0,
        RendererKind::Surface
    );
    assert_eq!(
        RendererKind::Surface.resolve(false, dir).0,
        RendererKind::Surface
    );
    assert_eq!(
        RendererKind::Volume.resolve(true, dir).0,
        RendererKind::Volume
    );
    assert_eq!(RendererKind::parse("volume"), Ok(RendererKind::Volume));
    assert!(RendererKind::parse("nerf")
        .unwrap_err()
        .contains("auto, surface or volume"));
    let config =
        RunConfig::from_toml("[renderer]\nkind = \"volume\"\n[volume]\nrays = 64").unwrap();
    assert_eq!(
        (config.renderer.kind, config.volume.rays),
        (RendererKind::Volume, 64)
    );
    let bad = RunConfig::from_toml("[volume]\nn_importance = 30\nup_sample_steps = 4").unwrap_err();
    assert!(bad.contains("volume.n_importance"), "{bad}");
    let bad = RunConfig::from_toml("[volume]\nbackground = [0.0, 2.0, 0.0]").unwrap_err();
    assert!(bad.contains("volume.background"), "{bad}");
    assert!(RunConfig::from_toml("[volume]\nup_sample_s = 0.0").is_err());
    assert_eq!(VolumeConfig::default().cos_anneal_ratio(1.0), 1.0);
    let no_anneal = VolumeConfig {
        cos_anneal: 0.0,
        ..VolumeConfig::default()
    };
    assert_eq!(
        no_anneal.cos_anneal_ratio(0.0),
        1.0,
        "no division by a zero anneal"
    );
}

/// The model as checkpoints held it before the volume renderer.
#[derive(Module, Debug)]
struct ModelBeforeVolume {
    sdf: SdfNetwork,
    appearance: AppearanceNetwork,
}

#[test]
fn a_checkpoint_without_volume_parameters_still_loads() {
    let dev = device();
    let config = idr::stability::harness::small_config(10);
    let model = IdrModel::new(&config, &dev);
    let sdf_values = |m: &SdfNetwork| {
        m.layers()
            .iter()
            .flat_map(|l| l.effective_values().0)
            .collect::<Vec<f64>>()
    };
    let expected = sdf_values(&model.sdf);
    let old = ModelBeforeVolume {
        sdf: model.sdf,
        appearance: model.appearance,
    };
    let dir = common::tempdir().unwrap();
    old.save_file(dir.path().join("model.bpk")).unwrap();
    let loaded = load_model(dir.path(), &config, &dev).unwrap();
    assert_eq!(sdf_values(&loaded.sdf), expected);
    assert_eq!(
        loaded.volume.values().0,
        config.volume.init_variance,
        "the config's start"
    );
    // A record missing more than the volume parameters is still refused, naming the file.
    #[derive(Module, Debug)]
    struct SdfOnly {
        sdf: SdfNetwork,
    }
    let partial = SdfOnly {
        sdf: IdrModel::new(&config, &dev).sdf,
    };
    partial.save_file(dir.path().join("model.bpk")).unwrap();
    let err = load_model(dir.path(), &config, &dev)
        .unwrap_err()
        .to_string();
    assert!(err.contains("model.bpk"), "{err}");
}

#[test]
fn the_border_colour_skips_non_finite_pixels() {
    let settings = idr::synth_sdf::RaycastSettings {
        views: 2,
        width: 16,
        height: 12,
        ..idr::synth_sdf::RaycastSettings::default()
    };
    let shape = idr::synth_sdf::AnalyticShape::Torus {
        major: 0.3,
        minor: 0.1,
    };
    let mut scene = idr::synth_sdf::raycast_scene(shape, &settings);
    // A small torus: the borders are background (black).
    assert_eq!(idr::train::trainer::border_colour(&scene), [0.0; 3]);
    let grey = [0.5f32; 3];
    scene.views[0].image.data.iter_mut().for_each(|p| *p = grey);
    scene.views[1]
        .image
        .data
        .iter_mut()
        .for_each(|p| *p = [f32::NAN; 3]);
    assert_eq!(idr::train::trainer::border_colour(&scene), [0.5; 3]);
    scene.views[0]
        .image
        .data
        .iter_mut()
        .for_each(|p| *p = [f32::NAN; 3]);
    assert_eq!(
        idr::train::trainer::border_colour(&scene),
        [0.0; 3],
        "no usable pixel"
    );
}
