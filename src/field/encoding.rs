//! Fourier positional encoding (NeRF/IDR): γ(x) = [x, sin(2⁰x), cos(2⁰x), …, sin(2^{L−1}x),
//! cos(2^{L−1}x)] for x ∈ ℝ³ (3 + 6L columns), and its Jacobian with respect to x, carried
//! forward so that the network's ∇ₓf is an ordinary differentiable tensor expression
//! (burn's autodiff is first-order only).
//!
//! Jacobians are stored as three row blocks: for N points, a (3N) × D tensor whose block j
//! (rows jN … (j+1)N) is ∂γ/∂x_j. ∂ sin(2ᵏx_i)/∂x_j = δ_ij 2ᵏ cos(2ᵏx_i) and
//! ∂ cos(2ᵏx_i)/∂x_j = −δ_ij 2ᵏ sin(2ᵏx_i).

use burn::tensor::{Device, Tensor, TensorData};

/// Width of γ(x) for `octaves` = L: 3 + 6L.
pub fn encoding_width(octaves: usize) -> usize {
    3 + 6 * octaves
}

/// γ(x) for N × 3 points.
pub fn positional_encoding(x: Tensor<2>, octaves: usize) -> Tensor<2> {
    let mut parts = vec![x.clone()];
    for k in 0..octaves {
        let scaled = x.clone().mul_scalar(2f64.powi(k as i32));
        parts.push(scaled.clone().sin());
        parts.push(scaled.cos());
    }
    Tensor::cat(parts, 1)
}

/// The 1 × 3 row with a one at column j.
fn unit_row(j: usize, device: &Device, like: &Tensor<2>) -> Tensor<2> {
    let mut row = [0.0f64; 3];
    row[j] = 1.0;
    Tensor::<2>::from_data(TensorData::new(row.to_vec(), [1, 3]), device).cast(like.dtype())
}

/// γ(x) and its Jacobian blocks ((3N) × D, see the module doc).
pub fn positional_encoding_with_jacobian(x: Tensor<2>, octaves: usize) -> (Tensor<2>, Tensor<2>) {
    let device = x.device();
    let n = x.dims()[0];
    let value = positional_encoding(x.clone(), octaves);
    let blocks: Vec<Tensor<2>> = (0..3)
        .map(|j| {
            let e = unit_row(j, &device, &x);
            let mut parts = vec![e.clone().repeat(&[n, 1])];
            for k in 0..octaves {
                let f = 2f64.powi(k as i32);
                let scaled = x.clone().mul_scalar(f);
                parts.push(scaled.clone().cos().mul_scalar(f).mul(e.clone()));
                parts.push(scaled.sin().mul_scalar(-f).mul(e.clone()));
            }
            Tensor::cat(parts, 1)
        })
        .collect();
    (value, Tensor::cat(blocks, 0))
}
