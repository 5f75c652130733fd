//! The exact object-space renderer of seed 000 (the NASA Ames Bayesian surface tools): per-pixel
//! area integrals of radiance over the visible parts of triangles, with occlusion, shadows and
//! exact derivatives, and image formation (PSF blur, noise).

mod bins;
pub mod formation;
mod plane;
pub mod polygon;
mod projection;
pub mod real;
pub mod render;
mod shading;
mod shadows;
mod visibility;

pub use render::{
    render, render_albedo, render_with_derivatives, Derivatives, Light, LightFrame, ParamLayout,
    RenderOptions,
};
pub use shading::Rendered;
