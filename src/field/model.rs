//! The IDR model: the geometry (SDF network, with its feature z) and the appearance (surface
//! light field) as one burn module — what a checkpoint holds. The two halves stay separate
//! fields, so one run's geometry can be paired with another run's appearance.

use burn::module::Module;
use burn::tensor::Device;

use super::appearance::AppearanceNetwork;
use super::sdf::SdfNetwork;
use crate::config::RunConfig;

/// Geometry + appearance.
#[derive(Module, Debug)]
pub struct IdrModel {
    pub sdf: SdfNetwork,
    pub appearance: AppearanceNetwork,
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
        }
    }
}
