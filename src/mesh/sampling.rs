//! Uniform random points on a triangle mesh's surface: a face chosen with probability
//! proportional to its area, then a uniform point in it, (1 − √r₁) a + √r₁ (1 − r₂) b + √r₁ r₂ c.

use glam::DVec3;
use rand::{Rng, SeedableRng};

use super::measure::triangle_area;
use super::TriMesh;

/// `count` seeded uniform samples of the surface (empty for a mesh without area).
pub fn sample_surface(mesh: &TriMesh, count: usize, seed: u64) -> Vec<DVec3> {
    let mut cumulative = Vec::with_capacity(mesh.faces.len());
    let mut total = 0.0;
    for f in 0..mesh.faces.len() {
        let [a, b, c] = mesh.triangle(f);
        total += triangle_area(a, b, c);
        cumulative.push(total);
    }
    if total.is_nan() || total <= 0.0 {
        return Vec::new();
    }
    let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
    (0..count)
        .map(|_| {
            let t = rng.random::<f64>() * total;
            let f = cumulative
                .partition_point(|&c| c < t)
                .min(mesh.faces.len() - 1);
            let [a, b, c] = mesh.triangle(f);
            let (r1, r2): (f64, f64) = (rng.random(), rng.random());
            let s = r1.sqrt();
            (1.0 - s) * a + s * (1.0 - r2) * b + s * r2 * c
        })
        .collect()
}
