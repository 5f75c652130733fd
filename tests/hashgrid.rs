//! The hash-grid SDF (`[sdf] encoding = "hashgrid"`) in f64: the layout (resolutions, dense and
//! hashed rows), ∇ₓf against central finite differences of f, the derivatives by x of f and
//! ∇ₓf (through x̂) and d(Eikonal)/d(table entry) against finite differences, the f32 inference copy against the burn forward, progressive
//! activation (masked levels give nothing and learn nothing), the numerical ∇ₓf of the Eikonal
//! term (the analytic one in the limit, neighbouring cells reached at a cell's step), the
//! geometric initialisation
//! (f ≈ ‖x‖ − r, the sphere tracer hits it at step 0), the config checks, and checkpoints
//! (a hash-grid one loads back with its active level count).

mod common;

use burn::module::Module;
use burn::tensor::{Device, FloatDType, Tensor, TensorData};
use common::Rng;
use glam::DVec3;
use idr::config::{HashGridConfig, RayTracerConfig, RunConfig, SdfEncoding, SdfNetworkConfig};
use idr::field::device::cpu_device;
use idr::field::hashgrid::{trilinear, trilinear_second, GridLayout};
use idr::field::inference::SdfInference;
use idr::field::params::edit_params;
use idr::field::sdf::SdfNetwork;
use idr::trace::sphere_tracing::{trace_rays, Trace};

fn device() -> Device {
    cpu_device(FloatDType::F64).expect("f64 CPU device")
}

fn flat(t: Tensor<2>) -> Vec<f64> {
    t.into_data().convert::<f64>().try_to_vec().unwrap()
}

/// n random points in [−0.9, 0.9]³, as values and as an N × 3 tensor.
fn points(rng: &mut Rng, n: usize, device: &Device) -> (Vec<DVec3>, Tensor<2>) {
    let p: Vec<DVec3> = (0..n).map(|_| rng.vec3(-0.9, 0.9)).collect();
    let v: Vec<f64> = p.iter().flat_map(|q| q.to_array()).collect();
    (
        p,
        Tensor::<2>::from_data(TensorData::new(v, [n, 3]), device),
    )
}

fn tensor_of(p: &[DVec3], device: &Device) -> Tensor<2> {
    let v: Vec<f64> = p.iter().flat_map(|q| q.to_array()).collect();
    Tensor::<2>::from_data(TensorData::new(v, [p.len(), 3]), device)
}

#[test]
fn resolutions_grow_geometrically_from_n_min_to_n_max() {
    let config = HashGridConfig {
        levels: 5,
        base_resolution: 16,
        max_resolution: 256,
        log2_table_size: 12,
        ..HashGridConfig::default()
    };
    // b = (256/16)^(1/4) = 2 exactly: 16, 32, 64, 128, 256.
    assert!((config.growth() - 2.0).abs() < 1e-12);
    assert_eq!(config.resolutions(), vec![16, 32, 64, 128, 256]);
    // T = 4096: 17³ = 4913 > 4096 already, so every level is hashed to 4096 rows.
    assert_eq!(config.table_sizes(), vec![4096; 5]);
    let single = HashGridConfig {
        levels: 1,
        ..config
    };
    assert_eq!(single.growth(), 1.0);
    assert_eq!(single.resolutions(), vec![16]);
}

