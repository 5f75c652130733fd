//! Chamfer distance in the DTU protocol (Aanæs et al. 2016; the evaluation script used by IDR,
//! NeuS and 2DGS):
//! 1. a mesh is sampled at density d: its vertices plus, on each triangle with edge vectors
//!    v₁, v₂ (lengths l₁, l₂, doubled area A₂), a lattice of n₁ × n₂ points
//!    (n_i = ⌊l_i / t⌋, t = d √(l₁ l₂ / A₂)) at the cell centres inside the triangle;
//! 2. the points are thinned to one per d-ball (seeded shuffle, then greedily keep a point and
//!    drop every other point within d of it);
//! 3. accuracy = mean distance from predicted to ground-truth points, completeness = mean
//!    distance from ground truth to prediction, each averaging only the distances below
//!    `max_dist`; overall = their mean.
//!
//! A point that is not finite (NaN or ±∞, e.g. from a broken extraction) makes the distances
//! undefined: the result then has no means and names the point in [`ChamferResult::non_finite`]
//! (a k-d tree holding NaN answers nearest-neighbour queries with plausible wrong distances).
//! An empty set has no means either (nothing to be near; `non_finite` is then `None`); one point is
//! an ordinary set.
//!
//! The density and the cut-off scale with the object: DTU's 0.2 mm and 20 mm are 0.1% and 10%
//! of its objects' bounding radius (≈ 200 mm), so by default d = 10⁻³ r and max_dist = 0.1 r
//! for a reference of bounding radius r ([`ChamferOptions::for_reference`]), d no finer than
//! √(A / 10⁶) for a reference of area A (at most ~10⁶ points); both scale with the object, so
//! the same surface at any world scale scores the same fraction of r.
//!
//! DTU's observation masks and ground-plane cut are not available here: optional culling by
//! the scene's masks plays their part ([`super::mask_culling`]), and for a reference mesh the
//! parts no camera observed can be left out of both sets ([`super::observed`]).

use glam::DVec3;
use rand::seq::SliceRandom;
use rand::SeedableRng;

use super::mask_culling::MaskCulling;
use super::nearest::PointIndex;
use super::observed::ObservedReference;
use crate::mesh::measure::{bounding_sphere, surface_area};
use crate::mesh::TriMesh;

/// The default density d / r and cut-off max_dist / r for a reference of bounding radius r
/// (DTU: 0.2 mm and 20 mm on objects of radius ≈ 200 mm).
pub const DENSITY_PER_RADIUS: f64 = 1e-3;
pub const MAX_DIST_PER_RADIUS: f64 = 0.1;
/// The most points a default density samples a reference with (sampling and thinning take
/// about 2 µs a point here: 10⁶ points ≈ 2–4 s; DTU's 0.1% of r on a closed object of radius r,
/// ≈ 4π · 10⁶ points, took over 5 minutes).
pub const MAX_DEFAULT_POINTS: f64 = 1e6;

/// Settings of the protocol; `Default` is DTU's absolute millimetre values, the commands take
/// [`ChamferOptions::for_reference`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ChamferOptions {
    /// Sampling density d (and thinning radius), world units.
    pub density: f64,
    /// Distances at or above this are left out of the means.
    pub max_dist: f64,
    /// Seed of the thinning shuffle.
    pub seed: u64,
}

impl ChamferOptions {
    /// The settings for `reference` (mesh or point cloud): `density` and `max_dist` where given,
    /// else [`DENSITY_PER_RADIUS`] and [`MAX_DIST_PER_RADIUS`] times its bounding radius r —
    /// the density no finer than √(A / [`MAX_DEFAULT_POINTS`]) for a reference of area A, so
    /// that a default never samples more than about that many points; validated (`what` names
    /// the two flags, or wherever the given values came from: the summary says so). A
    /// reference of radius 0 (one point, or none) has no defaults.
    pub fn for_reference(
        reference: &TriMesh,
        density: Option<f64>,
        max_dist: Option<f64>,
        what: [&str; 2],
    ) -> std::result::Result<ReferenceOptions, String> {
        let radius = bounding_sphere(&reference.positions).radius;
        if (density.is_none() || max_dist.is_none()) && !(radius > 0.0 && radius.is_finite()) {
            return Err(format!(
                "the reference's bounding radius is {radius}: give {} and {} explicitly",
                what[0], what[1]
            ));
        }
        // About area / d² points sample a surface of that area at density d.
        let cap = (surface_area(reference) / MAX_DEFAULT_POINTS).sqrt();
        let (density, density_source) = match density {
            Some(d) => (d, what[0].to_string()),
            None if cap > DENSITY_PER_RADIUS * radius => (
                cap,
                format!(
                    "√(area / {MAX_DEFAULT_POINTS:.0e}): {}% of r would sample ~{:.0e} points",
                    100.0 * DENSITY_PER_RADIUS,
                    MAX_DEFAULT_POINTS * (cap / (DENSITY_PER_RADIUS * radius)).powi(2)
                ),
            ),
            None => (
                DENSITY_PER_RADIUS * radius,
                format!("{}% of r", 100.0 * DENSITY_PER_RADIUS),
            ),
        };
        let (max_dist, max_dist_source) = match max_dist {
            Some(m) => (m, what[1].to_string()),
            None => (
                MAX_DIST_PER_RADIUS * radius,
                format!("{}% of r", 100.0 * MAX_DIST_PER_RADIUS),
            ),
        };
        let options = ChamferOptions {
            density,
            max_dist,
            seed: 0,
        };
        options.validate(what)?;
        let summary = format!(
            "Chamfer: density {density:.4e} ({density_source}), cut-off {max_dist:.4e} ({max_dist_source}); reference bounding radius r = {radius:.4e}"
        );
        Ok(ReferenceOptions {
            options,
            radius,
            summary,
        })
    }

