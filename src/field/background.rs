//! NeRF++'s inverted-sphere background field (Zhang et al. 2020, "NeRF++"; the `nerf_outside`
//! of NeuS): a NeRF for what lies outside the bounding sphere of radius r, on the coordinates
//!   x′ = (x/‖x‖, r/‖x‖) ∈ S² × (0, 1],   ‖x‖ clamped to ≥ r (NeuS clips it at 1),
//! which map the whole unbounded outside onto a bounded set, so that a point at infinity is as
//! well represented as one on the sphere. Layers (NeRF's with view directions):
//!   h = ReLU-MLP(γ(x′)),   density σ = softplus(w_σ · h),
//!   rgb = sigmoid(W_c · ReLU(W_v [h, γ(v)]))   (W_v: one layer of half the last width),
//! with γ the Fourier encoding of [`super::encoding`] (L octaves of each coordinate). NeRF's
//! `feature_linear` (a linear map of h before the concatenation) is left out: the next layer
//! is linear in h already. Composited along a ray by [`crate::render::volume::background_colour`].

use burn::module::Module;
use burn::tensor::activation::softplus;
use burn::tensor::{Device, Tensor};
use rand::SeedableRng;

use super::dense::Dense;
use super::encoding::positional_encoding;
use crate::config::BackgroundFieldConfig;

/// Width of γ(y) for a `dims`-vector y and L = `octaves`: dims · (1 + 2L).
fn encoded_width(dims: usize, octaves: usize) -> usize {
    dims * (1 + 2 * octaves)
}

/// The field.
#[derive(Module, Debug)]
pub struct BackgroundField {
    trunk: Vec<Dense>,
    density: Dense,
    view: Dense,
    colour: Dense,
    #[module(skip)]
    octaves: usize,
    #[module(skip)]
    view_octaves: usize,
}

/// The densities (N × 1, ≥ 0) and colours (N × 3, in (0, 1)) of N points.
pub struct BackgroundSamples {
    pub density: Tensor<2>,
    pub rgb: Tensor<2>,
}

/// x′ = (x/‖x‖, r/‖x‖) of N × 3 points, ‖x‖ clamped to ≥ r (N × 4). The clamp acts on ‖x‖²
/// before the square root, whose derivative 1/(2√s) is then never taken at s = 0.
pub fn inverted_sphere_coordinates(x: Tensor<2>, radius: f64) -> Tensor<2> {
    let norm = x
        .clone()
        .powi_scalar(2)
        .sum_dim(1)
        .clamp_min(radius * radius)
        .sqrt();
    let inverse = norm.recip();
    Tensor::cat(vec![x.mul(inverse.clone()), inverse.mul_scalar(radius)], 1)
}

impl BackgroundField {
    /// PyTorch's default initialisation of every layer, seeded.
    pub fn new(config: &BackgroundFieldConfig, seed: u64, device: &Device) -> Self {
        let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
        let mut layer = |d_in: usize, d_out: usize| {
            Dense::pytorch_default(d_in, d_out, false, &mut rng, device)
        };
        let mut width = encoded_width(4, config.multires);
        let trunk = config
            .hidden
            .iter()
            .map(|&w| {
                let dense = layer(width, w);
                width = w;
                dense
            })
            .collect();
        let half = (width / 2).max(1);
        BackgroundField {
            trunk,
            density: layer(width, 1),
            view: layer(width + encoded_width(3, config.multires_view), half),
            colour: layer(half, 3),
            octaves: config.multires,
            view_octaves: config.multires_view,
        }
    }

    /// σ and rgb at points `x` (N × 3, normalised space, outside the sphere of radius
    /// `radius`) seen along unit directions `dirs` (N × 3).
    pub fn forward(&self, x: Tensor<2>, dirs: Tensor<2>, radius: f64) -> BackgroundSamples {
        let mut h = positional_encoding(inverted_sphere_coordinates(x, radius), self.octaves);
        for layer in &self.trunk {
            h = layer.forward(h).clamp_min(0.0);
        }
        let density = softplus(self.density.forward(h.clone()), 1.0);
        let v = positional_encoding(dirs, self.view_octaves);
        let hidden = self.view.forward(Tensor::cat(vec![h, v], 1)).clamp_min(0.0);
        // σ(u) = (tanh(u/2) + 1)/2 (burn's sigmoid rounds through f32; see the appearance).
        let rgb = self
            .colour
            .forward(hidden)
            .mul_scalar(0.5)
            .tanh()
            .add_scalar(1.0)
            .mul_scalar(0.5);
        BackgroundSamples { density, rgb }
    }

    /// The layers, input to output (for the NaN guard).
    pub fn layers(&self) -> Vec<&Dense> {
        let mut layers: Vec<&Dense> = self.trunk.iter().collect();
        layers.extend([&self.density, &self.view, &self.colour]);
        layers
    }
}
