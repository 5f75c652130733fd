//! The SDF network in f64: ∇ₓf against central finite differences, the geometric
//! initialisation against ‖x‖ − r, and d(Eikonal)/dθ (through ∇ₓf) against finite differences.

mod common;

use burn::module::{Module, ParamId};
use burn::tensor::{Device, FloatDType, Tensor, TensorData};
use common::Rng;
use idr::config::SdfNetworkConfig;
use idr::field::dense::Dense;
use idr::field::device::cpu_device;
use idr::field::params::edit_params;
use idr::field::sdf::SdfNetwork;

fn device() -> Device {
    cpu_device(FloatDType::F64).expect("f64 CPU device")
}

fn values(t: Tensor<2>) -> Vec<f64> {
    t.into_data().convert::<f64>().try_to_vec().unwrap()
}

/// n random points in the unit ball.
fn points(rng: &mut Rng, n: usize, device: &Device) -> (Vec<f64>, Tensor<2>) {
    let mut v = Vec::with_capacity(3 * n);
    while v.len() < 3 * n {
        let p = rng.vec3(-1.0, 1.0);
        if p.length() <= 1.0 {
            v.extend(p.to_array());
        }
    }
    (
        v.clone(),
        Tensor::<2>::from_data(TensorData::new(v, [n, 3]), device),
    )
}

/// One parameter entry whose gradient is checked: the parameter's id, the entry's index
/// (row-major), its analytic derivative and a name for the message.
struct Entry {
    id: ParamId,
    index: usize,
    exact: f64,
    name: String,
}

/// The entries `index` of layer `l`'s V (as (row, col)), gains g and bias b, with their
/// derivatives from `grads`.
fn layer_entries(
    layer: &Dense,
    l: usize,
    grads: &burn::tensor::Gradients,
    v: &[(usize, usize)],
    g: &[usize],
    b: &[usize],
) -> Vec<Entry> {
    let derivative =
        |grad: Option<Vec<f64>>, index: usize| grad.expect("parameter has a gradient")[index];
    let flat = |t: Tensor<1>| t.into_data().convert::<f64>().try_to_vec::<f64>().unwrap();
    let cols = layer.dims()[1];
    let mut entries: Vec<Entry> = v
        .iter()
        .map(|&(row, col)| Entry {
            id: layer.v().id,
            index: row * cols + col,
            exact: derivative(layer.v().val().grad(grads).map(values), row * cols + col),
            name: format!("layer {l} V[{row},{col}]"),
        })
        .collect();
    let gains = layer.g().expect("weight normalisation");
    entries.extend(g.iter().map(|&k| Entry {
        id: gains.id,
        index: k,
        exact: derivative(gains.val().grad(grads).map(flat), k),
        name: format!("layer {l} g[{k}]"),
    }));
    entries.extend(b.iter().map(|&k| Entry {
        id: layer.b().id,
        index: k,
        exact: derivative(layer.b().val().grad(grads).map(flat), k),
        name: format!("layer {l} b[{k}]"),
    }));
    entries
}

/// Checks each entry's derivative against central finite differences (step `h`) of `value_of`
/// on copies of `module` with that entry moved.
fn check_gradients<M: Module>(
    module: &M,
    value_of: impl Fn(&M) -> f64,
    entries: &[Entry],
    h: f64,
    tolerance: f64,
) {
    for entry in entries {
        let e = |d: f64| {
            let moved = edit_params(module.clone(), Some(entry.id), |v, _| v[entry.index] += d);
            value_of(&moved)
        };
        let fd = (e(h) - e(-h)) / (2.0 * h);
        let exact = entry.exact;
        assert!(
            (fd - exact).abs() <= tolerance * (1.0 + exact.abs()) && fd != 0.0,
            "{}: fd {fd} vs {exact}",
            entry.name
        );
    }
}

/// [`check_gradients`] for entries (l, row, col) of the SDF network layers' V.
fn check_layer_gradients(
    net: &SdfNetwork,
    grads: &burn::tensor::Gradients,
    value_of: impl Fn(&SdfNetwork) -> f64,
    entries: &[(usize, usize, usize)],
    h: f64,
    tolerance: f64,
) {
    let entries: Vec<Entry> = entries
        .iter()
        .flat_map(|&(l, row, col)| {
            layer_entries(&net.layers()[l], l, grads, &[(row, col)], &[], &[])
        })
        .collect();
    check_gradients(net, value_of, &entries, h, tolerance);
}