#[test]
fn dense_levels_give_each_corner_its_own_row_and_hashed_rows_stay_in_their_table() {
    let config = common::grid_network_config(false).hashgrid;
    let layout = GridLayout::new(&config, 1.0);
    // N = 4, 8, 16, 32 (b = 2): (N+1)³ = 125 ≤ 256 is dense, 729 > 256 hashed.
    assert_eq!(layout.resolutions, vec![4, 8, 16, 32]);
    assert_eq!(layout.table_sizes, vec![125, 256, 256, 256]);
    assert_eq!(layout.offsets, vec![0, 125, 381, 637]);
    let mut seen = std::collections::HashSet::new();
    let n = 4;
    for i in 0..n {
        for j in 0..n {
            for k in 0..n {
                // The centre of cell (i, j, k): its 8 corners are distinct dense rows.
                let x = [i, j, k].map(|c| -1.0 + 2.0 * (c as f64 + 0.5) / n as f64);
                let cell = layout.cell(0, x);
                assert_eq!(cell.fraction, [0.5; 3]);
                seen.extend(cell.rows);
                let unique: std::collections::HashSet<_> = cell.rows.iter().collect();
                assert_eq!(unique.len(), 8);
            }
        }
    }
    // Every one of the (N+1)³ corners is reached, each at its own row.
    assert_eq!(seen.len(), 125);
    assert!(seen.iter().all(|&r| r < 125));
    let mut rng = Rng::new(3);
    for _ in 0..200 {
        let x = rng.vec3(-1.5, 1.5).to_array();
        for l in 1..4 {
            let cell = layout.cell(l, x);
            let range = layout.offsets[l]..layout.offsets[l] + 256;
            assert!(cell.rows.iter().all(|r| range.contains(r)));
            assert!(cell.fraction.iter().all(|d| (0.0..=1.0).contains(d)));
            // Clamped coordinates (outside the cube) have no slope.
            for i in 0..3 {
                assert_eq!(cell.slope[i] == 0.0, x[i].abs() > 1.0, "x = {x:?}");
            }
        }
    }
}

#[test]
fn trilinear_weights_sum_to_one_and_their_first_and_second_derivatives_match_finite_differences() {
    let mut rng = Rng::new(5);
    for _ in 0..20 {
        let d = rng.vec3(0.0, 1.0).to_array();
        let (w, dw) = trilinear(d);
        let second = trilinear_second(d);
        assert!((w.iter().sum::<f64>() - 1.0).abs() < 1e-14);
        // The interpolation of the corners' own positions is d itself.
        for (i, &di) in d.iter().enumerate() {
            let bit = 2 - i;
            let p: f64 = (0..8).map(|c| w[c] * ((c >> bit) & 1) as f64).sum();
            assert!((p - di).abs() < 1e-14);
        }
        let h = 1e-6;
        for j in 0..3 {
            let (mut up, mut down) = (d, d);
            up[j] += h;
            down[j] -= h;
            let (wu, wd) = (trilinear(up).0, trilinear(down).0);
            let (dwu, dwd) = (trilinear(up).1, trilinear(down).1);
            for c in 0..8 {
                let fd = (wu[c] - wd[c]) / (2.0 * h);
                assert!((fd - dw[j][c]).abs() < 1e-8, "∂w_{c}/∂d_{j}");
                // The second derivatives, ∂(∂w_c/∂d_m)/∂d_j (0 for m = j).
                for m in 0..3 {
                    let fd = (dwu[m][c] - dwd[m][c]) / (2.0 * h);
                    let exact = second[m][j][c];
                    assert!((fd - exact).abs() < 1e-8, "∂²w_{c}/∂d_{m}∂d_{j}");
                    assert!(m != j || exact == 0.0, "w is linear in each d_j");
                }
            }
        }
    }
}

/// Every point of `p` moved by s along axis j.
fn shifted(p: &[DVec3], j: usize, s: f64) -> Vec<DVec3> {
    p.iter()
        .map(|q| {
            let mut a = q.to_array();
            a[j] += s;
            DVec3::from_array(a)
        })
        .collect()
}

/// The central differences (up_i − down_i)/2h of per-point values at the points shifted by
/// ±h along axis j match `exact[3i + j]` within `tolerance`; `what` names the derivative.
fn assert_central_differences(
    up: &[f64],
    down: &[f64],
    h: f64,
    exact: &[f64],
    j: usize,
    tolerance: f64,
    what: &str,
) {
    assert!(up.len() == down.len() && 3 * up.len() == exact.len());
    for i in 0..up.len() {
        let fd = (up[i] - down[i]) / (2.0 * h);
        assert!(
            (fd - exact[3 * i + j]).abs() < tolerance,
            "point {i}, {what}_{j}: exact {} vs finite differences {fd}",
            exact[3 * i + j]
        );
    }
}

