//! Stability cases: the sphere tracer and IDR's differentiable intersection (`src/trace`), on
//! exact SDFs whose intersections are known in closed form — rays grazing a silhouette
//! (∇f · v → 0), sheets thinner than the tracer's sampling resolution, rays that start inside
//! the surface, surfaces outside the bounding sphere, rays tangent to it, NaN and ±∞ values —
//! and on IDR's SDF network, for the derivative of x̂ with respect to its parameters.
//!
//! The tracer's stated resolution, which the cases hold it to (Δ = chord/(n_steps − 1), the
//! spacing of IDR's even samples; f an exact distance):
//! - every hit has |f| ≤ sdf_threshold (a ray starting inside: a hit at its start, f < 0);
//! - a ray that stays farther than the threshold from the surface misses, reporting f within
//!   IDR's sampling of its minimum: f_min ≤ f ≤ f_min + (Δ/2)²/(2ρ) near a ball of radius ρ
//!   (f ≈ f_min + s²/(2ρ) at a distance s along the ray from the closest approach);
//! - a ray whose first crossing of the solid is at least Δ long is hit at that crossing (a
//!   step of at most max(f, Δ) cannot pass it); shorter crossings may be missed, as by IDR's
//!   sampler.

use burn::module::ParamId;
use burn::tensor::{Gradients, Tensor};
use glam::DVec3;
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};

use super::{harness, Budget, Case, Observed};
use crate::config::RayTracerConfig;
use crate::error::{Error, Result};
use crate::field::inference::SdfInference;
use crate::field::model::IdrModel;
use crate::field::params::edit_params;
use crate::field::sdf::SdfNetwork;
use crate::field::tensor::{point_values, tensor_from};
use crate::synth_sdf::AnalyticShape;
use crate::trace::intersection::differentiable_points;
use crate::trace::ray_points::ray_points;
use crate::trace::sphere_tracing::{
    line_sphere_crossings, sphere_chord, trace_rays, trace_surface, Trace,
};

/// The trace cases.
pub fn cases() -> Vec<Case> {
    vec![
        Case {
            name: "trace_grazing_silhouette",
            extreme: "rays passing 1e-8…1e-2 inside or outside a sphere's and a torus's silhouette",
            expected: "outside by more than the threshold: a miss with f at IDR's sampling of its \
                       minimum; crossing the solid over ≥ Δ = chord/99: a hit at the first \
                       crossing; every hit |f| ≤ threshold",
            check: grazing_silhouette,
        },
        Case {
            name: "trace_grazing_gradient",
            extreme: "∇f·v from 0.5 down to 1e-7 at a sphere's silhouette, through the \
                      differentiable intersection x̂",
            expected: "x̂ and ∂x̂/∂f finite, |∂t/∂f| ≤ 1/guard (the guard's count); where |∇f·v| \
                       ≥ guard, ∂t/∂f equals the central difference of the exact crossing of \
                       the level set through x₀, to f32 rounding",
            check: grazing_gradient,
        },
        Case {
            name: "trace_grazing_network_gradient",
            extreme: "grazing rays (∇f·v from 0.5 to 1e-5) at the silhouette of IDR's SDF network \
                      (4 × 64, geometric initialisation, f32 as in training)",
            expected: "∂t/∂θ = −(∂f/∂θ)/(∇f·v) finite and at most |∂f/∂θ|/guard; where |∇f·v| ≥ \
                       0.1 it equals the central difference of the re-traced level set",
            check: grazing_network_gradient,
        },
        Case {
            name: "trace_thin_sheet",
            extreme: "slabs 1e-3, 1e-6 and 0 thick (Δ ≈ 0.02), incidence |v·n| from 1 to 1e-4",
            expected: "crossings ≥ Δ hit at the front face, thinner ones hit or missed (counted), \
                       every hit |f| ≤ threshold, nothing non-finite",
            check: thin_sheet,
        },
        Case {
            name: "trace_starts_inside",
            extreme: "ray origins inside the surface; a surface enclosing the bounding sphere",
            expected: "a hit at the ray's start in the sphere (IDR's convention), the mask-loss \
                       point inside the chord, x̂ finite with |∂t/∂f| ≤ 1/guard",
            check: starts_inside,
        },
        Case {
            name: "trace_surface_outside_sphere",
            extreme: "walls and a shell 1e-3…0.5 outside the bounding sphere, rays along the \
                      wall's normal",
            expected: "nothing outside the sphere is hit: hits only on the ball inside (|f| ≤ \
                       threshold), every t within the chord (training's and rendering's tracer)",
            check: surface_outside_sphere,
        },
        Case {
            name: "trace_non_finite_sdf",
            extreme: "f = NaN, +∞ or −∞ everywhere, or in a ball poking out of a sphere",
            expected: "every t finite; a hit at |f| ≤ threshold, at a start with f < 0, or at \
                       the jump of f on the bad ball's boundary (within Δ), never at a NaN; rays \
                       clear of the bad ball traced exactly as without it",
            check: non_finite_sdf,
        },
        Case {
            name: "trace_bounding_sphere_tangent",
            extreme: "rays passing 1 ± 1e-16…1e-2 from the centre of the unit bounding sphere, \
                      cameras 1.5 to 1e3 away",
            expected: "outside: OutsideSphere; inside: the chord to rounding, a wall through it \
                       hit with |f| ≤ threshold, a ball inside missed with f ≥ its distance",
            check: bounding_sphere_tangent,
        },
    ]
}

/// A ball: the sphere of `radius` around `center`, as a surface.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Ball {
    pub center: DVec3,
    pub radius: f64,
}

impl Ball {
    /// The exact signed distance.
    pub fn sdf(&self, x: DVec3) -> f64 {
        (x - self.center).length() - self.radius
    }

    /// The line o + t d (d unit) at its closest to the centre: (t, how far it passes outside the
    /// sphere there, ‖w − (w·d)d‖ − radius with w = o − centre; < 0: through it).
    pub fn closest(&self, o: DVec3, d: DVec3) -> (f64, f64) {
        let w = o - self.center;
        let t = -w.dot(d);
        (t, (w + t * d).length() - self.radius)
    }

    /// How far the line o + t d passes outside the sphere (< 0: through it).
    pub fn margin(&self, o: DVec3, d: DVec3) -> f64 {
        self.closest(o, d).1
    }

    /// Where the line o + t d crosses the sphere, if it does.
    pub fn crossings(&self, o: DVec3, d: DVec3) -> Option<(f64, f64)> {
        line_sphere_crossings(o - self.center, d, self.radius)
    }

