//! Stability cases: the networks at extreme inputs, against closed forms and rounding bounds.
//! - softplus_β at IDR's β = 100 with pre-activations u up to ±1e30, through burn (value, its
//!   autodiff derivative, the slope σ(βu) of `forward_with_gradient` and that slope's autodiff
//!   derivative) and through the f32 inference path (value and ∇ₓf), against
//!   softplus_β(u) = max(u, 0) + ln(1 + e^{−β|u|})/β, σ(βu) and βσ(βu)(1 − σ(βu));
//! - IDR's 8 × 512 SDF network in f32 inference against burn's forward out to 1.5× the ray
//!   tracer's bounding sphere, within a first-order model of f32 rounding ([`rounding_sigmas`]);
//! - IDR's mask loss BCE(σ(−α f), m)/α at α = 1600 for min f up to ±10, against the closed form;
//! - weight normalisation with columns and rows of V at 0 and at 1e-30, forward and backward.
//!
//! The networks run on the f32 device of `idr train` ([`harness::device`]); u = 2⁻²⁴ is f32's
//! unit roundoff, the relative error of one correctly rounded operation.

use std::f64::consts::SQRT_2;

use burn::module::{Module, ModuleVisitor, Param};
use burn::tensor::{Device, Gradients, Tensor};
use glam::DVec3;
use rand::{Rng, SeedableRng};
use rand_distr::StandardNormal;

use super::harness::{self, relative_difference};
use super::{Budget, Case, Observed};
use crate::config::{AppearanceNetworkConfig, RayTracerConfig, SdfNetworkConfig};
use crate::error::Result;
use crate::field::appearance::AppearanceNetwork;
use crate::field::dense::Dense;
use crate::field::encoding::{positional_encoding_with_derivative, pull_back_through_encoding};
use crate::field::inference::SdfInference;
use crate::field::params::edit_params;
use crate::field::sdf::{softplus, softplus_derivative_from_value, SdfNetwork};
use crate::field::tensor::{point_values, tensor_from};
use crate::train::loss::{eikonal_loss, mask_loss, rgb_loss};

/// f32's unit roundoff 2⁻²⁴.
const U: f64 = f32::EPSILON as f64 / 2.0;
/// IDR's softplus sharpness.
const BETA: f64 = 100.0;

/// The network cases.
pub fn cases() -> Vec<Case> {
    vec![
        Case {
            name: "softplus_extreme_pre_activations",
            extreme: "softplus β = 100 at pre-activations u from −1e30 to 1e30 (and 0), burn and f32 inference paths",
            expected: "no overflow; f, f′ = σ(βu), f″ = βσ(1 − σ) finite and equal to the closed forms (f to 4 ulp, derivatives to 4u absolute, f″ to 4uβ)",
            check: softplus_extremes,
        },
        Case {
            name: "wide_inference_matches_burn",
            extreme: "IDR's 8 × 512 SDF network (skip at 4, multires 6, β 100) in f32 inference vs burn, |x| up to 1.5× the bounding sphere",
            expected: "f and ∇f agree within 6√2 σ, σ the f32 rounding error's standard deviation (512-term accumulations, propagated with the network's exact sensitivities)",
            check: wide_inference,
        },
        Case {
            name: "mask_loss_alpha_1600",
            extreme: "IDR's mask loss BCE(σ(−αf), m)/α at α = 1600, min f ∈ ±{10, 1, 0.01, 0.001, 0}, m ∈ {0, 1}",
            expected: "loss and dL/df finite (no log 0), each loss term to (8 + κ)u relative (κ its condition number in αf), dL/df = m − σ(−αf) to 4u",
            check: mask_loss_extremes,
        },
        Case {
            name: "weight_norm_zero_columns_and_rows",
            extreme: "weight-normalised SDF and appearance layers with columns and rows of V at 0 and at 1e-30",
            expected: "forward and backward finite; a column under the ‖V‖² floor gives W = gV/√floor, zero rows give zero weights, dL/dV there matches a finite difference",
            check: weight_norm_near_zero,
        },
    ]
}

/// Row-major values of a tensor.
fn values<const D: usize>(t: Tensor<D>) -> Vec<f64> {
    t.into_data()
        .convert::<f64>()
        .try_to_vec()
        .expect("float tensor")
}

/// σ(t) = 1/(1 + e^{−t}) without overflow.
fn sigmoid(t: f64) -> f64 {
    if t >= 0.0 {
        1.0 / (1.0 + (-t).exp())
    } else {
        t.exp() / (1.0 + t.exp())
    }
}

