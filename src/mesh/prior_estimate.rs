//! The fractal prior's parameters estimated from a surface: the maximum-likelihood (H, σ) given
//! the normal details d_v of the levels fitted so far, under the prior's own model
//! d_v ~ N(0, σ_{r(v)}² ℓ_v^{2H}) with its normaliser kept (flat priors on H ∈ [H_min, H_max]
//! and on log σ, so this is also their MAP). σ is one number (`r(v)` = the whole surface: the
//! fractal prior) or one per root face (the adaptive model below). The negative log-likelihood is
//!
//!   L(H, σ) = Σ_v [ d_v² / (2 σ_r² ℓ_v^{2H}) + log σ_r + H log ℓ_v ] + const.
//!
//! For fixed H it is minimised in closed form, σ_r²(H) = (1/N_r) Σ_{v ∈ r} d_v² ℓ_v^{−2H}, and
//! what is left is the 1-D profile
//!
//!   L(H) = Σ_r (N_r/2) log σ_r²(H) + H Σ_v log ℓ_v + const,
//!
//! convex in H (each log σ_r²(H) is a log-sum-exp of functions linear in H), minimised by
//! golden-section search. H is only identified when the local scales span a range: with
//! ℓ_max/ℓ_min below [`EstimateSettings::min_scale_ratio`] (one level of a near-regular mesh) H
//! is kept as given and only σ is estimated.
//!
//! The adaptive model ("scale-invariant adaptive Gaussian model" of seed 000): the roughness
//! σ_r is constant over each root face's descendants (the vertices first created inside or on
//! the edges of root face r), H is one for the whole surface. Root faces with fewer than
//! [`EstimateSettings::min_region_details`] details share one pooled σ, so that a region too
//! small to say anything does not get a σ of its two or three details.

use glam::DVec3;

use super::subdivision::SemiRegularMesh;
use super::wavelet::local_frame;

/// Constants of the estimator.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EstimateSettings {
    /// The interval H is searched in.
    pub hurst_range: (f64, f64),
    /// H is estimated only when ℓ_max/ℓ_min of the details used is at least this.
    pub min_scale_ratio: f64,
    /// Roots faces with fewer details than this pool their σ (adaptive model).
    pub min_region_details: usize,
    /// The golden-section search stops when the interval is this narrow.
    pub tolerance: f64,
    /// Smallest σ an estimate gives (details all zero would give σ = 0, log σ = −∞).
    pub min_sigma: f64,
}

impl Default for EstimateSettings {
    fn default() -> Self {
        EstimateSettings {
            hurst_range: (0.01, 0.99),
            min_scale_ratio: 1.5,
            min_region_details: 12,
            tolerance: 1e-6,
            min_sigma: 1e-6,
        }
    }
}

/// The estimated parameters.
#[derive(Clone, Debug, PartialEq)]
pub struct PriorEstimate {
    /// H (the given one when it could not be estimated).
    pub hurst: f64,
    /// Whether H was estimated (the scales spanned enough).
    pub hurst_estimated: bool,
    /// σ of the whole surface (all details pooled) at that H.
    pub sigma: f64,
    /// With regions: σ_r of every region (the pooled σ for regions with too few details).
    pub region_sigma: Option<Vec<f64>>,
    /// Number of details used.
    pub details: usize,
}

/// The normal detail d_v = (p_v − prediction)·n and the local scale ℓ_v of every vertex of
/// levels 1..=`levels`, with the vertex index.
pub fn normal_details(
    mesh: &SemiRegularMesh,
    positions: &[DVec3],
    levels: usize,
) -> Vec<(usize, f64, f64)> {
    let mut out = Vec::new();
    for level in mesh.levels.iter().take(levels) {
        let first = level.first_vertex as usize;
        for i in 0..level.len() {
            let frame = local_frame(level, i, positions);
            if frame.scale > 0.0 && frame.scale.is_finite() {
                let d = (positions[first + i] - level.predict(i, positions)).dot(frame.normal);
                out.push((first + i, d, frame.scale));
            }
        }
    }
    out
}

