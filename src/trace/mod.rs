//! Rays against implicit surfaces: sphere tracing with secant fallback (no gradient).

pub mod sphere_tracing;
