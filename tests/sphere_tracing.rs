//! Sphere tracing on analytic SDFs: hits within 1e-4 of the exact intersection (sphere, torus,
//! thin box), the search after the sphere-tracing iterations, misses with their minimal-SDF
//! point, rays starting inside, rays outside the bounding sphere; grazing rays just inside and
//! just outside a silhouette (decided at the tracer's resolution, every hit within the
//! threshold), surfaces outside the bounding sphere, non-finite fields, chords of far cameras.

mod common;

use common::Rng;
use glam::{DVec2, DVec3};
use idr::config::RayTracerConfig;
use idr::stability::trace::Ball;
use idr::trace::sphere_tracing::{sphere_chord, trace_rays, Trace};

fn sphere_sdf(r: f64) -> impl Fn(&[DVec3]) -> Vec<f64> {
    move |p: &[DVec3]| p.iter().map(|x| x.length() - r).collect()
}

fn torus_sdf(big: f64, small: f64) -> impl Fn(&[DVec3]) -> Vec<f64> {
    move |p: &[DVec3]| {
        p.iter()
            .map(|x| DVec2::new(DVec2::new(x.x, x.y).length() - big, x.z).length() - small)
            .collect()
    }
}

fn box_sdf(h: DVec3) -> impl Fn(&[DVec3]) -> Vec<f64> {
    move |p: &[DVec3]| {
        p.iter()
            .map(|x| {
                let q = x.abs() - h;
                q.max(DVec3::ZERO).length() + q.max_element().min(0.0)
            })
            .collect()
    }
}

/// First t where f crosses zero, by fine marching (1e-5) and bisection: the reference.
fn reference_hit(f: &dyn Fn(&[DVec3]) -> Vec<f64>, o: DVec3, d: DVec3, t_max: f64) -> Option<f64> {
    let step = 1e-5;
    let mut t = 0.0;
    let mut prev = f(&[o])[0];
    while t < t_max {
        let next = f(&[o + (t + step) * d])[0];
        if prev > 0.0 && next <= 0.0 {
            let (mut a, mut b) = (t, t + step);
            for _ in 0..60 {
                let m = 0.5 * (a + b);
                if f(&[o + m * d])[0] > 0.0 {
                    a = m;
                } else {
                    b = m;
                }
            }
            return Some(0.5 * (a + b));
        }
        prev = next;
        t += step;
    }
    None
}

/// A batched SDF.
type Sdf = Box<dyn Fn(&[DVec3]) -> Vec<f64>>;

fn rays(n: usize, seed: u64) -> (Vec<DVec3>, Vec<DVec3>) {
    let mut rng = Rng::new(seed);
    let o = DVec3::new(0.3, -0.4, 3.0);
    let dirs = (0..n)
        .map(|_| (DVec3::new(rng.uniform(-0.7, 0.7), rng.uniform(-0.7, 0.7), 0.0) - o).normalize())
        .collect();
    (vec![o; n], dirs)
}

#[test]
fn hits_match_the_exact_intersections() {
    let config = RayTracerConfig::default();
    let shapes: Vec<(&str, Sdf)> = vec![
        ("sphere", Box::new(sphere_sdf(0.5))),
        ("torus", Box::new(torus_sdf(0.45, 0.15))),
        ("thin box", Box::new(box_sdf(DVec3::new(0.5, 0.4, 0.02)))),
    ];
    for (name, f) in &shapes {
        let (o, d) = rays(60, 51);
        let traces = trace_rays(f.as_ref(), &o, &d, &config);
        let (mut hits, mut misses) = (0, 0);
        for i in 0..o.len() {
            let exact = reference_hit(f.as_ref(), o[i], d[i], 6.0);
            match (traces[i], exact) {
                (Trace::Hit { t }, Some(e)) => {
                    assert!((t - e).abs() < 1e-4, "{name} ray {i}: {t} vs {e}");
                    hits += 1;
                }
                (Trace::Miss { sdf, .. }, None) => {
                    assert!(sdf > 0.0);
                    misses += 1;
                }
                (got, want) => panic!("{name} ray {i}: traced {got:?}, reference {want:?}"),
            }
        }
        assert!(
            hits > 5 && misses > 5,
            "{name}: {hits} hits, {misses} misses"
        );
    }
}

