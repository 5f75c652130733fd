//! The occupancy grid (src/trace/occupancy.rs) on analytic SDFs: conservativeness (no cell that
//! holds surface is ever empty — sphere, torus, thin shell, a scaled SDF steeper than a
//! distance with its L), the DDA walk against a brute-force segment–box test, tracing through
//! the grid against tracing without it (same hits and misses), the degenerate grids, and the
//! conservative carving of cells by the masks' visual hull.

mod common;

use common::Rng;
use glam::{DVec2, DVec3};
use idr::config::RayTracerConfig;
use idr::trace::occupancy::{cell_centres, occupancy_grid, Degenerate, OccupancyGrid};
use idr::trace::sphere_tracing::{sphere_chord, trace_rays, trace_with, Trace};

/// A batched SDF.
type Sdf = Box<dyn Fn(&[DVec3]) -> Vec<f64>>;

/// An analytic SDF: its batch function, its Lipschitz bound, and surface points.
struct Shape {
    name: &'static str,
    f: Sdf,
    lipschitz: f64,
    surface: Vec<DVec3>,
}

/// A uniform point of the cube [−a, a]³.
fn in_cube(rng: &mut Rng, a: f64) -> DVec3 {
    DVec3::new(rng.uniform(-a, a), rng.uniform(-a, a), rng.uniform(-a, a))
}

fn unit(rng: &mut Rng) -> DVec3 {
    loop {
        let v = in_cube(rng, 1.0);
        if v.length() > 0.1 && v.length() <= 1.0 {
            return v.normalize();
        }
    }
}

fn shapes() -> Vec<Shape> {
    let mut rng = Rng::new(7);
    let sphere: Vec<DVec3> = (0..4000).map(|_| 0.55 * unit(&mut rng)).collect();
    let (big, small) = (0.5, 0.12);
    let torus: Vec<DVec3> = (0..4000)
        .map(|_| {
            let (u, v) = (
                rng.uniform(0.0, std::f64::consts::TAU),
                rng.uniform(0.0, std::f64::consts::TAU),
            );
            let ring = big + small * v.cos();
            DVec3::new(ring * u.cos(), ring * u.sin(), small * v.sin())
        })
        .collect();
    // A shell 0.01 thick (thinner than a cell): surfaces at 0.49 and 0.51.
    let shell: Vec<DVec3> = (0..4000)
        .map(|k| (if k % 2 == 0 { 0.49 } else { 0.51 }) * unit(&mut rng))
        .collect();
    let scaled: Vec<DVec3> = (0..4000).map(|_| 0.4 * unit(&mut rng)).collect();
    vec![
        Shape {
            name: "sphere",
            f: Box::new(|p: &[DVec3]| p.iter().map(|x| x.length() - 0.55).collect()),
            lipschitz: 1.0,
            surface: sphere,
        },
        Shape {
            name: "torus",
            f: Box::new(move |p: &[DVec3]| {
                p.iter()
                    .map(|x| DVec2::new(DVec2::new(x.x, x.y).length() - big, x.z).length() - small)
                    .collect()
            }),
            lipschitz: 1.0,
            surface: torus,
        },
        Shape {
            name: "thin shell",
            f: Box::new(|p: &[DVec3]| p.iter().map(|x| (x.length() - 0.5).abs() - 0.01).collect()),
            lipschitz: 1.0,
            surface: shell,
        },
        Shape {
            name: "scaled sphere (L = 3)",
            f: Box::new(|p: &[DVec3]| p.iter().map(|x| 3.0 * (x.length() - 0.4)).collect()),
            lipschitz: 3.0,
            surface: scaled,
        },
    ]
}

/// The index of the cell of [−1, 1]³ at resolution `n` that holds `p`.
fn cell_of(p: DVec3, n: usize) -> usize {
    let c = ((p + 1.0) / (2.0 / n as f64)).floor();
    let c = c.clamp(DVec3::ZERO, DVec3::splat((n - 1) as f64));
    (c.z as usize * n + c.y as usize) * n + c.x as usize
}