    /// The density and the cut-off must be finite and positive (a density of 0 or NaN would
    /// sample a mesh without end); `what` names them as the user gave them.
    pub fn validate(&self, what: [&str; 2]) -> std::result::Result<(), String> {
        for (name, v) in what.iter().zip([self.density, self.max_dist]) {
            if !(v.is_finite() && v > 0.0) {
                return Err(format!("{name} must be a finite number > 0, got {v}"));
            }
        }
        Ok(())
    }
}

impl Default for ChamferOptions {
    fn default() -> Self {
        ChamferOptions {
            density: 0.2,
            max_dist: 20.0,
            seed: 0,
        }
    }
}

/// The settings of [`ChamferOptions::for_reference`], the reference's bounding radius r (the
/// unit of the percentages reported) and the line that says what was used.
#[derive(Clone, Debug, PartialEq)]
pub struct ReferenceOptions {
    pub options: ChamferOptions,
    pub radius: f64,
    pub summary: String,
}

/// The result, in world units.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct ChamferResult {
    /// Mean prediction → ground-truth distance (below max_dist); `None` if no distance is (or
    /// a point is not finite).
    pub accuracy: Option<f64>,
    /// Mean ground-truth → prediction distance (below max_dist); `None` likewise.
    pub completeness: Option<f64>,
    /// (accuracy + completeness) / 2.
    pub overall: Option<f64>,
    pub predicted_points: usize,
    pub reference_points: usize,
    /// The first point that is not finite, which leaves the means undefined (`None`).
    pub non_finite: Option<NonFinitePoint>,
}

/// One of the two point sets of [`chamfer`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum PointSet {
    Predicted,
    Reference,
}

/// A point with a NaN or infinite coordinate.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct NonFinitePoint {
    pub set: PointSet,
    pub index: usize,
    pub point: DVec3,
}

impl std::fmt::Display for NonFinitePoint {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let set = match self.set {
            PointSet::Predicted => "predicted",
            PointSet::Reference => "reference",
        };
        write!(
            f,
            "{set} point {} is not finite: {}",
            self.index, self.point
        )
    }
}

/// Step 1 of the protocol: vertices and per-triangle lattice samples at density `d`.
pub fn sample_mesh_dtu(mesh: &TriMesh, d: f64) -> Vec<DVec3> {
    let mut points = mesh.positions.clone();
    for f in 0..mesh.faces.len() {
        let [a, b, c] = mesh.triangle(f);
        let (v1, v2) = (b - a, c - a);
        let (l1, l2) = (v1.length(), v2.length());
        let area2 = v1.cross(v2).length();
        if area2 <= 0.0 || !area2.is_finite() {
            continue;
        }
        let t = d * (l1 * l2 / area2).sqrt();
        let (n1, n2) = ((l1 / t).floor(), (l2 / t).floor());
        // Cells of the lattice: (i + ½)/n₁, (j + ½)/n₂ for i ≤ n₁, j ≤ n₂, inside the triangle.
        for i in 0..=(n1 as usize) {
            for j in 0..=(n2 as usize) {
                let s = (i as f64 + 0.5) / n1.max(1e-7);
                let u = (j as f64 + 0.5) / n2.max(1e-7);
                if s + u < 1.0 {
                    points.push(a + s * v1 + u * v2);
                }
            }
        }
    }
    points
}

