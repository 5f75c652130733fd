//! The learnable scalars of NeuS's volume rendering, as one burn module of the model: the
//! variance v of NeuS's `SingleVarianceNetwork`, whose sharpness s = exp(κ v) (κ =
//! `volume.variance_scale`, 10 in NeuS) sets the logistic density Φ_s(x) = 1/(1 + e^{−s x}),
//! and the logit b of the constant background colour σ(b) (a learned colour for what lies
//! outside the bounding sphere). A surface-rendered run carries them untouched.

use burn::module::{Module, Param};
use burn::tensor::activation::sigmoid;
use burn::tensor::{Device, Tensor, TensorData};

use crate::config::VolumeConfig;

/// Most and least sharpness s (NeuS clips inv_s to [1e-6, 1e6]).
const SHARPNESS_RANGE: (f64, f64) = (1e-6, 1e6);
/// The start colour c₀ is clamped into [ε, 1 − ε] before its logit ln(c₀/(1 − c₀)) is taken
/// (σ′ = c₀(1 − c₀) ≥ ~ε there: a black or white start can still learn).
const LOGIT_GUARD: f64 = 1e-2;

/// NeuS's variance and the background colour.
#[derive(Module, Debug)]
pub struct VolumeParams {
    variance: Param<Tensor<1>>,
    background: Param<Tensor<1>>,
}

/// ln(c/(1 − c)) of c clamped into [ε, 1 − ε], so that c = 0 or 1 stays finite.
pub fn logit(c: f64) -> f64 {
    let c = c.clamp(LOGIT_GUARD, 1.0 - LOGIT_GUARD);
    (c / (1.0 - c)).ln()
}

impl VolumeParams {
    /// v = `init_variance`, the background colour `config.background`.
    pub fn new(config: &VolumeConfig, device: &Device) -> Self {
        Self::with_background(config, config.background, device)
    }

    /// v = `init_variance`, the background colour `background`.
    pub fn with_background(config: &VolumeConfig, background: [f64; 3], device: &Device) -> Self {
        let one = |values: Vec<f64>| {
            let n = values.len();
            Param::from_tensor(Tensor::<1>::from_data(TensorData::new(values, [n]), device))
        };
        VolumeParams {
            variance: one(vec![config.init_variance]),
            background: one(background.iter().map(|&c| logit(c)).collect()),
        }
    }

    /// s = exp(κ v), clamped to NeuS's range (a 1 × 1 tensor).
    pub fn sharpness(&self, variance_scale: f64) -> Tensor<2> {
        let (lo, hi) = SHARPNESS_RANGE;
        self.variance
            .val()
            .mul_scalar(variance_scale)
            .exp()
            .clamp(lo, hi)
            .unsqueeze_dim::<2>(0)
    }

    /// The background colour σ(b) (1 × 3); constant when `learn` is false.
    pub fn background(&self, learn: bool) -> Tensor<2> {
        let b = self.background.val();
        let b = if learn { b } else { b.detach() };
        sigmoid(b).unsqueeze_dim::<2>(0)
    }

    /// v and σ(b) as plain numbers.
    pub fn values(&self) -> (f64, [f64; 3]) {
        let v = self.variance.val().into_scalar::<f64>();
        let b: Vec<f64> = sigmoid(self.background.val())
            .into_data()
            .convert::<f64>()
            .try_to_vec()
            .expect("float tensor");
        (v, [b[0], b[1], b[2]])
    }

    /// Whether v and b are finite.
    pub fn is_finite(&self) -> bool {
        let sum = self
            .variance
            .val()
            .abs()
            .sum()
            .add(self.background.val().abs().sum());
        sum.into_scalar::<f64>().is_finite()
    }
}