    /// The unit direction from `camera` whose line passes `distance` from the centre, turned
    /// from the centre toward `side` (in the plane of centre, camera and `side`).
    pub fn ray_past(&self, camera: DVec3, distance: f64, side: DVec3) -> DVec3 {
        let to_center = self.center - camera;
        let u = to_center.normalize();
        let w = (side - side.dot(u) * u).normalize();
        let sin = distance / to_center.length();
        (u * ((1.0 - sin) * (1.0 + sin)).sqrt() + w * sin).normalize()
    }
}

/// A pointwise SDF as the tracer's batch function.
fn batch(f: impl Fn(DVec3) -> f64) -> impl Fn(&[DVec3]) -> Vec<f64> {
    move |points: &[DVec3]| points.iter().map(|&x| f(x)).collect()
}

/// A uniformly random unit vector.
fn unit(rng: &mut StdRng) -> DVec3 {
    loop {
        let v = DVec3::new(
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
        );
        if (1e-3..=1.0).contains(&v.length_squared()) {
            return v.normalize();
        }
    }
}

/// A uniformly random point of the ball of `radius` at the origin.
fn in_ball(rng: &mut StdRng, radius: f64) -> DVec3 {
    unit(rng) * radius * rng.random_range(0.0f64..1.0).cbrt()
}

/// IDR's sampling resolution along a ray: the spacing Δ of n_steps even samples of its chord.
fn resolution(o: DVec3, d: DVec3, config: &RayTracerConfig) -> Option<f64> {
    sphere_chord(o, d, config.bounding_sphere).map(|(a, b)| (b - a) / (config.n_steps - 1) as f64)
}

/// Values of a tensor.
fn values(t: Tensor<2>) -> Vec<f64> {
    t.into_data()
        .convert::<f64>()
        .try_to_vec()
        .expect("a float tensor")
}

/// The differentiable intersection x̂ (IDR's sample network, as the training step calls it) of
/// rays (o, d) at traced depths `t0`, with f(x₀) = `sdf` as the differentiated leaf and ∇f(x₀)
/// = `gradient`: (x̂ as rows, ∂t/∂f of each ray, from one backward of Σᵢ dᵢ · x̂ᵢ — each x̂ᵢ
/// depends on its own fᵢ only, and dᵢ · dᵢ = 1).
fn intersection_derivative(
    rays: &[(DVec3, DVec3)],
    t0: &[f64],
    sdf: &[f64],
    gradient: &[DVec3],
    guard: f64,
) -> Result<(Vec<f64>, Vec<f64>)> {
    let device = harness::device()?;
    let rows = |v: Vec<DVec3>| tensor_from(point_values(&v), 3, &device);
    let f = tensor_from(sdf.to_vec(), 1, &device).require_grad();
    let dirs = rows(rays.iter().map(|r| r.1).collect());
    let x_hat = differentiable_points(
        f.clone(),
        rows(gradient.to_vec()),
        rows(rays.iter().map(|r| r.0).collect()),
        dirs.clone(),
        tensor_from(t0.to_vec(), 1, &device),
        guard,
    );
    let grads = x_hat.clone().mul(dirs).sum().backward();
    let dt_df = f
        .grad(&grads)
        .ok_or_else(|| Error::Invalid("x̂ does not depend on f".into()))?;
    Ok((values(x_hat), values(dt_df)))
}

/// Rays aimed at a silhouette, each with the balls whose union is the shape along it (the
/// exact truth), and the shape's SDF.
struct Silhouette {
    name: &'static str,
    sdf: Box<dyn Fn(DVec3) -> f64>,
    rays: Vec<(DVec3, DVec3, Vec<Ball>)>,
}

/// ±10^u, u uniform in [−8, −2], the sign alternating with `k`: how far a ray passes outside
/// (+) or inside (−) a silhouette.
fn silhouette_margin(k: usize, rng: &mut StdRng) -> f64 {
    let size = 10f64.powf(rng.random_range(-8.0..-2.0));
    if k.is_multiple_of(2) {
        size
    } else {
        -size
    }
}

/// `n` rays from cameras 1.5–4 away past the silhouette of a sphere of radius 0.5.
fn sphere_silhouette(n: usize, rng: &mut StdRng) -> Silhouette {
    let ball = Ball {
        center: DVec3::ZERO,
        radius: 0.5,
    };
    let rays = (0..n)
        .map(|k| {
            let camera = unit(rng) * rng.random_range(1.5..4.0);
            let d = ball.ray_past(camera, ball.radius + silhouette_margin(k, rng), unit(rng));
            (camera, d, vec![ball])
        })
        .collect();
    Silhouette {
        name: "sphere",
        sdf: Box::new(move |x| ball.sdf(x)),
        rays,
    }
}

/// `n` rays past the tube of the torus (0.45, 0.15) in the xy-plane, in vertical planes through
/// the z axis: in such a plane the torus is the two discs of radius r around ±R e (e the
/// plane's horizontal axis), so along the ray its SDF is that of two balls.
fn torus_silhouette(n: usize, rng: &mut StdRng) -> Silhouette {
    let (major, minor) = (0.45, 0.15);
    let rays = (0..n)
        .map(|k| {
            let phi = rng.random_range(0.0..std::f64::consts::TAU);
            let e = DVec3::new(phi.cos(), phi.sin(), 0.0);
            let camera = loop {
                let c = e * rng.random_range(-2.5..2.5) + DVec3::Z * rng.random_range(-3.0..3.0);
                if c.length() > 1.5 {
                    break c;
                }
            };
            let balls: Vec<Ball> = [major, -major]
                .iter()
                .map(|&s| Ball {
                    center: e * s,
                    radius: minor,
                })
                .collect();
            let side = e * rng.random_range(-1.0..1.0) + DVec3::Z * rng.random_range(-1.0..1.0);
            let d = balls[0].ray_past(camera, minor + silhouette_margin(k, rng), side);
            (camera, d, balls)
        })
        .collect();
    let torus = AnalyticShape::Torus { major, minor };
    Silhouette {
        name: "torus",
        sdf: Box::new(move |x| torus.sdf(x)),
        rays,
    }
}

