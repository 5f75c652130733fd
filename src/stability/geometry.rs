//! Stability cases: geometry at degenerate inputs.
//! - marching cubes on grids whose values sit exactly at the iso level: whole planes of zeros
//!   (an L∞ cube SDF with its faces on grid planes, and a zero-thickness wall of zeros across
//!   it), single zero corners (an L1 octahedron, a sphere of radius 5 or 25 through the
//!   integer points of Pythagorean quadruples, an isolated zero inside a ball) and checkerboards
//!   of +0/−0, on integer grids where every value is exact;
//! - Chamfer distances with an empty prediction, a single point, one point repeated, and points
//!   that are NaN or infinite;
//! - the fractal prior's energy and gradient as the detail scales ℓ → 0: the whole surface
//!   scaled by s down to 1e-300 (E(s) = s^{2−2H} E_n + E_∥ exactly), one edge collapsing
//!   (δ → 0, and δ = 0 exactly), and the gradient against central differences away from the
//!   limit.

use glam::DVec3;
use rand::{Rng, SeedableRng};

use super::{Budget, Case, Observed};
use crate::error::Result;
use crate::eval::chamfer::{chamfer, evaluation_points, ChamferOptions, ChamferResult, PointSet};
use crate::mesh::fractal::{fractal_surface, FractalShape};
use crate::mesh::marching_cubes::{marching_cubes, ScalarGrid};
use crate::mesh::measure::{signed_volume, triangle_area};
use crate::mesh::prior::FractalPrior;
use crate::mesh::subdivision::SemiRegularMesh;
use crate::mesh::topology::{edge_defects, euler_characteristic, face_components};
use crate::mesh::TriMesh;

/// The geometry cases.
pub fn cases() -> Vec<Case> {
    vec![
        Case {
            name: "marching_cubes_zero_planes",
            extreme: "grid values exactly 0 on whole planes: an L∞ cube SDF with its faces on grid planes, and the cube cut by a wall of zeros",
            expected: "no zero-area faces, no NaN vertices, vertices on the level set; one closed manifold of Euler characteristic 2 (the wall, an outside region of zero thickness, leaves no sheet)",
            check: zero_planes,
        },
        Case {
            name: "marching_cubes_zero_corners",
            extreme: "single grid values exactly 0: an L1 octahedron, a sphere through integer points, an isolated zero inside a ball",
            expected: "no zero-area faces, no NaN vertices, vertices on the level set; one closed manifold of Euler characteristic 2 each (the isolated zero, a point of the level set, yields no faces)",
            check: zero_corners,
        },
        Case {
            name: "marching_cubes_signed_zero_checkerboard",
            extreme: "checkerboards of +0 and −0: a whole grid of them, and the cube's and octahedron's zeros with alternating signs",
            expected: "the sign of a zero does not matter: an empty mesh for the grid, and the same meshes as with +0 everywhere",
            check: signed_zeros,
        },
        Case {
            name: "chamfer_degenerate_point_sets",
            extreme: "Chamfer with an empty prediction, a single point, one point repeated 5000×, NaN and ±∞ points (also from a mesh with a NaN vertex)",
            expected: "defined results: no means (None) for an empty set; the closed-form distances for one point; None with the first non-finite point named, never a number",
            check: chamfer_degenerate,
        },
        Case {
            name: "fractal_prior_small_scales",
            extreme: "the fractal prior's energy and gradient with the surface scaled down to 1e-300, an edge collapsing to δ = 1e-8 and to 0",
            expected: "E(s) = s^{2−2H} E_n + E_∥ and s∇E(s) likewise to 1e-9; finite E and ∇E near the collapse, an error naming the vertex at it; ∇E = central differences (1e-6 + their rounding) away from the limit",
            check: prior_small_scales,
        },
    ]
}

