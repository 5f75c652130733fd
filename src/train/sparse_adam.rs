//! Adam for the hash-grid tables as tiny-cuda-nn applies it to its encodings' parameters: an
//! entry whose gradient is exactly zero this step — no sample of the batch touched it — is left
//! as it is, moments included, and each entry debiases with its own step count.
//!
//! Dense Adam (burn's, IDR's) decays every entry's moments each step and moves the entry by
//! lr · m̂/(√v̂ + ε) even with g = 0: an entry touched once (m = (1 − β₁) g, v = (1 − β₂) g²) then
//! keeps moving for tens of steps, by lr · Σₖ 0.1 · 0.9ᵏ / √(0.001 · 0.999ᵏ) ≈ 32 lr in all with
//! IDR's β (3.2 lr at once), where an entry touched every step moves by about lr per step. With
//! the table's learning rate of 1e-2 that is 0.3 in feature units from one touch, for the coarse
//! levels' cells in empty space that only the Eikonal samples reach now and then.
//!
//! For an entry i with gᵢ ≠ 0 (and t ← t + 1 for it alone):
//!   mᵢ ← β₁ mᵢ + (1 − β₁) gᵢ,  vᵢ ← β₂ vᵢ + (1 − β₂) gᵢ²,
//!   θᵢ ← θᵢ − lr · √(1 − β₂^tᵢ)/(1 − β₁^tᵢ) · mᵢ / (√vᵢ + ε)
//! (tiny-cuda-nn's `adam_step` for non-matrix parameters; its ε is not scaled by the bias
//! correction, burn's is). With every gᵢ ≠ 0 at every step this is dense Adam.

use burn::optim::{LearningRate, Optimizer, RecordState, StateSink, StateSource};
use burn::tensor::{Device, Tensor};

/// Adam with β₁, β₂, ε that skips the entries of zero gradient (module doc).
#[derive(Clone, Copy, Debug)]
pub struct SparseAdam {
    pub beta_1: f64,
    pub beta_2: f64,
    pub epsilon: f64,
}

/// The per-entry moments and step counts (f32 counts: exact to 2²⁴ steps).
#[derive(Clone)]
pub struct SparseAdamState<const D: usize> {
    pub moment_1: Tensor<D>,
    pub moment_2: Tensor<D>,
    pub steps: Tensor<D>,
}

const LEAVES: [&str; 3] = ["moment_1", "moment_2", "steps"];

impl<const D: usize> SparseAdamState<D> {
    fn zeros_like(tensor: &Tensor<D>) -> Self {
        let zeros = tensor.zeros_like();
        SparseAdamState {
            moment_1: zeros.clone(),
            moment_2: zeros.clone(),
            steps: zeros,
        }
    }

    fn tensors(&self) -> [&Tensor<D>; 3] {
        [&self.moment_1, &self.moment_2, &self.steps]
    }
}

impl<const D: usize> RecordState for SparseAdamState<D> {
    fn state_flatten(&self, prefix: &str, out: &mut StateSink) {
        for (leaf, tensor) in LEAVES.iter().zip(self.tensors()) {
            out.push_tensor(prefix, leaf, tensor.to_data());
        }
    }

    fn state_unflatten(prefix: &str, src: &mut StateSource, device: &Device) -> Option<Self> {
        let mut take = |leaf| {
            src.take_tensor(prefix, leaf)
                .map(|data| Tensor::from_data(data, device))
        };
        Some(SparseAdamState {
            moment_1: take(LEAVES[0])?,
            moment_2: take(LEAVES[1])?,
            steps: take(LEAVES[2])?,
        })
    }
}

impl Optimizer for SparseAdam {
    type State<const D: usize> = SparseAdamState<D>;

    fn step<const D: usize>(
        &self,
        lr: LearningRate,
        tensor: Tensor<D>,
        grad: Tensor<D>,
        state: Option<Self::State<D>>,
    ) -> (Tensor<D>, Option<Self::State<D>>) {
        let SparseAdamState {
            moment_1,
            moment_2,
            steps,
        } = state.unwrap_or_else(|| SparseAdamState::zeros_like(&tensor));
        let touched = grad.clone().not_equal_elem(0.0);
        let (b1, b2) = (self.beta_1, self.beta_2);
        let moment_1 = moment_1.clone().mask_where(
            touched.clone(),
            moment_1
                .mul_scalar(b1)
                .add(grad.clone().mul_scalar(1.0 - b1)),
        );
        let moment_2 = moment_2.clone().mask_where(
            touched.clone(),
            moment_2
                .mul_scalar(b2)
                .add(grad.square().mul_scalar(1.0 - b2)),
        );
        let steps = steps.add(touched.clone().float());
        // √(1 − β₂ᵗ)/(1 − β₁ᵗ) per entry, βᵗ = e^{t ln β}; t ≥ 1 keeps the never-touched entries'
        // factor finite (their step is masked out below).
        let t = steps.clone().clamp_min(1.0);
        let one_minus_power =
            |beta: f64| t.clone().mul_scalar(beta.ln()).exp().neg().add_scalar(1.0);
        let correction = one_minus_power(b2).sqrt().div(one_minus_power(b1));
        let delta = moment_1
            .clone()
            .mul(correction)
            .div(moment_2.clone().sqrt().add_scalar(self.epsilon))
            .mul_scalar(lr)
            .mask_fill(touched.bool_not(), 0.0);
        let state = SparseAdamState {
            moment_1,
            moment_2,
            steps,
        };
        (tensor.sub(delta), Some(state))
    }

    fn to_device<const D: usize>(state: Self::State<D>, device: &Device) -> Self::State<D> {
        SparseAdamState {
            moment_1: state.moment_1.to_device(device),
            moment_2: state.moment_2.to_device(device),
            steps: state.steps.to_device(device),
        }
    }
}