/// Counts of the silhouette check, by what the truth says of each ray (its first event along
/// the line: entering a ball, or passing one within the threshold): (rays, missed) of those
/// with no event (farther than the threshold from the surface), (rays, hit) of those whose
/// first event is a crossing at least Δ long, (rays, hit) of the rest (within the resolution).
#[derive(Default)]
struct SilhouetteTally {
    far: (usize, usize),
    crossing: (usize, usize),
    near: (usize, usize),
    max_hit_f: f64,
    /// The largest f − f_min of a miss, as a fraction of the resolution's bound.
    max_excess: f64,
    /// The largest |t − t_entry| of a hit whose first event is a crossing ≥ Δ.
    max_t_error: f64,
    failed: usize,
    first_failure: Option<String>,
}

impl SilhouetteTally {
    /// Checks one ray's trace against the truth (module doc), `f` the shape's SDF: a hit has
    /// |f| ≤ threshold and is not past the middle of the first crossing ≥ Δ; a miss reports f
    /// at its t, at least f's minimum along the ray, within the resolution's bound of it when
    /// that is above the threshold, and only if no crossing is ≥ Δ.
    fn check(
        &mut self,
        (o, d, balls): &(DVec3, DVec3, Vec<Ball>),
        trace: Trace,
        f: &dyn Fn(DVec3) -> f64,
        config: &RayTracerConfig,
    ) {
        let (o, d) = (*o, *d);
        let threshold = config.sdf_threshold;
        let delta = resolution(o, d, config).unwrap_or(0.0);
        // The ball passed closest: its margin is f's minimum along the line.
        let closest = balls
            .iter()
            .min_by(|a, b| a.margin(o, d).total_cmp(&b.margin(o, d)))
            .expect("a ball");
        let margin = closest.margin(o, d);
        let first_long = balls
            .iter()
            .filter_map(|b| b.crossings(o, d))
            .filter(|c| c.1 - c.0 >= delta)
            .min_by(|a, b| a.0.total_cmp(&b.0));
        let first_event = balls
            .iter()
            .filter_map(|b| {
                let (t, m) = b.closest(o, d);
                (m <= threshold).then(|| b.crossings(o, d).map_or(t, |c| c.0))
            })
            .fold(f64::INFINITY, f64::min);
        let hit = matches!(trace, Trace::Hit { .. });
        let class = if margin > threshold {
            self.far.1 += usize::from(!hit);
            &mut self.far
        } else if first_long.is_some_and(|c| c.0 <= first_event) {
            self.crossing.1 += usize::from(hit);
            &mut self.crossing
        } else {
            self.near.1 += usize::from(hit);
            &mut self.near
        };
        class.0 += 1;
        let ok = match trace {
            Trace::Hit { t } => {
                let value = f(o + t * d);
                self.max_hit_f = self.max_hit_f.max(value.abs());
                if let Some((t_in, _)) = first_long.filter(|c| c.0 <= first_event) {
                    self.max_t_error = self.max_t_error.max((t - t_in).abs());
                }
                value.abs() <= threshold && first_long.is_none_or(|c| t <= 0.5 * (c.0 + c.1))
            }
            Trace::Miss { t, sdf } => {
                let bound = (0.5 * delta).powi(2) / (2.0 * (closest.radius + margin));
                let far = margin > threshold;
                if far {
                    self.max_excess = self.max_excess.max((sdf - margin) / bound);
                }
                sdf == f(o + t * d)
                    && sdf >= margin.max(0.0) - 1e-12
                    && first_long.is_none()
                    && (!far || sdf - margin <= bound)
            }
            Trace::OutsideSphere => false,
        };
        if !ok {
            self.failed += 1;
            self.first_failure
                .get_or_insert_with(|| format!("{trace:?} at margin {margin:.2e} ({o}, {d})"));
        }
    }
}

fn grazing_silhouette(budget: Budget) -> Result<Observed> {
    let config = RayTracerConfig::default();
    let n = budget.pick(400, 20_000);
    let mut rng = StdRng::seed_from_u64(17);
    let mut pass = true;
    let mut parts = Vec::new();
    for scene in [
        sphere_silhouette(n, &mut rng),
        torus_silhouette(n, &mut rng),
    ] {
        let origins: Vec<DVec3> = scene.rays.iter().map(|r| r.0).collect();
        let dirs: Vec<DVec3> = scene.rays.iter().map(|r| r.1).collect();
        let traces = trace_rays(&batch(&scene.sdf), &origins, &dirs, &config);
        let mut tally = SilhouetteTally::default();
        for (ray, trace) in scene.rays.iter().zip(traces) {
            tally.check(ray, trace, &scene.sdf, &config);
        }
        pass &= tally.failed == 0;
        let t = &tally;
        parts.push(format!(
            "{}: outside by > threshold {}/{} missed (f − f_min ≤ {:.2} of the bound), \
             crossing ≥ Δ {}/{} hit (|t − t_in| ≤ {:.1e}), within the resolution {} of {} hit; \
             max |f(hit)| {:.1e}{}",
            scene.name,
            t.far.1,
            t.far.0,
            t.max_excess,
            t.crossing.1,
            t.crossing.0,
            t.max_t_error,
            t.near.1,
            t.near.0,
            t.max_hit_f,
            t.first_failure.as_ref().map_or(String::new(), |f| format!(
                "; {} failed, e.g. {f}",
                t.failed
            )),
        ));
    }
    Ok(Observed::new(pass, parts.join("; ")))
}

/// u = 2⁻²⁴, the unit roundoff of the f32 tensors of training.
const F32_ROUNDOFF: f64 = f32::EPSILON as f64 / 2.0;

