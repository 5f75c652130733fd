//! The IDR model: the geometry (SDF network, with its feature z) and the appearance (surface
//! light field) as one burn module — what a checkpoint holds. The two halves stay separate
//! fields, so one run's geometry can be paired with another run's appearance; the volume
//! renderer's variance and background colour ride along (unused by surface rendering), and,
//! with `volume.background_model = "field"`, NeRF++'s background field.

use burn::module::Module;
use burn::tensor::{Device, Tensor};

use super::appearance::AppearanceNetwork;
use super::background::BackgroundField;
use super::sdf::SdfNetwork;
use super::volume_params::VolumeParams;
use crate::config::{BackgroundModel, RunConfig};

/// Geometry + appearance.
#[derive(Module, Debug)]
pub struct IdrModel {
    pub sdf: SdfNetwork,
    pub appearance: AppearanceNetwork,
    /// NeuS's variance and the background colour (trained by the volume renderer only).
    pub volume: VolumeParams,
    /// What lies outside the bounding sphere, for the volume renderer (`None`: the constant
    /// colour of `volume`).
    pub background: Option<BackgroundField>,
}

impl IdrModel {
    /// Initial networks for `config`, seeded by `config.train.seed`.
    pub fn new(config: &RunConfig, device: &Device) -> Self {
        let seed = config.train.seed;
        IdrModel {
            sdf: SdfNetwork::new(&config.sdf, config.feature_size, seed, device),
            appearance: AppearanceNetwork::new(
                &config.appearance,
                config.feature_size,
                seed.wrapping_add(1),
                device,
            ),
            volume: VolumeParams::new(&config.volume, device),
            background: (config.volume.background_model == BackgroundModel::Field).then(|| {
                BackgroundField::new(
                    &config.volume.background_field,
                    seed.wrapping_add(2),
                    device,
                )
            }),
        }
    }
}

impl IdrModel {
    /// The first layer whose effective weight (weight normalisation applied) or bias holds a
    /// NaN or Inf, named like `sdf layer 3` (or the hash-grid table, or `volume parameters`).
    pub fn non_finite_weight(&self) -> Option<String> {
        // Off the autodiff graph (see `SdfInference::from_network`).
        let model = self.valid();
        let finite = |t: Tensor<2>| t.abs().sum().into_scalar::<f64>().is_finite();
        if let Some(grid) = model.sdf.hashgrid() {
            if !finite(grid.table().val()) {
                return Some("sdf hash-grid table".into());
            }
        }
        let background = model.background.as_ref().map(|b| b.layers());
        let networks = [
            ("sdf", model.sdf.layers().iter().collect::<Vec<_>>()),
            ("appearance", model.appearance.layers().iter().collect()),
            ("background", background.unwrap_or_default()),
        ];
        let layer = networks.iter().find_map(|(name, layers)| {
            layers.iter().enumerate().find_map(|(l, layer)| {
                let ok = finite(layer.weight()) && finite(layer.bias().unsqueeze_dim::<2>(0));
                (!ok).then(|| format!("{name} layer {l}"))
            })
        });
        layer.or_else(|| (!model.volume.is_finite()).then(|| "volume parameters".to_string()))
    }
}