/// `f` on the integer points of [−k, k]³ (n = 2k + 1 per axis, unit spacing), x fastest.
fn integer_grid(k: i64, f: impl Fn(DVec3) -> f64) -> Vec<f64> {
    let range = || -k..=k;
    range()
        .flat_map(|z| range().flat_map(move |y| range().map(move |x| (x, y, z))))
        .map(|(x, y, z)| f(DVec3::new(x as f64, y as f64, z as f64)))
        .collect()
}

/// Marching cubes at iso 0 over an [`integer_grid`].
fn extract(k: i64, values: &[f64]) -> TriMesh {
    let n = (2 * k + 1) as usize;
    marching_cubes(
        &ScalarGrid {
            values,
            dims: [n; 3],
            origin: DVec3::splat(-k as f64),
            spacing: DVec3::ONE,
        },
        0.0,
    )
}

/// What is measured on an extracted mesh.
struct MeshCheck {
    faces: usize,
    zero_area: usize,
    non_finite: usize,
    boundary: usize,
    non_manifold: usize,
    euler: i64,
    components: usize,
    volume: f64,
    /// Largest |f| at a vertex.
    off_level: f64,
}

impl MeshCheck {
    fn of(mesh: &TriMesh, f: impl Fn(DVec3) -> f64) -> MeshCheck {
        let (boundary, non_manifold) = edge_defects(mesh);
        MeshCheck {
            faces: mesh.faces.len(),
            zero_area: (0..mesh.faces.len())
                .filter(|&i| {
                    let [a, b, c] = mesh.triangle(i);
                    let area = triangle_area(a, b, c);
                    area.is_nan() || area <= 0.0
                })
                .count(),
            non_finite: mesh.positions.iter().filter(|p| !p.is_finite()).count(),
            boundary,
            non_manifold,
            euler: euler_characteristic(mesh),
            components: face_components(mesh).1,
            volume: signed_volume(mesh),
            off_level: mesh
                .positions
                .iter()
                .map(|&p| f(p).abs())
                .fold(0.0, f64::max),
        }
    }

    /// One closed, outward 2-manifold of genus 0 with good faces and vertices within
    /// `tolerance` of the level set.
    fn is_closed_sphere(&self, tolerance: f64) -> bool {
        self.faces > 0
            && self.zero_area == 0
            && self.non_finite == 0
            && (self.boundary, self.non_manifold) == (0, 0)
            && self.euler == 2
            && self.components == 1
            && self.volume > 0.0
            && self.off_level <= tolerance
    }

    fn show(&self, name: &str) -> String {
        format!(
            "{name}: {} faces, {} zero-area, {} NaN, {} boundary + {} non-manifold edges, χ {}, \
             {} component(s), |f| ≤ {:.1e} at vertices",
            self.faces,
            self.zero_area,
            self.non_finite,
            self.boundary,
            self.non_manifold,
            self.euler,
            self.components,
            self.off_level
        )
    }
}

/// The cube max |p_i| − r (whole planes of zeros) and the same with the wall z = 0 at zero
/// inside it (f = max(|p|∞ − r, −|z|)); crossings are exact for these piecewise-linear
/// functions, so vertices lie on the level set to rounding.
fn zero_planes(budget: Budget) -> Result<Observed> {
    let (k, r) = budget.pick((6, 4.0), (40, 30.0));
    let cube = |p: DVec3| p.abs().max_element() - r;
    let wall = |p: DVec3| cube(p).max(-p.z.abs());
    let checks = [
        (
            "cube",
            MeshCheck::of(&extract(k, &integer_grid(k, cube)), cube),
        ),
        (
            "cube with a zero wall",
            MeshCheck::of(&extract(k, &integer_grid(k, wall)), wall),
        ),
    ];
    let pass = checks.iter().all(|(_, c)| c.is_closed_sphere(1e-12));
    let shown: Vec<String> = checks.iter().map(|(n, c)| c.show(n)).collect();
    Ok(Observed::new(pass, shown.join("; ")))
}