#[test]
fn steep_fields_that_make_steps_overshoot_still_give_the_first_crossing() {
    // 2.5 (‖x‖ − r): sphere-tracing steps overshoot the surface by 2.5×.
    let f = |p: &[DVec3]| {
        p.iter()
            .map(|x| 2.5 * (x.length() - 0.5))
            .collect::<Vec<f64>>()
    };
    let (o, d) = rays(40, 53);
    let mut hits = 0;
    for (i, tr) in trace_rays(&f, &o, &d, &RayTracerConfig::default())
        .iter()
        .enumerate()
    {
        match (tr, reference_hit(&f, o[i], d[i], 6.0)) {
            (Trace::Hit { t }, Some(e)) => {
                assert!((t - e).abs() < 1e-4, "ray {i}: {t} vs first crossing {e}");
                hits += 1;
            }
            (Trace::Miss { .. }, None) => {}
            (got, want) => panic!("ray {i}: {got:?} vs {want:?}"),
        }
    }
    assert!(hits > 5);
}

#[test]
fn rays_left_after_the_iterations_are_found_at_the_sampling_resolution() {
    // One sphere-tracing iteration only: the hits come from the search after it (steps of at
    // least 1/99 of what is left of the chord, then the secant method), for a distance and for a
    // field half as steep as one (sphere tracing converges slowly), with fewer evaluations
    // than IDR's 100 samples per ray.
    let config = RayTracerConfig {
        sphere_tracing_iters: 1,
        ..RayTracerConfig::default()
    };
    let evaluations = std::cell::Cell::new(0usize);
    for scale in [1.0, 0.5] {
        let f = |p: &[DVec3]| {
            evaluations.set(evaluations.get() + p.len());
            p.iter()
                .map(|x| scale * (x.length() - 0.5))
                .collect::<Vec<f64>>()
        };
        let (o, d) = rays(30, 52);
        evaluations.set(0);
        let traces = trace_rays(&f, &o, &d, &config);
        let per_ray = evaluations.get() as f64 / o.len() as f64;
        let mut hits = 0;
        for (i, tr) in traces.iter().enumerate() {
            match (tr, reference_hit(&f, o[i], d[i], 6.0)) {
                (Trace::Hit { t }, Some(e)) => {
                    assert!((t - e).abs() < 1e-4, "scale {scale} ray {i}: {t} vs {e}");
                    hits += 1;
                }
                (Trace::Miss { sdf, .. }, None) => assert!(*sdf > 0.0),
                (got, want) => panic!("scale {scale} ray {i}: {got:?} vs {want:?}"),
            }
        }
        assert!(hits > 5, "scale {scale}: {hits} hits");
        eprintln!("scale {scale}: {per_ray:.1} evaluations per ray");
        assert!(
            per_ray < 60.0,
            "scale {scale}: {per_ray} evaluations per ray"
        );
    }
}

#[test]
fn misses_inside_starts_and_outside_rays() {
    let config = RayTracerConfig::default();
    let f = sphere_sdf(0.5);
    let o = DVec3::new(0.0, 0.0, 3.0);
    // A miss: the minimal-SDF sample is near the ray's closest approach to the sphere.
    let d_miss = (DVec3::new(0.7, 0.0, 0.0) - o).normalize();
    // Starting inside the object; and a ray outside the bounding sphere.
    let (o_inside, d_inside) = (DVec3::new(0.1, 0.0, 0.0), DVec3::X);
    let d_out = DVec3::new(1.0, 0.0, 0.0);
    let origins = [o, o_inside, o];
    let dirs = [d_miss, d_inside, d_out];
    let traces = trace_rays(&f, &origins, &dirs, &config);
    match traces[0] {
        Trace::Miss { t, sdf } => {
            let closest = o + t * d_miss;
            assert!(sdf > 0.0 && (closest.length() - 0.5 - sdf).abs() < 1e-9);
            let t_closest = -o.dot(d_miss);
            assert!(
                (t - t_closest).abs() < 0.05,
                "min-SDF sample near the closest approach: {t} vs {t_closest}"
            );
        }
        other => panic!("{other:?}"),
    }
    assert_eq!(traces[1], Trace::Hit { t: 0.0 }, "starts inside");
    assert_eq!(traces[2], Trace::OutsideSphere);
    assert!(traces.iter().all(|t| t.t().is_none_or(f64::is_finite)));
}