/// The value of a one-element tensor.
fn scalar(t: Tensor<1>) -> f64 {
    t.into_data().convert::<f64>().try_to_vec::<f64>().unwrap()[0]
}

fn small_config() -> SdfNetworkConfig {
    SdfNetworkConfig {
        hidden: vec![64, 64, 64, 64],
        skip_in: vec![2],
        multires: 6,
        beta: 100.0,
        geometric_init: false,
        init_radius: 0.6,
        weight_norm: true,
        ..SdfNetworkConfig::default()
    }
}

#[test]
fn spatial_gradient_matches_finite_differences() {
    let device = device();
    let net = SdfNetwork::new(&small_config(), 8, 3, &device);
    let mut rng = Rng::new(41);
    let n = 16;
    let (x, xt) = points(&mut rng, n, &device);
    let out = net.forward_with_gradient(xt.clone());
    let grad = values(out.gradient.unwrap());
    let plain = values(net.forward(xt).sdf);
    let with = values(
        net.forward_with_gradient(Tensor::<2>::from_data(
            TensorData::new(x.clone(), [n, 3]),
            &device,
        ))
        .sdf,
    );
    assert!(
        plain.iter().zip(&with).all(|(a, b)| (a - b).abs() < 1e-12),
        "both forwards agree"
    );
    let h = 1e-6;
    for axis in 0..3 {
        let shifted = |s: f64| {
            let mut v = x.clone();
            (0..n).for_each(|i| v[3 * i + axis] += s);
            values(
                net.forward(Tensor::<2>::from_data(TensorData::new(v, [n, 3]), &device))
                    .sdf,
            )
        };
        let (plus, minus) = (shifted(h), shifted(-h));
        for i in 0..n {
            let fd = (plus[i] - minus[i]) / (2.0 * h);
            let g = grad[3 * i + axis];
            assert!(
                (fd - g).abs() <= 1e-4 * g.abs().max(1e-2),
                "point {i} axis {axis}: fd {fd} vs {g}"
            );
        }
    }
}

#[test]
fn geometric_initialisation_is_a_sphere() {
    let device = device();
    // With softplus close to ReLU (β = 10⁴) the initialisation is the sphere of Atzmon &
    // Lipman up to the finite width: each 512-unit layer keeps ‖h‖ to a few per cent.
    // (At IDR's β = 100 every unit adds up to log 2 / β ≈ 0.007 near zero pre-activation, and
    // the last layer's positive mean weights sum those offsets into a bias of up to ~+0.2
    // near the origin — measured 0.37 at worst inside the unit ball; IDR's own init has it too.)
    let config = SdfNetworkConfig {
        beta: 1e4,
        ..SdfNetworkConfig::default()
    };
    let net = SdfNetwork::new(&config, 256, 0, &device);
    let mut rng = Rng::new(42);
    let n = 500;
    let (x, xt) = points(&mut rng, n, &device);
    let out = net.forward_with_gradient(xt);
    let f = values(out.sdf);
    let g = values(out.gradient.unwrap());
    let mut worst: f64 = 0.0;
    let mut worst_grad: f64 = 0.0;
    let mut mean = 0.0;
    for i in 0..n {
        let r = (x[3 * i].powi(2) + x[3 * i + 1].powi(2) + x[3 * i + 2].powi(2)).sqrt();
        worst = worst.max((f[i] - (r - 0.6)).abs());
        mean += (f[i] - (r - 0.6)).abs() / n as f64;
        let gn = (g[3 * i].powi(2) + g[3 * i + 1].powi(2) + g[3 * i + 2].powi(2)).sqrt();
        worst_grad = worst_grad.max((gn - 1.0).abs());
    }
    // The initialisation is a sphere only in expectation over the random hidden weights: with
    // 8 × 512 units the deviation measured here is a few hundredths; 0.1 leaves room for seeds.
    eprintln!("geometric init: mean |f − (|x| − 0.6)| = {mean:.4}, max {worst:.4}, max |‖∇f‖ − 1| = {worst_grad:.4}");
    // Bound: a random width-512 layer keeps ‖h‖ to ≈ 1/√512 ≈ 4.4%; eight in a row ≈ 12% of
    // ‖x‖ ≤ 1 in quadrature, so the mean deviation stays under 0.1 and the worst of 500 points
    // (about 2σ) under 0.25; ‖∇f‖ likewise within 0.3 of 1.
    assert!(mean < 0.1, "mean |f − (‖x‖ − 0.6)| = {mean}");
    assert!(worst < 0.25, "|f − (‖x‖ − 0.6)| up to {worst}");
    assert!(worst_grad < 0.3, "‖∇f‖ − 1 up to {worst_grad}");
}