/// The octahedron |x| + |y| + |z| − r (zeros with one to three inside neighbours; exact
/// crossings), the sphere ‖p‖ − R through integer points (R = 5: (3, 4, 0), …; R = 25:
/// (9, 12, 20), …; crossings within h²/(8(R − 1)) of it, h = 1), and a ball of radius R − 1
/// with one zero at its centre.
fn zero_corners(budget: Budget) -> Result<Observed> {
    let (k, radius) = budget.pick((7, 5.0), (28, 25.0));
    let octahedron = |p: DVec3| p.abs().element_sum() - radius;
    let sphere = |p: DVec3| p.length() - radius;
    let ball = |p: DVec3| {
        if p == DVec3::ZERO {
            0.0
        } else {
            p.length() - (radius - 1.0)
        }
    };
    let ball_level = |p: DVec3| p.length() - (radius - 1.0);
    let curvature = 1.0 / (8.0 * (radius - 2.0));
    let checks = [
        (
            "octahedron",
            MeshCheck::of(&extract(k, &integer_grid(k, octahedron)), octahedron),
            1e-12,
        ),
        (
            "sphere",
            MeshCheck::of(&extract(k, &integer_grid(k, sphere)), sphere),
            curvature,
        ),
        (
            "ball with a zero at its centre",
            MeshCheck::of(&extract(k, &integer_grid(k, ball)), ball_level),
            curvature,
        ),
    ];
    let zeros = integer_grid(k, sphere)
        .iter()
        .filter(|&&v| v == 0.0)
        .count();
    let pass = checks.iter().all(|(_, c, t)| c.is_closed_sphere(*t));
    let shown: Vec<String> = checks.iter().map(|(n, c, _)| c.show(n)).collect();
    Ok(Observed::new(
        pass,
        format!(
            "{} (the sphere has {zeros} grid points on it)",
            shown.join("; ")
        ),
    ))
}

/// The two checkerboards of signs: by the parity of x + y + z (alternating between all six
/// neighbours) and of x alone (alternating along the octahedron's faces, where x + y + z is
/// constant).
/// Whether the grid point (x, y, z) gets a −0.
type Parity = fn(i64, i64, i64) -> bool;

const PATTERNS: [(&str, Parity); 2] = [
    ("x + y + z", |x, y, z| (x + y + z).rem_euclid(2) == 1),
    ("x", |x, _, _| x.rem_euclid(2) == 1),
];

/// The [`integer_grid`] of `f` with every zero at a grid point where `odd` holds made −0.
fn with_negative_zeros(k: i64, f: impl Fn(DVec3) -> f64, odd: Parity) -> Vec<f64> {
    integer_grid(k, |p| {
        let v = f(p);
        if v == 0.0 && odd(p.x as i64, p.y as i64, p.z as i64) {
            -0.0
        } else {
            v
        }
    })
}

/// A grid of alternating +0/−0 (all at the level: nothing inside), and the cube and octahedron
/// of the cases above with their zeros' signs in each checkerboard that flips some of them
/// (x + y + z is even all over the octahedron's faces): bit-identical meshes.
fn signed_zeros(budget: Budget) -> Result<Observed> {
    let k = budget.pick(6, 40);
    let r = budget.pick(4.0, 30.0);
    let all_zero = with_negative_zeros(k, |_| 0.0, PATTERNS[0].1);
    let zeros_only = extract(k, &all_zero);
    let cube = |p: DVec3| p.abs().max_element() - r;
    let octahedron = |p: DVec3| p.abs().element_sum() - r;
    let shapes: [(&str, &dyn Fn(DVec3) -> f64); 2] = [("cube", &cube), ("octahedron", &octahedron)];
    let mut same = Vec::new();
    for (name, f) in shapes {
        let plain = extract(k, &integer_grid(k, f));
        for (pattern, odd) in PATTERNS {
            let signed = with_negative_zeros(k, f, odd);
            let negative = signed
                .iter()
                .filter(|v| v.is_sign_negative() && **v == 0.0)
                .count();
            if negative > 0 {
                let equal = plain == extract(k, &signed) && !plain.faces.is_empty();
                same.push((name, pattern, equal, plain.faces.len(), negative));
            }
        }
    }
    let pass = zeros_only.faces.is_empty()
        && zeros_only.positions.is_empty()
        && shapes
            .iter()
            .all(|(name, _)| same.iter().any(|s| s.0 == *name))
        && same.iter().all(|s| s.2);
    let shown: Vec<String> =
        same.iter()
            .map(|(name, pattern, equal, faces, negative)| {
                format!(
                "{name} ({faces} faces) with {negative} zeros −0 by the parity of {pattern}: {}",
                if *equal { "same mesh" } else { "DIFFERENT mesh" }
            )
            })
            .collect();
    Ok(Observed::new(
        pass,
        format!(
            "±0 checkerboard of {} points: {} faces, {} vertices; {}",
            all_zero.len(),
            zeros_only.faces.len(),
            zeros_only.positions.len(),
            shown.join("; ")
        ),
    ))
}