#[test]
fn minimal_sdf_search_finds_the_minimum_at_fine_resolution() {
    use idr::trace::sphere_tracing::minimal_sdf_points;
    // Ray k starts at (0, 0, t*_k) along x; f(x) = (x − z)² + 0.1 is (t − t*_k)² + 0.1 along it,
    // minimal at t*_k. The search over [0, 2] must match 100 even samples' resolution.
    let mut rng = Rng::new(5);
    let stars: Vec<f64> = (0..50).map(|_| rng.uniform(0.0, 2.0)).collect();
    let origins: Vec<DVec3> = stars.iter().map(|&s| DVec3::new(0.0, 0.0, s)).collect();
    let dirs = vec![DVec3::X; stars.len()];
    let f = |p: &[DVec3]| -> Vec<f64> { p.iter().map(|x| (x.x - x.z).powi(2) + 0.1).collect() };
    let intervals = vec![vec![(0.0, 2.0)]; stars.len()];
    let found = minimal_sdf_points(&f, &origins, &dirs, &intervals, 100);
    for ((t, v), s) in found.iter().zip(&stars) {
        assert!((t - s).abs() <= 2.0 / 96.0, "t {t} vs t* {s}");
        assert!(*v >= 0.1 && *v - 0.1 < 1e-3, "f {v}");
    }
}

#[test]
fn minimum_refinement_is_exact_on_a_parabola_and_golden_on_a_kink() {
    use idr::trace::sphere_tracing::{refine_minima, MinimumSearch};
    // Ray k from (0, 0, t*_k) along x: f = (t − t*)² + 0.1 (smooth) or |t − t*| + 0.1 (a kink)
    // along it, sampled at t = 0, 0.25, …, 2 (the interval's ends among them).
    let stars = [0.0, 0.37, 0.5, 0.81, 1.3, 1.9];
    let origins: Vec<DVec3> = stars.iter().map(|&s| DVec3::new(0.0, 0.0, s)).collect();
    let ray = |r: usize| (origins[r], DVec3::X);
    let smooth =
        |p: &[DVec3]| -> Vec<f64> { p.iter().map(|x| (x.x - x.z).powi(2) + 0.1).collect() };
    let kink = |p: &[DVec3]| -> Vec<f64> { p.iter().map(|x| (x.x - x.z).abs() + 0.1).collect() };
    let samples = |f: &dyn Fn(&[DVec3]) -> Vec<f64>| -> Vec<Vec<(f64, f64)>> {
        origins
            .iter()
            .map(|&o| {
                let ts: Vec<f64> = (0..=8).map(|k| 0.25 * k as f64).collect();
                let values = f(&ts.iter().map(|&t| o + t * DVec3::X).collect::<Vec<_>>());
                ts.into_iter().zip(values).collect()
            })
            .collect()
    };
    let intervals = vec![(0.0, 2.0); stars.len()];
    let found = refine_minima(
        &smooth,
        ray,
        samples(&smooth),
        &intervals,
        MinimumSearch::Parabolic(2),
    );
    for ((t, v), s) in found.iter().zip(&stars) {
        // A parabolic step lands on the vertex; where the best sample is an end of the
        // interval (t* = 1.9: the sample at 2) a golden step first makes a bracket.
        assert!((t - s).abs() < 1e-9, "t {t} vs t* {s}");
        assert!((v - 0.1).abs() < 1e-12, "f {v}");
    }
    for k in [1, 3, 6] {
        let found = refine_minima(
            &kink,
            ray,
            samples(&kink),
            &intervals,
            MinimumSearch::Golden(k),
        );
        // The bracket of two sample spacings (0.5), narrowed to 0.618^(k−1) of it at least.
        let bound = 0.5 * 0.618f64.powi(k as i32 - 1) + 1e-12;
        for ((t, v), s) in found.iter().zip(&stars) {
            assert!((t - s).abs() <= bound, "{k} steps: t {t} vs t* {s}");
            assert!((v - 0.1 - (t - s).abs()).abs() < 1e-12, "f {v} is f at t");
        }
    }
}