#[test]
fn eikonal_gradient_matches_finite_differences() {
    let device = device();
    let net = SdfNetwork::new(&small_config(), 4, 5, &device);
    let mut rng = Rng::new(43);
    let n = 32;
    let (x, _) = points(&mut rng, n, &device);
    let eikonal = |net: &SdfNetwork| -> Tensor<1> {
        let xt = Tensor::<2>::from_data(TensorData::new(x.clone(), [n, 3]), &device);
        let g = net.forward_with_gradient(xt).gradient.unwrap();
        let norm = g.powi_scalar(2).sum_dim(1).sqrt();
        norm.sub_scalar(1.0).powi_scalar(2).mean().reshape([1])
    };
    check_layer_gradients(
        &net,
        &eikonal(&net).backward(),
        |n| scalar(eikonal(n)),
        &[
            (0, 0, 3),
            (0, 2, 10),
            (1, 5, 7),
            (2, 40, 1),
            (3, 31, 0),
            (4, 12, 0),
        ],
        1e-6,
        1e-5,
    );
    // The weight-normalisation gains and the biases, of a layer before the skip, the skip
    // layer and the output layer (its bias moves f, not ∇ₓf: a zero derivative, checked as
    // the finite difference being zero too would be; so only its gain).
    let grads = eikonal(&net).backward();
    let layers = net.layers();
    let mut entries = layer_entries(&layers[0], 0, &grads, &[], &[0, 17], &[3, 40]);
    entries.extend(layer_entries(&layers[2], 2, &grads, &[], &[5], &[9]));
    entries.extend(layer_entries(&layers[4], 4, &grads, &[], &[0], &[]));
    check_gradients(&net, |n| scalar(eikonal(n)), &entries, 1e-6, 1e-5);
}