fn grazing_gradient(budget: Budget) -> Result<Observed> {
    let config = RayTracerConfig::default();
    let guard = config.grazing_guard;
    let ball = Ball {
        center: DVec3::ZERO,
        radius: 0.5,
    };
    let n = budget.pick(64, 4000);
    let mut rng = StdRng::seed_from_u64(23);
    // cos θ* = 10^u at the true intersection, u from −7 to log₁₀ 0.5: the line passes
    // r sin θ* = r √((1 − c)(1 + c)) from the centre.
    let top = 0.5f64.log10();
    let rays: Vec<(DVec3, DVec3)> = (0..n)
        .map(|k| {
            let c = 10f64.powf(-7.0 + (top + 7.0) * k as f64 / (n - 1) as f64);
            let camera = unit(&mut rng) * 3.0;
            let distance = ball.radius * ((1.0 - c) * (1.0 + c)).sqrt();
            (camera, ball.ray_past(camera, distance, unit(&mut rng)))
        })
        .collect();
    let (origins, dirs): (Vec<DVec3>, Vec<DVec3>) = rays.iter().copied().unzip();
    let traces = trace_rays(&batch(|x| ball.sdf(x)), &origins, &dirs, &config);
    let (hit_rays, t0): (Vec<(DVec3, DVec3)>, Vec<f64>) = rays
        .iter()
        .zip(&traces)
        .filter_map(|(&ray, trace)| match *trace {
            Trace::Hit { t } => Some((ray, t)),
            _ => None,
        })
        .unzip();
    let x0: Vec<DVec3> = hit_rays
        .iter()
        .zip(&t0)
        .map(|(r, t)| r.0 + t * r.1)
        .collect();
    let residual: Vec<f64> = x0.iter().map(|&x| ball.sdf(x)).collect();
    let normals: Vec<DVec3> = x0.iter().map(|x| x.normalize()).collect();
    let (x_hat, dt_df) = intersection_derivative(&hit_rays, &t0, &residual, &normals, guard)?;
    let finite = x_hat.iter().chain(&dt_df).all(|v| v.is_finite());
    let u = F32_ROUNDOFF;
    let largest = dt_df.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    let bounded = largest <= (1.0 + 4.0 * u) / guard;
    let relative = |a: f64, b: f64| ((a - b) / b).abs();
    let (mut fired, mut compared, mut wrong) = (0, 0, 0);
    let (mut worst_fd, mut worst_bound, mut least_dot) = (0.0f64, 0.0f64, f64::INFINITY);
    // The largest relative difference from the true surface's derivative: (it, |∇f·v|, f(x₀)).
    let mut worst_surface = (0.0f64, 0.0, 0.0);
    for (k, &(o, d)) in hit_rays.iter().enumerate() {
        let dot = normals[k].dot(d);
        let sign = if dot >= 0.0 { 1.0 } else { -1.0 };
        if dot.abs() < guard * (1.0 - 1e-4) {
            // The guard: t = t₀ − (f − f₀)/(sign · guard).
            fired += 1;
            wrong += usize::from(relative(dt_df[k], -sign / guard) > 4.0 * u);
        } else if dot.abs() > guard * (1.0 + 1e-4) {
            // x̂'s derivative is that of the crossing of the level set through x₀ — for f + s
            // the sphere ‖x‖ = ρ − s, ρ = ‖x₀‖ — on x₀'s side of the closest approach: its
            // central difference with h = 10⁻³ (ρ − p) (p the line's distance from the centre)
            // is exact to (h/(ρ − p))²/8 ≈ 10⁻⁷. f32 tensors: ∇f·v to 5u absolute (6
            // roundings), the quotient to 2u.
            compared += 1;
            least_dot = least_dot.min(dot.abs());
            let rho = x0[k].length();
            let h = 1e-3 * (rho - (ball.margin(o, d) + ball.radius));
            let level = |s: f64| {
                let sphere = Ball {
                    center: DVec3::ZERO,
                    radius: rho - s,
                };
                sphere.crossings(o, d).map_or(
                    f64::NAN,
                    |(t_in, t_out)| if dot < 0.0 { t_in } else { t_out },
                )
            };
            let fd = (level(h) - level(-h)) / (2.0 * h);
            let error = relative(dt_df[k], fd);
            let bound = 5.0 * u / dot.abs() + 2.0 * u + 1e-6;
            worst_fd = worst_fd.max(error);
            worst_bound = worst_bound.max(error / bound);
            wrong += usize::from(error.is_nan() || error > bound);
            // The true surface's crossing on that side moves by ∂t*/∂f = ∓r/√(r² − p²) =
            // ∓1/cos θ*: x₀ is |f(x₀)| off it, which changes cos θ by ~|f(x₀)|/(r cos θ*).
            if let Some((t_in, t_out)) = ball.crossings(o, d) {
                let exact = -sign * 2.0 * ball.radius / (t_out - t_in);
                let diff = relative(dt_df[k], exact);
                if diff > worst_surface.0 {
                    worst_surface = (diff, dot.abs(), residual[k]);
                }
            }
        }
    }
    let pass = finite && bounded && wrong == 0 && fired > 0 && compared > 0;
    Ok(Observed::new(
        pass,
        format!(
            "{} rays (cos θ* 1e-7…0.5), {} hits, all finite: {finite}; guard fired on {fired} \
             (|∇f·v| < {guard:.0e}), max |∂t/∂f| {largest:.4e} (1/guard {:.4e}); where inactive \
             ({compared} rays, |∇f·v| down to {least_dot:.2e}) vs the central difference of the \
             level set through x₀: max rel. error {worst_fd:.1e} ({worst_bound:.2} of the f32 \
             bound); {wrong} wrong; vs the true surface's ∓1/cos θ*: max rel. diff {:.1e} \
             (at |∇f·v| {:.1e}, f(x₀) = {:.1e})",
            rays.len(),
            hit_rays.len(),
            1.0 / guard,
            worst_surface.0,
            worst_surface.1,
            worst_surface.2,
        ),
    ))
}

/// The parameters of the network gradient case, (id, ∂/∂θ of each entry in `grads`): the
/// output layer's bias (∂f/∂b₀ = 1), the first layer's V, the third layer's gains.
fn parameter_derivatives(net: &SdfNetwork, grads: &Gradients) -> Result<Vec<(ParamId, Vec<f64>)>> {
    let missing = || Error::Invalid("a parameter of the SDF network has no gradient".into());
    let flat = |t: Tensor<1>| values(t.unsqueeze_dim::<2>(0));
    let layers = net.layers();
    let bias = layers[layers.len() - 1].b();
    let gains = layers[2].g().ok_or_else(missing)?;
    Ok(vec![
        (bias.id, flat(bias.val().grad(grads).ok_or_else(missing)?)),
        (
            layers[0].v().id,
            values(layers[0].v().val().grad(grads).ok_or_else(missing)?),
        ),
        (gains.id, flat(gains.val().grad(grads).ok_or_else(missing)?)),
    ])
}

/// The t within `width` of `t0` where `inference`'s f along the ray equals `level`, by
/// bisection (None without a sign change there).
fn level_crossing(
    inference: &SdfInference,
    (o, d): (DVec3, DVec3),
    t0: f64,
    level: f64,
    width: f64,
) -> Option<f64> {
    let g = |t: f64| inference.sdf(&[o + t * d])[0] - level;
    let (mut a, mut b) = (t0 - width, t0 + width);
    let below = g(a) < 0.0;
    if below == (g(b) < 0.0) {
        return None;
    }
    for _ in 0..60 {
        let m = 0.5 * (a + b);
        if (g(m) < 0.0) == below {
            a = m;
        } else {
            b = m;
        }
    }
    Some(0.5 * (a + b))
}

