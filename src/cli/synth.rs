//! `idr synth`: a synthetic DTU-style scene rendered by the exact renderer from a built-in
//! shape, a fractal surface sampled from the wavelet prior, or a mesh; ground truth included.

use std::path::PathBuf;
use std::time::Instant;

use clap::Args;
use glam::DVec3;
use idr::data::writer::ensure_writable_dir;
use idr::fit::light_file::{write_light_file, SceneLight};
use idr::mesh::fractal::{fractal_surface, FractalShape};
use idr::mesh::mesh_spectrum::mesh_spectrum;
use idr::mesh::ply::{write_ply, PlyEncoding};
use idr::mesh::prior::FractalPrior;
use idr::mesh::remesh::Projection;
use idr::mesh::spectrum_report::format_table;
use idr::mesh::{read_mesh, shapes, TriMesh};
use idr::raster::{Light, LightFrame};
use idr::synth::{synthesize, write_synth_scene, AlbedoPattern, CameraLayout, SynthSettings};
use idr::Error;

/// Built-in shapes for `idr synth`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum SynthShape {
    Sphere,
    Torus,
    Box,
    /// Fractal asteroid sampled from the wavelet prior (--hurst, --sigma, --levels).
    Asteroid,
    /// Fractal terrain (height field over a square) sampled from the wavelet prior.
    Terrain,
}

#[derive(Args)]
pub struct SynthArgs {
    /// Built-in shape to render.
    #[arg(
        long,
        value_enum,
        required_unless_present = "mesh",
        conflicts_with = "mesh"
    )]
    pub shape: Option<SynthShape>,
    /// Mesh to render instead (.ply or .obj; OBJ seams are merged), in its own coordinates.
    #[arg(long)]
    pub mesh: Option<PathBuf>,
    /// Number of views.
    #[arg(long, default_value_t = 49)]
    pub views: usize,
    /// Camera layout.
    #[arg(long, value_enum, default_value_t = CameraLayout::Dtu)]
    pub layout: CameraLayout,
    /// Image size WIDTHxHEIGHT.
    #[arg(long, default_value = "400x300", value_parser = parse_resolution)]
    pub res: (u32, u32),
    /// Per-vertex albedo pattern.
    #[arg(long, value_enum, default_value_t = AlbedoPattern::Waves)]
    pub albedo: AlbedoPattern,
    /// Direction towards the light, X,Y,Z, in `--light-frame` (world: z up; camera: x right,
    /// y down, z forward). Default: 0.3,-0.5,0.8 in the world; in the camera frame
    /// -0.4,-0.4,-0.82 (from the upper left behind the camera, a 35° phase angle).
    #[arg(long, value_parser = parse_vec3)]
    pub light: Option<DVec3>,
    /// The frame the light is fixed in: `world` (one light for all views) or `camera` (it turns
    /// with every view, as the sun does in the frame of a rotating asteroid: every side is lit in
    /// some view).
    #[arg(long, value_enum, default_value_t = LightFrame::World)]
    pub light_frame: LightFrame,
    #[arg(long, default_value_t = 0.3)]
    pub ambient: f64,
    #[arg(long, default_value_t = 0.7)]
    pub direct: f64,
    /// Render without cast shadows.
    #[arg(long)]
    pub no_shadows: bool,
    /// Gaussian PSF standard deviation in pixels (0 = none).
    #[arg(long, default_value_t = 0.0)]
    pub psf: f64,
    /// Gaussian noise standard deviation on [0, 1] intensities (0 = none).
    #[arg(long, default_value_t = 0.0)]
    pub noise: f64,
    /// Hurst exponent H of the fractal prior (asteroid, terrain; 0 < H < 1, rougher as H falls).
    #[arg(long, default_value_t = 0.8)]
    pub hurst: f64,
    /// Roughness sigma: standard deviation of the normal details at local scale 1.
    #[arg(long, default_value_t = 0.05)]
    pub sigma: f64,
    /// Parallel (tangential) detail, relative to the local scale.
    #[arg(long, default_value_t = 0.0)]
    pub tau: f64,
    /// Subdivision levels of the fractal shapes.
    #[arg(long, default_value_t = 6)]
    pub levels: usize,
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Write only DIR/gt_mesh.ply (no rendering).
    #[arg(long)]
    pub mesh_only: bool,
    /// Output folder.
    #[arg(long)]
    pub out: PathBuf,
    /// Write into a non-empty output folder.
    #[arg(long)]
    pub overwrite: bool,
}