#[test]
fn spatial_gradient_matches_central_finite_differences() {
    let device = device();
    let net = SdfNetwork::new(&common::grid_network_config(false), 3, 7, &device);
    let mut rng = Rng::new(11);
    let (p, x) = points(&mut rng, 40, &device);
    let out = net.forward_with_gradient(x.clone());
    let g = flat(out.gradient.unwrap());
    // forward and forward_with_gradient agree on f.
    let (f0, f1) = (flat(out.sdf), flat(net.forward(x).sdf));
    assert!(f0.iter().zip(&f1).all(|(a, b)| (a - b).abs() < 1e-12));
    let scale = g.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    assert!(scale > 0.1, "the grid shapes f: |∇f| up to {scale}");
    let h = 1e-6;
    for j in 0..3 {
        let f = |s: f64| flat(net.forward(tensor_of(&shifted(&p, j, s), &device)).sdf);
        let (up, down) = (f(h), f(-h));
        assert_central_differences(&up, &down, h, &g, j, 1e-6 * scale, "∂f/∂x");
    }
}

/// The derivatives by x that the surface points' rgb term takes through x̂(θ) (IDR's sample
/// network): of f and of ∇ₓf (the trilinear weights' first and second derivatives), by
/// autodiff against central finite differences of L = Σ aᵢ fᵢ + Σ bᵢ·∇ₓfᵢ — with all levels
/// and with 2 of 4 active, and with points outside the cube along one axis (no slope there);
/// and the same values and gradients when the points come in a tracked and a constant part.
#[test]
fn derivatives_by_x_of_f_and_its_gradient_match_finite_differences() {
    let device = device();
    let mut rng = Rng::new(17);
    let (mut p, _) = points(&mut rng, 30, &device);
    for q in p.iter_mut().take(6) {
        q.x = 1.05;
    }
    let a: Vec<f64> = (0..p.len()).map(|_| rng.uniform(-1.0, 1.0)).collect();
    let b: Vec<f64> = (0..3 * p.len()).map(|_| rng.uniform(-1.0, 1.0)).collect();
    let full = SdfNetwork::new(&common::grid_network_config(false), 3, 5, &device);
    let coarse = full.clone().with_active_levels(2);
    for net in [&full, &coarse] {
        // Lᵢ of each point, and their sum L as a tensor.
        let terms = |q: &[DVec3]| {
            let out = net.forward_with_gradient(tensor_of(q, &device));
            let (f, g) = (flat(out.sdf), flat(out.gradient.unwrap()));
            (0..q.len())
                .map(|i| a[i] * f[i] + (0..3).map(|k| b[3 * i + k] * g[3 * i + k]).sum::<f64>())
                .collect::<Vec<f64>>()
        };
        let loss = |out: idr::field::sdf::SdfOutput| {
            let a = Tensor::<2>::from_data(TensorData::new(a.clone(), [p.len(), 1]), &device);
            let b = Tensor::<2>::from_data(TensorData::new(b.clone(), [p.len(), 3]), &device);
            out.sdf.mul(a).sum().add(out.gradient.unwrap().mul(b).sum())
        };
        let x = tensor_of(&p, &device).require_grad();
        let grads = loss(net.forward_with_gradient(x.clone())).backward();
        let exact = flat(x.grad(&grads).expect("x has a gradient"));
        let scale = exact.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        assert!(scale > 0.1, "L depends on x: |dL/dx| up to {scale}");
        let h = 1e-6;
        for j in 0..3 {
            // Lᵢ depends on point i alone: shifting every point by h e_j differences each.
            let (up, down) = (terms(&shifted(&p, j, h)), terms(&shifted(&p, j, -h)));
            assert_central_differences(&up, &down, h, &exact, j, 1e-6 * scale, "dL/dx");
        }
        // The first 12 points tracked, the rest a constant part: the same L, the same dL/dx
        // on the tracked rows, the same table gradient.
        let tracked = tensor_of(&p[..12], &device).require_grad();
        let out =
            net.forward_with_gradient_of_parts(vec![tracked.clone(), tensor_of(&p[12..], &device)]);
        let parted = loss(out).backward();
        let table = net.hashgrid().unwrap().table();
        let same = |u: Vec<f64>, v: Vec<f64>| {
            u.len() == v.len()
                && u.iter()
                    .zip(&v)
                    .all(|(u, v)| (u - v).abs() < 1e-12 * (1.0 + u.abs()))
        };
        assert!(same(
            flat(tracked.grad(&parted).unwrap()),
            exact[..36].to_vec()
        ));
        assert!(same(
            flat(table.val().grad(&parted).unwrap()),
            flat(table.val().grad(&grads).unwrap())
        ));
    }
}

