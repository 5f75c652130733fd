//! Products with the Jacobian of a derivative render, for Gauss–Newton and conjugate
//! gradients without forming it: J is the (3·W·H) × P matrix J₍₃ₚ₊꜀₎ᵢ = ∂rgb_c(pixel p)/∂θᵢ
//! (pixels in row-major order, then R, G, B; P = [`super::ParamLayout::count`] parameters),
//! whose rows are the sparse gradients of [`Derivatives::rgb`].

use super::render::Derivatives;

impl Derivatives {
    /// J·v = (Σᵢ ∂rgb_c(p)/∂θᵢ vᵢ) per pixel p and channel c; `v` has one entry per parameter.
    pub fn jacobian_times(&self, v: &[f64]) -> Vec<[f64; 3]> {
        assert_eq!(
            v.len(),
            self.layout.count(),
            "J·v: one entry of v per parameter"
        );
        self.rgb
            .iter()
            .map(|pixel| {
                pixel
                    .each_ref()
                    .map(|d| d.eps.iter().map(|&(i, g)| g * v[i as usize]).sum())
            })
            .collect()
    }

    /// Jᵀ·r = (Σ_{p,c} r_c(p) ∂rgb_c(p)/∂θᵢ) per parameter i; `r` has one RGB value per pixel.
    pub fn jacobian_transpose_times(&self, r: &[[f64; 3]]) -> Vec<f64> {
        assert_eq!(r.len(), self.rgb.len(), "Jᵀ·r: one RGB residual per pixel");
        let mut out = vec![0.0; self.layout.count()];
        for (pixel, residual) in self.rgb.iter().zip(r) {
            for (d, &rc) in pixel.iter().zip(residual) {
                for &(i, g) in &d.eps {
                    out[i as usize] += g * rc;
                }
            }
        }
        out
    }
}
