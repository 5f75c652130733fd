//! The neural fields of IDR: positional encoding, the SDF network f(x; θ) → (sdf, feature) with
//! its spatial gradient carried forward, on burn.

pub mod dense;
pub mod device;
pub mod encoding;
pub mod sdf;
