//! Starting surfaces of a fit, as positions of the root subdivided to the first level. On the
//! icosahedron: a sphere whose silhouettes have the masks' total area (radius by bisection: the
//! covered area grows with the radius), or a given closed genus-0 mesh remeshed semi-regularly
//! ([`crate::mesh::remesh`]) — e.g. the masks' visual hull ([`super::hull`]) or an earlier fit.
//! On the square grid (a height field): the flat square [−w, w]² at z = 0 of the normalised
//! frame, w sized the same way (its silhouettes cover the masks' total area). z = 0 is the
//! centre of the unit sphere, which `idr synth` puts at the centre of the terrain's bounding
//! sphere (its corners' mean height for a terrain much wider than high) and DTU-style
//! normalisations at the object's centre; the grid's axes are the frame's x and y.

use glam::DVec3;

use super::hull::visual_hull;
use super::likelihood::Observation;
use super::state::FitRoot;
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

/// Σ over views of the rendered coverage of `mesh`.
fn covered_area(observations: &[Observation], mesh: &TriMesh) -> f64 {
    let albedo = vec![[1.0; 3]; mesh.positions.len()];
    observations
        .iter()
        .map(|o| {
            render_albedo(mesh, &albedo, &o.camera, (o.width, o.height), [0.0; 3])
                .coverage
                .iter()
                .sum::<f64>()
        })
        .sum()
}

