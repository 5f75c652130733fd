//! Where the SDF network starts (`idr train --init`): IDR's geometric initialisation to a
//! sphere (the default, nothing to do), or a closed surface that the network is pre-fitted to
//! ([`super::prefit`]) — the masks' visual hull ([`crate::fit::hull`]) or a mesh file in world
//! coordinates (any closed mesh, e.g. the `mesh.ply` of a MAP fit). A mesh is mapped into the
//! normalised space the network lives in by the inverse of the scene's `scale_mat`
//! (x_normalised = scale_mat⁻¹ · x_world) and must be closed and inside the bounding sphere;
//! otherwise the error names the file and what is wrong.

use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;
use std::time::Instant;

use burn::tensor::Device;

use super::prefit::prefit;
use crate::config::RunConfig;
use crate::data::Scene;
use crate::error::{Error, Result};
use crate::field::sdf::SdfNetwork;
use crate::fit::hull::visual_hull;
use crate::mesh::topology::{edge_defects, is_closed};
use crate::mesh::{read_mesh, TriMesh};
use crate::run::folder::InitRecord;

/// What the SDF network starts from.
#[derive(Clone, Debug, Default, PartialEq)]
pub enum SurfaceInit {
    /// IDR's geometric initialisation (f ≈ ‖x‖ − `sdf.init_radius`).
    #[default]
    Sphere,
    /// The visual hull of the masks.
    Hull,
    /// A closed mesh (PLY or OBJ) in world coordinates.
    Mesh(PathBuf),
}

impl SurfaceInit {
    /// `sphere`, `hull`, a mesh file (`./hull` for a file of that name), or the folder of an
    /// `idr fit` (its `mesh.ply`).
    pub fn parse(text: &str) -> std::result::Result<Self, String> {
        match text {
            "sphere" => Ok(SurfaceInit::Sphere),
            "hull" => Ok(SurfaceInit::Hull),
            "fit" => Err(
                "--init fit does not run the fit itself: run `idr fit --data DIR --out FIT_DIR` \
                 first and pass --init FIT_DIR (or FIT_DIR/mesh.ply)"
                    .into(),
            ),
            "" => Err("expected sphere, hull or a mesh file".into()),
            path if Path::new(path).is_dir() => {
                let mesh = Path::new(path).join(FIT_MESH);
                if mesh.is_file() {
                    Ok(SurfaceInit::Mesh(mesh))
                } else {
                    Err(format!(
                        "{path} is a folder without {FIT_MESH}: give a mesh file or the output \
                         folder of `idr fit`"
                    ))
                }
            }
            path => Ok(SurfaceInit::Mesh(PathBuf::from(path))),
        }
    }
}

/// The mesh an `idr fit` folder holds.
pub const FIT_MESH: &str = "mesh.ply";

/// A surface to pre-fit to, in normalised space.
pub struct InitSurface {
    pub mesh: TriMesh,
    /// `visual hull` or the mesh file.
    pub name: String,
    /// Grid points inside the visual hull, and per axis.
    pub hull_cells: Option<(usize, usize)>,
    /// Seconds to make or read and check it.
    pub seconds: f64,
}

/// The surface `init` asks for (`None` for the sphere), checked.
pub fn initial_surface(
    init: &SurfaceInit,
    scene: &Scene,
    config: &RunConfig,
) -> Result<Option<InitSurface>> {
    let start = Instant::now();
    let radius = config.ray_tracer.bounding_sphere;
    let (mesh, name, hull_cells) = match init {
        SurfaceInit::Sphere => return Ok(None),
        SurfaceInit::Hull => {
            let hull = visual_hull(scene, radius, config.init.hull_resolution)?;
            let cells = Some((hull.kept, hull.resolution));
            (hull.mesh, "visual hull".to_string(), cells)
        }
        SurfaceInit::Mesh(path) => {
            let world = read_mesh(path, true)?;
            let mesh = normalised_mesh(&world, scene, radius, path)?;
            (mesh, path.display().to_string(), None)
        }
    };
    Ok(Some(InitSurface {
        mesh,
        name,
        hull_cells,
        seconds: start.elapsed().as_secs_f64(),
    }))
}

/// `world` (read from `path`) mapped into `scene`'s normalised space; it must be closed and
/// lie inside the bounding sphere of radius `radius` there.
pub fn normalised_mesh(
    world: &TriMesh,
    scene: &Scene,
    radius: f64,
    path: &Path,
) -> Result<TriMesh> {
    if !is_closed(world) {
        let (boundary, non_manifold) = edge_defects(world);
        return Err(Error::data(
            path,
            format!(
                "the mesh is not closed ({} faces, {boundary} boundary and {non_manifold} non-manifold edges): --init needs a closed surface to tell inside from outside",
                world.faces.len()
            ),
        ));
    }
    let to_normalised = scene.scale_mat.inverse();
    let mut mesh = world.clone();
    mesh.positions
        .iter_mut()
        .for_each(|p| *p = to_normalised.transform_point3(*p));
    let outside: Vec<f64> = mesh
        .positions
        .iter()
        .map(|p| p.length())
        // NaN coordinates count as outside.
        .filter(|&r| r.is_nan() || r > radius)
        .collect();
    if !outside.is_empty() {
        let farthest = outside.iter().copied().fold(f64::NAN, f64::max);
        return Err(Error::data(
            path,
            format!(
                "{} of the mesh's {} vertices lie outside the bounding sphere (farthest at {farthest:.4} in normalised units, radius {radius}): is it in the scene's world coordinates?",
                outside.len(),
                mesh.positions.len()
            ),
        ));
    }
    Ok(mesh)
}

/// Pre-fits `sdf` to `surface` and says so ("init: …; pre-fit …"); the record for run.json.
pub fn start_from_surface(
    sdf: SdfNetwork,
    surface: &InitSurface,
    config: &RunConfig,
    stop: &AtomicBool,
    device: &Device,
) -> (SdfNetwork, InitRecord) {
    let (sdf, report) = prefit(sdf, &surface.mesh, config, stop, device);
    let record = InitRecord {
        surface: surface.name.clone(),
        hull_cells: surface.hull_cells,
        faces: surface.mesh.faces.len(),
        surface_seconds: surface.seconds,
        prefit_steps: report.steps,
        prefit_seconds: report.seconds,
        mean_error_near: report.mean_error_near,
        mean_error_uniform: report.mean_error_uniform,
        tolerance: config.init.tolerance,
        reached: report.reached,
    };
    println!("{}", describe(&record));
    (sdf, record)
}

/// The line `idr train` prints about its start, e.g. `init: visual hull, 38.2k of 884.7k
/// cells (96³), 10240 faces, 0.4 s; pre-fit 14.2 s, 600 steps, mean |f − d| = 0.0031 near the
/// surface, 0.0102 in the sphere (tolerance 0.005 reached)`.
pub fn describe(record: &InitRecord) -> String {
    let cells = record.hull_cells.map_or(String::new(), |(kept, n)| {
        format!(
            ", {:.1}k of {:.1}k cells ({n}³)",
            kept as f64 / 1e3,
            (n * n * n) as f64 / 1e3
        )
    });
    format!(
        "init: {}{cells}, {} faces, {:.1} s; pre-fit {:.1} s, {} steps, mean |f − d| = {:.4} near the surface, {:.4} in the sphere (tolerance {} {})",
        record.surface,
        record.faces,
        record.surface_seconds,
        record.prefit_seconds,
        record.prefit_steps,
        record.mean_error_near,
        record.mean_error_uniform,
        record.tolerance,
        if record.reached {
            "reached"
        } else {
            "not reached; training goes on from there"
        }
    )
}