/// softplus₁(t) = ln(1 + eᵗ) = max(t, 0) + ln(1 + e^{−|t|}), in f64.
fn softplus_one(t: f64) -> f64 {
    t.max(0.0) + (-t.abs()).exp().ln_1p()
}

/// The worst of a set of comparisons: error / tolerance, with its input and values.
#[derive(Clone, Copy, Debug)]
struct Worst {
    ratio: f64,
    at: f64,
    got: f64,
    want: f64,
}

impl Worst {
    /// Compares `got[i]` with `want[i]` (at input `at[i]`) within `tolerance(want[i])`; a
    /// non-finite value counts as infinitely wrong.
    fn of(at: &[f64], got: &[f64], want: &[f64], tolerance: impl Fn(f64) -> f64) -> Worst {
        let mut worst = Worst {
            ratio: 0.0,
            at: f64::NAN,
            got: f64::NAN,
            want: f64::NAN,
        };
        for ((&a, &g), &w) in at.iter().zip(got).zip(want) {
            let error = (g - w).abs();
            let ratio = if !g.is_finite() || error.is_nan() {
                f64::INFINITY
            } else if error == 0.0 {
                0.0
            } else {
                error / tolerance(w)
            };
            if ratio > worst.ratio || worst.at.is_nan() {
                worst = Worst {
                    ratio,
                    at: a,
                    got: g,
                    want: w,
                };
            }
        }
        worst
    }

    fn pass(&self) -> bool {
        self.ratio <= 1.0
    }

    /// "0.25", or "3.1 (at 0: 1 vs 0.5)" for a failure.
    fn show(&self) -> String {
        if self.pass() {
            format!("{:.2}", self.ratio)
        } else {
            format!(
                "{:.3e} (at {:e}: {:e} vs {:e})",
                self.ratio, self.at, self.got, self.want
            )
        }
    }
}

/// Column `c` of row-major values with `cols` columns.
fn column(values: &[f64], cols: usize, c: usize) -> Vec<f64> {
    values.iter().skip(c).step_by(cols).copied().collect()
}

/// f(x) = softplus_β(x₀): one hidden unit fed x₀ (W₀ = (1, 0, 0)ᵀ, b₀ = 0), the output
/// W₁ = 1, b₁ = 0, no encoding, no weight normalisation; so ∂f/∂x = (σ(βx₀), 0, 0) and
/// ∂²f/∂x₀² = βσ(1 − σ).
fn unit_softplus_network(device: &Device) -> SdfNetwork {
    let config = SdfNetworkConfig {
        hidden: vec![1],
        skip_in: vec![],
        multires: 0,
        beta: BETA,
        geometric_init: false,
        init_radius: 0.0,
        weight_norm: false,
        ..SdfNetworkConfig::default()
    };
    edit_params(SdfNetwork::new(&config, 0, 0, device), None, |v, dims| {
        v.fill(0.0);
        if dims.len() == 2 {
            v[0] = 1.0;
        }
    })
}

