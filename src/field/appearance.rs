//! The appearance network of IDR (its `RenderingNetwork`), a surface light field
//! M(x, n, z, v; γ) → rgb: ReLU layers over the concatenation of the surface point x, the
//! encoded view direction γ(v), the normal n = ∇ₓf and the feature z, by mode — `idr` all four,
//! `no_view_dir` without v, `no_normal` without n — and a tanh (mapped to [0, 1] as
//! (tanh + 1)/2) or sigmoid output. Geometry and appearance share only (x, n, z), so one scene's
//! appearance network can shade another scene's geometry.

use burn::module::Module;
use burn::tensor::{Device, Tensor};
use rand::SeedableRng;

use super::dense::Dense;
use super::encoding::{encoding_width, positional_encoding};
use crate::config::{AppearanceMode, AppearanceNetworkConfig, ColorOutput};

/// Width of the network's input for a mode: 3 (x) + γ(v) + 3 (n) + |z|.
pub fn appearance_input_width(
    mode: AppearanceMode,
    view_octaves: usize,
    feature_size: usize,
) -> usize {
    let view = if mode == AppearanceMode::NoViewDir {
        0
    } else {
        encoding_width(view_octaves)
    };
    let normal = if mode == AppearanceMode::NoNormal {
        0
    } else {
        3
    };
    3 + view + normal + feature_size
}

/// The network.
#[derive(Module, Debug)]
pub struct AppearanceNetwork {
    layers: Vec<Dense>,
    #[module(skip)]
    mode: AppearanceMode,
    #[module(skip)]
    view_octaves: usize,
    #[module(skip)]
    output: ColorOutput,
}

impl AppearanceNetwork {
    /// PyTorch's default initialisation (U(−1/√d_in, 1/√d_in)), seeded.
    pub fn new(
        config: &AppearanceNetworkConfig,
        feature_size: usize,
        seed: u64,
        device: &Device,
    ) -> Self {
        let mut dims = vec![appearance_input_width(
            config.mode,
            config.multires_view,
            feature_size,
        )];
        dims.extend(&config.hidden);
        dims.push(3);
        let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
        let layers = dims
            .windows(2)
            .map(|d| Dense::pytorch_default(d[0], d[1], config.weight_norm, &mut rng, device))
            .collect();
        AppearanceNetwork {
            layers,
            mode: config.mode,
            view_octaves: config.multires_view,
            output: config.output,
        }
    }

    /// rgb in [0, 1] (N × 3) at points x with normals n, features z and view directions v
    /// (all N × ·).
    pub fn forward(
        &self,
        x: Tensor<2>,
        normal: Tensor<2>,
        feature: Tensor<2>,
        view: Tensor<2>,
    ) -> Tensor<2> {
        let mut parts = vec![x];
        if self.mode != AppearanceMode::NoViewDir {
            parts.push(positional_encoding(view, self.view_octaves));
        }
        if self.mode != AppearanceMode::NoNormal {
            parts.push(normal);
        }
        if feature.dims()[1] > 0 {
            parts.push(feature);
        }
        let mut h = Tensor::cat(parts, 1);
        let last = self.layers.len() - 1;
        for (l, layer) in self.layers.iter().enumerate() {
            h = layer.forward(h);
            if l < last {
                h = h.clamp_min(0.0);
            }
        }
        // (tanh(u) + 1)/2, or σ(u) = (tanh(u/2) + 1)/2 (burn's sigmoid rounds through f32).
        let u = match self.output {
            ColorOutput::Tanh => h,
            ColorOutput::Sigmoid => h.mul_scalar(0.5),
        };
        u.tanh().add_scalar(1.0).mul_scalar(0.5)
    }

    /// The layers, input to output.
    pub fn layers(&self) -> &[Dense] {
        &self.layers
    }
}
