//! `idr fit`: seed 000's MAP surface from posed images — a sphere (sized to the masks) or a given
//! mesh, fitted coarse to fine by Gauss-Newton with the exact renderer and the fractal prior —
//! and the uncertainty it keeps. Writes FIT/mesh.ply (world coordinates, albedo as colour, σ
//! per vertex), FIT/calibration.json, FIT/log.csv, FIT/eval.png and FIT/uncertainty.png.

use std::io::{IsTerminal, Write};
use std::path::{Path, PathBuf};

use clap::Args;
use glam::DVec3;
use idr::data::writer::ensure_writable_dir;
use idr::data::{load_scene, Grid, LoadOptions, Scene};
use idr::error::{Error, Result};
use idr::eval::chamfer::{chamfer, evaluation_points, ChamferOptions};
use idr::eval::metrics::psnr_from_mse;
use idr::fit::gauss_newton::GaussNewtonSettings;
use idr::fit::init::{start_positions, FitStart};
use idr::fit::light_file::{read_light_file, SceneLight};
use idr::fit::likelihood::{observations, ImageModel, Observation};
use idr::fit::map::{fit_surface, initial_state, FitOutcome, FitSettings, LogRow, PriorModel};
use idr::fit::state::{AlbedoModel, FitRoot, FitState};
use idr::fit::uncertainty::ProbingSettings;
use idr::mesh::bvh::Bvh;
use idr::mesh::measure::bounding_sphere;
use idr::mesh::ply::{write_ply_with_scalars, PlyEncoding};
use idr::mesh::prior::FractalPrior;
use idr::mesh::subdivision::SemiRegularMesh;
use idr::mesh::{read_mesh, TriMesh};
use idr::plot::plot_panels;
use idr::raster::{render_albedo, Light, LightFrame};
use idr::run::progress::progress_bar;

#[derive(Args)]
pub struct FitArgs {
    /// Scene folder (IDR/DTU, NeuS or NeRF-synthetic layout).
    #[arg(long)]
    pub data: PathBuf,
    /// Camera file, relative to the scene folder or absolute.
    #[arg(long)]
    pub cameras: Option<PathBuf>,
    /// Integer downscaling of images, masks and intrinsics.
    #[arg(long, default_value_t = 1)]
    pub downscale: u32,
    /// Root mesh of the subdivision: `icosahedron` (closed objects) or `grid` (height fields,
    /// terrain: an open square grid).
    #[arg(long, value_enum, default_value_t = FitRoot::Icosahedron)]
    pub root: FitRoot,
    /// Starting surface: with the icosahedron `sphere` (the default; sized to the masks), `hull`
    /// (the masks' visual hull) or a closed genus-0 mesh in world coordinates (e.g. FIT/mesh.ply
    /// of an earlier fit); with the grid `flat` (the default; a square at z = 0 sized to the
    /// masks).
    #[arg(long)]
    pub init: Option<String>,
    /// Grid points per axis of the visual hull of `--init hull`.
    #[arg(long, default_value_t = 64)]
    pub hull_resolution: usize,
    /// Subdivision levels of the root, coarse to fine: FIRST..LAST.
    #[arg(long, default_value = "2..4", value_parser = parse_levels)]
    pub levels: (usize, usize),
    #[arg(long, value_enum, default_value_t = AlbedoModel::Constant)]
    pub albedo: AlbedoModel,
    /// With `--albedo vertex`: σ_a of a smoothness prior on the albedo, each channel's
    /// difference across a mesh edge ~ N(0, σ_a²) (default: none).
    #[arg(long)]
    pub albedo_smoothness: Option<f64>,
    /// Estimate, together with the surface: `light` (its direction), `cameras` (every view's
    /// rotation), `centres` (every view's optical centre).
    #[arg(long, value_delimiter = ',')]
    pub calibrate: Vec<Calibrate>,
    /// σ_C of the prior C ~ N(C_given, σ_C²) on estimated camera centres (normalised units: the
    /// scene's bounding sphere has radius 1); it also fixes the similarity gauge.
    #[arg(long, default_value_t = 0.05)]
    pub centre_sigma: f64,
    /// Hurst exponent H of the fractal prior.
    #[arg(long, default_value_t = 0.8)]
    pub hurst: f64,
    /// Roughness σ_S of the prior (normal details at local scale 1, normalised units).
    #[arg(long, default_value_t = 0.05)]
    pub sigma: f64,
    /// Parallel (regularity) prior τ, relative to the local scale.
    #[arg(long, default_value_t = 0.05)]
    pub tau: f64,
    /// Estimate the prior's H and σ_S from the fitted surface at the start of every level after
    /// the first (--hurst and --sigma are the starting values).
    #[arg(long)]
    pub estimate_prior: bool,
    /// `fractal`: one σ_S for the whole surface; `adaptive`: one σ_S per root face, estimated
    /// with H like --estimate-prior (the scale-invariant adaptive Gaussian model).
    #[arg(long, value_enum, default_value_t = PriorFlag::Fractal)]
    pub prior: PriorFlag,
    /// Leave the prior's normalising term (H + 2) Σ log ℓ out of the energy.
    #[arg(long)]
    pub no_normaliser: bool,
    /// Image noise σ on [0, 1] intensities; estimated at each level when left out.
    #[arg(long)]
    pub noise: Option<f64>,
    /// Gaussian PSF σ in pixels (0 = none).
    #[arg(long, default_value_t = 0.0)]
    pub psf: f64,
    /// Render without cast shadows.
    #[arg(long)]
    pub no_shadows: bool,
    /// Direction towards the light X,Y,Z (in `--light-frame`); default: DIR/light.json (written
    /// by `idr synth`), else `idr synth`'s default 0.3,-0.5,0.8 in the world.
    #[arg(long, value_parser = super::synth::parse_vec3)]
    pub light: Option<DVec3>,
    /// The frame the light direction is fixed in: `world` or `camera` (it turns with each view;
    /// then it is not calibrated); default: DIR/light.json's, else `world`.
    #[arg(long, value_enum)]
    pub light_frame: Option<LightFrame>,
    #[arg(long)]
    pub ambient: Option<f64>,
    #[arg(long)]
    pub direct: Option<f64>,
    /// Gauss-Newton iterations per level at most.
    #[arg(long, default_value_t = 12)]
    pub iterations: usize,
    /// Stop after this many seconds, keeping the last state.
    #[arg(long)]
    pub time_limit: Option<f64>,
    /// Skip the posterior uncertainty at the end.
    #[arg(long)]
    pub no_uncertainty: bool,
    /// Ground-truth mesh (world coordinates): Chamfer and RMS surface distance per iteration.
    #[arg(long)]
    pub gt: Option<PathBuf>,
    #[arg(long)]
    pub out: PathBuf,
    /// Write into a non-empty output folder.
    #[arg(long)]
    pub overwrite: bool,
}