/// The root face every vertex of `mesh` descends from: the level-j face f is a child of root
/// face f / 4^j (1→4 subdivision appends a face's four children in order), and a new vertex
/// belongs to the first face that creates it (face 4f = (a, ab, ca), 4f + 1 = (ab, b, bc)).
/// Root vertices get the first root face they are a corner of.
pub fn root_face_regions(mesh: &SemiRegularMesh) -> Vec<usize> {
    let mut region = vec![usize::MAX; mesh.vertex_count()];
    for (f, face) in mesh.faces[0].iter().enumerate() {
        for &v in face {
            if region[v as usize] == usize::MAX {
                region[v as usize] = f;
            }
        }
    }
    for j in 0..mesh.depth() {
        let fine = &mesh.faces[j + 1];
        for f in 0..mesh.faces[j].len() {
            let root = f >> (2 * j);
            for v in [fine[4 * f][1], fine[4 * f][2], fine[4 * f + 1][2]] {
                if region[v as usize] == usize::MAX {
                    region[v as usize] = root;
                }
            }
        }
    }
    region
}

/// Σ_k x_k² ℓ_k^{−2H} / N, scaled free of overflow: log of it.
fn log_mean_scaled(group: &[(f64, f64)], h: f64, min_sigma: f64) -> f64 {
    let terms: Vec<f64> = group
        .iter()
        .map(|&(d, log_ell)| 2.0 * d.abs().max(f64::MIN_POSITIVE).ln() - 2.0 * h * log_ell)
        .collect();
    let top = terms.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
    let sum: f64 = terms.iter().map(|t| (t - top).exp()).sum();
    (top + (sum / group.len() as f64).ln()).max(2.0 * min_sigma.ln())
}

/// The estimate from `details` ((vertex, d, ℓ) as [`normal_details`] gives them), with σ per
/// region when `regions` gives every vertex's region (of `count` regions); H kept at
/// `given_hurst` when the scales do not span enough. `None` when there are no details.
pub fn estimate_prior(
    details: &[(usize, f64, f64)],
    regions: Option<(&[usize], usize)>,
    given_hurst: f64,
    settings: &EstimateSettings,
) -> Option<PriorEstimate> {
    if details.is_empty() {
        return None;
    }
    // Groups of (d, log ℓ): one per region with enough details, the rest pooled (last).
    let mut groups: Vec<Vec<(f64, f64)>> = match regions {
        Some((_, count)) => vec![Vec::new(); count + 1],
        None => vec![Vec::new()],
    };
    for &(v, d, ell) in details {
        let g = regions.map_or(0, |(r, _)| r[v]);
        groups[g].push((d, ell.ln()));
    }
    let pooled = groups.len() - 1;
    let mut group_of: Vec<usize> = (0..groups.len()).collect();
    for g in 0..pooled {
        if groups[g].len() < settings.min_region_details {
            let moved = std::mem::take(&mut groups[g]);
            groups[pooled].extend(moved);
            group_of[g] = pooled;
        }
    }
    let sum_log_ell: f64 = details.iter().map(|&(_, _, ell)| ell.ln()).sum();
    let profile = |h: f64| -> f64 {
        groups
            .iter()
            .filter(|g| !g.is_empty())
            .map(|g| 0.5 * g.len() as f64 * log_mean_scaled(g, h, settings.min_sigma))
            .sum::<f64>()
            + h * sum_log_ell
    };
    let (lo, hi) = details
        .iter()
        .fold((f64::INFINITY, 0.0f64), |(lo, hi), &(_, _, ell)| {
            (lo.min(ell), hi.max(ell))
        });
    let hurst_estimated = hi >= settings.min_scale_ratio * lo;
    let hurst = if hurst_estimated {
        golden_section(profile, settings.hurst_range, settings.tolerance)
    } else {
        given_hurst
    };
    let all: Vec<(f64, f64)> = details.iter().map(|&(_, d, ell)| (d, ell.ln())).collect();
    let sigma = (0.5 * log_mean_scaled(&all, hurst, settings.min_sigma)).exp();
    let region_sigma = regions.map(|(_, count)| {
        (0..count)
            .map(|r| {
                let g = &groups[group_of[r]];
                if g.is_empty() {
                    sigma
                } else {
                    (0.5 * log_mean_scaled(g, hurst, settings.min_sigma)).exp()
                }
            })
            .collect()
    });
    Some(PriorEstimate {
        hurst,
        hurst_estimated,
        sigma,
        region_sigma,
        details: details.len(),
    })
}