/// Tolerances of [`softplus_extremes`]: f to 4 ulp (8u) relative — a handful of correctly
/// rounded or 1-ulp operations — plus an absolute 2e-37: the inference path clamps e^{−β|u|}
/// at e^{−80}, so it returns e^{−80}/β ≈ 1.805e-37 for an e^{βu}/β that underflows;
/// σ ∈ [0, 1] to 4u absolute (the slope 1 − e^{−βh} is documented to one ulp of 1, which is what
/// multiplies the Jacobian); βσ(1 − σ) ∈ [0, β/4] to 4uβ.
fn softplus_extremes(_: Budget) -> Result<Observed> {
    let device = harness::device()?;
    let magnitudes = [1e30, 1e4, 10.0, 1.0, 0.1, 0.01, 1e-3];
    let mut us: Vec<f64> = magnitudes.iter().map(|m| -m).collect();
    us.push(0.0);
    us.extend(magnitudes.iter().rev());
    // What both paths see: the f32 value.
    let us: Vec<f64> = us.iter().map(|&u| f64::from(u as f32)).collect();
    let value: Vec<f64> = us.iter().map(|&u| softplus_one(BETA * u) / BETA).collect();
    let slope: Vec<f64> = us.iter().map(|&u| sigmoid(BETA * u)).collect();
    let curvature: Vec<f64> = slope.iter().map(|s| BETA * s * (1.0 - s)).collect();

    let net = unit_softplus_network(&device);
    let points: Vec<DVec3> = us.iter().map(|&u| DVec3::new(u, 0.0, 0.0)).collect();
    let input = || tensor_from(point_values(&points), 3, &device).require_grad();
    // burn: f and its autodiff derivative.
    let x = input();
    let f = net.forward(x.clone()).sdf;
    let grads = f.sum().backward();
    let f_burn = values(net.forward(input()).sdf);
    let df_burn = column(&values(x.grad(&grads).expect("x requires grad")), 3, 0);
    // burn: the slope of forward_with_gradient and its autodiff derivative.
    let x = input();
    let slope_t = net
        .forward_with_gradient(x.clone())
        .gradient
        .expect("asked for ∇f")
        .narrow(1, 0, 1);
    let grads = slope_t.clone().sum().backward();
    let slope_burn = values(slope_t);
    let d2f_burn = column(&values(x.grad(&grads).expect("x requires grad")), 3, 0);
    // f32 inference.
    let e = SdfInference::from_network(&net).evaluate(&points, false, true);
    let f_inf: Vec<f64> = e.sdf.iter().map(|&v| f64::from(v)).collect();
    let df_inf: Vec<f64> = e.gradient.iter().map(|g| f64::from(g[0])).collect();
    let rest_of_gradient = e
        .gradient
        .iter()
        .map(|g| g[1].abs().max(g[2].abs()))
        .fold(0.0f32, f32::max);

    let floor = 2e-37;
    let value_tol = |w: f64| 8.0 * U * w.abs() + floor;
    let slope_tol = |_: f64| 4.0 * U;
    let curvature_tol = |_: f64| 4.0 * U * BETA;
    let rows = [
        ("burn f", Worst::of(&us, &f_burn, &value, value_tol)),
        ("f′", Worst::of(&us, &df_burn, &slope, slope_tol)),
        ("slope", Worst::of(&us, &slope_burn, &slope, slope_tol)),
        ("f″", Worst::of(&us, &d2f_burn, &curvature, curvature_tol)),
        ("inference f", Worst::of(&us, &f_inf, &value, value_tol)),
        ("∇f", Worst::of(&us, &df_inf, &slope, slope_tol)),
    ];
    let pass = rows.iter().all(|(_, w)| w.pass()) && rest_of_gradient == 0.0;
    let shown: Vec<String> = rows
        .iter()
        .map(|(name, w)| format!("{name} {}", w.show()))
        .collect();
    Ok(Observed::new(
        pass,
        format!(
            "{} pre-activations; worst error / tolerance: {}; ∂f/∂x₁,₂ {rest_of_gradient:e}",
            us.len(),
            shown.join(", ")
        ),
    ))
}

/// γ_n = nu/(1 − nu): the worst-case relative error of an n-term f32 dot product (Higham,
/// Accuracy and Stability of Numerical Algorithms, §3.1), whatever the summation order or FMA.
fn gamma(n: usize) -> f64 {
    let nu = n as f64 * U;
    nu / (1.0 - nu)
}

/// Zero tensors added at the nodes of a computation, whose gradients are the sensitivities of an
/// output to a rounding error there, each with the variance of that local rounding error.
#[derive(Default)]
struct Probes {
    nodes: Vec<(Tensor<2>, Tensor<2>)>,
}

impl Probes {
    /// `value`, with a probe whose local rounding error has the given variance (element-wise).
    fn at(&mut self, value: Tensor<2>, variance: Tensor<2>) -> Tensor<2> {
        let probe = value.zeros_like().detach().require_grad();
        self.nodes.push((probe.clone(), variance.detach()));
        value.add(probe)
    }

    /// `value` rounded `roundings` times relative to itself: variance roundings · (u²/3) value².
    fn rounded(&mut self, value: Tensor<2>, roundings: f64) -> Tensor<2> {
        let variance = value
            .clone()
            .detach()
            .powi_scalar(2)
            .mul_scalar(roundings * U * U / 3.0);
        self.at(value, variance)
    }

    /// s = a B (+ b), an n-term accumulation (n = a's width + 1), with the variance of its
    /// rounding error (u²/3)(n s²/3 + (n/2 + 1) Σ_i (a_i B_ij)²): each of the n roundings is
    /// uniform in ±u of its partial sum, and the partial sums of terms in any order are
    /// ≈ (k/n) s plus a random walk over the terms.
    fn accumulation(&mut self, a: Tensor<2>, b_matrix: Tensor<2>, s: Tensor<2>) -> Tensor<2> {
        let n = a.dims()[1] as f64 + 1.0;
        let squares = a
            .clone()
            .detach()
            .powi_scalar(2)
            .matmul(b_matrix.detach().powi_scalar(2));
        let variance = s
            .clone()
            .detach()
            .powi_scalar(2)
            .mul_scalar(n / 3.0)
            .add(squares.mul_scalar(n / 2.0 + 1.0))
            .mul_scalar(U * U / 3.0);
        self.at(s, variance)
    }