#[test]
fn appearance_loss_gradient_through_the_normal_matches_finite_differences() {
    use idr::config::{AppearanceMode, AppearanceNetworkConfig, ColorOutput};
    use idr::field::appearance::AppearanceNetwork;
    let device = device();
    let feature = 4;
    let sdf = SdfNetwork::new(&small_config(), feature, 7, &device);
    let config = AppearanceNetworkConfig {
        mode: AppearanceMode::Idr,
        hidden: vec![32, 32],
        multires_view: 4,
        output: ColorOutput::Sigmoid,
        weight_norm: true,
    };
    let app = AppearanceNetwork::new(&config, feature, 8, &device);
    let mut rng = Rng::new(44);
    let n = 24;
    let (x, _) = points(&mut rng, n, &device);
    let (v, _) = points(&mut rng, n, &device);
    let target: Vec<f64> = (0..3 * n).map(|_| rng.uniform(0.0, 1.0)).collect();
    let loss = |sdf: &SdfNetwork, app: &AppearanceNetwork| -> Tensor<1> {
        let t = |d: &Vec<f64>| Tensor::<2>::from_data(TensorData::new(d.clone(), [n, 3]), &device);
        let out = sdf.forward_with_gradient(t(&x));
        let rgb = app.forward(t(&x), out.gradient.unwrap(), out.feature, t(&v));
        rgb.sub(t(&target)).powi_scalar(2).mean().reshape([1])
    };
    let loss_of = |sdf: &SdfNetwork| loss(sdf, &app);
    // Layers 0 and 2 reach the loss only through n = ∇ₓf and z; layer 4 (the output layer)
    // through f's gradient column and the features.
    check_layer_gradients(
        &sdf,
        &loss_of(&sdf).backward(),
        |n| scalar(loss_of(n)),
        &[(0, 1, 5), (2, 7, 3), (3, 10, 20), (4, 3, 0), (4, 9, 2)],
        1e-6,
        1e-5,
    );
    // The appearance network's own parameters: V, gains and biases of its first and last
    // layers.
    let grads = loss(&sdf, &app).backward();
    let layers = app.layers();
    let last = layers.len() - 1;
    let mut entries = layer_entries(&layers[0], 0, &grads, &[(0, 0), (10, 3)], &[2], &[1]);
    entries.extend(layer_entries(
        &layers[last],
        last,
        &grads,
        &[(5, 1)],
        &[0, 2],
        &[1],
    ));
    check_gradients(&app, |a| scalar(loss(&sdf, a)), &entries, 1e-6, 1e-5);
    // Colours are in [0, 1]; a feature size of 0 works.
    let t = |d: &Vec<f64>| Tensor::<2>::from_data(TensorData::new(d.clone(), [n, 3]), &device);
    let no_feature = AppearanceNetwork::new(
        &AppearanceNetworkConfig {
            mode: AppearanceMode::NoViewDir,
            ..config
        },
        0,
        9,
        &device,
    );
    let rgb = values(no_feature.forward(t(&x), t(&v), Tensor::<2>::zeros([n, 0], &device), t(&v)));
    assert_eq!(rgb.len(), 3 * n);
    assert!(rgb.iter().all(|c| (0.0..=1.0).contains(c)));
}

#[test]
fn a_feature_size_of_zero_works() {
    let device = device();
    let net = SdfNetwork::new(&small_config(), 0, 13, &device);
    let mut rng = Rng::new(46);
    let (_, x) = points(&mut rng, 5, &device);
    let out = net.forward_with_gradient(x);
    assert_eq!(out.feature.dims(), [5, 0]);
    assert_eq!(out.sdf.dims(), [5, 1]);
    assert_eq!(out.gradient.unwrap().dims(), [5, 3]);
}

#[test]
fn differentiable_intersection_has_the_derivative_of_the_traced_point() {
    use glam::DVec3;
    use idr::config::RayTracerConfig;
    use idr::trace::intersection::differentiable_points;
    use idr::trace::sphere_tracing::{trace_rays, Trace};
    let device = device();
    let config = SdfNetworkConfig {
        geometric_init: true,
        ..small_config()
    };
    let net = SdfNetwork::new(&config, 4, 11, &device);
    // Traced tightly, so re-tracing after a nudge measures the true intersection.
    let tracer = RayTracerConfig {
        sdf_threshold: 1e-13,
        sphere_tracing_iters: 60,
        n_steps: 200,
        n_secant_steps: 60,
        ..RayTracerConfig::default()
    };
    let origin = DVec3::new(0.2, -0.3, 2.5);
    let mut rng = Rng::new(45);
    let dirs: Vec<DVec3> = (0..12)
        .map(|_| (rng.vec3(-0.3, 0.3) - origin).normalize())
        .collect();
    let weights: Vec<f64> = (0..36).map(|_| rng.uniform(-1.0, 1.0)).collect();
    let trace = |net: &SdfNetwork| -> Vec<f64> {
        let f = |p: &[DVec3]| {
            let flat: Vec<f64> = p.iter().flat_map(|x| x.to_array()).collect();
            values(
                net.forward(Tensor::<2>::from_data(
                    TensorData::new(flat, [p.len(), 3]),
                    &device,
                ))
                .sdf,
            )
        };
        trace_rays(&f, &vec![origin; dirs.len()], &dirs, &tracer)
            .iter()
            .map(|t| match t {
                Trace::Hit { t } => *t,
                other => panic!("every test ray hits the initial surface: {other:?}"),
            })
            .collect()
    };
    let t0 = trace(&net);
    let n = dirs.len();
    let tensor =
        |v: Vec<f64>, cols: usize| Tensor::<2>::from_data(TensorData::new(v, [n, cols]), &device);
    let c = tensor((0..n).flat_map(|_| origin.to_array()).collect(), 3);
    let v = tensor(dirs.iter().flat_map(|d| d.to_array()).collect(), 3);
    let t0_tensor = tensor(t0.clone(), 1);
    let x0 = c.clone().add(v.clone().mul(t0_tensor.clone()));
    let at_x0 = net.forward_with_gradient(x0);
    let gradient = at_x0.gradient.expect("∇f");
    let x_hat = differentiable_points(at_x0.sdf, gradient, c, v, t0_tensor, 1e-6);
    let xv = values(x_hat.clone());
    for i in 0..n {
        let traced = origin + t0[i] * dirs[i];
        assert!(
            (DVec3::new(xv[3 * i], xv[3 * i + 1], xv[3 * i + 2]) - traced).length() < 1e-12,
            "value is the traced point"
        );
    }
    let grads = x_hat.mul(tensor(weights.clone(), 3)).sum().backward();
    let functional = |t: &[f64]| -> f64 {
        (0..n)
            .map(|i| {
                (0..3)
                    .map(|k| weights[3 * i + k] * (origin[k] + t[i] * dirs[i][k]))
                    .sum::<f64>()
            })
            .sum()
    };
    // Re-tracing is accurate to ~1e-12 in t, so h = 1e-5 and a 1e-4 tolerance.
    check_layer_gradients(
        &net,
        &grads,
        |n| functional(&trace(n)),
        &[(0, 0, 3), (1, 4, 9), (4, 7, 0)],
        1e-5,
        1e-4,
    );
}

