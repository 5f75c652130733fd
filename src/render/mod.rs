//! Rendering a trained model into a view: per pixel, the sphere-traced surface point (no
//! gradient), its normal n = ∇ₓf/‖∇ₓf‖, depth along the ray, and the appearance network's
//! colour M(x, ∇ₓf, z, −v). Rays go in chunks, each chunk traced in parallel; pixels whose ray
//! finds no surface are background (black, zero normal, depth 0, mask false).
//!
//! A rendered view is written as rgb/normal/mask PNGs and normal/depth EXRs
//! ([`write_rendered`]); [`check_swap`] says whether one run's appearance network can shade
//! another's geometry. [`surface`]: a trained model's surface as a mesh (extraction, vertex
//! colours); [`frames`]: training views or novel-view paths rendered into a folder; [`volume`]:
//! NeuS's volume rendering of the SDF (samples along rays, compositing), which training uses.

use burn::module::Module;
use burn::tensor::Tensor;
use glam::DVec3;

pub mod frames;
pub mod surface;
pub mod volume;

use crate::camera::{pixel_rays, Camera};
use crate::config::{RayTracerConfig, RunConfig};
use crate::data::image::{write_exr_rgb, write_exr_scalar, write_mask_png, write_rgb_png};
use crate::data::{Grid, Mask, RgbImage};
use crate::error::Result;
use crate::field::appearance::AppearanceNetwork;
use crate::field::inference::{SdfEvaluation, SdfInference};
use crate::field::tensor::{point_values, tensor_from};
use crate::trace::occupancy::occupancy_grid;
use crate::trace::sphere_tracing::{trace_with, Trace};

/// Rays per chunk.
const CHUNK: usize = 8192;

/// The images of one rendered view.
#[derive(Clone, Debug)]
pub struct RenderedView {
    pub rgb: RgbImage,
    /// Unit normals in normalised space (zero off the object).
    pub normal: Grid<[f32; 3]>,
    /// Distance along the (unit) ray in normalised units (0 off the object).
    pub depth: Grid<f32>,
    pub mask: Mask,
}

impl RenderedView {
    /// Normals mapped to colours, (n + 1)/2 (black off the object).
    pub fn normal_image(&self) -> RgbImage {
        Grid {
            width: self.normal.width,
            height: self.normal.height,
            data: self
                .normal
                .data
                .iter()
                .zip(&self.mask.data)
                .map(|(n, &m)| {
                    if m {
                        n.map(|v| 0.5 * (v + 1.0))
                    } else {
                        [0.0; 3]
                    }
                })
                .collect(),
        }
    }
}

/// The appearance network's colours M(x, ∇ₓf, z, v) at points x (normalised space) with their
/// SDF evaluation (feature and gradient) and the network's view input v (= −ray direction), as
/// flat rgb values. `appearance` should be a `valid()` copy (no autodiff graph).
pub fn shade(
    appearance: &AppearanceNetwork,
    points: &[DVec3],
    eval: &SdfEvaluation,
    view: &[DVec3],
) -> Vec<f32> {
    let device = appearance.layers()[0].v().val().device();
    let fs = eval.feature.len() / points.len().max(1);
    let feature = if fs > 0 {
        tensor_from(eval.feature.clone(), fs, &device)
    } else {
        Tensor::<2>::zeros([points.len(), 0], &device)
    };
    appearance
        .forward(
            tensor_from(point_values(points), 3, &device),
            tensor_from(
                eval.gradient.iter().flatten().copied().collect(),
                3,
                &device,
            ),
            feature,
            tensor_from(point_values(view), 3, &device),
        )
        .into_data()
        .convert::<f32>()
        .try_to_vec()
        .expect("float tensor")
}