/// The size s in (0, 1] (normalised units) at which `shape(s)`'s silhouettes cover as many
/// pixels as the masks (bisection: the covered area grows with s; 1 when even s = 1 covers
/// less); an error when the masks are empty.
fn size_from_masks(observations: &[Observation], shape: impl Fn(f64) -> TriMesh) -> Result<f64> {
    let target: f64 = observations
        .iter()
        .map(|o| o.mask.iter().filter(|&&m| m).count() as f64)
        .sum();
    if target == 0.0 {
        return Err(Error::Invalid(
            "fit: every mask is empty, so no starting surface can be sized".into(),
        ));
    }
    let (mut lo, mut hi) = (0.0, 1.0);
    if covered_area(observations, &shape(hi)) <= target {
        return Ok(hi);
    }
    for _ in 0..RADIUS_STEPS {
        let mid = 0.5 * (lo + hi);
        if covered_area(observations, &shape(mid)) < target {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    Ok(0.5 * (lo + hi))
}

/// The radius (normalised units, centre at the origin) of the sphere whose silhouettes cover
/// as many pixels as the masks; an error when the masks are empty.
pub fn sphere_radius_from_masks(observations: &[Observation]) -> Result<f64> {
    let srm = SemiRegularMesh::new(12, &icosahedron().faces, AREA_LEVEL);
    let directions = icosphere_directions(&srm);
    size_from_masks(observations, |r| {
        TriMesh::new(
            directions.iter().map(|&d| r * d).collect(),
            srm.faces[AREA_LEVEL].clone(),
        )
    })
}

/// The root grid mapped onto the flat square [−w, w]² at z = 0.
fn flat_root(half_width: f64) -> TriMesh {
    let mut root = FitRoot::Grid.mesh();
    for p in &mut root.positions {
        *p = DVec3::new(
            half_width * (2.0 * p.x - 1.0),
            half_width * (2.0 * p.y - 1.0),
            0.0,
        );
    }
    root
}

/// The half-width w of the flat square [−w, w]² at z = 0 whose silhouettes cover as many
/// pixels as the masks; an error when the masks are empty.
pub fn flat_half_width_from_masks(observations: &[Observation]) -> Result<f64> {
    size_from_masks(observations, flat_root)
}

/// The flat square [−w, w]² at z = 0 on the grid root subdivided to `mesh`'s depth (the
/// butterfly scheme reproduces planes, so every vertex lies on the square, evenly spaced).
pub fn flat_positions(mesh: &SemiRegularMesh, half_width: f64) -> Vec<DVec3> {
    mesh.subdivide_positions(&flat_root(half_width).positions)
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

/// Coarsest visual hull [`hull_positions`] tries.
pub const MIN_HULL_RESOLUTION: usize = 16;

/// The masks' visual hull (over the bounding sphere of radius `radius`) remeshed at `level`,
/// and a line saying what it is: at `resolution` grid points per axis and, when that hull is not
/// genus 0 (carving leaves tunnels), at half the resolution and so on down to
/// [`MIN_HULL_RESOLUTION`] (coarser grids close the tunnels), each hull refused said in the
/// line. The hull's own errors (an empty hull names the view) are errors; no usable hull at any
/// resolution is the inner `Err`, saying why each was refused.
pub fn hull_positions(
    scene: &Scene,
    radius: f64,
    resolution: usize,
    level: usize,
) -> Result<std::result::Result<(Vec<DVec3>, String), String>> {
    let mut refused = Vec::new();
    let coarsest = MIN_HULL_RESOLUTION.min(resolution).max(1);
    let mut r = resolution;
    while r >= coarsest {
        let hull = visual_hull(scene, radius, r)?;
        match remesh(&hull.mesh, level, Projection::Auto) {
            Ok(remeshed) => {
                let mut what = format!(
                    "visual hull ({} of {}³ grid points kept), remeshed at level {level}",
                    hull.kept, hull.resolution
                );
                if !refused.is_empty() {
                    what += &format!(" — finer hulls refused: {}", refused.join("; "));
                }
                return Ok(Ok((remeshed.positions, what)));
            }
            Err(why) => refused.push(format!("{r}³ ({why})")),
        }
        r /= 2;
    }
    Ok(Err(format!(
        "no visual hull from {resolution}³ down to {coarsest}³ can start a fit: {}",
        refused.join("; ")
    )))
}

/// What a fit starts from.
#[derive(Clone, Debug)]
pub enum FitStart {
    /// A centred sphere sized to the masks (icosahedral root).
    Sphere,
    /// A flat square at z = 0 sized to the masks (grid root).
    Flat,
    /// The masks' visual hull on a grid of this many points per axis over the unit cube.
    Hull { resolution: usize },
    /// A closed genus-0 mesh in normalised coordinates, and its name for messages.
    Mesh { mesh: TriMesh, name: String },
}

impl FitStart {
    /// What the start is called on the command line (`--init`).
    fn name(&self) -> &str {
        match self {
            FitStart::Sphere => "sphere",
            FitStart::Flat => "flat",
            FitStart::Hull { .. } => "hull",
            FitStart::Mesh { name, .. } => name,
        }
    }

    /// The root this start is a surface of: the flat square is an open grid, the others are
    /// closed genus-0 surfaces (remeshed on the icosahedron).
    fn root(&self) -> FitRoot {
        match self {
            FitStart::Flat => FitRoot::Grid,
            _ => FitRoot::Icosahedron,
        }
    }
}

/// The positions of `start` on `root` subdivided to `level`, and a line saying what they are
/// (e.g. `visual hull (38k of 64³ grid points kept), remeshed at level 2`); an error when the
/// start is not a surface of that root (`--init hull` with `--root grid`).
pub fn start_positions(
    start: &FitStart,
    root: FitRoot,
    scene: &Scene,
    observations: &[Observation],
    level: usize,
) -> Result<(Vec<DVec3>, String)> {
    if start.root() != root {
        let (kind, starts) = match root {
            FitRoot::Icosahedron => ("an open height field", "sphere, hull or a closed mesh"),
            FitRoot::Grid => ("a closed surface", "flat"),
        };
        return Err(Error::Invalid(format!(
            "fit: --init {} is {kind}, which cannot start a fit on --root {}; with this root use \
             --init {starts}",
            start.name(),
            root.name(),
        )));
    }
    Ok(match start {
        FitStart::Sphere => {
            let r = sphere_radius_from_masks(observations)?;
            let mesh = SemiRegularMesh::new(12, &icosahedron().faces, level);
            (
                sphere_positions(&mesh, r),
                format!("sphere of radius {r:.3} (normalised units; its silhouettes cover the masks' area)"),
            )
        }
        FitStart::Flat => {
            let w = flat_half_width_from_masks(observations)?;
            let mesh = &FitRoot::Grid.level_meshes(level)[level];
            (
                flat_positions(mesh, w),
                format!("flat square of half-width {w:.3} at z = 0 (normalised units; its silhouettes cover the masks' area)"),
            )
        }
        FitStart::Hull { resolution } => {
            hull_positions(scene, 1.0, *resolution, level)?.map_err(Error::Invalid)?
        }
        FitStart::Mesh { mesh, name } => (
            mesh_positions(mesh, level, name)?,
            format!("{name} remeshed at level {level}"),
        ),
    })
}