#[test]
fn grazing_rays_have_a_guarded_finite_derivative() {
    use idr::trace::intersection::differentiable_points;
    let device = device();
    let net = SdfNetwork::new(
        &SdfNetworkConfig {
            geometric_init: true,
            ..small_config()
        },
        0,
        12,
        &device,
    );
    let t = |v: Vec<f64>, c: usize| Tensor::<2>::from_data(TensorData::new(v, [1, c]), &device);
    // A ray exactly perpendicular to ∇f at x₀ (∇f · v = 0 up to rounding).
    let x0 = glam::DVec3::new(0.6, 0.0, 0.0);
    let g0 = values(
        net.forward_with_gradient(t(x0.to_array().to_vec(), 3))
            .gradient
            .unwrap(),
    );
    let v = glam::DVec3::new(g0[0], g0[1], g0[2])
        .cross(glam::DVec3::Z)
        .normalize();
    // |∂f/∂θ| at x₀, the numerator of dt/dθ.
    let df = net
        .forward(t(x0.to_array().to_vec(), 3))
        .sdf
        .sum()
        .backward();
    let df_max = values(net.layers()[0].v().val().grad(&df).unwrap())
        .iter()
        .fold(0.0f64, |m, x| m.max(x.abs()));
    let guard = 1e-3;
    let at_x0 = net.forward_with_gradient(t(x0.to_array().to_vec(), 3));
    let x_hat = differentiable_points(
        at_x0.sdf,
        at_x0.gradient.expect("∇f"),
        t((x0 - v).to_array().to_vec(), 3),
        t(v.to_array().to_vec(), 3),
        t(vec![1.0], 1),
        guard,
    );
    let grads = x_hat.sum().backward();
    let g = values(net.layers()[0].v().val().grad(&grads).expect("gradient"));
    let g_max = g.iter().fold(0.0f64, |m, x| m.max(x.abs()));
    // dx̂/dθ = −v (∂f/∂θ)/denominator with |denominator| ≥ guard; Σ over 3 coordinates of v.
    assert!(g.iter().all(|x| x.is_finite()));
    assert!(
        g_max <= 3.0 * df_max / guard * (1.0 + 1e-9),
        "{g_max} vs bound {}",
        3.0 * df_max / guard
    );
    assert!(
        g_max > 0.1 * df_max / guard,
        "the guard, not the tiny dot product, sets the scale"
    );
}

