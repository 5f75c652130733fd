//! Synthetic DTU-style scenes: a mesh with known geometry rendered by the analytic renderer
//! from a ring of cameras, written in the IDR layout (image/, mask/, cameras.npz) with the
//! ground truth (gt_mesh.ply in world coordinates, gt_points.ply surface samples) and the exact
//! depth, normal and coverage maps (EXR), so every loader and evaluator of the project reads it
//! as it reads DTU.
//!
//! Normalisation: the unit sphere of normalised space is the mesh's minimal bounding sphere
//! enlarged by 10% (`scale_mat`). Cameras look at its centre from distance 3 (normalised; DTU's
//! are at 2.7–4) with z up; the focal length makes the unit sphere fill the shorter image
//! side, so every camera sees it whole. `dtu` layout: elevations 10°–60° over 200° of azimuth,
//! as DTU's robot arm; `full`: directions spread over the whole sphere (Fibonacci lattice).

use std::path::Path;

use glam::{DMat4, DVec3};

use crate::camera::{Camera, Pose};
use crate::data::image::{write_exr_rgb, write_exr_scalar, Grid};
use crate::data::writer::write_idr_scene;
use crate::data::View;
use crate::error::{Error, Result};
use crate::mesh::measure::bounding_sphere;
use crate::mesh::ply::{write_ply, PlyEncoding};
use crate::mesh::sampling::sample_surface;
use crate::mesh::TriMesh;
use crate::raster::formation::{add_noise, blur};
use crate::raster::{render, Light, LightFrame, RenderOptions, Rendered};

/// Camera distance from the centre, in normalised units.
pub const CAMERA_DISTANCE: f64 = 3.0;
/// Bounding-sphere enlargement that defines the unit sphere.
pub const SPHERE_MARGIN: f64 = 1.1;
/// Surface samples in gt_points.ply.
pub const GT_POINTS: usize = 100_000;

/// Where the cameras are.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum CameraLayout {
    /// A spherical cap like DTU's: elevation 10°–60°, 200° of azimuth.
    Dtu,
    /// All around (Fibonacci sphere).
    Full,
}

/// Per-vertex albedo patterns (linear RGB in [0, 1]) over normalised coordinates.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum AlbedoPattern {
    /// One grey.
    Constant,
    /// Smooth colour waves: 0.5 + 0.35 sin(3x + k) per channel.
    Waves,
    /// A 3-D checkerboard of cells 0.25 wide, two colours.
    Checker,
}

impl AlbedoPattern {
    pub fn albedo(self, p: DVec3) -> [f64; 3] {
        match self {
            AlbedoPattern::Constant => [0.7; 3],
            AlbedoPattern::Waves => [
                0.5 + 0.35 * (3.0 * p.x + 1.0).sin(),
                0.5 + 0.35 * (3.0 * p.y + 2.0).sin(),
                0.5 + 0.35 * (3.0 * p.z + 3.0).sin(),
            ],
            AlbedoPattern::Checker => {
                let cell = (p / 0.25).floor();
                if (cell.x + cell.y + cell.z).rem_euclid(2.0) < 1.0 {
                    [0.85, 0.75, 0.3]
                } else {
                    [0.2, 0.35, 0.7]
                }
            }
        }
    }
}

/// How to make a synthetic scene.
#[derive(Clone, Debug)]
pub struct SynthSettings {
    pub views: usize,
    pub layout: CameraLayout,
    pub width: u32,
    pub height: u32,
    pub albedo: AlbedoPattern,
    /// The light, its direction in `light_frame`.
    pub light: Light,
    pub light_frame: LightFrame,
    pub shadows: bool,
    /// Gaussian PSF, pixels (0 = none).
    pub psf: f64,
    /// Gaussian noise σ on [0, 1] intensities (0 = none).
    pub noise: f64,
    pub seed: u64,
}

/// Unit directions of the cameras (normalised space, z up).
pub fn camera_directions(layout: CameraLayout, n: usize) -> Vec<DVec3> {
    let golden = std::f64::consts::PI * (3.0 - 5f64.sqrt());
    (0..n)
        .map(|i| {
            let t = (i as f64 + 0.5) / n as f64;
            let (elevation, azimuth) = match layout {
                CameraLayout::Dtu => {
                    // Rows of elevation, azimuth sweeping 200° within each, interleaved.
                    let e = (10.0 + 50.0 * ((i as f64 * 0.618_034) % 1.0)).to_radians();
                    (e, (-100.0 + 200.0 * t).to_radians())
                }
                CameraLayout::Full => ((1.0 - 2.0 * t).asin(), golden * i as f64),
            };
            DVec3::new(
                elevation.cos() * azimuth.cos(),
                elevation.cos() * azimuth.sin(),
                elevation.sin(),
            )
        })
        .collect()
}