/// A tracked point with an infinite or huge coordinate (a grazing ray's x̂ before its guard)
/// gets finite features, Jacobian and derivatives by x from the encoding — its first-order
/// term x − x₀ stays 0 — and a finite point beside it the derivatives it has alone.
#[test]
fn a_tracked_point_at_infinity_keeps_a_finite_encoding() {
    let device = device();
    let net = SdfNetwork::new(&common::grid_network_config(false), 3, 5, &device);
    let grid = net.hashgrid().unwrap();
    let inner = DVec3::new(0.2, -0.3, 0.1);
    let loss = |e: idr::field::hashgrid::GridEncoding| {
        let [jx, jy, jz] = e.jacobian.unwrap();
        e.features.sum().add(jx.sum()).add(jy.sum()).add(jz.sum())
    };
    let alone = tensor_of(&[inner], &device).require_grad();
    let expected = flat(
        alone
            .grad(&loss(grid.encode(alone.clone(), true)).backward())
            .unwrap(),
    );
    assert!(expected.iter().any(|v| v.abs() > 1e-3), "{expected:?}");
    for far in [f64::INFINITY, f64::NEG_INFINITY, 1e35] {
        let x = tensor_of(&[DVec3::new(far, 0.1, 0.2), inner], &device).require_grad();
        let encoded = grid.encode(x.clone(), true);
        let mut values = flat(encoded.features.clone());
        for j in encoded.jacobian.clone().unwrap() {
            values.extend(flat(j));
        }
        assert!(values.iter().all(|v| v.is_finite()), "{far}: {values:?}");
        let grad = flat(x.grad(&loss(encoded).backward()).unwrap());
        assert!(grad.iter().all(|v| v.is_finite()), "{far}: {grad:?}");
        assert_eq!(grad[0], 0.0, "{far}: no slope along the far axis");
        for k in 0..3 {
            let d = (grad[3 + k] - expected[k]).abs();
            assert!(d < 1e-12, "{far}: {grad:?} against {expected:?}");
        }
    }
}

/// The Eikonal loss mean (‖∇f‖ − 1)² of the gradients `g` (N × 3).
fn eikonal_of(g: Tensor<2>) -> Tensor<1> {
    g.powi_scalar(2)
        .sum_dim(1)
        .sqrt()
        .sub_scalar(1.0)
        .powi_scalar(2)
        .mean()
}

/// The Eikonal loss of `net` at `x`, with the analytic ∇ₓf.
fn eikonal(net: &SdfNetwork, x: Tensor<2>) -> Tensor<1> {
    eikonal_of(net.forward_with_gradient(x).gradient.unwrap())
}

#[test]
fn eikonal_gradient_by_the_table_matches_finite_differences() {
    let device = device();
    let net = SdfNetwork::new(&common::grid_network_config(false), 3, 9, &device);
    let mut rng = Rng::new(13);
    let (p, x) = points(&mut rng, 30, &device);
    let grads = eikonal(&net, x.clone()).backward();
    let table = net.hashgrid().unwrap().table();
    let exact = flat(table.val().grad(&grads).expect("the table has a gradient"));
    let layout = net.hashgrid().unwrap().layout().clone();
    let f = layout.features;
    // Entries the points use, on every level: corners of the first points' cells.
    let entries: Vec<usize> = (0..layout.levels())
        .flat_map(|l| {
            let cell = layout.cell(l, p[l].to_array());
            [cell.rows[0] * f, cell.rows[5] * f + 1, cell.rows[7] * f]
        })
        .collect();
    let scale = exact.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    assert!(scale > 0.0);
    let h = 1e-6;
    for &e in &entries {
        let moved = |s: f64| {
            let edited = edit_params(net.clone(), Some(table.id), |v, _| v[e] += s);
            eikonal(&edited, x.clone()).into_scalar::<f64>()
        };
        let fd = (moved(h) - moved(-h)) / (2.0 * h);
        assert!(
            (fd - exact[e]).abs() < 1e-6 * scale.max(fd.abs()),
            "entry {e}: autodiff {} vs finite differences {fd}",
            exact[e]
        );
        assert!(
            fd.abs() > 1e-9,
            "entry {e} is used: its derivative is not 0"
        );
    }
}