#[test]
fn f32_inference_matches_the_burn_forward_and_its_gradient() {
    let device = device();
    let mut rng = Rng::new(77);
    for geometric_init in [true, false] {
        let config = SdfNetworkConfig {
            geometric_init,
            ..small_config()
        };
        let net = SdfNetwork::new(&config, 5, 13, &device);
        // More points than one parallel chunk, so chunk boundaries are exercised.
        let (flat, _) = points(&mut rng, 1300, &device);
        let pts: Vec<glam::DVec3> = flat
            .chunks(3)
            .map(|c| glam::DVec3::new(c[0], c[1], c[2]))
            .collect();
        common::assert_inference_matches(&net, &pts, &device);
    }
}

#[test]
fn both_cpu_backends_give_the_same_values_and_gradients() {
    use idr::field::device::{cpu_device_on, CpuBackend};
    // The same seeded network on Flex and on NdArray (f64): f, ∇ₓf and d(Eikonal)/dV agree.
    let run = |backend: CpuBackend| -> (Vec<f64>, Vec<f64>) {
        let device = cpu_device_on(backend, FloatDType::F64).expect("f64 device");
        let net = SdfNetwork::new(&small_config(), 4, 5, &device);
        let mut rng = Rng::new(47);
        let (_, x) = points(&mut rng, 16, &device);
        let out = net.forward_with_gradient(x);
        let gradient = out.gradient.expect("∇f");
        let mut value = values(out.sdf);
        value.extend(values(gradient.clone()));
        let eikonal = gradient
            .powi_scalar(2)
            .sum_dim(1)
            .sqrt()
            .sub_scalar(1.0)
            .powi_scalar(2)
            .mean();
        let grads = eikonal.backward();
        let d_v = values(net.layers()[2].v().val().grad(&grads).expect("gradient"));
        (value, d_v)
    };
    let (flex, ndarray) = (run(CpuBackend::Flex), run(CpuBackend::NdArray));
    for (a, b) in [(&flex.0, &ndarray.0), (&flex.1, &ndarray.1)] {
        assert_eq!(a.len(), b.len());
        let scale = a.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        assert!(scale > 0.0);
        for (u, v) in a.iter().zip(b.iter()) {
            assert!((u - v).abs() <= 1e-12 * scale, "{u} vs {v}");
        }
    }
    assert_eq!(CpuBackend::parse("").unwrap(), CpuBackend::Flex);
    assert_eq!(CpuBackend::parse("ndarray").unwrap(), CpuBackend::NdArray);
    assert!(CpuBackend::parse("cuda")
        .unwrap_err()
        .contains("expected flex or ndarray"));
}

#[test]
fn appearance_modes_ignore_exactly_the_inputs_they_leave_out() {
    use idr::config::{AppearanceMode, AppearanceNetworkConfig, ColorOutput};
    use idr::field::appearance::AppearanceNetwork;
    let device = device();
    let mut rng = Rng::new(45);
    let n = 16;
    let t = |rng: &mut Rng| points(rng, n, &device).1;
    let (x, normal, other_normal, feature) = (t(&mut rng), t(&mut rng), t(&mut rng), t(&mut rng));
    let (view, other_view) = (t(&mut rng), t(&mut rng));
    let rgb = |app: &AppearanceNetwork, normal: &Tensor<2>, view: &Tensor<2>| {
        values(app.forward(x.clone(), normal.clone(), feature.clone(), view.clone()))
    };
    let differs = |a: &[f64], b: &[f64]| a.iter().zip(b).any(|(p, q)| (p - q).abs() > 1e-9);
    for mode in [
        AppearanceMode::Idr,
        AppearanceMode::NoViewDir,
        AppearanceMode::NoNormal,
    ] {
        let config = AppearanceNetworkConfig {
            mode,
            hidden: vec![16],
            multires_view: 4,
            output: ColorOutput::Sigmoid,
            weight_norm: true,
        };
        let app = AppearanceNetwork::new(&config, 3, 9, &device);
        let base = rgb(&app, &normal, &view);
        let normal_moved = rgb(&app, &other_normal, &view);
        let view_moved = rgb(&app, &normal, &other_view);
        assert_eq!(
            differs(&base, &normal_moved),
            mode != AppearanceMode::NoNormal,
            "{mode:?}: normal"
        );
        assert_eq!(
            differs(&base, &view_moved),
            mode != AppearanceMode::NoViewDir,
            "{mode:?}: view direction"
        );
    }
}