/// The cameras of a scene in normalised coordinates.
pub fn synth_cameras(layout: CameraLayout, n: usize, width: u32, height: u32) -> Vec<Camera> {
    // One pixel of margin so rounding never puts the sphere's edge outside the frame.
    let half = 0.5 * width.min(height) as f64 - 1.0;
    let f = half / (1.0 / CAMERA_DISTANCE).asin().tan();
    camera_directions(layout, n)
        .into_iter()
        .map(|d| {
            let centre = CAMERA_DISTANCE * d;
            // Straight up or down: any other "up" will do.
            let pose = Pose::look_at(centre, DVec3::ZERO, DVec3::Z)
                .or_else(|| Pose::look_at(centre, DVec3::ZERO, DVec3::Y))
                .expect("camera off the centre");
            Camera::from_intrinsics(
                f,
                f,
                (width as f64 - 1.0) / 2.0,
                (height as f64 - 1.0) / 2.0,
                0.0,
                pose,
            )
        })
        .collect()
}

/// A synthesised scene in memory.
pub struct SynthScene {
    pub views: Vec<View>,
    pub renders: Vec<Rendered>,
    pub scale_mat: DMat4,
}

/// Renders `mesh` (world coordinates) into a scene.
pub fn synthesize(mesh: &TriMesh, settings: &SynthSettings) -> Result<SynthScene> {
    if mesh.faces.is_empty() {
        return Err(Error::Invalid("the mesh has no faces to render".into()));
    }
    let sphere = bounding_sphere(&mesh.positions);
    let radius = sphere.radius * SPHERE_MARGIN;
    if !(radius > 0.0 && radius.is_finite()) {
        return Err(Error::Invalid(
            "the mesh has no extent (all vertices coincide or are not finite)".into(),
        ));
    }
    let scale_mat =
        DMat4::from_translation(sphere.centre) * DMat4::from_scale(DVec3::splat(radius));
    // Render in normalised space: the same image, since the similarity is applied to
    // both the mesh and the cameras.
    let normalised = mesh.transformed(&scale_mat.inverse());
    let albedo: Vec<[f64; 3]> = normalised
        .positions
        .iter()
        .map(|&p| settings.albedo.albedo(p))
        .collect();
    let cameras = synth_cameras(
        settings.layout,
        settings.views,
        settings.width,
        settings.height,
    );
    let options = RenderOptions {
        shadows: settings.shadows,
        ..RenderOptions::default()
    };
    let mut views = Vec::with_capacity(cameras.len());
    let mut renders = Vec::with_capacity(cameras.len());
    for (i, camera) in cameras.into_iter().enumerate() {
        let r = render(
            &normalised,
            &albedo,
            &camera,
            settings.width,
            settings.height,
            &settings.light.in_view(settings.light_frame, &camera),
            &options,
        );
        let mut rgb = blur(r.rgb.clone(), r.width, r.height, settings.psf);
        add_noise(
            &mut rgb,
            settings.noise,
            settings.seed.wrapping_add(i as u64),
        );
        let image = Grid {
            width: r.width,
            height: r.height,
            data: rgb
                .iter()
                .map(|p| p.map(|v| v.clamp(0.0, 1.0) as f32))
                .collect(),
        };
        let mask = Grid {
            width: r.width,
            height: r.height,
            data: r.coverage.iter().map(|&c| c > 0.5).collect(),
        };
        views.push(View {
            name: format!("{i:06}"),
            image,
            mask: Some(mask),
            camera,
        });
        renders.push(r);
    }
    Ok(SynthScene {
        views,
        renders,
        scale_mat,
    })
}

/// Writes a synthesised scene: the IDR layout, gt_mesh.ply (world), gt_points.ply, and
/// depth/ (camera z, normalised units), normal/ (world), coverage/ EXR maps.
pub fn write_synth_scene(
    dir: &Path,
    mesh: &TriMesh,
    scene: &SynthScene,
    seed: u64,
    overwrite: bool,
) -> Result<()> {
    write_idr_scene(dir, &scene.views, &scene.scale_mat, overwrite)?;
    write_ply(
        &dir.join("gt_mesh.ply"),
        mesh,
        PlyEncoding::BinaryLittleEndian,
    )?;
    let points = TriMesh::new(sample_surface(mesh, GT_POINTS, seed), Vec::new());
    write_ply(
        &dir.join("gt_points.ply"),
        &points,
        PlyEncoding::BinaryLittleEndian,
    )?;
    for sub in ["depth", "normal", "coverage"] {
        std::fs::create_dir_all(dir.join(sub)).map_err(|e| Error::io(dir.join(sub), e))?;
    }
    for (i, r) in scene.renders.iter().enumerate() {
        let name = format!("{i:06}.exr");
        let depth: Vec<f32> = r.depth.iter().map(|&d| d as f32).collect();
        write_exr_scalar(
            &dir.join("depth").join(&name),
            r.width,
            r.height,
            "Z",
            &depth,
        )?;
        let normal: Vec<[f32; 3]> = r.normal.iter().map(|n| n.as_vec3().to_array()).collect();
        write_exr_rgb(&dir.join("normal").join(&name), r.width, r.height, &normal)?;
        let coverage: Vec<f32> = r.coverage.iter().map(|&c| c as f32).collect();
        write_exr_scalar(
            &dir.join("coverage").join(&name),
            r.width,
            r.height,
            "Y",
            &coverage,
        )?;
    }
    Ok(())
}