/// The table rows whose gradient of `loss` is not 0.
fn touched_rows(net: &SdfNetwork, loss: Tensor<1>) -> std::collections::BTreeSet<usize> {
    let table = net.hashgrid().unwrap().table();
    let g = flat(
        table
            .val()
            .grad(&loss.backward())
            .expect("a table gradient"),
    );
    let f = net.hashgrid().unwrap().layout().features;
    (0..g.len() / f)
        .filter(|&row| g[row * f..(row + 1) * f].iter().any(|v| *v != 0.0))
        .collect()
}

#[test]
fn the_numerical_gradient_is_the_analytic_one_in_the_limit_and_reaches_neighbouring_cells() {
    let device = device();
    let mut rng = Rng::new(17);
    let (_, x) = points(&mut rng, 30, &device);
    // Central differences: within O(ε²) of ∇ₓf, on the Fourier network and inside the grid's
    // cells (ε far below a cell).
    let fourier = SdfNetwork::new(&SdfNetworkConfig::default(), 3, 5, &device);
    let grid = SdfNetwork::new(&common::grid_network_config(false), 3, 7, &device);
    for (name, net, eps) in [("fourier", &fourier, 1e-4), ("hash grid", &grid, 1e-7)] {
        let analytic = flat(net.forward_with_gradient(x.clone()).gradient.unwrap());
        let numerical = flat(net.central_differences(x.clone(), eps, 0).gradient);
        let scale = analytic.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        assert!(scale > 0.1, "{name}: |∇f| up to {scale}");
        for (a, n) in analytic.iter().zip(&numerical) {
            assert!(
                (a - n).abs() < 1e-5 * scale,
                "{name}: analytic {a}, numerical {n}"
            );
        }
    }
    // The step of training is the finest active level's cell: 2r/N_{a−1}.
    let layout = grid.hashgrid().unwrap().layout().clone();
    assert_eq!(
        grid.hashgrid().unwrap().finest_active_cell(),
        2.0 * layout.radius / layout.resolutions[3] as f64
    );
    let two_levels = grid.clone().with_active_levels(2);
    assert_eq!(
        two_levels.hashgrid().unwrap().finest_active_cell(),
        2.0 * layout.radius / layout.resolutions[1] as f64
    );
    // At that step the Eikonal term's gradient reaches the table rows of the neighbouring
    // cells, which the analytic ∇ₓf (a point's own 8 corners per level) never touches.
    let (_, one) = points(&mut rng, 1, &device);
    let eps = grid.hashgrid().unwrap().finest_active_cell();
    let analytic = touched_rows(&grid, eikonal(&grid, one.clone()));
    let numerical = touched_rows(
        &grid,
        eikonal_of(grid.central_differences(one, eps, 0).gradient),
    );
    assert!(analytic.len() <= 8 * layout.levels(), "{}", analytic.len());
    assert!(
        numerical.difference(&analytic).count() >= 8,
        "numerical {} rows, analytic {}",
        numerical.len(),
        analytic.len()
    );
}

