//! Fourier positional encoding (NeRF/IDR): γ(x) = [x, sin(2⁰x), cos(2⁰x), …, sin(2^{L−1}x),
//! cos(2^{L−1}x)] for x ∈ ℝ³ (3 + 6L columns), and the pull-back of a gradient by γ(x) to one by
//! x, as ordinary differentiable tensor expressions (burn's autodiff is first-order only, so the
//! network's ∇ₓf is written out): ∂ sin(2ᵏx_i)/∂x_j = δ_ij 2ᵏ cos(2ᵏx_i) and
//! ∂ cos(2ᵏx_i)/∂x_j = −δ_ij 2ᵏ sin(2ᵏx_i).

use burn::tensor::Tensor;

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

/// γ(x) and the derivative of each column by the coordinate it depends on (N × D):
/// 1 for x_i, 2ᵏ cos(2ᵏx_i) for sin(2ᵏx_i), −2ᵏ sin(2ᵏx_i) for cos(2ᵏx_i). Column j depends on
/// x_{j mod 3} only, so the Jacobian ∂γ/∂x is this tensor spread over three columns.
pub fn positional_encoding_with_derivative(x: Tensor<2>, octaves: usize) -> (Tensor<2>, Tensor<2>) {
    let value = positional_encoding(x.clone(), octaves);
    let mut parts = vec![x.ones_like()];
    for k in 0..octaves {
        let f = 2f64.powi(k as i32);
        let scaled = x.clone().mul_scalar(f);
        parts.push(scaled.clone().cos().mul_scalar(f));
        parts.push(scaled.sin().mul_scalar(-f));
    }
    (value, Tensor::cat(parts, 1))
}

/// ∇ₓ of a scalar from its gradient by γ(x) (N × D) and the column derivatives of
/// [`positional_encoding_with_derivative`]: ∂/∂x_i = Σ_{j ≡ i mod 3} g_j · ∂γ_j/∂x_i (N × 3).
pub fn pull_back_through_encoding(g: Tensor<2>, derivative: Tensor<2>) -> Tensor<2> {
    let [n, width] = derivative.dims();
    g.mul(derivative)
        .reshape([n, width / 3, 3])
        .sum_dim(1)
        .reshape([n, 3])
}
