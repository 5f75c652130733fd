//! Where the SDF network starts (`idr train --init`): IDR's geometric initialisation to a
//! sphere (the default, nothing to do), or a closed surface that the network is pre-fitted to
//! ([`super::prefit`]) — the masks' visual hull ([`crate::fit::hull`]), a MAP fit run first
//! from that hull ([`crate::fit::map`], on downscaled views, bounded in time: `[init] fit_*`), or
//! a mesh file in world coordinates (any closed mesh, e.g. the `mesh.ply` of an `idr fit`). A
//! mesh is mapped into the
//! normalised space the network lives in by the inverse of the scene's `scale_mat`
//! (x_normalised = scale_mat⁻¹ · x_world) and must be closed and inside the bounding sphere;
//! otherwise the error names the file and what is wrong.

use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;
use std::time::Instant;

use burn::tensor::Device;
use glam::DVec3;

use super::prefit::prefit;
use crate::config::RunConfig;
use crate::data::{downscale_views, Scene};
use crate::error::{Error, Result};
use crate::field::sdf::SdfNetwork;
use crate::fit::gauss_newton::GaussNewtonSettings;
use crate::fit::hull::visual_hull;
use crate::fit::init::{hull_positions, start_positions, FitStart};
use crate::fit::light_file::read_light_file;
use crate::fit::likelihood::{observations, Observation};
use crate::fit::map::{fit_surface, initial_state, FitSettings, PriorModel};
use crate::fit::state::{AlbedoModel, FitRoot};
use crate::mesh::prior::FractalPrior;
use crate::mesh::topology::{edge_defects, is_closed};
use crate::mesh::{read_mesh, TriMesh};
use crate::raster::LightFrame;
use crate::run::folder::InitRecord;

/// What the SDF network starts from.
#[derive(Clone, Debug, Default, PartialEq)]
pub enum SurfaceInit {
    /// IDR's geometric initialisation (f ≈ ‖x‖ − `sdf.init_radius`).
    #[default]
    Sphere,
    /// The visual hull of the masks.
    Hull,
    /// A MAP fit ([`crate::fit::map`]) from the visual hull, run first.
    Fit,
    /// A closed mesh (PLY or OBJ) in world coordinates.
    Mesh(PathBuf),
}

impl SurfaceInit {
    /// `sphere`, `hull`, `fit`, a mesh file (`./hull` for a file of that name), or the folder
    /// of an `idr fit` (its `mesh.ply`).
    pub fn parse(text: &str) -> std::result::Result<Self, String> {
        match text {
            "sphere" => Ok(SurfaceInit::Sphere),
            "hull" => Ok(SurfaceInit::Hull),
            "fit" => Ok(SurfaceInit::Fit),
            "" => Err("expected sphere, hull, fit or a mesh file".into()),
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
        SurfaceInit::Fit => {
            let (mesh, name) = fitted_surface(scene, config)?;
            check_inside(&mesh, radius, &scene.root.join("(fit)"))?;
            (mesh, name, None)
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
    let mesh = world.transformed(&scene.scale_mat.inverse());
    check_inside(&mesh, radius, path)?;
    Ok(mesh)
}

/// An error naming `path` when vertices of `mesh` (normalised space) lie outside the bounding
/// sphere of radius `radius` or are not finite.
fn check_inside(mesh: &TriMesh, radius: f64, path: &Path) -> Result<()> {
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
    Ok(())
}

/// Where the fit of `--init fit` starts, at level `level`: the visual hull at
/// `init.hull_resolution` or coarser ([`hull_positions`]: carving can leave tunnels), else a
/// sphere sized to the masks; each fallback said in one line. The hull's own errors (an empty
/// hull names the view) stop the run.
fn fit_start(
    scene: &Scene,
    config: &RunConfig,
    obs: &[Observation],
    level: usize,
) -> Result<(Vec<DVec3>, String)> {
    let radius = config.ray_tracer.bounding_sphere;
    match hull_positions(scene, radius, config.init.hull_resolution, level)? {
        Ok(start) => Ok(start),
        Err(why) => {
            println!("init: {why}; the fit starts from a sphere");
            start_positions(&FitStart::Sphere, FitRoot::Icosahedron, scene, obs, level)
        }
    }
}

/// The MAP fit of `--init fit` (settings `config.init.fit_*`), from the masks' visual hull
/// ([`fit_start`]), on the views downscaled to at most `fit_width` pixels across: its mesh
/// (normalised space) and a name saying what was fitted, e.g. `MAP fit (levels 2..4 from the visual hull, 16 views of
/// 100×75, 12 iterations, 21.4 s)`.
pub fn fitted_surface(scene: &Scene, config: &RunConfig) -> Result<(TriMesh, String)> {
    let init = &config.init;
    if !scene.has_masks() {
        return Err(Error::data(
            &scene.root,
            "--init fit starts from the masks' visual hull, and the scene has no masks",
        ));
    }
    let width = scene.views.iter().map(|v| v.image.width).max().unwrap_or(1);
    let factor = width.div_ceil(init.fit_width).max(1);
    let mut views = scene.views.clone();
    downscale_views(&mut views, factor);
    let mut obs = observations(&views);
    let [first, last] = init.fit_levels;
    let (positions, what) = fit_start(scene, config, &obs, first)?;
    let scene_light = read_light_file(&scene.root)?.unwrap_or_default();
    let light = scene_light.light;
    scene_light.fix_in(&mut obs);
    let calibrate_light = init.fit_calibrate_light && scene_light.frame == LightFrame::World;
    if init.fit_calibrate_light && !calibrate_light {
        println!("init: the light is fixed in the camera frame (light.json): not calibrated");
    }
    let settings = FitSettings {
        root: FitRoot::Icosahedron,
        levels: (first, last),
        albedo: if init.fit_vertex_albedo {
            AlbedoModel::Vertex
        } else {
            AlbedoModel::Constant
        },
        calibrate_light,
        calibrate_cameras: false,
        calibrate_centres: None,
        albedo_smoothness: None,
        prior: FractalPrior::default(),
        prior_model: PriorModel::Given,
        normaliser: true,
        noise: None,
        psf: 0.0,
        shadows: true,
        solver: GaussNewtonSettings {
            max_iterations: init.fit_iterations,
            ..GaussNewtonSettings::default()
        },
        time_limit: Some(init.fit_seconds),
        probing: None,
    };
    println!(
        "init: MAP fit of {} views of {}×{}, levels {first}..{last}, from the {what}",
        obs.len(),
        obs[0].width,
        obs[0].height
    );
    let mut iterations = 0;
    let outcome = fit_surface(
        &obs,
        initial_state(positions, [0.5; 3], light, &obs),
        &settings,
        |row, _, _| {
            iterations = row.iteration;
            println!(
                "  fit level {} iteration {} {:.1} s, rms residual {:.4}",
                row.level,
                row.iteration,
                row.seconds,
                row.energy.fit.object_rms()
            );
        },
    )?;
    for note in &outcome.notes {
        println!("  fit: {note}");
    }
    let name = format!(
        "MAP fit (levels {first}..{} from the {}, {} views of {}×{}, {iterations} iterations, {:.1} s)",
        outcome.mesh.depth(),
        what.split(" (").next().unwrap_or(&what),
        obs.len(),
        obs[0].width,
        obs[0].height,
        outcome.seconds
    );
    Ok((outcome.mesh.mesh(&outcome.state.positions), name))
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