#[test]
fn the_central_laplacian_is_the_divergence_of_the_analytic_gradient() {
    let device = device();
    let mut rng = Rng::new(23);
    let (p, x) = points(&mut rng, 20, &device);
    // IDR's network at its geometric initialisation, f ≈ ‖x‖ − r (Δf ≈ 2/‖x‖, curved enough
    // to see a wrong stencil): Δf by the 7-point stencil at ε = 1e-3 (O(ε²) off) against the
    // divergence of the analytic ∇ₓf by central differences at h = 1e-4 (f64: rounding far
    // below both).
    let net = SdfNetwork::new(&SdfNetworkConfig::default(), 3, 11, &device);
    let d = net.central_differences(x.clone(), 1e-3, p.len());
    let laplacian = flat(d.laplacian.expect("asked for"));
    // Asked for at the first 5 points only: the same values there.
    let first = flat(
        net.central_differences(x.clone(), 1e-3, 5)
            .laplacian
            .unwrap(),
    );
    assert_eq!(first.len(), 5);
    for (a, b) in first.iter().zip(&laplacian) {
        assert!((a - b).abs() < 1e-9 * b.abs().max(1.0), "{a} vs {b}");
    }
    // The same pass gives ∇ₓf: the stencil's first differences.
    let analytic = flat(net.forward_with_gradient(x).gradient.unwrap());
    let slope = analytic.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    for (a, n) in analytic.iter().zip(flat(d.gradient)) {
        assert!(
            (a - n).abs() < 1e-4 * slope,
            "∇f: analytic {a}, central {n}"
        );
    }
    let h = 1e-4;
    let mut divergence = vec![0.0; p.len()];
    for axis in 0..3 {
        let gradient_at = |sign: f64| {
            let mut offset = DVec3::ZERO;
            offset[axis] = sign * h;
            let q: Vec<DVec3> = p.iter().map(|&q| q + offset).collect();
            flat(
                net.forward_with_gradient(tensor_of(&q, &device))
                    .gradient
                    .unwrap(),
            )
        };
        let (up, down) = (gradient_at(1.0), gradient_at(-1.0));
        for (i, d) in divergence.iter_mut().enumerate() {
            *d += (up[3 * i + axis] - down[3 * i + axis]) / (2.0 * h);
        }
    }
    let scale = divergence.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    assert!(scale > 1.0, "|Δf| up to {scale}");
    for (l, d) in laplacian.iter().zip(&divergence) {
        assert!((l - d).abs() < 1e-4 * scale, "Δf: stencil {l}, div ∇f {d}");
    }
}

#[test]
fn inactive_levels_give_no_features_and_get_no_gradient() {
    let device = device();
    let net =
        SdfNetwork::new(&common::grid_network_config(false), 3, 5, &device).with_active_levels(2);
    let grid = net.hashgrid().unwrap();
    assert_eq!(grid.active_levels(), 2);
    let mut rng = Rng::new(17);
    let (_, x) = points(&mut rng, 50, &device);
    let encoded = grid.encode(x.clone(), true);
    let features = flat(encoded.features);
    let width = 8;
    for row in features.chunks(width) {
        // Levels 0, 1 carry values, levels 2, 3 (columns 4..8) are masked.
        assert!(row[..4].iter().any(|v| v.abs() > 1e-3));
        assert!(row[4..].iter().all(|&v| v == 0.0));
    }
    for j in encoded.jacobian.unwrap() {
        assert!(flat(j)
            .chunks(width)
            .all(|r| r[4..].iter().all(|&v| v == 0.0)));
    }
    let grads = eikonal(&net, x).backward();
    let g = flat(grid.table().val().grad(&grads).unwrap());
    let layout = grid.layout();
    let start = layout.offsets[2] * layout.features;
    assert!(g[..start].iter().any(|v| v.abs() > 0.0));
    assert!(g[start..].iter().all(|&v| v == 0.0));
    // The f32 copy masks the same levels.
    let all = SdfNetwork::new(&common::grid_network_config(false), 3, 5, &device);
    let pts = [DVec3::new(0.1, -0.2, 0.3)];
    let masked = SdfInference::from_network(&net).sdf(&pts)[0];
    let unmasked = SdfInference::from_network(&all).sdf(&pts)[0];
    let burn_masked = flat(net.forward(tensor_of(&pts, &device)).sdf)[0];
    assert!((masked - burn_masked).abs() < 1e-5);
    assert!((masked - unmasked).abs() > 1e-5);
}

#[test]
fn f32_inference_matches_the_burn_forward_and_its_gradient() {
    let device = device();
    let mut rng = Rng::new(19);
    for geometric_init in [true, false] {
        let net = SdfNetwork::new(&common::grid_network_config(geometric_init), 4, 21, &device);
        // More points than one parallel chunk, and points outside the cube (clamped, no
        // slope there).
        let p: Vec<DVec3> = (0..700).map(|_| rng.vec3(-1.1, 1.1)).collect();
        common::assert_inference_matches(&net, &p, &device);
    }
}