/// Whether `r` has no means and names point `index` of `set` as not finite.
fn names_non_finite(r: &ChamferResult, set: PointSet, index: usize) -> bool {
    r.accuracy.is_none()
        && r.completeness.is_none()
        && r.overall.is_none()
        && r.non_finite
            .is_some_and(|p| p.set == set && p.index == index)
}

/// |a − b| ≤ 1e-12 (1 + |b|) for two defined values.
fn close(a: Option<f64>, b: f64) -> bool {
    a.is_some_and(|a| (a - b).abs() <= 1e-12 * (1.0 + b.abs()))
}

/// Reference points 0.1 apart on the x axis from 0 to 9.9; against it: nothing, one point
/// (distances in closed form), 5000 copies of one point, NaN / ∞ among 100 points (at index
/// 5), a NaN reference point, and the evaluation points of a triangle with a NaN vertex.
fn chamfer_degenerate(budget: Budget) -> Result<Observed> {
    let n = budget.pick(100, 10_000);
    let spacing = 9.9 / (n - 1) as f64;
    let line: Vec<DVec3> = (0..n)
        .map(|i| DVec3::new(i as f64 * spacing, 0.0, 0.0))
        .collect();
    let max_dist = 20.0;
    let mut rows: Vec<(String, bool)> = Vec::new();
    let mut row = |name: &str, r: &ChamferResult, ok: bool| {
        let shown = match r.non_finite {
            Some(p) => format!("None ({p})"),
            None => format!("{:?}", r.overall),
        };
        rows.push((format!("{name}: {shown}"), ok));
    };

    let empty = chamfer(&[], &line, max_dist);
    let ok = empty.accuracy.is_none()
        && empty.completeness.is_none()
        && empty.overall.is_none()
        && empty.non_finite.is_none();
    row("empty", &empty, ok);
    let none = chamfer(&[], &[], max_dist);
    row(
        "both empty",
        &none,
        none.overall.is_none() && none.non_finite.is_none(),
    );

    // One point q = (x₀, y₀, 0) over the line: accuracy = its distance to the nearest line
    // point, completeness = the mean distance of the line points to it.
    let q = DVec3::new(2.0 + 0.5 * spacing, 1.0, 0.0);
    let accuracy = line
        .iter()
        .map(|p| (*p - q).length())
        .fold(f64::INFINITY, f64::min);
    let completeness = line.iter().map(|p| (*p - q).length()).sum::<f64>() / n as f64;
    let single = chamfer(&[q], &line, max_dist);
    let ok = close(single.accuracy, accuracy)
        && close(single.completeness, completeness)
        && close(single.overall, 0.5 * (accuracy + completeness));
    row("one point", &single, ok);
    let repeated = chamfer(&vec![q; 5000], &line, max_dist);
    let ok = close(repeated.accuracy, accuracy) && close(repeated.completeness, completeness);
    row("one point ×5000", &repeated, ok);
    let lone = chamfer(&[q], &[q], max_dist);
    row("one point both", &lone, close(lone.overall, 0.0));

    for (name, bad) in [
        ("NaN", DVec3::new(f64::NAN, 0.0, 0.0)),
        ("+∞", DVec3::splat(f64::INFINITY)),
        ("−∞", DVec3::new(0.0, f64::NEG_INFINITY, 0.0)),
    ] {
        let mut points = line[..100.min(n)].to_vec();
        points[5] = bad;
        let r = chamfer(&points, &line, max_dist);
        row(
            &format!("{name} predicted"),
            &r,
            names_non_finite(&r, PointSet::Predicted, 5),
        );
        let r = chamfer(&line, &points, max_dist);
        row(
            &format!("{name} reference"),
            &r,
            names_non_finite(&r, PointSet::Reference, 5),
        );
    }
    let broken = TriMesh::new(
        vec![DVec3::ZERO, DVec3::X, DVec3::new(0.0, f64::NAN, 0.0)],
        vec![[0, 1, 2]],
    );
    let options = ChamferOptions {
        density: 0.01,
        ..ChamferOptions::default()
    };
    let sampled = evaluation_points(&broken, &options);
    let index = sampled.iter().position(|p| !p.is_finite());
    let r = chamfer(&sampled, &line, max_dist);
    let ok = index.is_some_and(|i| names_non_finite(&r, PointSet::Predicted, i));
    row("mesh with a NaN vertex", &r, ok);

    let pass = rows.iter().all(|r| r.1);
    let shown: Vec<String> = rows
        .iter()
        .map(|(text, ok)| {
            if *ok {
                text.clone()
            } else {
                format!("{text} WRONG")
            }
        })
        .collect();
    Ok(Observed::new(
        pass,
        format!("against {n} points: {}", shown.join("; ")),
    ))
}

