//! IDR's loss (its `IDRLoss`), for a batch of N sampled pixels:
//!   L = w_rgb · L_rgb + w_mask · L_mask + w_eik · L_eik (+ w_sp · L_sp),
//! - L_rgb = (1/N) Σ_{p ∈ S} ‖c_p − ĉ_p‖₁ over the pixels S that are object in both the
//!   network's and the GT mask, colours on IDR's [−1, 1] scale (so 2 × the difference of
//!   [0, 1] values, and IDR's weights keep their balance);
//! - L_mask = (1/(α N)) Σ_{p ∉ S} BCE(σ(−α f_p), m_p), f_p the SDF at the ray's loss point
//!   (its minimum along the ray), as binary cross-entropy with logits −α f_p;
//! - L_eik = mean over the Eikonal points of (‖∇ₓf‖ − 1)²;
//! - L_curv = (ε/ε₀) (1/|P|) Σ_{p ∈ P} |Δf(p)| (Neuralangelo's curvature term, eq. 9; hash
//!   grid only), P the surface points S with surface rendering (the traced x₀, detached: the
//!   sphere tracer's stand-in for the samples near the surface where Neuralangelo's volume
//!   rendering puts its weight; 1/7 of the cost of taking all the Eikonal points) and the
//!   Eikonal points with volume rendering (Neuralangelo's choice): Δf by central differences
//!   at the finest active level's cell ε, scaled by its ratio to the coarsest level's cell
//!   ε₀ = 2r/N₀ (Neuralangelo divides its weight by b^(a−1) = ε₀/ε as levels switch on), so
//!   that the term smooths the coarse shape and leaves the fine levels their detail.
//!   Neuralangelo also ramps the weight up linearly over its first 1% of steps; left out (the
//!   coarse-to-fine levels start the term on a smooth field);
//! - L_sp = (1/|Q|) Σ_{q ∈ Q} exp(−|f(q)| / (σ r)) over uniform points Q of [−r, r]³
//!   (SparseNeuS's sparseness term, volume rendering only): without masks nothing tells an
//!   unseen region (behind the object, under it) to be empty, and a surface there that takes
//!   the background's colour costs the colour term nothing; this term charges every point
//!   near a zero level set, so a surface stays only where the colours need it.
//!
//! Each is a sum over pixels or points divided by a count of the whole batch, so a batch shared
//! out among parts ([`super::parallel`]) passes the whole batch's N, number of Eikonal points
//! and number of uniform points (|Q|) to each part.
//!
//! A term over an empty set is absent (IDR counts it as 0).

use burn::tensor::Tensor;

use crate::config::LossConfig;

/// The terms of IDR's loss.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum LossTerm {
    Rgb,
    Mask,
    Eikonal,
    Sparseness,
    Curvature,
}

impl LossTerm {
    /// Every term, in the order of RUN/log.csv's columns.
    pub const ALL: [LossTerm; 5] = [
        LossTerm::Rgb,
        LossTerm::Mask,
        LossTerm::Eikonal,
        LossTerm::Sparseness,
        LossTerm::Curvature,
    ];

    /// The term's name in logs and messages.
    pub fn name(self) -> &'static str {
        match self {
            LossTerm::Rgb => "rgb",
            LossTerm::Mask => "mask",
            LossTerm::Eikonal => "eikonal",
            LossTerm::Sparseness => "sparseness",
            LossTerm::Curvature => "curvature",
        }
    }

    /// w_term of the module doc's total.
    pub fn weight(self, loss: &LossConfig) -> f64 {
        match self {
            LossTerm::Rgb => loss.rgb_weight,
            LossTerm::Mask => loss.mask_weight,
            LossTerm::Eikonal => loss.eikonal_weight,
            LossTerm::Sparseness => loss.sparseness_weight,
            LossTerm::Curvature => loss.curvature_weight,
        }
    }
}