#[test]
fn geometric_initialisation_is_a_sphere_the_tracer_hits_at_step_0() {
    let device = device();
    let config = SdfNetworkConfig {
        hidden: vec![64, 64],
        beta: 100.0,
        ..common::grid_network_config(true)
    };
    let net = SdfNetwork::new(&config, 8, 0, &device);
    let mut rng = Rng::new(23);
    let (p, x) = points(&mut rng, 400, &device);
    let f = flat(net.forward(x).sdf);
    let mean = p
        .iter()
        .zip(&f)
        .map(|(q, f)| (f - (q.length() - 0.6)).abs())
        .sum::<f64>()
        / p.len() as f64;
    let bias = p
        .iter()
        .zip(&f)
        .map(|(q, f)| f - (q.length() - 0.6))
        .sum::<f64>()
        / p.len() as f64;
    eprintln!("hash-grid geometric init: mean |f − (‖x‖ − 0.6)| = {mean:.4}, mean f − (‖x‖ − 0.6) = {bias:.4}");
    // A sphere in expectation over the hidden weights only: each random 64-unit layer keeps
    // ‖h‖ to ≈ 1/√64 = 12%, so two of them deviate by ≈ 0.12 · ‖x‖ (‖x‖ ≤ 1.56 in the cube;
    // measured: mean 0.12, bias −0.016) — a smooth, sphere-like start, not a sign error.
    assert!(
        mean < 0.2 && bias.abs() < 0.05,
        "mean |f − (‖x‖ − 0.6)| = {mean}, bias {bias}"
    );
    // Rays from a camera at distance 3 towards the central region all hit the initial
    // surface, on its zero level and between r/2 and the bounding sphere (measured from +z:
    // radius 0.69–0.95; the same width fluctuation makes that side of the blob larger).
    let inference = SdfInference::from_network(&net);
    let sdf = |q: &[DVec3]| inference.sdf(q);
    let origin = DVec3::new(0.0, 0.0, 3.0);
    let dirs: Vec<DVec3> = (0..50)
        .map(|_| (rng.vec3(-0.2, 0.2) - origin).normalize())
        .collect();
    let tracer = RayTracerConfig::default();
    let traces = trace_rays(&sdf, &vec![origin; dirs.len()], &dirs, &tracer);
    for (d, t) in dirs.iter().zip(&traces) {
        let Trace::Hit { t } = *t else {
            panic!("ray {d:?} missed the initial surface: {t:?}")
        };
        let hit = origin + t * *d;
        assert!(
            (0.3..1.0).contains(&hit.length()),
            "hit at radius {}",
            hit.length()
        );
        assert!(
            sdf(&[hit])[0].abs() < 1e-3,
            "f at the hit: {}",
            sdf(&[hit])[0]
        );
    }
}

#[test]
fn a_table_too_large_for_memory_is_refused_and_fine_levels_are_lowered_to_the_pixels() {
    let mut config = RunConfig::default();
    config.sdf.encoding = SdfEncoding::Hashgrid;
    config.sdf.skip_in = vec![];
    config.sdf.hashgrid.log2_table_size = 24;
    config.sdf.hashgrid.levels = 16;
    config.sdf.hashgrid.max_resolution = 2048;
    let err = config.validate().unwrap_err();
    assert!(
        err.contains("sdf.hashgrid") && err.contains("memory_limit_mb"),
        "{err}"
    );
    config.sdf.hashgrid.log2_table_size = 15;
    config.sdf.hashgrid.max_resolution = 256;
    config.validate().unwrap();
    // A pixel of 0.02 at the object: 2r / 0.02 = 100 cells at most.
    let line = config.limit_hashgrid_resolution(0.02).expect("lowered");
    assert!(line.contains("from 256 to 100"), "{line}");
    assert_eq!(config.sdf.hashgrid.max_resolution, 100);
    assert_eq!(config.limit_hashgrid_resolution(0.02), None);
    // Never below N_min; a vanishing, infinite or NaN footprint changes nothing.
    assert!(config.limit_hashgrid_resolution(1.0).is_some());
    assert_eq!(config.sdf.hashgrid.max_resolution, 16);
    for footprint in [0.0, f64::INFINITY, f64::NAN] {
        assert_eq!(config.limit_hashgrid_resolution(footprint), None);
    }
    // Other bad settings, each named.
    for (edit, key) in [
        (
            (|c: &mut RunConfig| c.sdf.hashgrid.start_levels = 0) as fn(&mut RunConfig),
            "start_levels",
        ),
        (|c| c.sdf.hashgrid.max_resolution = 8, "max_resolution"),
        (|c| c.sdf.hashgrid.radius = 0.5, "radius"),
        (|c| c.sdf.hashgrid.log2_table_size = 31, "log2_table_size"),
        (|c| c.sdf.hashgrid.features = 0, "features"),
        (|c| c.sdf.hashgrid.levels = 1_000_000, "levels"),
    ] {
        let mut bad = config.clone();
        edit(&mut bad);
        let err = bad.validate().unwrap_err();
        assert!(err.contains(key), "{key}: {err}");
    }
    // The Fourier network ignores the grid's keys.
    let mut fourier = RunConfig::default();
    fourier.sdf.hashgrid.features = 0;
    fourier.validate().unwrap();
    assert_eq!(fourier.limit_hashgrid_resolution(0.02), None);
}