#[test]
fn rays_that_miss_report_the_minimal_sdf_along_the_chord() {
    // Misses of a torus at various distances: the reported f (from the sphere-traced samples and
    // 3 refining ones) against 20 000 even samples of the chord. Enough iterations that the
    // two ends meet (rays that run out of iterations keep IDR's sampler minimum between the
    // ends, which is a different search).
    let f = torus_sdf(0.5, 0.2);
    let config = RayTracerConfig {
        sphere_tracing_iters: 200,
        ..RayTracerConfig::default()
    };
    let mut rng = Rng::new(17);
    let (mut excess, mut idr_total, mut worst) = (Vec::new(), 0.0, 0.0f64);
    for _ in 0..400 {
        let o = rng.vec3(-1.0, 1.0).normalize() * 2.5;
        let d = (rng.vec3(-0.9, 0.9) - o).normalize();
        let Trace::Miss { t, sdf } = trace_rays(&f, &[o], &[d], &config)[0] else {
            continue;
        };
        let (a, b) = sphere_chord(o, d, 1.0).unwrap();
        let dense: Vec<DVec3> = (0..=20_000)
            .map(|k| o + (a + (b - a) * k as f64 / 20_000.0) * d)
            .collect();
        let truth = f(&dense).into_iter().fold(f64::INFINITY, f64::min);
        // IDR's search: the least of 100 even samples of the chord.
        let idr: Vec<DVec3> = (0..100)
            .map(|k| o + (a + (b - a) * k as f64 / 99.0) * d)
            .collect();
        let idr_excess = f(&idr).into_iter().fold(f64::INFINITY, f64::min) - truth;
        assert!((f(&[o + t * d])[0] - sdf).abs() < 1e-12, "sdf is f at t");
        assert!(
            sdf >= truth - 1e-6,
            "found {sdf} below the dense minimum {truth}"
        );
        assert!(
            sdf - truth <= 3.0 * idr_excess + 0.01 * truth + 1e-5,
            "found {sdf}, minimum {truth}, IDR's sampling {}",
            truth + idr_excess
        );
        worst = worst.max(sdf - truth);
        excess.push(sdf - truth);
        idr_total += idr_excess;
    }
    let checked = excess.len();
    assert!(checked > 100, "{checked} misses");
    eprintln!(
        "{checked} misses: mean excess over the minimum {:.2e} (IDR's 100 samples {:.2e}), worst {worst:.2e}",
        excess.iter().sum::<f64>() / checked as f64,
        idr_total / checked as f64
    );
}

/// IDR's sampling resolution of the ray's chord: Δ = (t₁ − t₀)/(n_steps − 1).
fn resolution(o: DVec3, d: DVec3, config: &RayTracerConfig) -> f64 {
    let (a, b) = sphere_chord(o, d, config.bounding_sphere).expect("the ray enters the sphere");
    (b - a) / (config.n_steps - 1) as f64
}