#[test]
fn no_cell_that_holds_surface_is_marked_empty() {
    for shape in shapes() {
        for n in [8, 17, 64] {
            // No margin: the bound alone must be conservative.
            let grid = OccupancyGrid::build(shape.f.as_ref(), 1.0, n, shape.lipschitz, 0.0, None);
            for p in &shape.surface {
                assert!(
                    grid.is_occupied(cell_of(*p, n)),
                    "{} at {n}³: the cell of surface point {p} is empty",
                    shape.name
                );
            }
            let fraction = grid.occupied_fraction();
            assert!(
                fraction > 0.0 && fraction < 0.75,
                "{} at {n}³: {fraction} occupied",
                shape.name
            );
        }
    }
    // A bound below the true L is not conservative: the check above can fail.
    let steep = &shapes()[3];
    let grid = OccupancyGrid::build(steep.f.as_ref(), 1.0, 64, 1.0, 0.0, None);
    assert!(steep
        .surface
        .iter()
        .any(|p| !grid.is_occupied(cell_of(*p, 64))));
}

/// t-interval of the segment o + t d, t ∈ [t0, t1], inside the box [lo, hi] (slab test).
fn segment_in_box(o: DVec3, d: DVec3, (t0, t1): (f64, f64), lo: DVec3, hi: DVec3) -> (f64, f64) {
    let (mut a, mut b) = (t0, t1);
    for k in 0..3 {
        if d[k] == 0.0 {
            if o[k] < lo[k] || o[k] > hi[k] {
                return (1.0, 0.0);
            }
            continue;
        }
        let (u, v) = ((lo[k] - o[k]) / d[k], (hi[k] - o[k]) / d[k]);
        a = a.max(u.min(v));
        b = b.min(u.max(v));
    }
    (a, b)
}

#[test]
fn the_dda_walk_visits_exactly_the_cells_a_segment_test_finds() {
    let n = 9;
    let grid = OccupancyGrid::from_values(1.0, n, &vec![0.0; n * n * n], 1.0, 0.0, None);
    let h = 2.0 / n as f64;
    let mut rng = Rng::new(11);
    let mut checked = 0;
    for case in 0..300 {
        let target = 0.9 * in_cube(&mut rng, 1.0) / 3f64.sqrt();
        let mut o = 3.0 * unit(&mut rng);
        // Some rays parallel to a coordinate plane or an axis: zero direction components.
        if case % 5 == 0 {
            o.x = target.x;
        }
        if case % 10 == 0 {
            o.y = target.y;
        }
        let d = (target - o).normalize();
        let Some(chord) = sphere_chord(o, d, 1.0) else {
            continue;
        };
        let walk = grid.walk(o, d, chord);
        // Contiguous, in order, covering the chord.
        assert_eq!(walk[0].t_in, chord.0);
        assert!((walk[walk.len() - 1].t_out - chord.1).abs() < 1e-12);
        for w in walk.windows(2) {
            assert_eq!(w[0].t_out, w[1].t_in);
        }
        let eps = 1e-9;
        let mut by_walk: Vec<usize> = walk
            .iter()
            .filter(|c| c.t_out - c.t_in > eps)
            .map(|c| c.cell)
            .collect();
        by_walk.sort();
        let mut by_test = Vec::new();
        for k in 0..n * n * n {
            let c = DVec3::new((k % n) as f64, ((k / n) % n) as f64, (k / (n * n)) as f64);
            let lo = DVec3::splat(-1.0) + h * c;
            let (a, b) = segment_in_box(o, d, chord, lo, lo + h);
            if b - a > eps {
                by_test.push(k);
            }
        }
        assert_eq!(by_walk, by_test, "ray {case}: {o} + t {d}");
        // Each crossing's interval is the segment–box interval.
        for c in walk.iter().filter(|c| c.t_out - c.t_in > eps) {
            let k = c.cell;
            let cell = DVec3::new((k % n) as f64, ((k / n) % n) as f64, (k / (n * n)) as f64);
            let lo = DVec3::splat(-1.0) + h * cell;
            let (a, b) = segment_in_box(o, d, chord, lo, lo + h);
            assert!((a - c.t_in).abs() < 1e-9 && (b - c.t_out).abs() < 1e-9);
        }
        checked += 1;
    }
    assert_eq!(checked, 300, "every ray enters the sphere");
}

fn camera_rays(n: usize, seed: u64) -> (Vec<DVec3>, Vec<DVec3>) {
    let mut rng = Rng::new(seed);
    let mut origins = Vec::new();
    let mut dirs = Vec::new();
    for _ in 0..n {
        let o = 2.5 * unit(&mut rng);
        let target = in_cube(&mut rng, 0.7);
        origins.push(o);
        dirs.push((target - o).normalize());
    }
    (origins, dirs)
}