pub fn parse_resolution(s: &str) -> Result<(u32, u32), String> {
    let (w, h) = s
        .split_once('x')
        .ok_or_else(|| format!("expected WIDTHxHEIGHT, got `{s}`"))?;
    let parse = |v: &str| {
        v.trim()
            .parse::<u32>()
            .ok()
            .filter(|&n| n > 0)
            .ok_or_else(|| format!("bad image size `{s}`"))
    };
    Ok((parse(w)?, parse(h)?))
}

pub fn parse_vec3(s: &str) -> Result<DVec3, String> {
    let v: Vec<f64> = s
        .split(',')
        .map(|t| t.trim().parse::<f64>())
        .collect::<Result<_, _>>()
        .map_err(|_| format!("expected X,Y,Z, got `{s}`"))?;
    match v.as_slice() {
        [x, y, z] if (x * x + y * y + z * z) > 0.0 => Ok(DVec3::new(*x, *y, *z)),
        _ => Err(format!("expected a non-zero X,Y,Z, got `{s}`")),
    }
}

/// Refuses impossible settings, naming the flag.
fn check(args: &SynthArgs) -> idr::Result<()> {
    if !(args.sigma >= 0.0 && args.tau >= 0.0 && args.hurst.is_finite()) {
        return Err(Error::Invalid(
            "--sigma and --tau must be >= 0 and --hurst finite".into(),
        ));
    }
    if args.levels > 9 || args.views == 0 {
        return Err(Error::Invalid(
            "--levels must be at most 9 and --views at least 1".into(),
        ));
    }
    if !(args.psf >= 0.0 && args.noise >= 0.0) {
        return Err(Error::Invalid("--psf and --noise must be >= 0".into()));
    }
    Ok(())
}

/// The mesh to render: read, built in, or sampled from the fractal prior (its spectrum printed).
fn synth_mesh(args: &SynthArgs) -> idr::Result<TriMesh> {
    let prior = FractalPrior {
        hurst: args.hurst,
        sigma: args.sigma,
        tau: args.tau,
    };
    Ok(match (&args.mesh, args.shape) {
        (Some(path), _) => read_mesh(path, true)?,
        (None, Some(SynthShape::Sphere)) => shapes::sphere(1.0, 5),
        (None, Some(SynthShape::Torus)) => shapes::torus(1.0, 0.4, 96, 48),
        (None, Some(SynthShape::Box)) => shapes::cuboid(DVec3::new(0.8, 0.6, 0.4), 24),
        (None, Some(shape)) => {
            let fractal = if shape == SynthShape::Asteroid {
                FractalShape::Asteroid
            } else {
                FractalShape::Terrain
            };
            let (srm, positions) = fractal_surface(fractal, &prior, args.levels, args.seed);
            let mesh = srm.mesh(&positions);
            // The path `idr spectrum gt_mesh.ply` takes: the mesh's own connectivity.
            let s = mesh_spectrum(&mesh, args.levels, Projection::Auto).map_err(Error::Invalid)?;
            print!("{}", format_table(&s, None));
            mesh
        }
        (None, None) => unreachable!("clap requires --shape or --mesh"),
    })
}

pub fn run(args: SynthArgs) -> idr::Result<()> {
    check(&args)?;
    ensure_writable_dir(&args.out, args.overwrite)?;
    let start = Instant::now();
    let mesh = synth_mesh(&args)?;
    if args.mesh_only {
        let path = args.out.join("gt_mesh.ply");
        write_ply(&path, &mesh, PlyEncoding::BinaryLittleEndian)?;
        println!(
            "{} vertices, {} faces -> {}",
            mesh.positions.len(),
            mesh.faces.len(),
            path.display()
        );
        return Ok(());
    }
    let settings = SynthSettings {
        views: args.views,
        layout: args.layout,
        width: args.res.0,
        height: args.res.1,
        albedo: args.albedo,
        light: Light {
            direction: args
                .light
                .unwrap_or(SceneLight::default_in(args.light_frame).light.direction),
            ambient: args.ambient,
            direct: args.direct,
        },
        light_frame: args.light_frame,
        shadows: !args.no_shadows,
        psf: args.psf,
        noise: args.noise,
        seed: args.seed,
    };
    let scene = synthesize(&mesh, &settings)?;
    write_synth_scene(&args.out, &mesh, &scene, args.seed, true)?;
    write_light_file(
        &args.out,
        &SceneLight {
            light: settings.light,
            frame: settings.light_frame,
        },
    )?;
    let seconds = start.elapsed().as_secs_f64();
    println!(
        "{} views of {}x{} of a {}-triangle mesh -> {} ({:.2} s, {:.3} s per view)",
        args.views,
        args.res.0,
        args.res.1,
        mesh.faces.len(),
        args.out.display(),
        seconds,
        seconds / args.views as f64
    );
    Ok(())
}