#[test]
fn grazing_rays_just_outside_miss_and_just_inside_hit() {
    // Rays passing a sphere of radius 0.5 at known margins, from cameras in many directions.
    // Outside by more than the threshold: a miss whose f is the minimum along the ray to IDR's
    // sampling (one of 100 even samples within Δ/2 of the closest approach, where
    // f ≈ m + s²/(2(r + m))). Inside by a margin whose crossing 2√(r² − (r − m)²) is at least
    // Δ: a hit at the entry, |f| ≤ threshold.
    let config = RayTracerConfig::default();
    let threshold = config.sdf_threshold;
    let ball = Ball {
        center: DVec3::ZERO,
        radius: 0.5,
    };
    let f = sphere_sdf(ball.radius);
    let mut rng = Rng::new(61);
    let (mut misses, mut hits) = (0, 0);
    for _ in 0..40 {
        let camera = rng.vec3(-1.0, 1.0).normalize() * rng.uniform(1.5, 4.0);
        let side = rng.vec3(-1.0, 1.0);
        for margin in [1.01 * threshold, 2.0 * threshold, 1e-3, 1e-2] {
            let d = ball.ray_past(camera, ball.radius + margin, side);
            let m = ball.margin(camera, d);
            let delta = resolution(camera, d, &config);
            let bound = (0.5 * delta).powi(2) / (2.0 * (ball.radius + m));
            match trace_rays(&f, &[camera], &[d], &config)[0] {
                Trace::Miss { sdf, .. } => {
                    assert!(sdf >= m - 1e-12 && sdf - m <= bound, "margin {m}: f {sdf}");
                    misses += 1;
                }
                other => panic!("outside by {m}: {other:?}"),
            }
        }
        // Crossings of Δ (r − √(r² − Δ²/4) deep), 2Δ, and deeper.
        let delta = resolution(camera, ball.ray_past(camera, ball.radius, side), &config);
        let shallowest = ball.radius - (ball.radius.powi(2) - 0.25 * delta * delta).sqrt();
        for depth in [1.05 * shallowest, 4.0 * shallowest, 1e-2] {
            let d = ball.ray_past(camera, ball.radius - depth, side);
            let (t_in, t_out) = ball.crossings(camera, d).expect("through the ball");
            assert!(t_out - t_in >= resolution(camera, d, &config));
            match trace_rays(&f, &[camera], &[d], &config)[0] {
                Trace::Hit { t } => {
                    let value = f(&[camera + t * d])[0];
                    // Within the threshold band at the entry: |t − t_in| ≲ threshold / cos θ.
                    let cos = (t_out - t_in) / (2.0 * ball.radius);
                    assert!(
                        value.abs() <= threshold && (t - t_in).abs() <= 2.0 * threshold / cos,
                        "inside by {depth}: t {t} vs {t_in}, f {value}"
                    );
                    hits += 1;
                }
                other => panic!("inside by {depth}: {other:?}"),
            }
        }
    }
    assert_eq!((misses, hits), (160, 120));
}

#[test]
fn converged_hits_at_grazing_incidence_are_within_the_threshold() {
    // Rays past the tube of a torus within the threshold (f's minimum along them in (0, 5e-5]:
    // they may converge) or crossing it by less: the front converges where f falls slowly,
    // and the secant step of its last two points is long (up to Δ). That step is kept only
    // where f was evaluated at its end and |f| did not grow (before, 202 of these 4000 rays
    // were hits with |f| up to 5.0e-4, 10× the threshold). In a vertical plane through the z
    // axis the torus is two discs, so the margins are exact.
    let config = RayTracerConfig::default();
    let threshold = config.sdf_threshold;
    let (major, minor) = (0.45, 0.15);
    let f = torus_sdf(major, minor);
    let mut rng = Rng::new(67);
    let (mut origins, mut dirs) = (Vec::new(), Vec::new());
    for k in 0..4000usize {
        let phi = rng.uniform(0.0, std::f64::consts::TAU);
        let e = DVec3::new(phi.cos(), phi.sin(), 0.0);
        let camera = e * rng.uniform(-2.5, 2.5) + DVec3::Z * rng.uniform(1.2, 3.0);
        let tube = Ball {
            center: e * major,
            radius: minor,
        };
        let margin =
            threshold * rng.uniform(-1.0, 1.0) * if k.is_multiple_of(2) { 1.0 } else { 1e-2 };
        let side = e * rng.uniform(-1.0, 1.0) + DVec3::Z * rng.uniform(-1.0, 1.0);
        origins.push(camera);
        dirs.push(tube.ray_past(camera, minor + margin, side));
    }
    let traces = trace_rays(&f, &origins, &dirs, &config);
    let mut hits = 0;
    for ((o, d), trace) in origins.iter().zip(&dirs).zip(&traces) {
        if let Trace::Hit { t } = *trace {
            let value = f(&[*o + t * *d])[0];
            assert!(value.abs() <= threshold, "{o} {d}: hit at f {value}");
            hits += 1;
        }
    }
    assert!(hits > 1000, "{hits} hits");
}

