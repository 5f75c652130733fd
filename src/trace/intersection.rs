//! The differentiable ray–surface intersection of IDR: with x₀ = c + t₀v found by tracing
//! (no gradient), the point
//!   x̂(θ) = c + t(θ) v,   t(θ) = t₀ − (f(x₀; θ) − f₀) / (∇ₓf(x₀) · v),
//! with f₀ = f(x₀; θ) and the denominator detached, equals x₀ in value and has the derivative
//! of the exact intersection, dt/dθ = −(∂f/∂θ)/(∇ₓf · v) (implicit function theorem). The
//! denominator is kept away from 0 for grazing rays (∇f ⊥ v) by |∇f·v| ≥ `guard`, sign kept.
//! When the ray itself depends on parameters (camera refinement: c and v tensors of the pose),
//! f is evaluated at x₀ = c + t₀v built from them, and the same formula gives the derivative of
//! the exact intersection with respect to the ray too:
//!   dx̂ = (I − v ∇fᵀ/(∇f·v)) (dc + t₀ dv).

use burn::tensor::Tensor;

/// x̂ (N × 3) for rays with origins `c`, unit directions `v` (N × 3, constants or tensors of the
/// pose) and traced depths `t0` (N × 1, constant), from f(x₀; θ) (`sdf`, N × 1, differentiable,
/// evaluated at x₀ = c + t₀v) and ∇ₓf(x₀) (`gradient`, N × 3, used as a constant) — IDR's
/// `SampleNetwork`.
pub fn differentiable_points(
    sdf: Tensor<2>,
    gradient: Tensor<2>,
    c: Tensor<2>,
    v: Tensor<2>,
    t0: Tensor<2>,
    guard: f64,
) -> Tensor<2> {
    let f0 = sdf.clone().detach();
    let dot = gradient.detach().mul(v.clone()).sum_dim(1);
    // sign(d) · max(|d|, guard), with sign(0) = +1.
    let sign = dot
        .clone()
        .greater_equal_elem(0.0)
        .float()
        .mul_scalar(2.0)
        .sub_scalar(1.0);
    let denom = dot.abs().clamp_min(guard).mul(sign);
    let t = t0.sub(sdf.sub(f0).div(denom));
    c.add(v.mul(t))
}
