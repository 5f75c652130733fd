//! The hash-grid tables' Adam (`sdf.hashgrid.sparse_adam`, `src/train/sparse_adam.rs`) against
//! closed forms and burn's dense Adam: an entry without a gradient stays where it is (dense
//! Adam keeps moving it), each entry's first step is lr · sign(g), with every gradient non-zero
//! it is dense Adam. Its state through a checkpoint: tests/train.rs (a resumed hash-grid run
//! ends with the table of an uninterrupted one, with either Adam).

use burn::optim::{AdamConfig, Optimizer};
use burn::tensor::{Device, FloatDType, Tensor, TensorData};
use idr::field::device::cpu_device;
use idr::train::sparse_adam::SparseAdam;

fn device() -> Device {
    cpu_device(FloatDType::F64).expect("f64 CPU device")
}

fn tensor(values: &[f64]) -> Tensor<1> {
    Tensor::from_data(TensorData::new(values.to_vec(), [values.len()]), &device())
}

fn values(t: &Tensor<1>) -> Vec<f64> {
    t.to_data().convert::<f64>().try_to_vec().unwrap()
}

const ADAM: SparseAdam = SparseAdam {
    beta_1: 0.9,
    beta_2: 0.999,
    epsilon: 1e-15,
};
const LR: f64 = 0.01;

#[test]
fn an_entry_without_a_gradient_stays_and_each_first_step_is_the_learning_rate() {
    let x = tensor(&[1.0, 2.0, 3.0]);
    let (x1, state) = ADAM.step(LR, x, tensor(&[0.5, 0.0, -4.0]), None);
    // A first step: m̂/√v̂ = g/|g| (the update runs in f32, the training device's type).
    let expected = [1.0 - LR, 2.0, 3.0 + LR];
    for (a, b) in values(&x1).iter().zip(expected) {
        assert!((a - b).abs() < 1e-6, "{a} against {b}");
    }
    let state = state.unwrap();
    assert_eq!(
        values(&state.beta_1_power),
        [0.9f32 as f64, 1.0, 0.9f32 as f64]
    );
    assert_eq!(values(&state.moment_1)[1], 0.0);
    // Step 2 touches only the middle entry: its own first step; the others keep their values.
    let (x2, state) = ADAM.step(LR, x1.clone(), tensor(&[0.0, 2.0, 0.0]), Some(state));
    let (before, after) = (values(&x1), values(&x2));
    assert_eq!((after[0], after[2]), (before[0], before[2]));
    assert!((after[1] - (2.0 - LR)).abs() < 1e-6, "{}", after[1]);
    assert_eq!(values(&state.unwrap().beta_2_power), [0.999f32 as f64; 3]);
    // burn's dense Adam moves the untouched first entry on by its momentum ((0.9/1.9)/
    // √(0.999/1.999) ≈ 0.67 of the first step, after debiasing).
    let dense = AdamConfig::new().with_epsilon(1e-15).build();
    let (d1, s) = dense.step(
        LR,
        tensor(&[1.0, 2.0, 3.0]),
        tensor(&[0.5, 0.0, -4.0]),
        None,
    );
    let (d2, _) = dense.step(LR, d1.clone(), tensor(&[0.0, 2.0, 0.0]), s);
    let moved = values(&d1)[0] - values(&d2)[0];
    assert!(
        moved > 0.4 * LR,
        "dense Adam moved the untouched entry by {moved}"
    );
}

/// A table of ~10⁵ entries, updated in parallel chunks: every entry gets its own closed form
/// (lr · sign(g) on a first touch, nothing without a gradient), chunk borders included.
#[test]
fn a_large_table_updates_each_entry_by_its_own_gradient() {
    let n = 100_003;
    let x: Vec<f64> = (0..n).map(|i| (i % 97) as f64 * 0.01).collect();
    let g: Vec<f64> = (0..n)
        .map(|i| match i % 3 {
            0 => 0.0,
            1 => 0.5 + (i % 7) as f64,
            _ => -1.0 - (i % 5) as f64,
        })
        .collect();
    let (x1, state) = ADAM.step(LR, tensor(&x), tensor(&g), None);
    let after = values(&x1);
    let powers = values(&state.unwrap().beta_1_power);
    for i in 0..n {
        let expected = x[i] - LR * g[i].signum() * f64::from(g[i] != 0.0);
        assert!(
            (after[i] - expected).abs() < 1e-6,
            "entry {i}: {} against {expected}",
            after[i]
        );
        let power = if g[i] == 0.0 { 1.0 } else { 0.9f32 as f64 };
        assert_eq!(powers[i], power, "entry {i}");
    }
}

#[test]
fn with_every_gradient_non_zero_it_is_dense_adam() {
    // burn keeps β in f32 (the same β here) and debiases in f32: 1 − β₂ᵗ at t = 1 is 0.001
    // within ~1e-4 relative, so the two agree to ~1e-4 of the distance moved (8 steps of ~lr),
    // where any difference in the method would be of the order of lr.
    let sparse = SparseAdam {
        beta_1: f64::from(0.9f32),
        beta_2: f64::from(0.999f32),
        epsilon: 1e-15,
    };
    let dense = AdamConfig::new()
        .with_beta_1(0.9)
        .with_beta_2(0.999)
        .with_epsilon(1e-15)
        .build();
    let (mut sparse_x, mut dense_x) = (tensor(&[0.3, -1.2, 2.0]), tensor(&[0.3, -1.2, 2.0]));
    let (mut sparse_state, mut dense_state) = (None, None);
    for k in 0..8 {
        let g = [
            1.0 + k as f64,
            -0.5 * (k as f64 + 1.0).sin(),
            0.01 * (k % 3 + 1) as f64,
        ];
        (sparse_x, sparse_state) = sparse.step(LR, sparse_x, tensor(&g), sparse_state);
        (dense_x, dense_state) = dense.step(LR, dense_x, tensor(&g), dense_state);
    }
    for (a, b) in values(&sparse_x).iter().zip(values(&dense_x)) {
        assert!((a - b).abs() < 1e-5, "{a} against {b}");
    }
}

#[test]
fn the_hash_grid_table_gets_the_sparse_adam_when_asked() {
    use burn::optim::GradientsParams;
    use idr::config::{RunConfig, SdfEncoding};
    use idr::field::model::IdrModel;
    use idr::train::update::{learning_rates, network_optimizer};
    // The optimiser's record after one step: burn's Adam keeps two moments per parameter, the
    // sparse one four tensors for the table (moments and powers): two more.
    let counts = [false, true].map(|sparse_adam| {
        let mut config = RunConfig::default();
        config.sdf.encoding = SdfEncoding::Hashgrid;
        (config.sdf.hidden, config.sdf.skip_in) = (vec![32, 32], vec![]);
        config.sdf.hashgrid.log2_table_size = 10;
        config.sdf.hashgrid.sparse_adam = sparse_adam;
        let d = device();
        let model = IdrModel::new(&config, &d);
        let x = Tensor::<1>::from_data(
            TensorData::new(vec![0.1, -0.2, 0.3, 0.5, 0.4, -0.6], [6]),
            &d,
        )
        .reshape([2, 3]);
        let loss = model.sdf.forward(x).sdf.sum();
        let grads = GradientsParams::from_grads(loss.backward(), &model);
        let mut optimizer = network_optimizer(&config);
        optimizer.step(learning_rates(&config, 1e-3), model, grads);
        optimizer.to_record().len()
    });
    assert_eq!(counts[1], counts[0] + 2, "{counts:?}");
}