/// What `--prior` may be.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum PriorFlag {
    Fractal,
    Adaptive,
}

/// What `--calibrate` may estimate.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Calibrate {
    Light,
    /// Every view's rotation.
    Cameras,
    /// Every view's optical centre, held near the given one by N(C₀, σ_C²) (`--centre-sigma`).
    Centres,
}

fn parse_levels(s: &str) -> std::result::Result<(usize, usize), String> {
    let (a, b) = s.split_once("..").unwrap_or((s, s));
    let parse = |v: &str| {
        v.trim()
            .parse::<usize>()
            .map_err(|_| format!("bad level `{v}` in `{s}`"))
    };
    let (a, b) = (parse(a)?, parse(b)?);
    if a > b || b > 7 {
        return Err(format!("levels `{s}`: need FIRST <= LAST <= 7"));
    }
    Ok((a, b))
}

/// The light: flags, else DIR/light.json, else `idr synth`'s defaults.
fn scene_light(args: &FitArgs) -> Result<SceneLight> {
    let file = read_light_file(&args.data)?;
    let frame = args
        .light_frame
        .or(file.map(|f| f.frame))
        .unwrap_or_default();
    // Without light.json: `idr synth`'s default light in that frame.
    let SceneLight { mut light, .. } = file.unwrap_or(SceneLight::default_in(frame));
    if frame == LightFrame::Camera && args.calibrate.contains(&Calibrate::Light) {
        return Err(Error::Invalid(
            "`--calibrate light` estimates one light fixed in the world; this light is fixed in \
             the camera frame (--light-frame or light.json)"
                .into(),
        ));
    }
    if let Some(d) = args.light {
        light.direction = d;
    }
    light.ambient = args.ambient.unwrap_or(light.ambient);
    light.direct = args.direct.unwrap_or(light.direct);
    if !(light.direction.length() > 0.0 && light.direction.is_finite()) {
        return Err(Error::Invalid(
            "the light direction must be finite and non-zero".into(),
        ));
    }
    Ok(SceneLight { light, frame })
}