fn grazing_network_gradient(budget: Budget) -> Result<Observed> {
    let device = harness::device()?;
    let config = harness::small_config(1);
    let model = IdrModel::new(&config, &device);
    let net = &model.sdf;
    let inference = SdfInference::from_network(net);
    let tracer = &config.ray_tracer;
    let guard = tracer.grazing_guard;
    let n = budget.pick(24, 240);
    let mut rng = StdRng::seed_from_u64(43);
    let sdf = |p: &[DVec3]| inference.sdf(p);
    // Points x_s of the network's surface (f ≈ ‖x‖ − 0.6 at the start) traced along radial
    // rays, and rays entering it there at cos θ = 10^u to its normal n, u from −5 to
    // log₁₀ 0.5: v = −cos θ n + sin θ w (w ⊥ n) from x_s − 3v (x_s is where the ray enters
    // the convex surface).
    let radial: Vec<DVec3> = (0..n).map(|_| unit(&mut rng)).collect();
    let cameras: Vec<DVec3> = radial.iter().map(|&e| 3.0 * e).collect();
    let inward: Vec<DVec3> = radial.iter().map(|&e| -e).collect();
    let top = 0.5f64.log10();
    let mut rays = Vec::with_capacity(n);
    for (k, (trace, &e)) in trace_rays(&sdf, &cameras, &inward, tracer)
        .iter()
        .zip(&radial)
        .enumerate()
    {
        let Trace::Hit { t } = *trace else {
            return Err(Error::Invalid(format!(
                "the radial ray {e} misses the network"
            )));
        };
        let surface = 3.0 * e - t * e;
        let gradient = inference.evaluate(&[surface], false, true).gradient[0];
        let normal = DVec3::from(gradient.map(f64::from)).normalize();
        let c = 10f64.powf(-5.0 + (top + 5.0) * k as f64 / (n - 1) as f64);
        let w = unit(&mut rng);
        let w = (w - w.dot(normal) * normal).normalize();
        let v = -normal * c + w * ((1.0 - c) * (1.0 + c)).sqrt();
        rays.push((surface - 3.0 * v, v));
    }
    let (origins, dirs): (Vec<DVec3>, Vec<DVec3>) = rays.iter().copied().unzip();
    let traces = trace_rays(&sdf, &origins, &dirs, tracer);
    let rows = |v: DVec3| tensor_from(point_values(&[v]), 3, &device);
    let radius = config.sdf.init_radius;
    let (mut hits, mut fired, mut compared, mut wrong, mut unbounded) = (0, 0, 0, 0, 0);
    let (mut finite, mut worst_ratio, mut worst_fd, mut worst_bound, mut least_dot) =
        (true, 0.0f64, 0.0f64, 0.0f64, f64::INFINITY);
    for (&(o, d), trace) in rays.iter().zip(&traces) {
        let Trace::Hit { t: t0 } = *trace else {
            continue;
        };
        hits += 1;
        // As the training step: f(x₀; θ) from the network, ∇f(x₀) from its f32 copy.
        let x0 = o + t0 * d;
        let at_x0 = inference.evaluate(&[x0], false, true);
        let gradient = DVec3::from(at_x0.gradient[0].map(f64::from));
        let level = f64::from(at_x0.sdf[0]);
        let dot = gradient.dot(d);
        let x_hat = differentiable_points(
            net.forward(rows(x0)).sdf,
            rows(gradient),
            rows(o),
            rows(d),
            tensor_from(vec![t0], 1, &device),
            guard,
        );
        let dt = parameter_derivatives(net, &x_hat.mul(rows(d)).sum().backward())?;
        let df = parameter_derivatives(net, &net.forward(rows(x0)).sdf.sum().backward())?;
        fired += usize::from(dot.abs() < guard);
        for ((id, dt), (_, df)) in dt.iter().zip(&df) {
            finite &= dt.iter().all(|v| v.is_finite());
            // |∂t/∂θ| = |∂f/∂θ| / max(|∇f·v|, guard), to the f32 rounding of the two backward
            // passes: ~u relative to the parameter's largest entry (sums of terms of that size).
            let largest = df.iter().fold(0.0f64, |m, v| m.max(v.abs()));
            for (&dt_k, &df_k) in dt.iter().zip(df) {
                let slack = 16.0 * F32_ROUNDOFF * largest;
                if df_k.abs() >= 1e-3 * largest {
                    worst_ratio = worst_ratio.max(dt_k.abs() * guard / df_k.abs());
                }
                unbounded += usize::from(dt_k.abs() * guard > df_k.abs() + slack);
            }
            if dot.abs() < 0.1 {
                continue;
            }
            // The entry f depends on most, moved so that f moves by Δf = min(10⁻³,
            // r (∇f·v)²/50) — the crossing by Δf/|∇f·v|, a fiftieth of the way to where the
            // ray would leave the level set (r = 0.6, the curvature radius) — and by 2Δf: the
            // central difference at Δf against ∂t/∂θ, within the change from 2Δf to Δf (its
            // truncation error, O(Δf²), falls 4× from one to the other) and f32 rounding: each
            // crossing is where f − f₀ changes sign under f's rounding, ≲ 8 ulps of the terms
            // it sums (of size r, the output bias), a relative 16u r/Δf on the difference.
            compared += 1;
            least_dot = least_dot.min(dot.abs());
            let index = (0..df.len())
                .max_by(|&a, &b| df[a].abs().total_cmp(&df[b].abs()))
                .expect("a parameter has entries");
            let delta_f = 1e-3f64.min(radius * dot * dot / 50.0);
            let central = |scale: f64| {
                let h = scale * delta_f / df[index].abs();
                let width = 3.0 * scale * delta_f / dot.abs();
                let crossing = |step: f64| {
                    let net = edit_params(net.clone(), Some(*id), |v, _| v[index] += step);
                    level_crossing(&SdfInference::from_network(&net), (o, d), t0, level, width)
                };
                match (crossing(h), crossing(-h)) {
                    (Some(a), Some(b)) => (a - b) / (2.0 * h),
                    _ => f64::NAN,
                }
            };
            let (fd, coarse) = (central(1.0), central(2.0));
            let error = ((dt[index] - fd) / fd).abs();
            worst_fd = worst_fd.max(error);
            let bound = ((coarse - fd) / fd).abs() + 16.0 * F32_ROUNDOFF * radius / delta_f;
            worst_bound = worst_bound.max(error / bound);
            wrong += usize::from(error.is_nan() || error > bound);
        }
    }
    let pass = finite && unbounded == 0 && wrong == 0 && fired > 0 && compared > 0;
    Ok(Observed::new(
        pass,
        format!(
            "{n} rays (cos θ 1e-5…0.5 where they enter the initial surface), {hits} hits; \
             ∂t/∂θ for the output bias, the first layer's V and the third layer's gains all \
             finite: {finite}; guard fired on {fired} rays; max |∂t/∂θ| · guard/|∂f/∂θ| = \
             {worst_ratio:.4} ({unbounded} entries above 1); {compared} derivatives (the entry f depends on most, |∇f·v| \
             down to {least_dot:.2}) vs the central difference of the re-traced level set: max \
             rel. error {worst_fd:.1e} (at most {worst_bound:.2} of its bound); {wrong} wrong"
        ),
    ))
}

