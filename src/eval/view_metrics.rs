//! Image metrics of a trained model on chosen views: each view rendered at its resolution,
//! masked PSNR over the GT mask (IDR's definition) and IoU of the network's mask against the GT;
//! and the same for a coloured mesh rendered by the exact renderer (`idr eval --exact`).

use super::metrics::{mask_iou, masked_psnr};
use crate::config::RunConfig;
use crate::data::{Grid, Mask, RgbImage, Scene, View};
use crate::field::inference::SdfInference;
use crate::field::model::IdrModel;
use crate::mesh::TriMesh;
use crate::raster::render_albedo;
use crate::render::render_view;

/// Image metrics of one view.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct ViewMetrics {
    pub view: String,
    /// Masked PSNR (dB) over the GT mask (the whole image without masks).
    pub psnr: Option<f64>,
    /// IoU of the rendered mask against the GT mask (None without masks).
    pub mask_iou: Option<f64>,
}

/// Renders views `indices` of `scene` (at the scene's resolution) and compares them.
pub fn view_metrics(
    model: &IdrModel,
    config: &RunConfig,
    scene: &Scene,
    indices: &[usize],
) -> Vec<ViewMetrics> {
    let sdf = SdfInference::from_network(&model.sdf);
    indices
        .iter()
        .filter_map(|&i| scene.views.get(i))
        .map(|view| {
            let r = render_view(
                &sdf,
                &model.appearance,
                &view.camera,
                view.image.width,
                view.image.height,
                &config.ray_tracer,
            );
            compare(view, &r.rgb, &r.mask)
        })
        .collect()
}

/// A rendered image and mask of `view` against its photograph and mask.
fn compare(view: &View, rgb: &RgbImage, rendered_mask: &Mask) -> ViewMetrics {
    let all = Grid::filled(view.image.width, view.image.height, true);
    let mask = view.mask.as_ref().unwrap_or(&all);
    ViewMetrics {
        view: view.name.clone(),
        psnr: masked_psnr(rgb, &view.image, mask),
        mask_iou: view.mask.as_ref().and_then(|m| mask_iou(rendered_mask, m)),
    }
}

/// The same metrics for a mesh rendered by the exact renderer (`crate::raster`) with its vertex
/// colours as radiance (`colours`, linear RGB in [0, 1]; `mesh` in normalised coordinates):
/// an evaluation of the surface that does not go through the neural appearance network. The
/// rendered mask is coverage > ½, as `idr synth` makes its masks.
pub fn exact_view_metrics(
    mesh: &TriMesh,
    colours: &[[f64; 3]],
    scene: &Scene,
    indices: &[usize],
) -> Vec<ViewMetrics> {
    indices
        .iter()
        .filter_map(|&i| scene.views.get(i))
        .map(|view| {
            let size = (view.image.width, view.image.height);
            let r = render_albedo(mesh, colours, &view.camera, size, [0.0; 3]);
            let rgb = Grid {
                width: size.0,
                height: size.1,
                data: r.rgb.iter().map(|c| c.map(|v| v as f32)).collect(),
            };
            let mask = Grid {
                width: size.0,
                height: size.1,
                data: r.coverage.iter().map(|&c| c > 0.5).collect(),
            };
            compare(view, &rgb, &mask)
        })
        .collect()
}

/// Mean of the present values.
pub fn mean_of(values: impl Iterator<Item = Option<f64>>) -> Option<f64> {
    let v: Vec<f64> = values.flatten().filter(|v| v.is_finite()).collect();
    (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
}