/// Traces with and without `grid`: the same hits (within `tolerance`) and misses; returns the
/// evaluations per ray (without, with).
fn compare_traces(
    name: &str,
    f: &dyn Fn(&[DVec3]) -> Vec<f64>,
    grid: &OccupancyGrid,
    config: &RayTracerConfig,
    tolerance: f64,
) -> (f64, f64) {
    let (o, d) = camera_rays(400, 13);
    let count = std::cell::Cell::new(0usize);
    let counted = |p: &[DVec3]| {
        count.set(count.get() + p.len());
        f(p)
    };
    let plain = trace_rays(&counted, &o, &d, config);
    let without = count.replace(0) as f64 / o.len() as f64;
    let skipping = trace_with(&counted, &o, &d, config, Some(grid), true);
    let with = count.get() as f64 / o.len() as f64;
    let mut hits = 0;
    for (i, (a, b)) in plain.iter().zip(&skipping).enumerate() {
        match (a, b) {
            (Trace::Hit { t: ta }, Trace::Hit { t: tb }) => {
                assert!(
                    (ta - tb).abs() < tolerance,
                    "{name} ray {i}: hit at {ta} without the grid, {tb} with it"
                );
                hits += 1;
            }
            (Trace::Miss { .. }, Trace::Miss { sdf, .. }) => {
                assert!(*sdf > 0.0, "{name} ray {i}: a miss with minimal f {sdf}");
            }
            (Trace::OutsideSphere, Trace::OutsideSphere) => {}
            _ => panic!("{name} ray {i}: {a:?} without the grid, {b:?} with it"),
        }
    }
    assert!(hits > 50, "{name}: {hits} hits");
    (without, with)
}

#[test]
fn tracing_through_the_grid_finds_the_same_hits_with_fewer_evaluations() {
    let config = RayTracerConfig::default();
    for shape in shapes() {
        let grid = OccupancyGrid::build(shape.f.as_ref(), 1.0, 64, shape.lipschitz, 0.01, None);
        let (without, with) = compare_traces(shape.name, shape.f.as_ref(), &grid, &config, 1e-4);
        assert!(
            with < without,
            "{}: {with} evaluations per ray with the grid, {without} without",
            shape.name
        );
    }
}

/// The training step traces its parts' rays side by side (`train::step`): each ray's loss point
/// is its own, so the points of any split of the batch, put together, are those of one call —
/// with and without the grid, for hits inside and outside the mask and misses.
#[test]
fn ray_points_of_a_split_batch_are_those_of_the_whole() {
    use idr::trace::ray_points::ray_points;
    let config = RayTracerConfig::default();
    let (o, d) = camera_rays(301, 29);
    let mask: Vec<bool> = (0..o.len()).map(|i| i % 3 != 0).collect();
    for shape in shapes() {
        let grid = OccupancyGrid::build(shape.f.as_ref(), 1.0, 32, shape.lipschitz, 0.01, None);
        for occupancy in [None, Some(&grid)] {
            let f = shape.f.as_ref();
            let whole = ray_points(f, &o, &d, &mask, &config, occupancy);
            assert!(whole.iter().any(|p| p.hit) && whole.iter().any(|p| !p.hit));
            for split in [1, 150, 299] {
                let mut parts = ray_points(
                    f,
                    &o[..split],
                    &d[..split],
                    &mask[..split],
                    &config,
                    occupancy,
                );
                parts.extend(ray_points(
                    f,
                    &o[split..],
                    &d[split..],
                    &mask[split..],
                    &config,
                    occupancy,
                ));
                assert!(parts == whole, "{}: split at {split}", shape.name);
            }
        }
    }
}

#[test]
fn degenerate_grids_are_not_used() {
    let sphere = |p: &[DVec3]| -> Vec<f64> { p.iter().map(|x| x.length() - 0.5).collect() };
    let on = RayTracerConfig {
        occupancy: true,
        occupancy_resolution: 16,
        ..RayTracerConfig::default()
    };
    assert!(occupancy_grid(&sphere, &on, None).is_some());
    // Off: no grid.
    assert!(occupancy_grid(&sphere, &RayTracerConfig::default(), None).is_none());
    // Every cell ruled out (as by an empty visual hull): all empty.
    let none = vec![false; 16 * 16 * 16];
    let empty = OccupancyGrid::build(&sphere, 1.0, 16, 1.0, 0.0, Some(&none));
    assert_eq!(empty.degenerate(), Some(Degenerate::Empty));
    assert!(occupancy_grid(&sphere, &on, Some(&none)).is_none());
    // A margin larger than any |f| in the cube: all occupied.
    let wide = RayTracerConfig {
        occupancy_margin: 3.0,
        ..on.clone()
    };
    assert_eq!(
        OccupancyGrid::build(&sphere, 1.0, 16, 1.0, 3.0, None).degenerate(),
        Some(Degenerate::Full)
    );
    assert!(occupancy_grid(&sphere, &wide, None).is_none());
    // NaN at a centre never marks the cell empty.
    let nan = |p: &[DVec3]| -> Vec<f64> { vec![f64::NAN; p.len()] };
    let grid = OccupancyGrid::build(&nan, 1.0, 4, 1.0, 0.0, None);
    assert_eq!(grid.degenerate(), Some(Degenerate::Full));
    assert_eq!(cell_centres(1.0, 4).len(), 64);
}