fn thin_sheet(budget: Budget) -> Result<Observed> {
    let config = RayTracerConfig::default();
    let threshold = config.sdf_threshold;
    let n = budget.pick(300, 20_000);
    let mut rng = StdRng::seed_from_u64(29);
    let mut pass = true;
    let mut parts = Vec::new();
    for thickness in [1e-3, 1e-6, 0.0] {
        let normal = unit(&mut rng);
        let offset = rng.random_range(-0.2..0.2);
        let half = 0.5 * thickness;
        let f = move |x: DVec3| (normal.dot(x) - offset).abs() - half;
        let in_plane = |rng: &mut StdRng| {
            let v = unit(rng);
            (v - v.dot(normal) * normal).normalize()
        };
        // Rays through p on the mid-plane at incidence s = |d · n|, from 3 away on the + side:
        // the mid-plane at t = 3, the front face at t = 3 − half/s.
        let rays: Vec<(DVec3, DVec3, f64)> = (0..n)
            .map(|_| {
                let s = 10f64.powf(rng.random_range(-4.0..0.0));
                let p = normal * offset
                    + in_plane(&mut rng) * 0.6 * rng.random_range(0.0f64..1.0).sqrt();
                let d = -(normal * s + in_plane(&mut rng) * ((1.0 - s) * (1.0 + s)).sqrt());
                (p - 3.0 * d, d, s)
            })
            .collect();
        let origins: Vec<DVec3> = rays.iter().map(|r| r.0).collect();
        let dirs: Vec<DVec3> = rays.iter().map(|r| r.1).collect();
        let traces = trace_rays(&batch(f), &origins, &dirs, &config);
        // (rays, hits) starting inside (a hit at the entry), with a crossing ≥ Δ in the chord
        // (a hit), with a shorter one (either); the largest incidence of a miss.
        let (mut inside, mut long, mut short) = ((0, 0), (0, 0), (0, 0));
        let (mut max_f, mut widest_miss, mut failed) = (0.0f64, None::<f64>, 0);
        for (&(o, d, s), trace) in rays.iter().zip(traces) {
            let Some((a, b)) = sphere_chord(o, d, config.bounding_sphere) else {
                failed += 1;
                continue;
            };
            let delta = (b - a) / (config.n_steps - 1) as f64;
            // The faces (the mid-plane, at t = 3, is inside the sphere).
            let (front, back) = (3.0 - half / s, 3.0 + half / s);
            let starts_inside = thickness > 0.0 && front <= a;
            let must_hit = thickness > 0.0 && back.min(b) - front >= delta;
            let class = if starts_inside {
                &mut inside
            } else if must_hit {
                &mut long
            } else {
                &mut short
            };
            class.0 += 1;
            class.1 += usize::from(matches!(trace, Trace::Hit { .. }));
            let ok = match trace {
                Trace::Hit { t } if starts_inside => t == a,
                Trace::Hit { t } => {
                    let value = f(o + t * d);
                    max_f = max_f.max(value.abs());
                    // Before the mid-plane where the two faces' threshold bands are apart.
                    value.abs() <= threshold && (half <= threshold || t <= 3.0)
                }
                Trace::Miss { t, sdf } => {
                    widest_miss = Some(widest_miss.map_or(s, |w| w.max(s)));
                    !starts_inside && !must_hit && sdf >= 0.0 && sdf == f(o + t * d)
                }
                Trace::OutsideSphere => false,
            };
            failed += usize::from(!ok);
        }
        pass &= failed == 0 && inside.0 == inside.1 && long.0 == long.1;
        let misses = widest_miss.map_or("none missed".into(), |w| {
            format!("misses at |v·n| ≤ {w:.1e}")
        });
        parts.push(if thickness > 0.0 {
            format!(
                "thickness {thickness:.0e}: starting inside {}/{} hit at the entry, crossing ≥ Δ \
                 {}/{} hit, shorter {} of {} hit ({misses}), max \
                 |f(hit)| {max_f:.1e}, {failed} wrong",
                inside.1, inside.0, long.1, long.0, short.1, short.0
            )
        } else {
            format!(
                "thickness 0 (f = |n·x − c| ≥ 0, no inside): {} of {} converged as hits \
                 ({misses}), max |f(hit)| {max_f:.1e}, {failed} wrong",
                short.1, short.0
            )
        });
    }
    Ok(Observed::new(pass, parts.join("; ")))
}