/// E and ∇E of `prior`, or the error's message.
fn energy(
    prior: &FractalPrior,
    mesh: &SemiRegularMesh,
    p: &[DVec3],
) -> std::result::Result<(f64, Vec<DVec3>), String> {
    prior
        .energy_and_gradient(mesh, p)
        .map_err(|e| e.to_string())
}

/// The largest |component| of a set of vectors.
fn largest(v: &[DVec3]) -> f64 {
    v.iter().map(|g| g.abs().max_element()).fold(0.0, f64::max)
}

/// The worst |fd − ∂E/∂p| / tolerance over `samples` random components, fd by central
/// differences with step h = 1e-4 × the smallest parent-edge length ℓ. Tolerance: 1e-6 |∂E/∂p|
/// (the truncation error (h/ℓ)²/6 ≤ 2e-9 of it) plus the rounding error of the difference,
/// 2 √n ε E / (2h) for an energy of n positive terms summed in f64 (√n ε E each).
fn finite_difference_ratio(
    prior: &FractalPrior,
    mesh: &SemiRegularMesh,
    p: &[DVec3],
    grad: &[DVec3],
    samples: usize,
    seed: u64,
) -> std::result::Result<f64, String> {
    let ell = mesh
        .levels
        .iter()
        .flat_map(|l| &l.edges)
        .map(|&[a, b]| (p[b as usize] - p[a as usize]).length())
        .fold(f64::INFINITY, f64::min);
    let step = 1e-4 * ell;
    let e = energy(prior, mesh, p)?.0;
    let rounding = (p.len() as f64).sqrt() * f64::EPSILON * e / step;
    let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
    let mut worst = 0.0f64;
    for _ in 0..samples {
        let v = rng.random_range(0..p.len());
        let axis = rng.random_range(0..3);
        let moved = |d: f64| -> std::result::Result<f64, String> {
            let mut q = p.to_vec();
            q[v][axis] += d;
            Ok(energy(prior, mesh, &q)?.0)
        };
        let fd = (moved(step)? - moved(-step)?) / (2.0 * step);
        let g = grad[v][axis];
        worst = worst.max((fd - g).abs() / (1e-6 * g.abs() + rounding));
    }
    Ok(worst)
}

