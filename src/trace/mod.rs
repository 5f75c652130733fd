//! Rays against implicit surfaces: sphere tracing with secant fallback (no gradient) and the
//! differentiable intersection built on its result.

pub mod intersection;
pub mod occupancy;
pub mod ray_points;
pub mod sphere_tracing;
