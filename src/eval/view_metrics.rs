//! Image metrics of a trained model on chosen views: each view rendered at its resolution,
//! masked PSNR over the GT mask (IDR's definition) and IoU of the network's mask against the GT.

use super::metrics::{mask_iou, masked_psnr};
use crate::config::RunConfig;
use crate::data::{Grid, Scene};
use crate::field::inference::SdfInference;
use crate::field::model::IdrModel;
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
            let all = Grid::filled(view.image.width, view.image.height, true);
            let mask = view.mask.as_ref().unwrap_or(&all);
            ViewMetrics {
                view: view.name.clone(),
                psnr: masked_psnr(&r.rgb, &view.image, mask),
                mask_iou: view.mask.as_ref().and_then(|m| mask_iou(&r.mask, m)),
            }
        })
        .collect()
}

/// Mean of the present values.
pub fn mean_of(values: impl Iterator<Item = Option<f64>>) -> Option<f64> {
    let v: Vec<f64> = values.flatten().filter(|v| v.is_finite()).collect();
    (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
}