/// Renders `camera` at width × height with geometry `sdf` and appearance `appearance`. With
/// `tracer.occupancy`, through an occupancy grid built from `sdf` first, of at most one cell
/// per pixel (R = min(occupancy_resolution, ⌊∛(width · height)⌋), so that the build costs no
/// more than one evaluation per ray).
pub fn render_view(
    sdf: &SdfInference,
    appearance: &AppearanceNetwork,
    camera: &Camera,
    width: u32,
    height: u32,
    tracer: &RayTracerConfig,
) -> RenderedView {
    let count = width as usize * height as usize;
    let appearance = appearance.valid();
    let mut rgb = Grid::filled(width, height, [0.0f32; 3]);
    let mut normal = Grid::filled(width, height, [0.0f32; 3]);
    let mut depth = Grid::filled(width, height, 0.0f32);
    let mut mask = Grid::filled(width, height, false);
    let pixels: Vec<usize> = (0..count).collect();
    let resolution = (count as f64).cbrt().floor() as usize;
    let occupancy = (resolution >= 4)
        .then(|| {
            let coarse = RayTracerConfig {
                occupancy_resolution: tracer.occupancy_resolution.min(resolution),
                ..tracer.clone()
            };
            occupancy_grid(&|p| sdf.sdf(p), &coarse, None)
        })
        .flatten();
    for chunk in pixels.chunks(CHUNK) {
        let (origins, dirs) = pixel_rays(camera, width, chunk);
        let traces = trace_with(
            &|p| sdf.sdf(p),
            &origins,
            &dirs,
            tracer,
            occupancy.as_ref(),
            false,
        );
        let hits: Vec<(usize, f64)> = traces
            .iter()
            .enumerate()
            .filter_map(|(k, t)| match *t {
                Trace::Hit { t } => Some((k, t)),
                _ => None,
            })
            .collect();
        if hits.is_empty() {
            continue;
        }
        let points: Vec<DVec3> = hits
            .iter()
            .map(|&(k, t)| origins[k] + t * dirs[k])
            .collect();
        let eval = sdf.evaluate(&points, true, true);
        let view: Vec<DVec3> = hits.iter().map(|&(k, _)| -dirs[k]).collect();
        let colours = shade(&appearance, &points, &eval, &view);
        for (j, &(k, t)) in hits.iter().enumerate() {
            let p = chunk[k];
            let g = DVec3::from_array(eval.gradient[j].map(f64::from));
            rgb.data[p] = [colours[3 * j], colours[3 * j + 1], colours[3 * j + 2]];
            normal.data[p] = g.normalize_or_zero().as_vec3().to_array();
            depth.data[p] = t as f32;
            mask.data[p] = true;
        }
    }
    RenderedView {
        rgb,
        normal,
        depth,
        mask,
    }
}

/// Writes DIR/NAME_rgb.png, NAME_normal.png, NAME_normal.exr, NAME_depth.exr, NAME_mask.png.
pub fn write_rendered(dir: &std::path::Path, name: &str, view: &RenderedView) -> Result<()> {
    let path = |kind: &str| dir.join(format!("{name}_{kind}"));
    let (w, h) = (view.rgb.width, view.rgb.height);
    write_rgb_png(&path("rgb.png"), &view.rgb)?;
    write_rgb_png(&path("normal.png"), &view.normal_image())?;
    write_exr_rgb(&path("normal.exr"), w, h, &view.normal.data)?;
    write_exr_scalar(&path("depth.exr"), w, h, "Z", &view.depth.data)?;
    write_mask_png(&path("mask.png"), &view.mask)
}

/// Whether the appearance network of run B can shade the geometry of run A: it reads A's
/// feature vector z, so the feature sizes must agree (x, n and v are the same quantities in
/// every run; B's own view encoding and mode go with B's network). The message names the
/// setting that differs.
pub fn check_swap(geometry: &RunConfig, appearance: &RunConfig) -> std::result::Result<(), String> {
    if geometry.feature_size != appearance.feature_size {
        return Err(format!(
            "feature_size differs: the geometry run has {} features, the appearance network reads {}",
            geometry.feature_size, appearance.feature_size
        ));
    }
    Ok(())
}