/// The minimiser of a unimodal `f` on `[a, b]`, to within `tolerance`.
fn golden_section(f: impl Fn(f64) -> f64, (mut a, mut b): (f64, f64), tolerance: f64) -> f64 {
    let ratio = 0.5 * (5f64.sqrt() - 1.0);
    let (mut c, mut d) = (b - ratio * (b - a), a + ratio * (b - a));
    let (mut fc, mut fd) = (f(c), f(d));
    while b - a > tolerance {
        if fc < fd {
            b = d;
            d = c;
            fd = fc;
            c = b - ratio * (b - a);
            fc = f(c);
        } else {
            a = c;
            c = d;
            fc = fd;
            d = a + ratio * (b - a);
            fd = f(d);
        }
    }
    0.5 * (a + b)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::fractal::{fractal_surface, FractalShape};
    use crate::mesh::prior::FractalPrior;

    #[test]
    fn golden_section_finds_the_minimum_of_a_parabola() {
        let x = golden_section(|x| (x - 0.3).powi(2), (0.0, 1.0), 1e-9);
        assert!((x - 0.3).abs() < 1e-8, "{x}");
    }

    #[test]
    fn zero_details_give_the_floor_not_minus_infinity() {
        let details = vec![(12, 0.0, 0.5), (13, 0.0, 0.25)];
        let e = estimate_prior(&details, None, 0.8, &EstimateSettings::default()).unwrap();
        assert!(e.sigma.is_finite() && e.sigma > 0.0, "{e:?}");
        assert!(e.sigma <= 1.01 * EstimateSettings::default().min_sigma);
        assert!(estimate_prior(&[], None, 0.8, &EstimateSettings::default()).is_none());
    }

    #[test]
    fn one_scale_keeps_the_given_hurst() {
        let details = vec![(12, 0.1, 0.5), (13, -0.2, 0.5), (14, 0.05, 0.55)];
        let e = estimate_prior(&details, None, 0.8, &EstimateSettings::default()).unwrap();
        assert!(!e.hurst_estimated && e.hurst == 0.8, "{e:?}");
        // σ² = mean d² ℓ^{−2H}, closed form.
        let expected = (details
            .iter()
            .map(|&(_, d, l): &(usize, f64, f64)| d * d * l.powf(-1.6))
            .sum::<f64>()
            / 3.0)
            .sqrt();
        assert!((e.sigma - expected).abs() < 1e-12 * expected);
    }

    #[test]
    fn every_vertex_of_a_terrain_gets_the_root_face_it_lies_in() {
        let prior = FractalPrior::default();
        let (mesh, _) = fractal_surface(FractalShape::Terrain, &prior, 3, 1);
        let flat = mesh.subdivide_positions(&crate::mesh::subdivision::square_grid(4).positions);
        let regions = root_face_regions(&mesh);
        assert!(regions.iter().all(|&r| r < 32));
        let root = &mesh.faces[0];
        // A vertex created inside or on a root face lies in that face's triangle (flat grid).
        for (v, &r) in regions.iter().enumerate() {
            let [a, b, c] = root[r].map(|k| flat[k as usize]);
            let p = flat[v];
            let area = |x: DVec3, y: DVec3, z: DVec3| (y - x).cross(z - x).z;
            let total = area(a, b, c);
            let l = [area(p, b, c), area(a, p, c), area(a, b, p)];
            assert!(
                l.iter().all(|&w| w >= -1e-12 * total.abs()),
                "vertex {v} outside root face {r}"
            );
        }
    }
}