    /// Σ over the probes of (∂out/∂probe)² × variance: the variance of `out`'s rounding error
    /// per point (row), from the gradients of `out` summed over the points.
    fn variance(&self, grads: &Gradients, points: usize) -> Vec<f64> {
        let mut total = vec![0.0; points];
        for (probe, variance) in &self.nodes {
            let Some(g) = probe.grad(grads) else { continue };
            let part = values(g.powi_scalar(2).mul(variance.clone()).sum_dim(1));
            total.iter_mut().zip(part).for_each(|(t, p)| *t += p);
        }
        total
    }
}

/// f and ∇ₓf of `net` at `x` by the operations of `forward_with_gradient`, with a probe at every
/// rounding (encoding, skip scaling, each accumulation, softplus, its slope, each product of
/// the reverse pass): local errors of (u²/3) × value² per rounding (round to nearest, uniform in
/// ±u), a few roundings for the transcendental functions (softplus: its tail ln(1 + e^{−β|u|})/β
/// below ln 2/β to 4 roundings; the slope 1 − e^{−βh} to 2 ulp of 1; sin, cos to an ulp).
fn probed_evaluation(
    net: &SdfNetwork,
    x: Tensor<2>,
    probes: &mut Probes,
) -> (Tensor<2>, Tensor<2>) {
    let beta = net.beta();
    let (encoding, derivative) = positional_encoding_with_derivative(x, net.octaves());
    let encoding = probes.rounded(encoding, 4.0);
    let derivative = probes.rounded(derivative, 4.0);
    let d_enc = encoding.dims()[1];
    let layers = net.layers();
    let last = layers.len() - 1;
    let weights: Vec<Tensor<2>> = layers.iter().map(Dense::weight).collect();
    let mut slopes = Vec::with_capacity(last);
    let mut h = encoding.clone();
    let mut f = None;
    for (l, layer) in layers.iter().enumerate() {
        if net.skip_in().contains(&l) {
            h = probes.rounded(
                Tensor::cat(vec![h, encoding.clone()], 1).div_scalar(SQRT_2),
                2.0,
            );
        }
        let u = layer.forward_with_weight(h.clone(), weights[l].clone());
        let u = probes.accumulation(h, weights[l].clone(), u);
        if l == last {
            f = Some(u.narrow(1, 0, 1));
            break;
        }
        h = softplus(u, beta);
        let tail = h
            .clone()
            .zeros_like()
            .add_scalar((4.0 / beta).powi(2) * U * U / 3.0);
        let variance = h
            .clone()
            .detach()
            .powi_scalar(2)
            .mul_scalar(U * U / 3.0)
            .add(tail);
        h = probes.at(h, variance);
        let s = softplus_derivative_from_value(h.clone(), beta);
        let eval = s.clone().zeros_like().add_scalar(4.0 * U * U / 3.0);
        slopes.push(probes.at(s, eval));
    }
    let mut g = weights[last].clone().narrow(1, 0, 1).transpose();
    let mut on_encoding: Option<Tensor<2>> = None;
    for l in (0..=last).rev() {
        if l < last {
            let t = probes.rounded(g.mul(slopes[l].clone()), 1.0);
            let w_t = weights[l].clone().transpose();
            g = probes.accumulation(t.clone(), w_t.clone(), t.matmul(w_t));
        }
        if net.skip_in().contains(&l) {
            let before = g.dims()[1] - d_enc;
            let part = probes.rounded(g.clone().narrow(1, before, d_enc).div_scalar(SQRT_2), 2.0);
            on_encoding = Some(match on_encoding.take() {
                None => part,
                Some(sum) => probes.rounded(sum.add(part), 1.0),
            });
            g = probes.rounded(g.narrow(1, 0, before).div_scalar(SQRT_2), 2.0);
        }
    }
    let g = match on_encoding {
        None => g,
        Some(sum) => probes.rounded(sum.add(g), 1.0),
    };
    // ∇ₓf_i = Σ_j g_j ∂γ_j/∂x_i over the 2L + 1 columns j ≡ i (mod 3).
    let gradient = pull_back_through_encoding(g.clone(), derivative.clone());
    let [n, width] = derivative.dims();
    let terms = g
        .mul(derivative)
        .detach()
        .powi_scalar(2)
        .reshape([n, width / 3, 3])
        .sum_dim(1)
        .reshape([n, 3]);
    let k = (width / 3) as f64 + 1.0;
    let variance = gradient
        .clone()
        .detach()
        .powi_scalar(2)
        .mul_scalar(k / 3.0)
        .add(terms.mul_scalar(k / 2.0 + 1.0))
        .mul_scalar(U * U / 3.0);
    let gradient = probes.at(gradient, variance);
    (f.expect("the last layer"), gradient)
}