/// Step 2: one point per `radius`-ball, in a seeded random order.
pub fn thin_points(points: &[DVec3], radius: f64, seed: u64) -> Vec<DVec3> {
    let mut shuffled = points.to_vec();
    shuffled.shuffle(&mut rand::rngs::StdRng::seed_from_u64(seed));
    let Some(index) = PointIndex::new(&shuffled) else {
        return Vec::new();
    };
    let mut keep = vec![true; shuffled.len()];
    for i in 0..shuffled.len() {
        if keep[i] {
            for j in index.within(shuffled[i], radius) {
                keep[j] = false;
            }
            keep[i] = true;
        }
    }
    shuffled
        .into_iter()
        .zip(keep)
        .filter_map(|(p, k)| k.then_some(p))
        .collect()
}

/// Steps 1 and 2 for a mesh; a point cloud (no faces) is used as it is.
pub fn evaluation_points(mesh: &TriMesh, options: &ChamferOptions) -> Vec<DVec3> {
    if mesh.faces.is_empty() {
        return mesh.positions.clone();
    }
    thin_points(
        &sample_mesh_dtu(mesh, options.density),
        options.density,
        options.seed,
    )
}

/// Mean of the distances below `max_dist`; `None` if there are none.
fn inlier_mean(distances: &[f64], max_dist: f64) -> Option<f64> {
    let inliers: Vec<f64> = distances
        .iter()
        .copied()
        .filter(|&d| d < max_dist)
        .collect();
    (!inliers.is_empty()).then(|| inliers.iter().sum::<f64>() / inliers.len() as f64)
}

/// The first point of `points` with a NaN or infinite coordinate.
fn non_finite_point(points: &[DVec3], set: PointSet) -> Option<NonFinitePoint> {
    points
        .iter()
        .position(|p| !p.is_finite())
        .map(|index| NonFinitePoint {
            set,
            index,
            point: points[index],
        })
}

/// Step 3 on two point sets (no means, and [`ChamferResult::non_finite`] set, if a point is not
/// finite).
pub fn chamfer(predicted: &[DVec3], reference: &[DVec3], max_dist: f64) -> ChamferResult {
    let non_finite = non_finite_point(predicted, PointSet::Predicted)
        .or_else(|| non_finite_point(reference, PointSet::Reference));
    if non_finite.is_some() {
        return ChamferResult {
            accuracy: None,
            completeness: None,
            overall: None,
            predicted_points: predicted.len(),
            reference_points: reference.len(),
            non_finite,
        };
    }
    let (pred_index, ref_index) = (PointIndex::new(predicted), PointIndex::new(reference));
    let accuracy = ref_index
        .as_ref()
        .and_then(|r| inlier_mean(&r.nearest_distances(predicted), max_dist));
    let completeness = pred_index
        .as_ref()
        .and_then(|p| inlier_mean(&p.nearest_distances(reference), max_dist));
    ChamferResult {
        accuracy,
        completeness,
        overall: accuracy.zip(completeness).map(|(a, c)| 0.5 * (a + c)),
        predicted_points: predicted.len(),
        reference_points: reference.len(),
        non_finite: None,
    }
}

/// The Chamfer distance of a predicted mesh against reference points, and how many points the
/// prediction gave before culling.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MeshChamfer {
    pub result: ChamferResult,
    /// Points after sampling and thinning, before culling.
    pub sampled: usize,
}

/// What a Chamfer evaluation leaves out of the predicted points: those a scene's masks
/// exclude ([`MaskCulling`]), and with an [`ObservedReference`] those in parts of the scene no
/// camera saw (the caller then passes its observed points as the reference).
#[derive(Clone, Copy, Default)]
pub struct Culling<'a> {
    pub masks: Option<&'a MaskCulling>,
    pub observed: Option<&'a ObservedReference>,
}

/// Steps 1–3 for a predicted mesh against `reference` points (already sampled): the mesh's
/// evaluation points, culled by `culling`, against the reference. The one path of `idr eval`
/// and of the Chamfer column of RUN/eval.csv.
pub fn mesh_chamfer(
    predicted: &TriMesh,
    reference: &[DVec3],
    options: &ChamferOptions,
    culling: Culling,
) -> MeshChamfer {
    let points = evaluation_points(predicted, options);
    let sampled = points.len();
    let points = match culling.masks {
        Some(c) => c.cull(&points),
        None => points,
    };
    // Nearest to a reference point no view observes: in an unobserved part.
    let points = match culling.observed {
        Some(o) => o.cull(&points),
        None => points,
    };
    MeshChamfer {
        result: chamfer(&points, reference, options.max_dist),
        sampled,
    }
}