fn starts_inside(budget: Budget) -> Result<Observed> {
    let config = RayTracerConfig::default();
    let guard = config.grazing_guard;
    let n = budget.pick(200, 10_000);
    let mut rng = StdRng::seed_from_u64(31);
    let (small, large) = (
        Ball {
            center: DVec3::ZERO,
            radius: 0.5,
        },
        Ball {
            center: DVec3::ZERO,
            radius: 1.3,
        },
    );
    // Origins inside the small ball, and on its surface (f ~ 1e-17): the chord starts at the
    // origin (t = 0); cameras outside the bounding sphere looking into the large ball, which
    // encloses it: the chord's entry has f = −0.3.
    let inside: Vec<(DVec3, DVec3)> = (0..n)
        .map(|k| {
            let o = if k % 10 == 0 {
                unit(&mut rng) * small.radius
            } else {
                in_ball(&mut rng, small.radius)
            };
            (o, unit(&mut rng))
        })
        .collect();
    let enclosing: Vec<(DVec3, DVec3)> = (0..n)
        .map(|_| {
            let camera = unit(&mut rng) * rng.random_range(1.5..4.0);
            (camera, (in_ball(&mut rng, 0.9) - camera).normalize())
        })
        .collect();
    let mut wrong = 0;
    let mut hits = 0;
    let mut rays_x0 = Vec::new();
    for (ball, rays) in [(small, &inside), (large, &enclosing)] {
        let sdf = batch(|x| ball.sdf(x));
        let (origins, dirs): (Vec<DVec3>, Vec<DVec3>) = rays.iter().copied().unzip();
        let traces = trace_rays(&sdf, &origins, &dirs, &config);
        // The mask-loss point of a hit outside the GT mask: the least f between it and the exit.
        let masked = ray_points(
            &sdf,
            &origins,
            &dirs,
            &vec![false; rays.len()],
            &config,
            None,
        );
        for ((&(o, d), trace), point) in rays.iter().zip(traces).zip(masked) {
            let Some((entry, exit)) = sphere_chord(o, d, config.bounding_sphere) else {
                wrong += 1;
                continue;
            };
            let start = ball.sdf(o + entry * d);
            let deepest_ok = point.hit
                && (entry..=exit).contains(&point.t)
                && ball.sdf(o + point.t * d) <= start;
            if trace == (Trace::Hit { t: entry }) && start < config.sdf_threshold && deepest_ok {
                hits += 1;
                rays_x0.push(((o, d), entry));
            } else {
                wrong += 1;
            }
        }
    }
    // The differentiable intersection there (∇f = x/‖x‖; at f ≠ 0 it is not a surface point).
    let (rays, t0): (Vec<(DVec3, DVec3)>, Vec<f64>) = rays_x0.into_iter().unzip();
    let x0: Vec<DVec3> = rays.iter().zip(&t0).map(|(r, t)| r.0 + t * r.1).collect();
    let residual: Vec<f64> = x0
        .iter()
        .map(|&x| {
            if x.length() < 1.0 - 1e-9 {
                small.sdf(x)
            } else {
                large.sdf(x)
            }
        })
        .collect();
    let normals: Vec<DVec3> = x0.iter().map(|x| x.normalize_or(DVec3::Z)).collect();
    let (x_hat, dt_df) = intersection_derivative(&rays, &t0, &residual, &normals, guard)?;
    let finite = x_hat.iter().chain(&dt_df).all(|v| v.is_finite());
    let largest = dt_df.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    let fired = normals
        .iter()
        .zip(&rays)
        .filter(|(g, r)| g.dot(r.1).abs() < guard)
        .count();
    let bounded = largest <= (1.0 + 4.0 * F32_ROUNDOFF) / guard;
    Ok(Observed::new(
        wrong == 0 && finite && bounded,
        format!(
            "{hits} of {} rays (origins inside or on a ball, or entering a ball that encloses \
             the bounding sphere) hit at their start in the sphere, mask-loss point inside the \
             chord with f ≤ f(start); x̂ finite: {finite}, max |∂t/∂f| {largest:.3e} (guard \
             fired on {fired}); {wrong} wrong",
            2 * n
        ),
    ))
}

fn bounding_sphere_tangent(budget: Budget) -> Result<Observed> {
    let config = RayTracerConfig::default();
    let radius = config.bounding_sphere;
    let threshold = config.sdf_threshold;
    let distances: &[f64] = budget.pick(&[1.5, 3.0, 1e3], &[1.5, 2.0, 3.0, 10.0, 1e2, 1e3, 1e4]);
    let epsilons: Vec<f64> = (1..=8)
        .flat_map(|k| {
            let e = 10f64.powi(-2 * k);
            [e, -e]
        })
        .chain([0.0])
        .collect();
    let inner = Ball {
        center: DVec3::ZERO,
        radius: 0.5,
    };
    let axes = [DVec3::X, DVec3::Y, DVec3::Z];
    let (mut rays, mut entered, mut worst_ulps, mut wrong) = (0, 0, 0.0f64, 0);
    let mut max_wall_f = 0.0f64;
    for &distance in distances {
        for &epsilon in &epsilons {
            for (i, j, sign) in (0..3)
                .flat_map(|i| (0..3).map(move |j| (i, j)))
                .filter(|(i, j)| i != j)
                .flat_map(|(i, j)| [(i, j, 1.0), (i, j, -1.0)])
            {
                // Axis-aligned, so that the geometry is exact: the line passes b = 1 − ε from
                // the centre (1 − b exact), closest at t = distance, chord distance ∓ √(1 − b²).
                let b = radius * (1.0 - epsilon);
                let d = axes[j] * sign;
                let o = axes[i] * b - d * distance;
                rays += 1;
                let exact = (b < radius).then(|| {
                    let half = ((radius - b) * (radius + b)).sqrt();
                    (distance - half, distance + half)
                });
                let chord = sphere_chord(o, d, radius);
                let ulp = f64::EPSILON * (distance + radius);
                let chord_ok = match (chord, exact) {
                    (Some(c), Some(e)) => {
                        let ulps = (c.0 - e.0).abs().max((c.1 - e.1).abs()) / ulp;
                        worst_ulps = worst_ulps.max(ulps);
                        ulps <= 2.0
                    }
                    (None, None) => true,
                    _ => false,
                };
                entered += usize::from(exact.is_some());
                // A ball inside (missed, f at least the line's distance from it) and a wall
                // through the chord's midpoint, solid beyond it (hit).
                let q = o + distance * d;
                let wall = move |x: DVec3| (q - x).dot(d);
                let ball_trace = trace_rays(&batch(|x| inner.sdf(x)), &[o], &[d], &config)[0];
                let wall_trace = trace_rays(&batch(wall), &[o], &[d], &config)[0];
                let in_chord = |t: f64| chord.is_some_and(|(a, b)| (a..=b).contains(&t));
                let traces_ok = match (exact, ball_trace, wall_trace) {
                    (None, Trace::OutsideSphere, Trace::OutsideSphere) => true,
                    (Some(_), Trace::Miss { t, sdf }, Trace::Hit { t: t_wall }) => {
                        let f_wall = wall(o + t_wall * d);
                        max_wall_f = max_wall_f.max(f_wall.abs());
                        in_chord(t)
                            && sdf == inner.sdf(o + t * d)
                            && sdf >= inner.margin(o, d) - 1e-12
                            && in_chord(t_wall)
                            && f_wall.abs() <= threshold
                    }
                    _ => false,
                };
                wrong += usize::from(!(chord_ok && traces_ok));
            }
        }
    }
    Ok(Observed::new(
        wrong == 0,
        format!(
            "{rays} rays at 1 − b = ±1e-2…±1e-16, 0, cameras {:.1}…{:.0e} away: {entered} \
             entered (exactly those with b < 1), chord ends within {worst_ulps:.1} ulp of the \
             exact ones; the ball inside missed with f ≥ its distance, the wall hit with |f| ≤ \
             {max_wall_f:.1e}; {wrong} wrong",
            distances[0],
            distances[distances.len() - 1],
        ),
    ))
}

