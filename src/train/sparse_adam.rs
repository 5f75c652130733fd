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
use burn::tensor::{Device, Tensor, TensorData};
use rayon::prelude::*;

/// Adam with β₁, β₂, ε that skips the entries of zero gradient (module doc).
#[derive(Clone, Copy, Debug)]
pub struct SparseAdam {
    pub beta_1: f64,
    pub beta_2: f64,
    pub epsilon: f64,
}

/// The per-entry moments and powers β₁^tᵢ, β₂^tᵢ of each entry's own step count tᵢ (kept as
/// running products: one multiplication per touched entry and step, no per-entry power).
#[derive(Clone)]
pub struct SparseAdamState<const D: usize> {
    pub moment_1: Tensor<D>,
    pub moment_2: Tensor<D>,
    pub beta_1_power: Tensor<D>,
    pub beta_2_power: Tensor<D>,
}

const LEAVES: [&str; 4] = ["moment_1", "moment_2", "beta_1_power", "beta_2_power"];

/// The fewest entries a parallel task of the update takes.
const MIN_CHUNK: usize = 4096;

/// 0 for a power below f32's normal range.
fn flush(power: f32) -> f32 {
    if power < f32::MIN_POSITIVE {
        0.0
    } else {
        power
    }
}

/// The entries of `t` in f32 (the training device's type: no conversion there; on an f64
/// device every entry, touched or not, is rounded to f32 by a step).
fn values<const D: usize>(t: Tensor<D>) -> Vec<f32> {
    t.into_data()
        .convert::<f32>()
        .try_into_vec()
        .expect("float tensor")
}

impl<const D: usize> SparseAdamState<D> {
    /// The state of the tensors in [`LEAVES`]'s order.
    fn from_tensors([moment_1, moment_2, beta_1_power, beta_2_power]: [Tensor<D>; 4]) -> Self {
        SparseAdamState {
            moment_1,
            moment_2,
            beta_1_power,
            beta_2_power,
        }
    }

    fn tensors(&self) -> [&Tensor<D>; 4] {
        [
            &self.moment_1,
            &self.moment_2,
            &self.beta_1_power,
            &self.beta_2_power,
        ]
    }

    fn into_tensors(self) -> [Tensor<D>; 4] {
        [
            self.moment_1,
            self.moment_2,
            self.beta_1_power,
            self.beta_2_power,
        ]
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
        let [m, v, p1, p2] = LEAVES.map(&mut take);
        Some(Self::from_tensors([m?, v?, p1?, p2?]))
    }
}

impl Optimizer for SparseAdam {
    type State<const D: usize> = SparseAdamState<D>;

    /// One fused pass over the entries in f32 (the table has ~10⁶: a dozen tensor operations,
    /// each a pass of its own, cost 30% of a fast.toml step).
    fn step<const D: usize>(
        &self,
        lr: LearningRate,
        tensor: Tensor<D>,
        grad: Tensor<D>,
        state: Option<Self::State<D>>,
    ) -> (Tensor<D>, Option<Self::State<D>>) {
        let (device, shape, dtype) = (tensor.device(), tensor.shape(), tensor.dtype());
        let (mut theta, g) = (values(tensor), values(grad));
        let n = theta.len();
        let [mut m, mut v, mut p1, mut p2] = match state {
            Some(s) => s.into_tensors().map(values),
            None => [vec![0.0; n], vec![0.0; n], vec![1.0; n], vec![1.0; n]],
        };
        let (b1, b2) = (self.beta_1 as f32, self.beta_2 as f32);
        let (lr, epsilon) = (lr as f32, self.epsilon as f32);
        // In parallel chunks: each entry's update is its own (about 4 chunks per thread, at
        // least MIN_CHUNK entries each).
        assert!(
            [g.len(), m.len(), v.len(), p1.len(), p2.len()]
                .iter()
                .all(|&l| l == n),
            "sparse Adam: the state's size differs from the parameter's"
        );
        let chunk = n.div_ceil(4 * rayon::current_num_threads()).max(MIN_CHUNK);
        (
            theta.par_chunks_mut(chunk),
            g.par_chunks(chunk),
            m.par_chunks_mut(chunk),
        )
            .into_par_iter()
            .zip((
                v.par_chunks_mut(chunk),
                p1.par_chunks_mut(chunk),
                p2.par_chunks_mut(chunk),
            ))
            .for_each(|((theta, g, m), (v, p1, p2))| {
                for i in 0..theta.len() {
                    let gi = g[i];
                    if gi == 0.0 {
                        continue;
                    }
                    m[i] = b1 * m[i] + (1.0 - b1) * gi;
                    v[i] = b2 * v[i] + (1.0 - b2) * gi * gi;
                    // Flushed to 0 where f32 would go subnormal (β₁ᵗ after ~830 touches):
                    // 1 − 0 = 1 is the correction's limit anyway, and subnormal arithmetic is
                    // slow on x86.
                    p1[i] = flush(p1[i] * b1);
                    p2[i] = flush(p2[i] * b2);
                    // √(1 − β₂^t)/(1 − β₁^t), t ≥ 1 here: 1 − β₁^t ≥ 1 − β₁ > 0.
                    let correction = (1.0 - p2[i]).sqrt() / (1.0 - p1[i]);
                    theta[i] -= lr * correction * m[i] / (v[i].sqrt() + epsilon);
                }
            });
        let tensor_of = |values: Vec<f32>| {
            Tensor::from_data(TensorData::new(values, shape.clone()), (&device, dtype))
        };
        let state = SparseAdamState::from_tensors([m, v, p1, p2].map(&tensor_of));
        (tensor_of(theta), Some(state))
    }

    fn to_device<const D: usize>(state: Self::State<D>, device: &Device) -> Self::State<D> {
        Self::State::from_tensors(state.into_tensors().map(|t| t.to_device(device)))
    }
}