#[test]
fn a_zero_weight_column_has_finite_gradients() {
    // Weight normalisation divides by ‖V‖ per column: a column of zeros (a dead unit, or a
    // corrupted update) must give finite values and gradients, not 0·∞.
    let device = device();
    let net = SdfNetwork::new(&small_config(), 4, 5, &device);
    let id = net.layers()[1].v().id;
    let net = edit_params(net, Some(id), |v, dims| {
        v.iter_mut().step_by(dims[1]).for_each(|x| *x = 0.0)
    });
    let mut rng = Rng::new(46);
    let (_, x) = points(&mut rng, 16, &device);
    let out = net.forward_with_gradient(x);
    let loss = out
        .sdf
        .sum()
        .add(out.gradient.unwrap().powi_scalar(2).sum())
        .reshape([1]);
    assert!(scalar(loss.clone()).is_finite());
    let grads = loss.backward();
    let dv = values(net.layers()[1].v().val().grad(&grads).unwrap());
    let bad = dv.iter().filter(|g| !g.is_finite()).count();
    assert_eq!(
        bad,
        0,
        "{bad} of {} entries of dL/dV are not finite",
        dv.len()
    );
}

#[test]
fn geometric_initialisation_at_idr_beta_has_its_zero_level_near_the_init_radius() {
    // At IDR's β = 100 f is offset near the origin (see the test above); what training starts
    // from is the zero level set: along every direction f changes sign exactly once in (0, 1),
    // near r = 0.6, with ‖∇f‖ near 1 there.
    let device = device();
    let net = SdfNetwork::new(&SdfNetworkConfig::default(), 256, 0, &device);
    let mut rng = Rng::new(47);
    let directions: Vec<glam::DVec3> = (0..32)
        .map(|_| loop {
            let v = rng.vec3(-1.0, 1.0);
            if v.length() > 0.1 && v.length() <= 1.0 {
                break v.normalize();
            }
        })
        .collect();
    let samples = 101;
    let radii: Vec<f64> = (0..samples)
        .map(|k| k as f64 / (samples - 1) as f64)
        .collect();
    let pts: Vec<f64> = directions
        .iter()
        .flat_map(|d| radii.iter().flat_map(move |&r| (*d * r).to_array()))
        .collect();
    let n = pts.len() / 3;
    let out = net.forward_with_gradient(Tensor::<2>::from_data(
        TensorData::new(pts, [n, 3]),
        &device,
    ));
    let f = values(out.sdf);
    let g = values(out.gradient.unwrap());
    let mut worst: f64 = 0.0;
    let mut worst_grad: f64 = 0.0;
    for (k, _) in directions.iter().enumerate() {
        let row = &f[k * samples..(k + 1) * samples];
        let crossings: Vec<usize> = (1..samples)
            .filter(|&i| (row[i - 1] < 0.0) != (row[i] < 0.0))
            .collect();
        assert_eq!(
            crossings.len(),
            1,
            "direction {k}: sign changes at {crossings:?}"
        );
        let i = crossings[0];
        let r0 = radii[i - 1] + (radii[i] - radii[i - 1]) * row[i - 1] / (row[i - 1] - row[i]);
        worst = worst.max((r0 - 0.6).abs());
        let j = k * samples + i;
        let gn = (g[3 * j].powi(2) + g[3 * j + 1].powi(2) + g[3 * j + 2].powi(2)).sqrt();
        worst_grad = worst_grad.max((gn - 1.0).abs());
    }
    eprintln!("β = 100: zero level at |r − 0.6| ≤ {worst:.4}, |‖∇f‖ − 1| ≤ {worst_grad:.4} there");
    // Measured (seed 0, 32 directions): 0.24 and 0.36 — IDR's initialisation at β = 100 is a
    // sphere of radius 0.6 ± 0.25; these bounds catch an initialisation that is not one.
    assert!(worst < 0.3, "zero level {worst} from r = 0.6");
    assert!(
        worst_grad < 0.5,
        "‖∇f‖ − 1 up to {worst_grad} at the zero level"
    );
}