#[test]
fn active_levels_rise_every_level_steps() {
    let config = HashGridConfig {
        levels: 6,
        start_levels: 2,
        level_steps: 10,
        ..HashGridConfig::default()
    };
    let counts: Vec<usize> = [0, 9, 10, 25, 40, 1000]
        .iter()
        .map(|&s| config.active_levels(s))
        .collect();
    assert_eq!(counts, vec![2, 2, 3, 4, 6, 6]);
    let all = HashGridConfig {
        level_steps: 0,
        ..config
    };
    assert_eq!(all.active_levels(0), 6);
}

#[test]
fn a_hash_grid_record_loads_back_with_its_table_and_active_levels() {
    let device = device();
    let config = common::grid_network_config(false);
    let net = SdfNetwork::new(&config, 3, 1, &device).with_active_levels(3);
    let dir = std::env::temp_dir().join(format!("idr-hashgrid-record-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("sdf.bpk");
    net.clone().save_file(&path).unwrap();
    // A fresh network (other seed, start_levels active) takes the record's values.
    let fresh = SdfNetwork::new(&config, 3, 2, &device).with_active_levels(1);
    let record = burn::store::ModuleRecord::load(&path).unwrap();
    let loaded = fresh.try_load_record(record).unwrap();
    assert_eq!(loaded.hashgrid().unwrap().active_levels(), 3);
    let (a, b) = (
        flat(net.hashgrid().unwrap().table().val()),
        flat(loaded.hashgrid().unwrap().table().val()),
    );
    assert_eq!(a, b);
    let p = [DVec3::new(0.3, 0.1, -0.4)];
    assert_eq!(
        SdfInference::from_network(&net).sdf(&p),
        SdfInference::from_network(&loaded).sdf(&p)
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn the_table_learns_at_its_own_rate_and_the_mlp_at_the_base_rate() {
    use burn::optim::GradientsParams;
    use idr::field::model::IdrModel;
    use idr::train::update::{learning_rates, network_optimizer};
    let device = device();
    let mut config = RunConfig {
        feature_size: 3,
        sdf: common::grid_network_config(false),
        ..RunConfig::default()
    };
    config.appearance.hidden = vec![16];
    config.validate().unwrap();
    let model = IdrModel::new(&config, &device);
    let mut rng = Rng::new(29);
    let (_, x) = points(&mut rng, 64, &device);
    let grads = GradientsParams::from_grads(eikonal(&model.sdf, x).backward(), &model);
    let lr = 1e-3;
    let stepped =
        network_optimizer(&config).step(learning_rates(&config, lr), model.clone(), grads);
    let largest_change = |a: Tensor<2>, b: Tensor<2>| {
        flat(a)
            .iter()
            .zip(flat(b))
            .fold(0.0f64, |m, (a, b)| m.max((a - b).abs()))
    };
    // Adam's first step moves an entry by lr · g/(|g| + ε): lr · 10 for the table (ε = 1e-15),
    // at most lr for a weight.
    let table = largest_change(
        model.sdf.hashgrid().unwrap().table().val(),
        stepped.sdf.hashgrid().unwrap().table().val(),
    );
    let factor = config.sdf.hashgrid.learning_rate_factor;
    assert!(
        (table - lr * factor).abs() < 1e-6 * lr,
        "table moved {table}"
    );
    let weight = largest_change(
        model.sdf.layers()[1].v().val(),
        stepped.sdf.layers()[1].v().val(),
    );
    assert!(
        weight <= lr * (1.0 + 1e-9) && weight > 0.9 * lr,
        "weight moved {weight}"
    );
}