/// The standard deviations of the f32 rounding error of f and of each component of ∇ₓf at each
/// row of `x` (N × 4), to first order: Σ over the roundings of (sensitivity × local error)²,
/// the sensitivities exact (autodiff through [`probed_evaluation`]), the local errors
/// independent.
fn rounding_sigmas(net: &SdfNetwork, x: &Tensor<2>) -> Vec<[f64; 4]> {
    let n = x.dims()[0];
    let mut sigmas = vec![[0.0; 4]; n];
    for k in 0..4 {
        let mut probes = Probes::default();
        let (f, gradient) = probed_evaluation(net, x.clone(), &mut probes);
        let out = if k == 0 {
            f
        } else {
            gradient.narrow(1, k - 1, 1)
        };
        let grads = out.sum().backward();
        for (s, v) in sigmas.iter_mut().zip(probes.variance(&grads, n)) {
            s[k] = v.sqrt();
        }
    }
    sigmas
}

/// `n` points at radii spread evenly over [0, r_max] (the last two exactly at the bounding
/// radius and at r_max) in seeded random directions.
fn shell_points(n: usize, bounding: f64, r_max: f64, seed: u64) -> Vec<DVec3> {
    let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
    (0..n)
        .map(|k| {
            let r = match n - k {
                1 => r_max,
                2 => bounding,
                _ => r_max * k as f64 / (n - 2) as f64,
            };
            let dir = loop {
                let v = DVec3::new(
                    rng.random_range(-1.0..1.0),
                    rng.random_range(-1.0..1.0),
                    rng.random_range(-1.0..1.0),
                );
                if let Some(d) = v.try_normalize().filter(|_| v.length() <= 1.0) {
                    break d;
                }
            };
            r * dir
        })
        .collect()
}

/// The largest of `values`, NaN if any is NaN.
fn max_of(values: impl IntoIterator<Item = f64>) -> f64 {
    values.into_iter().fold(0.0, |m, v| {
        if v.is_nan() || m.is_nan() {
            f64::NAN
        } else {
            m.max(v)
        }
    })
}

/// How many standard deviations of [`rounding_sigmas`] two f32 evaluations may differ by (their
/// difference has √2 σ: two independent sets of roundings).
const SIGMAS: f64 = 6.0;

/// IDR's SDF network (8 × 512, skip at 4, multires 6, β 100, 256 features), moved off its
/// initialisation as training does (every parameter tensor plus 0.1 × its RMS × N(0, 1): the
/// initialisation zeroes the encoding's weights), in the f32 inference path (the full
/// evaluation and the f-only path of sphere tracing) against burn's `forward_with_gradient`, at
/// radii up to 1.5× the bounding sphere: f and each component of ∇ₓf within [`SIGMAS`] × √2 ×
/// the rounding standard deviation of [`rounding_sigmas`].
fn wide_inference(budget: Budget) -> Result<Observed> {
    const CHUNK: usize = 512;
    let device = harness::device()?;
    let mut rng = rand::rngs::StdRng::seed_from_u64(17);
    let net = edit_params(
        SdfNetwork::new(&SdfNetworkConfig::default(), 256, 3, &device),
        None,
        |v, _| {
            let rms = (v.iter().map(|x| x * x).sum::<f64>() / v.len() as f64).sqrt();
            v.iter_mut()
                .for_each(|x| *x += 0.1 * rms * rng.sample::<f64, _>(StandardNormal))
        },
    );
    let inference = SdfInference::from_network(&net);
    let bounding = RayTracerConfig::default().bounding_sphere;
    let points = shell_points(budget.pick(256, 4096), bounding, 1.5 * bounding, 5);
    let (mut df_inside, mut df_beyond, mut df_only, mut dg_relative) = (0.0, 0.0, 0.0, 0.0);
    let (mut f_ratio, mut g_ratio) = (0.0f64, 0.0f64);
    for chunk in points.chunks(CHUNK) {
        let x = tensor_from(point_values(chunk), 3, &device);
        let out = net.forward_with_gradient(x.clone());
        let f = values(out.sdf);
        let g = values(out.gradient.expect("asked for ∇f"));
        let sigmas = rounding_sigmas(&net, &x);
        let full = inference.evaluate(chunk, true, true);
        let only = inference.sdf(chunk);
        for (i, p) in chunk.iter().enumerate() {
            let tolerance = |k: usize| SIGMAS * SQRT_2 * sigmas[i][k];
            let df = (f64::from(full.sdf[i]) - f[i]).abs();
            let d_only = (only[i] - f[i]).abs();
            let burn_g = DVec3::new(g[3 * i], g[3 * i + 1], g[3 * i + 2]);
            let dg = DVec3::from(full.gradient[i].map(f64::from)) - burn_g;
            if p.length() <= bounding {
                df_inside = max_of([df_inside, df]);
            } else {
                df_beyond = max_of([df_beyond, df]);
            }
            df_only = max_of([df_only, d_only]);
            dg_relative = max_of([dg_relative, dg.length() / burn_g.length()]);
            f_ratio = max_of([f_ratio, df.max(d_only) / tolerance(0)]);
            for k in 0..3 {
                g_ratio = max_of([g_ratio, dg[k].abs() / tolerance(k + 1)]);
            }
        }
    }
    let pass = f_ratio <= 1.0 && g_ratio <= 1.0;
    Ok(Observed::new(
        pass,
        format!(
            "{} points, |x| ≤ {:.1}: max |Δf| {df_inside:.1e} (|x| ≤ {bounding}), {df_beyond:.1e} \
             (beyond), f-only path {df_only:.1e}; max ‖Δ∇f‖/‖∇f‖ {dg_relative:.1e}; worst \
             difference / tolerance ({SIGMAS}√2 σ): f {f_ratio:.3}, ∇f {g_ratio:.3}",
            points.len(),
            1.5 * bounding
        ),
    ))
}