#[test]
fn rays_that_cross_no_occupied_cell_cost_no_evaluation() {
    let sphere = |p: &[DVec3]| -> Vec<f64> { p.iter().map(|x| x.length() - 0.3).collect() };
    let grid = OccupancyGrid::build(&sphere, 1.0, 32, 1.0, 0.0, None);
    let count = std::cell::Cell::new(0usize);
    let counted = |p: &[DVec3]| {
        count.set(count.get() + p.len());
        sphere(p)
    };
    // Rays passing 0.6 from the centre: far from every occupied cell.
    let origins: Vec<DVec3> = (0..20)
        .map(|k| DVec3::new(-3.0, 0.6, 0.01 * k as f64))
        .collect();
    let dirs = vec![DVec3::X; origins.len()];
    let traces = trace_with(
        &counted,
        &origins,
        &dirs,
        &RayTracerConfig::default(),
        Some(&grid),
        true,
    );
    assert_eq!(count.get(), 0);
    for (trace, o) in traces.iter().zip(&origins) {
        let Trace::Miss { t, sdf } = *trace else {
            panic!("{trace:?}");
        };
        // The grid's estimate: near the closest approach (t = 3), f near 0.6 − 0.3.
        assert!((t - 3.0).abs() < 0.1, "t {t}");
        let exact = (*o + t * DVec3::X).length() - 0.3;
        assert!((sdf - exact).abs() < 2.0 / 32.0, "f {sdf} vs {exact}");
    }
}

#[test]
fn drift_beyond_the_margin_is_seen_and_none_is_seen_without_it() {
    let sphere = |p: &[DVec3]| -> Vec<f64> { p.iter().map(|x| x.length() - 0.5).collect() };
    let grid = OccupancyGrid::build(&sphere, 1.0, 16, 1.0, 0.05, None);
    let mut rng = Rng::new(17);
    let points: Vec<DVec3> = (0..2000).map(|_| in_cube(&mut rng, 1.0)).collect();
    let same = sphere(&points);
    assert!(points.iter().zip(&same).all(|(p, f)| !grid.drifted(*p, *f)));
    // Moved by 0.04 < m: never drifted; by 0.06 > m: seen wherever the bound is tight enough
    // (near the centres), at least somewhere.
    assert!(points
        .iter()
        .zip(&same)
        .all(|(p, f)| !grid.drifted(*p, f + 0.04)));
    assert!(points
        .iter()
        .zip(&same)
        .any(|(p, f)| grid.drifted(*p, f + 0.06)));
    // Points outside the cube and NaN values never count.
    assert!(!grid.drifted(DVec3::splat(1.5), 10.0));
    assert!(!grid.drifted(DVec3::ZERO, f64::NAN));
}

#[test]
fn values_outside_occupied_cells_keep_the_sign_of_f() {
    for shape in shapes() {
        let grid = OccupancyGrid::build(shape.f.as_ref(), 1.0, 16, shape.lipschitz, 0.0, None);
        let mut rng = Rng::new(19);
        let points: Vec<DVec3> = (0..3000).map(|_| in_cube(&mut rng, 1.2)).collect();
        let count = std::cell::Cell::new(0usize);
        let counted = |p: &[DVec3]| {
            count.set(count.get() + p.len());
            (shape.f)(p)
        };
        let values = grid.sdf_where_occupied(&counted, &points);
        let exact = (shape.f)(&points);
        for ((p, v), e) in points.iter().zip(&values).zip(&exact) {
            assert_eq!(v.signum(), e.signum(), "{} at {p}: {v} vs {e}", shape.name);
        }
        assert!(
            count.get() < points.len() / 2,
            "{}: {} evaluated",
            shape.name,
            count.get()
        );
    }
}