/// A mesh file in world coordinates, mapped into the scene's normalised space.
fn read_normalised_mesh(path: &Path, scene: &Scene) -> Result<TriMesh> {
    Ok(read_mesh(path, true)?.transformed(&scene.scale_mat.inverse()))
}

/// The ground truth in normalised coordinates, for per-iteration errors.
struct Truth {
    bvh: Bvh,
    points: Vec<DVec3>,
    radius: f64,
    options: ChamferOptions,
}

impl Truth {
    fn new(path: &Path, scene: &Scene) -> Result<Truth> {
        let mesh = read_normalised_mesh(path, scene)?;
        if mesh.faces.is_empty() {
            return Err(Error::data(
                path,
                "the ground truth must be a mesh (it has no faces)",
            ));
        }
        let radius = bounding_sphere(&mesh.positions).radius;
        // Per-iteration errors: sampled at 1% of the radius (DTU's 0.1% would sample ~10⁷
        // points every iteration); the cut-off at 10% (DTU's 20 mm of ~200 mm).
        let options = ChamferOptions {
            density: 1e-2 * radius,
            max_dist: 0.1 * radius,
            seed: 0,
        };
        Ok(Truth {
            bvh: Bvh::new(&mesh),
            points: evaluation_points(&mesh, &options),
            radius,
            options,
        })
    }

    /// (Chamfer, RMS distance of the fitted vertices to the truth), both / the truth's radius.
    fn errors(&self, mesh: &TriMesh) -> (f64, f64) {
        let c = chamfer(
            &evaluation_points(mesh, &self.options),
            &self.points,
            self.options.max_dist,
        );
        let sq: f64 = mesh
            .positions
            .iter()
            .map(|&p| {
                self.bvh
                    .closest_point(p)
                    .map_or(f64::INFINITY, |c| c.distance * c.distance)
            })
            .sum();
        let rms = (sq / mesh.positions.len() as f64).sqrt();
        (
            c.overall.unwrap_or(f64::NAN) / self.radius,
            rms / self.radius,
        )
    }
}

/// The starting state at the first level.
fn start_state(
    args: &FitArgs,
    scene: &Scene,
    obs: &[Observation],
    light: Light,
) -> Result<FitState> {
    let init = args.init.as_deref().unwrap_or(match args.root {
        FitRoot::Icosahedron => "sphere",
        FitRoot::Grid => "flat",
    });
    let start = match init {
        "sphere" => FitStart::Sphere,
        "flat" => FitStart::Flat,
        "hull" => FitStart::Hull {
            resolution: args.hull_resolution,
        },
        path => FitStart::Mesh {
            mesh: read_normalised_mesh(Path::new(path), scene)?,
            name: path.to_string(),
        },
    };
    let (positions, what) = start_positions(&start, args.root, scene, obs, args.levels.0)?;
    println!("init: {what}");
    Ok(initial_state(positions, [0.5; 3], light, obs))
}

/// Writes the fitted mesh in world coordinates (albedo as colour, σ in world units), through a
/// temporary file so an interrupted write never leaves a broken mesh.ply.
fn write_mesh(
    path: &Path,
    scene: &Scene,
    mesh: &SemiRegularMesh,
    state: &FitState,
    sigma: Option<&[f64]>,
) -> Result<()> {
    let scale = scene.scale_mat.x_axis.truncate().length();
    let mut world = mesh.mesh(&state.positions);
    world.positions = world.positions.iter().map(|&p| scene.to_world(p)).collect();
    world.colors = Some(
        state
            .albedo
            .iter()
            .map(|a| a.map(|c| (c.clamp(0.0, 1.0) * 255.0).round() as u8))
            .collect(),
    );
    let sigma_world: Option<Vec<f64>> = sigma.map(|s| s.iter().map(|v| v * scale).collect());
    let scalars: Vec<(&str, &[f64])> = sigma_world
        .as_deref()
        .map(|s| ("sigma", s))
        .into_iter()
        .collect();
    let tmp = path.with_extension("ply.tmp");
    write_ply_with_scalars(&tmp, &world, PlyEncoding::BinaryLittleEndian, &scalars)?;
    std::fs::rename(&tmp, path).map_err(|e| Error::io(path, e))
}