fn non_finite_sdf(budget: Budget) -> Result<Observed> {
    let config = RayTracerConfig::default();
    let threshold = config.sdf_threshold;
    let n = budget.pick(200, 10_000);
    let mut rng = StdRng::seed_from_u64(37);
    let rays: Vec<(DVec3, DVec3)> = (0..n)
        .map(|_| {
            let camera = unit(&mut rng) * 3.0;
            (camera, (in_ball(&mut rng, 0.7) - camera).normalize())
        })
        .collect();
    let (origins, dirs): (Vec<DVec3>, Vec<DVec3>) = rays.iter().copied().unzip();
    let sphere = Ball {
        center: DVec3::ZERO,
        radius: 0.5,
    };
    let plain = trace_rays(&batch(|x| sphere.sdf(x)), &origins, &dirs, &config);
    let bad = Ball {
        center: DVec3::new(0.45, 0.0, 0.0),
        radius: 0.2,
    };
    let mut pass = true;
    let mut parts = Vec::new();
    for value in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
        for everywhere in [true, false] {
            let f = move |x: DVec3| {
                if everywhere || bad.sdf(x) < 0.0 {
                    value
                } else {
                    sphere.sdf(x)
                }
            };
            let sdf = batch(f);
            let traces = trace_rays(&sdf, &origins, &dirs, &config);
            let points = ray_points(&sdf, &origins, &dirs, &vec![false; n], &config, None);
            let (mut hits, mut through, mut wrong) = (0, 0, 0);
            for (k, trace) in traces.iter().enumerate() {
                let (o, d) = rays[k];
                let clear = !everywhere && bad.margin(o, d) > 0.0;
                through += usize::from(!everywhere && !clear);
                let entry = sphere_chord(o, d, config.bounding_sphere).map(|c| c.0);
                let ok = match *trace {
                    Trace::Hit { t } => {
                        hits += 1;
                        let x = o + t * d;
                        let value = f(x);
                        let delta = resolution(o, d, &config).unwrap_or(0.0);
                        value.abs() <= threshold
                            || (Some(t) == entry && value < 0.0)
                            || (!everywhere && !value.is_nan() && bad.sdf(x).abs() <= delta)
                    }
                    Trace::Miss { t, .. } => t.is_finite(),
                    Trace::OutsideSphere => false,
                };
                let same = !clear || *trace == plain[k];
                wrong += usize::from(!(ok && same && points[k].t.is_finite()));
            }
            pass &= wrong == 0;
            let name = match (value.is_nan(), value > 0.0) {
                (true, _) => "NaN",
                (false, true) => "+∞",
                (false, false) => "−∞",
            };
            parts.push(if everywhere {
                format!("{name} everywhere: {hits} of {n} hits")
            } else {
                format!(
                    "{name} in a ball: {through} rays through it, {hits} hits in all, the rest as \
                     without it"
                )
            });
            parts
                .last_mut()
                .expect("pushed")
                .push_str(&format!(", {wrong} wrong"));
        }
    }
    Ok(Observed::new(
        pass,
        format!(
            "all t finite (traces and mask-loss points): {}",
            parts.join("; ")
        ),
    ))
}

fn surface_outside_sphere(budget: Budget) -> Result<Observed> {
    let config = RayTracerConfig::default();
    let threshold = config.sdf_threshold;
    let n = budget.pick(200, 10_000);
    let mut rng = StdRng::seed_from_u64(41);
    let ball = Ball {
        center: DVec3::ZERO,
        radius: 0.5,
    };
    let mut pass = true;
    let mut parts = Vec::new();
    for (gap, shell) in [(1e-3, false), (0.05, false), (0.5, false), (0.05, true)] {
        // Solid beyond the plane n·x = 1 + gap, or outside the sphere ‖x‖ = 1 + gap.
        let normal = unit(&mut rng);
        let outside = move |x: DVec3| {
            if shell {
                1.0 + gap - x.length()
            } else {
                1.0 + gap - normal.dot(x)
            }
        };
        // Rays through the ball inside, most within 10^[−6, −1.3] of the wall's normal.
        let rays: Vec<(DVec3, DVec3)> = (0..n)
            .map(|k| {
                let d = if k % 4 == 3 {
                    unit(&mut rng)
                } else {
                    let angle = 10f64.powf(rng.random_range(-6.0..-1.3));
                    let w = unit(&mut rng);
                    let w = (w - w.dot(normal) * normal).normalize();
                    normal * angle.cos() + w * angle.sin()
                };
                (in_ball(&mut rng, ball.radius) - 3.0 * d, d)
            })
            .collect();
        let (origins, dirs): (Vec<DVec3>, Vec<DVec3>) = rays.iter().copied().unzip();
        // Hits without and with the ball, of both tracers.
        let (mut hits, mut wrong) = ([0, 0], 0);
        for with_ball in [false, true] {
            let f = move |x: DVec3| {
                let exterior = outside(x);
                if with_ball {
                    exterior.min(ball.sdf(x))
                } else {
                    exterior
                }
            };
            let sdf = batch(f);
            for traces in [
                trace_rays(&sdf, &origins, &dirs, &config),
                trace_surface(&sdf, &origins, &dirs, &config),
            ] {
                for (&(o, d), trace) in rays.iter().zip(traces) {
                    let chord = sphere_chord(o, d, config.bounding_sphere);
                    let in_chord = |t: f64| chord.is_some_and(|(a, b)| (a..=b).contains(&t));
                    let ok = match trace {
                        Trace::Hit { t } => {
                            hits[usize::from(with_ball)] += 1;
                            with_ball && in_chord(t) && ball.sdf(o + t * d).abs() <= threshold
                        }
                        Trace::Miss { t, .. } => {
                            in_chord(t) && !(with_ball && ball.margin(o, d) < -1e-3)
                        }
                        Trace::OutsideSphere => false,
                    };
                    wrong += usize::from(!ok);
                }
            }
        }
        pass &= wrong == 0;
        parts.push(format!(
            "{} {gap:.0e} outside: {} hits alone, {} with the ball, {wrong} wrong",
            if shell { "shell" } else { "wall" },
            hits[0],
            hits[1]
        ));
    }
    Ok(Observed::new(
        pass,
        format!(
            "{n} rays through a ball of radius 0.5, traced by both tracers against the exterior \
             surface alone and with the ball: {}",
            parts.join("; ")
        ),
    ))
}
