//! Seed 000's inference (the NASA Ames Bayesian surface tools): the MAP surface given the
//! images, P(S, Θ | images) ∝ p(images | S, Θ) p(S), with the exact renderer in the likelihood
//! (`likelihood.rs`), the fractal wavelet prior (`prior_terms.rs`, [`crate::mesh::prior`]),
//! damped Gauss-Newton with a matrix-free conjugate gradient (`gauss_newton.rs`, `cg.rs`,
//! `sparse.rs`), coarse to fine over subdivision levels (`map.rs`), light calibration, and the
//! posterior uncertainty at the end (`uncertainty.rs`); the scene's light file (`light_file.rs`); and the visual hull of the masks
//! (`hull.rs`), a starting surface for the fit and for the trainer.

pub mod cg;
pub mod gauss_newton;
pub mod hull;
pub mod init;
pub mod light_file;
pub mod likelihood;
pub mod map;
pub mod prior_terms;
pub mod sparse;
pub mod state;
pub mod uncertainty;