#[test]
fn hull_cells_keep_every_cell_of_the_object_and_carve_most_others() {
    use idr::fit::hull::{hull_cells, visual_hull};
    use idr::stability::harness::sphere_scene;
    use idr::synth_sdf::RaycastSettings;
    let (scene, _) = sphere_scene(0.5, &RaycastSettings::default());
    let n = 32;
    let kept = hull_cells(&scene, 1.0, n).unwrap();
    let mut rng = Rng::new(23);
    // Every cell holding a point of the ball (surface or inside) is kept.
    for _ in 0..5000 {
        let p = rng.uniform(0.0, 0.5) * unit(&mut rng);
        assert!(kept[cell_of(p, n)], "the cell of {p} is carved");
    }
    let fraction = kept.iter().filter(|&&k| k).count() as f64 / kept.len() as f64;
    // The ball is 6.5% of the cube; 16 views carve the rest to within a few cells.
    assert!(fraction > 0.065 && fraction < 0.2, "{fraction} kept");
    // The point hull lies in kept cells too.
    let hull = visual_hull(&scene, 1.0, 33).unwrap();
    for v in &hull.mesh.positions {
        let inward = *v * (1.0 - 1e-6);
        assert!(kept[cell_of(inward, n)], "hull vertex {v} in a carved cell");
    }
    let no_masks = idr::data::Scene {
        views: scene
            .views
            .iter()
            .map(|v| idr::data::View {
                mask: None,
                ..v.clone()
            })
            .collect(),
        ..scene.clone()
    };
    let err = hull_cells(&no_masks, 1.0, n).unwrap_err().to_string();
    assert!(err.contains("no mask"), "{err}");
}

#[test]
fn tracing_a_trained_network_through_its_grid_finds_the_same_hits() {
    use common::training::small_config;
    use idr::field::inference::SdfInference;
    use idr::stability::harness::{torus_scene, train_scratch};
    let (scene, _) = torus_scene(16, 64, 48);
    // Trained with the grid on (rebuilt, carved by the hull, the drift check).
    let mut config = small_config(200);
    config.ray_tracer.occupancy = true;
    config.ray_tracer.occupancy_resolution = 32;
    config.ray_tracer.occupancy_refresh_steps = 50;
    let trained = train_scratch(&scene, &config).unwrap();
    assert_eq!(trained.summary.end_step, 200);
    let sdf = SdfInference::from_network(&trained.run.model.sdf);
    let f = |p: &[DVec3]| sdf.sdf(p);
    let rt = &config.ray_tracer;
    let grid = OccupancyGrid::build(
        &f,
        1.0,
        64,
        rt.occupancy_lipschitz,
        rt.occupancy_margin,
        None,
    );
    let (without, with) = compare_traces("trained torus", &f, &grid, rt, 1e-3);
    assert!(
        with < without,
        "{with} evaluations per ray with the grid, {without} without"
    );
}

#[test]
fn a_hull_only_grid_never_drifts_and_traces_the_same_hits() {
    // After a drift, training traces with the visual hull's cells alone
    // (`OccupancyGrid::only_allowed`): its empty cells come from the masks, not from f, so any
    // f — here a network grid built from a ball of the wrong radius — is traced as without a
    // grid wherever its surface lies inside the hull, and no value counts as a drift.
    use idr::fit::hull::hull_cells;
    use idr::stability::harness::sphere_scene;
    use idr::synth_sdf::RaycastSettings;
    let (scene, _) = sphere_scene(0.5, &RaycastSettings::default());
    let n = 32;
    let kept = hull_cells(&scene, 1.0, n).unwrap();
    let stale = |p: &[DVec3]| -> Vec<f64> { p.iter().map(|x| x.length() - 0.2).collect() };
    let ball = |p: &[DVec3]| -> Vec<f64> { p.iter().map(|x| x.length() - 0.5).collect() };
    let hull = OccupancyGrid::build(&stale, 1.0, n, 1.0, 0.0, None).only_allowed(&kept);
    assert!((0..kept.len()).all(|k| hull.is_occupied(k) == kept[k]));
    let mut rng = Rng::new(29);
    for _ in 0..1000 {
        let p = in_cube(&mut rng, 1.0);
        assert!(!hull.drifted(p, 10.0) && !hull.drifted(p, -10.0));
    }
    let (without, with) = compare_traces("ball", &ball, &hull, &RayTracerConfig::default(), 1e-4);
    assert!(
        with < without,
        "{with} evaluations per ray with the hull, {without} without"
    );
}