impl std::fmt::Display for LossTerm {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// Floor under ‖∇f‖² before the square root: d√s/ds is unbounded at s = 0.
const NORM_FLOOR: f64 = 1e-12;

/// Each row of `rows` (M × C) times its pixel's importance weight (M × 1; None: all 1,
/// IDR's uniform sampler — see [`super::sampling`]).
fn weighted(rows: Tensor<2>, weights: Option<Tensor<2>>) -> Tensor<2> {
    match weights {
        Some(w) => rows.mul(w),
        None => rows,
    }
}

/// L_rgb for rgb (M × 3) against the GT (M × 3), both in [0, 1], over `n_pixels` sampled
/// pixels: (2/N) Σ_i w_i ‖rgb_i − gt_i‖₁ (IDR's [−1, 1] scale; w = the pixels' weights).
pub fn rgb_loss(
    rgb: Tensor<2>,
    rgb_gt: Tensor<2>,
    weights: Option<Tensor<2>>,
    n_pixels: usize,
) -> Tensor<1> {
    weighted(rgb.sub(rgb_gt).abs(), weights)
        .sum()
        .mul_scalar(2.0 / n_pixels as f64)
}

/// L_mask for SDF values (K × 1) and GT mask values (K × 1, 0 or 1): (1/(αN)) Σ_i w_i
/// BCE(σ(−α f_i), m_i), w the pixels' weights (None: all 1).
pub fn mask_loss(
    sdf: Tensor<2>,
    mask_gt: Tensor<2>,
    weights: Option<Tensor<2>>,
    alpha: f64,
    n_pixels: usize,
) -> Tensor<1> {
    // BCE with logits z: max(z, 0) − z·y + ln(1 + e^{−|z|}), summed in that order: for y ∈ {0, 1}
    // the first difference is exact (max(z, 0) or max(−z, 0)), so a correctly classified pixel
    // keeps its e^{−|z|}, by log1p (ln(1 + ·) rounds it to 0 in f32 for |z| > 17, and is 6% off
    // at |z| = 16). max(z, 0) as (z + |z|)/2: autodiff's sign(0) = 0 gives it the derivative ½
    // at z = 0, so dBCE/dz = σ(0) − y there (with `clamp_min`, 1 − y).
    let z = sdf.mul_scalar(-alpha);
    let magnitude = z.clone().abs();
    let bce = z
        .clone()
        .add(magnitude.clone())
        .mul_scalar(0.5)
        .sub(z.mul(mask_gt))
        .add(magnitude.neg().exp().log1p());
    weighted(bce, weights)
        .sum()
        .mul_scalar(1.0 / (alpha * n_pixels as f64))
}

/// L_eik for ∇ₓf (P × 3) of a batch of `points` Eikonal points (P of them here, or more when
/// this is a part of the batch): (1/points) Σ (‖∇ₓf‖ − 1)².
pub fn eikonal_loss(gradient: Tensor<2>, points: usize) -> Tensor<1> {
    gradient
        .powi_scalar(2)
        .sum_dim(1)
        .clamp_min(NORM_FLOOR)
        .sqrt()
        .sub_scalar(1.0)
        .powi_scalar(2)
        .sum()
        .div_scalar(points.max(1) as f64)
}

/// L_sp for SDF values f (Q × 1) of a batch of `points` uniform points (Q here, or more when
/// this is a part of the batch), σ r = `scale`: (1/points) Σ exp(−|f| / (σ r)). In (0, 1]
/// per point, 1 on the surface; ∂/∂f = −sign(f) e^{−|f|/(σ r)} / (σ r): pushes f away from 0
/// (autodiff's sign(0) = 0 leaves a point exactly on the surface alone). `scale` > 0 (the
/// config's check).
pub fn sparseness_loss(sdf: Tensor<2>, scale: f64, points: usize) -> Tensor<1> {
    sdf.abs()
        .div_scalar(-scale)
        .exp()
        .sum()
        .div_scalar(points.max(1) as f64)
}

/// L_curv for Δf (P × 1) of a batch of `points` curvature points (P here, or more when this is
/// a part of the batch), `scale` = ε/ε₀: scale · (1/points) Σ |Δf|.
pub fn curvature_loss(laplacian: Tensor<2>, scale: f64, points: usize) -> Tensor<1> {
    laplacian
        .abs()
        .sum()
        .mul_scalar(scale / points.max(1) as f64)
}