/// The first view rendered with the σ per vertex as a grey level (white = the largest σ).
fn write_uncertainty_png(
    path: &Path,
    obs: &Observation,
    mesh: &TriMesh,
    sigma: &[f64],
) -> Result<()> {
    let top = sigma
        .iter()
        .cloned()
        .fold(0.0, f64::max)
        .max(f64::MIN_POSITIVE);
    let albedo: Vec<[f64; 3]> = sigma.iter().map(|&s| [s / top; 3]).collect();
    let r = render_albedo(
        mesh,
        &albedo,
        &obs.camera,
        (obs.width, obs.height),
        [0.0, 0.0, 0.3],
    );
    let image = Grid {
        width: r.width,
        height: r.height,
        data: r.rgb.iter().map(|c| c.map(|v| v as f32)).collect(),
    };
    idr::data::image::write_rgb_png(path, &image)
}

/// Masked PSNR of the fitted renders against the photographs, over all views.
fn fitted_psnr(settings: &FitSettings, outcome: &FitOutcome, obs: &[Observation]) -> Option<f64> {
    let image = ImageModel {
        noise: outcome.noise,
        psf: settings.psf,
        shadows: settings.shadows,
    };
    let mesh = outcome.mesh.mesh(&outcome.state.positions);
    let (mut sum, mut count) = (0.0, 0usize);
    for (view, o) in obs.iter().enumerate() {
        let (rgb, _) = image.predict(&mesh, &outcome.state, view, o);
        for p in (0..rgb.len()).filter(|&p| o.mask[p]) {
            sum += (0..3)
                .map(|c| (rgb[p][c] - o.rgb[p][c]).powi(2))
                .sum::<f64>();
            count += 3;
        }
    }
    (count > 0).then(|| psnr_from_mse(sum / count as f64))
}

/// Every view's estimated rotation correction ΔR = R_fit R_givenᵀ (camera-to-world rotations,
/// world frame) as an angle in degrees about a world axis, the corrected camera-to-world
/// rotation, and the centre's shift and corrected centre (world coordinates).
fn camera_corrections(scene: &Scene, state: &FitState) -> serde_json::Value {
    let views = scene
        .views
        .iter()
        .zip(&state.cameras)
        .map(|(view, fitted)| {
            let given = view.camera.pose.rotation;
            let delta = fitted.pose.rotation * given.transpose();
            let (axis, angle) = glam::DQuat::from_mat3(&delta).to_axis_angle();
            let r = fitted.pose.rotation.transpose();
            let world = |c: DVec3| scene.scale_mat.transform_point3(c);
            let centre = world(fitted.pose.centre);
            serde_json::json!({
                "view": view.name,
                "rotation_deg": angle.to_degrees(),
                "axis": axis.to_array(),
                "camera_to_world": [r.x_axis.to_array(), r.y_axis.to_array(), r.z_axis.to_array()],
                "centre_shift": (centre - world(view.camera.pose.centre)).to_array(),
                "centre": centre.to_array(),
            })
        });
    serde_json::Value::Array(views.collect())
}

