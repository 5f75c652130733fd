//! Starting surfaces of a fit, as positions of the icosahedron subdivided to the first level:
//! a sphere whose silhouettes have the masks' total area (radius by bisection: the covered area
//! grows with the radius), or a given closed genus-0 mesh remeshed semi-regularly
//! ([`crate::mesh::remesh`]) — e.g. the masks' visual hull ([`super::hull`]) or an earlier fit.

use glam::DVec3;

use super::hull::visual_hull;
use super::likelihood::Observation;
use crate::data::Scene;
use crate::error::{Error, Result};
use crate::mesh::remesh::{icosphere_directions, remesh, Projection};
use crate::mesh::subdivision::{icosahedron, SemiRegularMesh};
use crate::mesh::TriMesh;
use crate::raster::render_albedo;

/// Bisection steps for the sphere radius (relative precision 2⁻²⁰ of the unit sphere).
const RADIUS_STEPS: usize = 20;
/// Subdivision level of the sphere used to measure silhouette areas.
const AREA_LEVEL: usize = 3;

/// Σ over views of the rendered coverage of the centred sphere of radius `r`.
fn covered_area(observations: &[Observation], r: f64) -> f64 {
    let srm = SemiRegularMesh::new(12, &icosahedron().faces, AREA_LEVEL);
    let sphere = TriMesh::new(
        icosphere_directions(&srm)
            .into_iter()
            .map(|d| r * d)
            .collect(),
        srm.faces[AREA_LEVEL].clone(),
    );
    let albedo = vec![[1.0; 3]; sphere.positions.len()];
    observations
        .iter()
        .map(|o| {
            render_albedo(&sphere, &albedo, &o.camera, (o.width, o.height), [0.0; 3])
                .coverage
                .iter()
                .sum::<f64>()
        })
        .sum()
}

/// The radius (normalised units, centre at the origin) of the sphere whose silhouettes cover
/// as many pixels as the masks; an error when the masks are empty.
pub fn sphere_radius_from_masks(observations: &[Observation]) -> Result<f64> {
    let target: f64 = observations
        .iter()
        .map(|o| o.mask.iter().filter(|&&m| m).count() as f64)
        .sum();
    if target == 0.0 {
        return Err(Error::Invalid(
            "fit: every mask is empty, so no starting sphere can be sized".into(),
        ));
    }
    let (mut lo, mut hi) = (0.0, 1.0);
    if covered_area(observations, hi) <= target {
        return Ok(hi);
    }
    for _ in 0..RADIUS_STEPS {
        let mid = 0.5 * (lo + hi);
        if covered_area(observations, mid) < target {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    Ok(0.5 * (lo + hi))
}

/// The icosphere of radius `r` at `level` (vertices on the sphere).
pub fn sphere_positions(mesh: &SemiRegularMesh, r: f64) -> Vec<DVec3> {
    icosphere_directions(mesh)
        .into_iter()
        .map(|d| r * d)
        .collect()
}

/// `target` (normalised coordinates; closed, genus 0) remeshed on the icosahedron at `level`.
pub fn mesh_positions(target: &TriMesh, level: usize, name: &str) -> Result<Vec<DVec3>> {
    let remeshed = remesh(target, level, Projection::Auto).map_err(|why| {
        Error::Invalid(format!(
            "fit: the starting mesh {name} cannot be used: {why}"
        ))
    })?;
    Ok(remeshed.positions)
}

/// What a fit starts from.
#[derive(Clone, Debug)]
pub enum FitStart {
    /// A centred sphere sized to the masks.
    Sphere,
    /// The masks' visual hull on a grid of this many points per axis over the unit cube.
    Hull { resolution: usize },
    /// A closed genus-0 mesh in normalised coordinates, and its name for messages.
    Mesh { mesh: TriMesh, name: String },
}

/// The positions of `start` on the icosahedron subdivided to `level`, and a line saying what
/// they are (e.g. `visual hull (38k of 64³ grid points kept), remeshed at level 2`).
pub fn start_positions(
    start: &FitStart,
    scene: &Scene,
    observations: &[Observation],
    level: usize,
) -> Result<(Vec<DVec3>, String)> {
    Ok(match start {
        FitStart::Sphere => {
            let r = sphere_radius_from_masks(observations)?;
            let mesh = SemiRegularMesh::new(12, &icosahedron().faces, level);
            (
                sphere_positions(&mesh, r),
                format!("sphere of radius {r:.3} (normalised units; its silhouettes cover the masks' area)"),
            )
        }
        FitStart::Hull { resolution } => {
            let hull = visual_hull(scene, 1.0, *resolution)?;
            (
                mesh_positions(&hull.mesh, level, "the visual hull")?,
                format!(
                    "visual hull ({} of {}³ grid points kept), remeshed at level {level}",
                    hull.kept, hull.resolution
                ),
            )
        }
        FitStart::Mesh { mesh, name } => (
            mesh_positions(mesh, level, name)?,
            format!("{name} remeshed at level {level}"),
        ),
    })
}
