//! The neural fields of IDR on burn: positional encoding (Fourier, or the multiresolution hash
//! grid), the SDF network f(x; θ) → (sdf,
//! feature) with its spatial gradient written out as a differentiable reverse sweep, and the
//! appearance network (surface light field), and the scalars and background field of volume
//! rendering.

pub mod appearance;
pub mod average;
pub mod background;
pub mod dense;
pub mod device;
pub mod encoding;
pub mod hashgrid;
pub mod inference;
pub mod model;
pub mod params;
pub mod sdf;
pub mod tensor;
pub mod volume_params;