pub fn run(args: FitArgs) -> Result<()> {
    if !(args.hurst > 0.0 && args.hurst < 1.0 && args.sigma > 0.0 && args.tau > 0.0) {
        return Err(Error::Invalid(
            "--hurst must be in (0, 1), --sigma and --tau > 0".into(),
        ));
    }
    if args.albedo_smoothness.is_some() && args.albedo != AlbedoModel::Vertex {
        return Err(Error::Invalid(
            "--albedo-smoothness is a prior on per-vertex albedo: it needs --albedo vertex".into(),
        ));
    }
    if !(args.centre_sigma > 0.0 && args.centre_sigma.is_finite()) {
        return Err(Error::Invalid(
            "--centre-sigma must be a positive number".into(),
        ));
    }
    if args.hull_resolution < 8 {
        return Err(Error::Invalid(
            "--hull-resolution must be at least 8".into(),
        ));
    }
    if args.noise.is_some_and(|n| !(n > 0.0 && n.is_finite()))
        || args.psf.is_nan()
        || args.psf < 0.0
    {
        return Err(Error::Invalid("--noise must be > 0 and --psf >= 0".into()));
    }
    let options = LoadOptions {
        cameras: args.cameras.clone(),
        downscale: args.downscale,
        ..LoadOptions::default()
    };
    let scene = load_scene(&args.data, &options)?;
    if !scene.has_masks() {
        println!("no masks: the photographs are used as they are (their background must be black)");
    }
    ensure_writable_dir(&args.out, args.overwrite)?;
    let scene_light = scene_light(&args)?;
    let SceneLight { light, frame } = scene_light;
    let mut obs = observations(&scene.views);
    scene_light.fix_in(&mut obs);
    let truth = args
        .gt
        .as_deref()
        .map(|p| Truth::new(p, &scene))
        .transpose()?;
    let settings = FitSettings {
        root: args.root,
        levels: args.levels,
        albedo: args.albedo,
        calibrate_light: args.calibrate.contains(&Calibrate::Light),
        calibrate_cameras: args.calibrate.contains(&Calibrate::Cameras),
        calibrate_centres: args
            .calibrate
            .contains(&Calibrate::Centres)
            .then_some(args.centre_sigma),
        albedo_smoothness: args.albedo_smoothness,
        prior: FractalPrior {
            hurst: args.hurst,
            sigma: args.sigma,
            tau: args.tau,
        },
        prior_model: match (args.prior, args.estimate_prior) {
            (PriorFlag::Adaptive, _) => PriorModel::Adaptive,
            (PriorFlag::Fractal, true) => PriorModel::Estimated,
            (PriorFlag::Fractal, false) => PriorModel::Given,
        },
        normaliser: !args.no_normaliser,
        noise: args.noise,
        psf: args.psf,
        shadows: !args.no_shadows,
        solver: GaussNewtonSettings {
            max_iterations: args.iterations,
            ..GaussNewtonSettings::default()
        },
        time_limit: args.time_limit,
        probing: (!args.no_uncertainty).then(ProbingSettings::default),
    };
    let start = start_state(&args, &scene, &obs, light)?;
    println!(
        "fit: {} views, root {}, levels {}..{}, albedo {:?}, light {}{}, prior H = {} σ = {} τ = {} ({:?}), noise {}",
        obs.len(),
        args.root.name(),
        args.levels.0,
        args.levels.1,
        args.albedo,
        if settings.calibrate_light {
            "calibrated"
        } else {
            "fixed"
        },
        match frame {
            LightFrame::World => "",
            LightFrame::Camera => " in the camera frame",
        },
        args.hurst,
        args.sigma,
        args.tau,
        settings.prior_model,
        args.noise
            .map_or("estimated".to_string(), |n| n.to_string()),
    );
    let log_path = args.out.join("log.csv");
    let mut log = std::fs::File::create(&log_path).map_err(|e| Error::io(&log_path, e))?;
    let header = "iteration,seconds,level,energy,data,prior,normaliser,cg_iterations,noise,rms_residual,hurst,sigma_s,chamfer,rms_distance\n";
    log.write_all(header.as_bytes())
        .map_err(|e| Error::io(&log_path, e))?;
    let mesh_path = args.out.join("mesh.ply");
    let mut rows: Vec<(LogRow, Option<(f64, f64)>)> = Vec::new();
    let mut failure: Option<Error> = None;
    let levels = args.levels.1 - args.levels.0 + 1;
    let bar = progress_bar(std::io::stderr().is_terminal(), levels * args.iterations, 0);
    let outcome = fit_surface(&obs, start, &settings, |row, state, mesh| {
        let errors = truth
            .as_ref()
            .map(|t| t.errors(&mesh.mesh(&state.positions)));
        let e = row.energy;
        let line = format!(
            "{},{:.3},{},{:.6e},{:.6e},{:.6e},{:.6e},{},{:.6e},{:.6e},{:.6},{:.6e},{},{}\n",
            row.iteration,
            row.seconds,
            row.level,
            e.total,
            e.data,
            e.prior,
            e.normaliser,
            row.cg_iterations,
            row.noise,
            e.fit.object_rms(),
            row.hurst,
            row.sigma,
            errors.map_or(String::new(), |x| format!("{:.6e}", x.0)),
            errors.map_or(String::new(), |x| format!("{:.6e}", x.1)),
        );
        bar.set_position(row.iteration as u64);
        bar.set_message(format!("level {}", row.level));
        bar.suspend(|| {
            println!(
                "level {} iteration {:>3} {:>7.1} s  E {:.4e}  rms residual {:.4}{}",
                row.level,
                row.iteration,
                row.seconds,
                e.total,
                e.fit.object_rms(),
                errors.map_or(String::new(), |x| format!(
                    "  Chamfer {:.3}% RMS distance {:.3}% of the radius",
                    100.0 * x.0,
                    100.0 * x.1
                ))
            )
        });
        let written = log
            .write_all(line.as_bytes())
            .map_err(|e| Error::io(&log_path, e))
            .and_then(|_| write_mesh(&mesh_path, &scene, mesh, state, None));
        if let Err(e) = written {
            failure.get_or_insert(e);
        }
        rows.push((*row, errors));
    });
    bar.finish_and_clear();
    let outcome = outcome?;
    if let Some(e) = failure {
        return Err(e);
    }
    for note in &outcome.notes {
        println!("note: {note}");
    }
    for (level, e) in &outcome.estimates {
        println!(
            "prior estimated {} from {} details: H = {:.4}{} σ_S = {:.4e}{}",
            if *level > outcome.mesh.depth() {
                "from the result".to_string()
            } else {
                format!("for level {level}")
            },
            e.details,
            e.hurst,
            if e.hurst_estimated {
                ""
            } else {
                " (kept: too few scales)"
            },
            e.sigma,
            e.region_sigma.as_ref().map_or(String::new(), |r| {
                let lo = r.iter().cloned().fold(f64::INFINITY, f64::min);
                let hi = r.iter().cloned().fold(0.0, f64::max);
                format!(" (per root face {lo:.3e}..{hi:.3e})")
            }),
        );
    }
    let estimates: Vec<serde_json::Value> = outcome
        .estimates
        .iter()
        .map(|(level, e)| {
            serde_json::json!({
                "level": level,
                "hurst": e.hurst,
                "hurst_estimated": e.hurst_estimated,
                "sigma": e.sigma,
                "region_sigma": e.region_sigma,
                "details": e.details,
            })
        })
        .collect();
    write_mesh(
        &mesh_path,
        &scene,
        &outcome.mesh,
        &outcome.state,
        outcome.sigma.as_deref(),
    )?;
    let psnr = fitted_psnr(&settings, &outcome, &obs);
    let calibration = serde_json::json!({
        "light": {
            "direction": outcome.state.light.direction.to_array(),
            "ambient": outcome.state.light.ambient,
            "direct": outcome.state.light.direct,
            "calibrated": settings.calibrate_light,
            "frame": frame.name(),
        },
        "albedo": if args.albedo == AlbedoModel::Constant { Some(outcome.state.albedo[0]) } else { None },
        "prior": {
            "model": settings.prior_model,
            "hurst": args.hurst,
            "sigma": args.sigma,
            "tau": args.tau,
            "estimates": estimates,
        },
        "noise": outcome.noise,
        "noise_estimated": args.noise.is_none(),
        "camera_corrections": (settings.calibrate_cameras || settings.calibrate_centres.is_some())
            .then(|| camera_corrections(&scene, &outcome.state)),
        "root": args.root,
        "levels": [args.levels.0, args.levels.1],
        "seconds": outcome.seconds,
        "masked_psnr": psnr,
        "notes": outcome.notes,
    });
    let cal_path = args.out.join("calibration.json");
    std::fs::write(
        &cal_path,
        serde_json::to_string_pretty(&calibration).expect("json"),
    )
    .map_err(|e| Error::io(&cal_path, e))?;
    let energy: Vec<(f64, f64)> = rows
        .iter()
        .map(|(r, _)| (r.seconds, r.energy.total.abs().max(1e-300).log10()))
        .collect();
    let mut panels = vec![(
        "energy",
        "seconds",
        "log10 E",
        vec![("E".to_string(), energy)],
    )];
    if truth.is_some() {
        let series = |k: usize| {
            rows.iter()
                .filter_map(|(r, e)| e.map(|e| (r.seconds, 100.0 * if k == 0 { e.0 } else { e.1 })))
                .collect::<Vec<_>>()
        };
        panels.push((
            "error against run time",
            "seconds",
            "% of the radius",
            vec![
                ("Chamfer".to_string(), series(0)),
                ("RMS distance".to_string(), series(1)),
            ],
        ));
    }
    plot_panels(&args.out.join("eval.png"), &panels)?;
    if let Some(sigma) = &outcome.sigma {
        let mesh = outcome.mesh.mesh(&outcome.state.positions);
        write_uncertainty_png(&args.out.join("uncertainty.png"), &obs[0], &mesh, sigma)?;
        let scale = scene.scale_mat.x_axis.truncate().length();
        let mean = sigma.iter().sum::<f64>() / sigma.len() as f64;
        println!(
            "uncertainty: posterior σ along the normals, mean {:.3e}, max {:.3e} (world units)",
            mean * scale,
            sigma.iter().cloned().fold(0.0, f64::max) * scale
        );
    }
    println!(
        "{} vertices, {:.1} s, masked PSNR of the fitted render {} -> {}",
        outcome.state.positions.len(),
        outcome.seconds,
        psnr.map_or("n/a".to_string(), |p| format!("{p:.2} dB")),
        args.out.display()
    );
    Ok(())
}