/// IDR's mask loss, one pixel at a time (N = 1) and all pixels at once, against
/// BCE(z, m) = ln(1 + eᶻ) − zm (= softplus₁(z) for m = 0, softplus₁(−z) for m = 1), z = −αf,
/// L = BCE/(αN), dL/df = (m − σ(z))/N. Tolerances: a term to (8 + κ)u relative, κ =
/// |z| |σ(z) − m| / BCE its condition number in z (z = −αf is itself rounded in f32: for a
/// correctly classified pixel BCE ≈ e^{−|z|} and κ ≈ |z|), plus f32's smallest normal number
/// (terms that underflow); the batch to (8 + max κ + N)u; dL/df to 4u/N absolute (branches of
/// size 1 cancel in it).
fn mask_loss_extremes(_: Budget) -> Result<Observed> {
    const ALPHA: f64 = 1600.0;
    let device = harness::device()?;
    let magnitudes = [10.0, 1.0, 0.01, 1e-3, 0.0];
    let fs: Vec<f64> = magnitudes
        .iter()
        .flat_map(|&m| [-m, m])
        .map(|f| f64::from(f as f32))
        .collect();
    let pairs: Vec<(f64, f64)> = fs.iter().flat_map(|&f| [(f, 0.0), (f, 1.0)]).collect();
    let term = |f: f64, m: f64| {
        let z = -ALPHA * f;
        let bce = if m == 0.0 {
            softplus_one(z)
        } else {
            softplus_one(-z)
        };
        let kappa = if bce > 0.0 {
            z.abs() * (sigmoid(z) - m).abs() / bce
        } else {
            0.0
        };
        (bce / ALPHA, kappa, m - sigmoid(z))
    };
    // L and dL/df of `pairs` in one call.
    let evaluate = |pairs: &[(f64, f64)]| {
        let f: Vec<f64> = pairs.iter().map(|p| p.0).collect();
        let m: Vec<f64> = pairs.iter().map(|p| p.1).collect();
        let sdf = tensor_from(f, 1, &device).require_grad();
        let loss = mask_loss(
            sdf.clone(),
            tensor_from(m, 1, &device),
            None,
            ALPHA,
            pairs.len(),
        );
        let grads = loss.backward();
        let gradient = values(sdf.grad(&grads).expect("sdf requires grad"));
        (values(loss)[0], gradient)
    };
    let at: Vec<f64> = pairs.iter().map(|p| p.0).collect();
    let mut loss = Vec::new();
    let mut gradient = Vec::new();
    for &(f, m) in &pairs {
        let (l, g) = evaluate(&[(f, m)]);
        loss.push(l);
        gradient.extend(g);
    }
    let exact: Vec<(f64, f64, f64)> = pairs.iter().map(|&(f, m)| term(f, m)).collect();
    let terms = pairs
        .iter()
        .zip(&exact)
        .zip(&loss)
        .map(|((p, &(l, kappa, _)), &got)| {
            let w = Worst::of(&[p.0], &[got], &[l], |l| {
                (8.0 + kappa) * U * l + f64::from(f32::MIN_POSITIVE)
            });
            (w, p.1)
        })
        .max_by(|a, b| a.0.ratio.total_cmp(&b.0.ratio))
        .expect("some pairs");
    let slopes: Vec<f64> = exact.iter().map(|e| e.2).collect();
    let slope = Worst::of(&at, &gradient, &slopes, |_| 4.0 * U);
    let n = pairs.len() as f64;
    let (batch, batch_gradient) = evaluate(&pairs);
    let batch_exact: f64 = exact.iter().map(|e| e.0).sum::<f64>() / n;
    let kappa_max = exact.iter().map(|e| e.1).fold(0.0, f64::max);
    let batch_error = relative_difference(batch, batch_exact) / ((8.0 + kappa_max + n) * U);
    let batch_slopes: Vec<f64> = slopes.iter().map(|s| s / n).collect();
    let batch_slope = Worst::of(&at, &batch_gradient, &batch_slopes, |_| 4.0 * U / n);
    let pass = terms.0.pass() && slope.pass() && batch_error <= 1.0 && batch_slope.pass();
    Ok(Observed::new(
        pass,
        format!(
            "{} (min f, m) pairs: worst error / tolerance: loss term {}{}, dL/df {}; batch of {}: \
             loss {batch_error:.2}, dL/df {}",
            pairs.len(),
            terms.0.show(),
            if terms.0.pass() {
                String::new()
            } else {
                format!(" with m = {}", terms.1)
            },
            slope.show(),
            pairs.len(),
            batch_slope.show()
        ),
    ))
}