/// An asteroid sampled from the prior (H = 0.7, σ = 0.1, τ = 0.2), scaled by s: with E_n the
/// normal part (τ = 0) and E_∥ = E − E_n, the terms scale as E(s) = s^{2−2H} E_n(1) + E_∥(1)
/// and s ∇E(s) = s^{2−2H} ∇E_n(1) + ∇E_∥(1); root vertex 1 moved onto vertex 0 as
/// p₁ ← p₀ + δ (p₁ − p₀): finite at δ = 1e-2 … 1e-8, an error at δ = 0; central differences at
/// s = 1 and at δ = 1e-2.
fn prior_small_scales(budget: Budget) -> Result<Observed> {
    let prior = FractalPrior {
        hurst: 0.7,
        sigma: 0.1,
        tau: 0.2,
    };
    let normal_only = FractalPrior { tau: 0.0, ..prior };
    let (mesh, p) = fractal_surface(FractalShape::Asteroid, &prior, budget.pick(3, 5), 1);
    let samples = budget.pick(12, 60);
    let run = || -> std::result::Result<(bool, String), String> {
        let (e1, g1) = energy(&prior, &mesh, &p)?;
        let (en, gn) = energy(&normal_only, &mesh, &p)?;
        let g_scale = largest(&g1);
        let (mut worst_e, mut worst_g) = (0.0f64, 0.0f64);
        let scales = [1.0, 1e-3, 1e-50, 1e-100, 1e-150, 1e-200, 1e-250, 1e-300];
        for &s in &scales {
            let q: Vec<DVec3> = p.iter().map(|x| *x * s).collect();
            let (e, g) = energy(&prior, &mesh, &q).map_err(|e| format!("s = {s:e}: {e}"))?;
            let k = s.powf(2.0 - 2.0 * prior.hurst);
            let expected = k * en + (e1 - en);
            worst_e = worst_e.max((e - expected).abs() / expected.abs());
            for ((gs, g1), gn) in g.iter().zip(&g1).zip(&gn) {
                let expected = k * *gn + (*g1 - *gn);
                worst_g = worst_g.max((*gs * s - expected).abs().max_element() / g_scale);
            }
        }
        let fd_unit = finite_difference_ratio(&prior, &mesh, &p, &g1, samples, 2)?;
        let collapse = |delta: f64| {
            let mut q = p.clone();
            q[1] = q[0] + delta * (q[1] - q[0]);
            (energy(&prior, &mesh, &q), q)
        };
        let mut near = Vec::new();
        for delta in [1e-2, 1e-4, 1e-8] {
            let (e, _) = collapse(delta);
            let (e, g) = e.map_err(|e| format!("δ = {delta:e}: {e}"))?;
            near.push((delta, e, largest(&g)));
        }
        let (at_1e2, q) = collapse(1e-2);
        let g_near = at_1e2?.1;
        let fd_near = finite_difference_ratio(&prior, &mesh, &q, &g_near, samples, 3)?;
        let (at_zero, _) = collapse(0.0);
        let collapse_error = at_zero.err();
        let finite = near.iter().all(|(_, e, g)| e.is_finite() && g.is_finite());
        let pass = worst_e <= 1e-9
            && worst_g <= 1e-9
            && fd_unit <= 1.0
            && fd_near <= 1.0
            && finite
            && collapse_error.is_some();
        let near_text: Vec<String> = near
            .iter()
            .map(|(d, e, g)| format!("δ = {d:e}: E {e:.2e}, max |∇E| {g:.1e}"))
            .collect();
        Ok((
            pass,
            format!(
                "{} vertices, s from 1 to 1e-300: E(s) to {worst_e:.1e} of the closed form, s∇E(s) \
                 to {worst_g:.1e} (of max |∇E|); central differences (worst / tolerance): {fd_unit:.2} \
                 at s = 1, {fd_near:.2} at δ = 1e-2; {}; δ = 0: {}",
                p.len(),
                near_text.join(", "),
                collapse_error.unwrap_or_else(|| "no error".into())
            ),
        ))
    };
    let (pass, text) = run().unwrap_or_else(|e| (false, format!("unexpected error: {e}")));
    Ok(Observed::new(pass, text))
}