#[test]
fn surfaces_outside_the_bounding_sphere_are_not_hit() {
    // A wall 0.05 beyond the bounding sphere, rays along its normal: the front's first step
    // (f, the distance to the wall) ends on the wall, outside the sphere; it is a miss, its t
    // in the chord, for both tracers.
    let config = RayTracerConfig::default();
    let wall = |p: &[DVec3]| p.iter().map(|x| 1.05 - x.x).collect::<Vec<f64>>();
    let origins: Vec<DVec3> = (0..20)
        .map(|k| DVec3::new(-3.0, 0.03 * k as f64, -0.02 * k as f64))
        .collect();
    let dirs = vec![DVec3::X; origins.len()];
    for traces in [
        trace_rays(&wall, &origins, &dirs, &config),
        idr::trace::sphere_tracing::trace_surface(&wall, &origins, &dirs, &config),
    ] {
        for (o, trace) in origins.iter().zip(traces) {
            let (a, b) = sphere_chord(*o, DVec3::X, 1.0).unwrap();
            match trace {
                Trace::Miss { t, .. } => assert!((a..=b).contains(&t), "{o}: t {t}"),
                other => panic!("{o}: {other:?}"),
            }
        }
    }
}

#[test]
fn infinite_and_nan_values_give_finite_results() {
    // +∞ in a ball poking out of a sphere: a bracket from f = +∞ to f < 0 made regula falsi's
    // guess ∞/∞ = NaN, a hit at t = NaN. NaN in the same ball, and everywhere.
    let config = RayTracerConfig::default();
    let bad = DVec3::new(0.45, 0.0, 0.0);
    let mut rng = Rng::new(71);
    let (origins, dirs): (Vec<DVec3>, Vec<DVec3>) = (0..400)
        .map(|_| {
            let o = rng.vec3(-1.0, 1.0).normalize() * 3.0;
            (o, (rng.vec3(-0.5, 0.5) - o).normalize())
        })
        .unzip();
    for value in [f64::INFINITY, f64::NAN] {
        for everywhere in [false, true] {
            let f = |p: &[DVec3]| {
                p.iter()
                    .map(|x| {
                        if everywhere || (*x - bad).length() < 0.2 {
                            value
                        } else {
                            x.length() - 0.5
                        }
                    })
                    .collect::<Vec<f64>>()
            };
            for (k, trace) in trace_rays(&f, &origins, &dirs, &config).iter().enumerate() {
                let t = trace.t().expect("every ray enters the sphere");
                assert!(t.is_finite(), "{value} ray {k}: {trace:?}");
                if let Trace::Hit { t } = trace {
                    assert!(
                        !f(&[origins[k] + *t * dirs[k]])[0].is_nan(),
                        "a hit at a NaN"
                    );
                }
            }
        }
    }
}

#[test]
fn chords_of_far_cameras_are_exact_to_rounding() {
    // Axis-aligned rays passing b = 1 − ε from the centre of the unit sphere, 10³ away: the
    // chord is 10³ ∓ √((1 − b)(1 + b)) exactly (to rounding). The discriminant
    // (o·d)² − (‖o‖² − 1) cancelled ~10⁻¹⁰: tangent rays were decided by rounding and their
    // ends moved by up to 10⁻¹⁰/half-chord.
    for epsilon in [1e-4, 1e-8, 1e-12, 1e-15, 0.0, -1e-15] {
        let b = 1.0 - epsilon;
        let o = DVec3::new(b, -1e3, 0.0);
        let exact = (b < 1.0).then(|| {
            let half = ((1.0 - b) * (1.0 + b)).sqrt();
            (1e3 - half, 1e3 + half)
        });
        match (sphere_chord(o, DVec3::Y, 1.0), exact) {
            (Some(c), Some(e)) => assert!(
                (c.0 - e.0).abs() <= 2.3e-13 && (c.1 - e.1).abs() <= 2.3e-13,
                "ε {epsilon}: {c:?} vs {e:?}"
            ),
            (None, None) => {}
            (c, e) => panic!("ε {epsilon}: {c:?} vs {e:?}"),
        }
    }
}
