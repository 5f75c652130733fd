//! Synthetic scenes of analytic SDFs, ray-cast (no mesh): each pixel's ray is sphere-traced
//! against the exact SDF, shaded Lambertian, albedo · (ambient + direct · max(n · l, 0)), with n
//! the SDF's gradient (central differences); the mask is the set of hits. The scene lives in
//! normalised space already (`scale_mat` = identity), cameras as in [`crate::synth`]. Used by
//! `idr demo` and by the trainer's convergence tests, where the true surface is known exactly.

use std::path::PathBuf;

use glam::{DMat4, DVec2, DVec3};

use crate::camera::Camera;
use crate::config::RayTracerConfig;
use crate::data::{Format, Grid, Scene, View};
use crate::raster::Light;
use crate::synth::{synth_cameras, AlbedoPattern, CameraLayout};
use crate::trace::sphere_tracing::{trace_surface, Trace};

/// Analytic shapes inside the unit sphere.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum AnalyticShape {
    Sphere {
        radius: f64,
    },
    /// Ring in the xy-plane: major radius R, tube radius r.
    Torus {
        major: f64,
        minor: f64,
    },
}

impl AnalyticShape {
    /// The exact signed distance.
    pub fn sdf(&self, p: DVec3) -> f64 {
        match *self {
            AnalyticShape::Sphere { radius } => p.length() - radius,
            AnalyticShape::Torus { major, minor } => {
                DVec2::new(DVec2::new(p.x, p.y).length() - major, p.z).length() - minor
            }
        }
    }

    /// ∇ sdf by central differences (unit away from the medial axis).
    pub fn normal(&self, p: DVec3) -> DVec3 {
        let h = 1e-6;
        DVec3::new(
            self.sdf(p + DVec3::X * h) - self.sdf(p - DVec3::X * h),
            self.sdf(p + DVec3::Y * h) - self.sdf(p - DVec3::Y * h),
            self.sdf(p + DVec3::Z * h) - self.sdf(p - DVec3::Z * h),
        )
        .normalize_or_zero()
    }
}

/// What to ray-cast.
#[derive(Clone, Debug)]
pub struct RaycastSettings {
    pub views: usize,
    pub layout: CameraLayout,
    pub width: u32,
    pub height: u32,
    pub albedo: AlbedoPattern,
    /// Multiplies the albedo (e.g. a reddish or bluish tint).
    pub tint: [f64; 3],
    pub light: Light,
}

impl Default for RaycastSettings {
    fn default() -> Self {
        RaycastSettings {
            views: 16,
            layout: CameraLayout::Full,
            width: 64,
            height: 48,
            albedo: AlbedoPattern::Waves,
            tint: [1.0; 3],
            light: Light {
                direction: DVec3::new(1.0, 0.5, 2.0),
                ambient: 0.3,
                direct: 0.7,
            },
        }
    }
}

/// The ray-cast scene of `shape` seen by [`synth_cameras`] of the settings' layout.
pub fn raycast_scene(shape: AnalyticShape, settings: &RaycastSettings) -> Scene {
    let cameras = synth_cameras(
        settings.layout,
        settings.views,
        settings.width,
        settings.height,
    );
    raycast_views(shape, &cameras, settings)
}

/// The ray-cast scene of `shape` seen by `cameras` (normalised space; `settings.views` and
/// `layout` are not used).
pub fn raycast_views(
    shape: AnalyticShape,
    cameras: &[Camera],
    settings: &RaycastSettings,
) -> Scene {
    let tracer = RayTracerConfig {
        sdf_threshold: 1e-7,
        sphere_tracing_iters: 200,
        ..RayTracerConfig::default()
    };
    let sdf = |p: &[DVec3]| p.iter().map(|&x| shape.sdf(x)).collect::<Vec<f64>>();
    let light = settings.light.direction.normalize();
    let (w, h) = (settings.width, settings.height);
    let views = cameras
        .iter()
        .enumerate()
        .map(|(i, camera)| {
            let dirs: Vec<DVec3> = (0..h)
                .flat_map(|row| (0..w).map(move |col| (col, row)))
                .map(|(col, row)| camera.ray_direction(DVec2::new(col as f64, row as f64)))
                .collect();
            let origins = vec![camera.pose.centre; dirs.len()];
            let traces = trace_surface(&sdf, &origins, &dirs, &tracer);
            let mut image = Grid::filled(w, h, [0.0f32; 3]);
            let mut mask = Grid::filled(w, h, false);
            for (k, trace) in traces.iter().enumerate() {
                if let Trace::Hit { t } = *trace {
                    let x = origins[k] + t * dirs[k];
                    let n = shape.normal(x);
                    let shade =
                        settings.light.ambient + settings.light.direct * n.dot(light).max(0.0);
                    let albedo = settings.albedo.albedo(x);
                    image.data[k] = std::array::from_fn(|c| {
                        (albedo[c] * settings.tint[c] * shade).clamp(0.0, 1.0) as f32
                    });
                    mask.data[k] = true;
                }
            }
            View {
                name: format!("{i:06}"),
                image,
                mask: Some(mask),
                camera: *camera,
            }
        })
        .collect();
    Scene {
        format: Format::Idr,
        root: PathBuf::from("<ray-cast scene>"),
        camera_file: PathBuf::from("<ray-cast scene>"),
        views,
        scale_mat: DMat4::IDENTITY,
        warnings: Vec::new(),
    }
}