/// Every float parameter's gradient: how many entries are not finite, and the largest |entry|.
struct GradientScan<'a> {
    grads: &'a Gradients,
    non_finite: usize,
    entries: usize,
    largest: f64,
}

impl ModuleVisitor for GradientScan<'_> {
    fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
        if let Some(g) = param.val().grad(self.grads) {
            let g = values(g);
            self.entries += g.len();
            self.non_finite += g.iter().filter(|v| !v.is_finite()).count();
            self.largest = g
                .iter()
                .filter(|v| v.is_finite())
                .fold(self.largest, |m, v| m.max(v.abs()));
        }
    }
}

/// IDR's loss terms (colour, mask at α = 50, Eikonal) of a small SDF + appearance pair at
/// seeded points and directions: the scalar whose backward is checked.
fn small_loss(sdf: &SdfNetwork, appearance: &AppearanceNetwork, device: &Device) -> Tensor<1> {
    let n = 64;
    let mut rng = rand::rngs::StdRng::seed_from_u64(9);
    let mut rows = |scale: f64| -> Vec<f64> {
        (0..3 * n)
            .map(|_| scale * rng.random_range(-1.0..1.0))
            .collect()
    };
    let (x, v, rgb_gt) = (rows(0.8), rows(1.0), rows(0.5));
    let mask: Vec<f64> = (0..n).map(|i| (i % 2) as f64).collect();
    let out = sdf.forward_with_gradient(tensor_from(x.clone(), 3, device));
    let gradient = out.gradient.expect("asked for ∇f");
    let rgb = appearance.forward(
        tensor_from(x, 3, device),
        gradient.clone(),
        out.feature,
        tensor_from(v, 3, device),
    );
    rgb_loss(rgb, tensor_from(rgb_gt, 3, device).add_scalar(0.5), None, n)
        .add(mask_loss(
            out.sdf,
            tensor_from(mask, 1, device),
            None,
            50.0,
            n,
        ))
        .add(eikonal_loss(gradient, n))
}

/// The column-norm floor of weight normalisation (on ‖V‖², `Dense::weight`).
const NORM_SQUARED_FLOOR: f64 = 1e-24;

/// Columns 0 and 1 of V set to 0 and to 1e-30, rows 0 and 1 likewise, in SDF layer 1 and in
/// the appearance network's first layer (f32: 1e-30² underflows, so both columns sit under
/// the ‖V‖² floor). Checks: the loss and every parameter gradient finite; the floored columns'
/// effective weights W = gV/√floor (to 4u), the rows' W = gV/‖V‖ (to 4u + γ_{d_in}: 0 for the
/// zero row, ~1e-30 for the other); dL/dV[2, 0] (an entry
/// of the zero column, where W is linear in V with slope g/√floor) against a central
/// difference whose step keeps ‖V‖² under the floor and moves that entry of W by ±0.1: within
/// 5% (a dropped or doubled factor is off by ≥ 50%; the step's truncation error measured 0.4%)
/// plus the f32 resolution of L over the step, 4u (|L₊| + |L₋|)/(2 step).
fn weight_norm_near_zero(_: Budget) -> Result<Observed> {
    let device = harness::device()?;
    let sdf_config = SdfNetworkConfig {
        hidden: vec![64; 4],
        skip_in: vec![2],
        multires: 4,
        ..SdfNetworkConfig::default()
    };
    let app_config = AppearanceNetworkConfig {
        hidden: vec![64],
        ..AppearanceNetworkConfig::default()
    };
    let feature = 16;
    // Column 0 zero, column 1 at 1e-30; rows 0 and 1 likewise over the other columns.
    let zero_edit = |v: &mut [f64], dims: &[usize]| {
        for (r, row) in v.chunks_mut(dims[1]).enumerate() {
            row[0] = 0.0;
            row[1] = 1e-30;
            match r {
                0 => row[2..].fill(0.0),
                1 => row[2..].fill(1e-30),
                _ => {}
            }
        }
    };
    let sdf = SdfNetwork::new(&sdf_config, feature, 1, &device);
    let sdf = edit_params(sdf.clone(), Some(sdf.layers()[1].v().id), zero_edit);
    let app = AppearanceNetwork::new(&app_config, feature, 2, &device);
    let app = edit_params(app.clone(), Some(app.layers()[0].v().id), zero_edit);

    let loss = small_loss(&sdf, &app, &device);
    let grads = loss.backward();
    let loss_value = values(loss)[0];
    let mut scan = GradientScan {
        grads: &grads,
        non_finite: 0,
        entries: 0,
        largest: 0.0,
    };
    sdf.visit(&mut scan);
    app.visit(&mut scan);

    // Effective weights of the edited layers.
    let mut weight_error = 0.0f64;
    for layer in [&sdf.layers()[1], &app.layers()[0]] {
        let [rows, cols] = layer.dims();
        let (w, _) = layer.effective_values();
        let v = values(layer.v().val());
        let g = values(layer.g().expect("weight normalisation").val());
        let norm = |c: usize| {
            (0..rows)
                .map(|r| v[r * cols + c].powi(2))
                .sum::<f64>()
                .sqrt()
        };
        for (i, (&wi, &vi)) in w.iter().zip(&v).enumerate() {
            let (r, c) = (i / cols, i % cols);
            // (expected W, relative tolerance)
            let (expected, tolerance) = match (r, c) {
                (_, 0 | 1) => (g[c] * vi / NORM_SQUARED_FLOOR.sqrt(), 4.0 * U),
                (0 | 1, _) => (g[c] * vi / norm(c), 4.0 * U + gamma(rows)),
                _ => continue,
            };
            let ratio = if expected == 0.0 {
                if wi == 0.0 {
                    0.0
                } else {
                    f64::INFINITY
                }
            } else {
                relative_difference(wi, expected) / tolerance
            };
            weight_error = max_of([weight_error, ratio]);
        }
    }

    // dL/dV[2, 0] of SDF layer 1 against a central difference.
    let layer = &sdf.layers()[1];
    let [_, cols] = layer.dims();
    let index = 2 * cols;
    let id = layer.v().id;
    let exact = values(layer.v().val().grad(&grads).expect("V has a gradient"))[index];
    let g0 = values(layer.g().expect("weight normalisation").val())[0];
    let step = 0.1 * NORM_SQUARED_FLOOR.sqrt() / g0.abs().max(1e-3);
    let moved = |d: f64| {
        let sdf = edit_params(sdf.clone(), Some(id), |v, _| v[index] += d);
        values(small_loss(&sdf, &app, &device))[0]
    };
    let (plus, minus) = (moved(step), moved(-step));
    let fd = (plus - minus) / (2.0 * step);
    let resolution = 4.0 * U * (plus.abs() + minus.abs()) / (2.0 * step);
    let fd_ok = (fd - exact).abs() <= 0.05 * exact.abs() + resolution && exact != 0.0;

    let pass = loss_value.is_finite() && scan.non_finite == 0 && weight_error <= 1.0 && fd_ok;
    Ok(Observed::new(
        pass,
        format!(
            "loss {loss_value:.4}; {} of {} gradient entries non-finite, max |grad| {:.2e}; \
             floored-column weights to {weight_error:.2} of 4u; dL/dV in the zero column {exact:.4e} \
             vs central difference {fd:.4e} (f32 resolution {resolution:.1e})",
            scan.non_finite, scan.entries, scan.largest
        ),
    ))
}
