//! Image formation after rendering: a Gaussian point-spread function (separable convolution,
//! the image border clamped) and additive Gaussian noise (seeded).

use rand::SeedableRng;
use rand_distr::{Distribution, Normal};

use super::real::Real;

/// The normalised 1-D Gaussian kernel of standard deviation `sigma` pixels, radius ⌈3σ⌉.
pub fn gaussian_kernel(sigma: f64) -> Vec<f64> {
    let radius = (3.0 * sigma).ceil().max(0.0) as i64;
    let raw: Vec<f64> = (-radius..=radius)
        .map(|i| (-(i * i) as f64 / (2.0 * sigma * sigma)).exp())
        .collect();
    let sum: f64 = raw.iter().sum();
    raw.into_iter().map(|v| v / sum).collect()
}

/// Convolves a W×H image of 3-channel pixels with the Gaussian PSF (σ in pixels; σ ≤ 0 is
/// no blur). Linear, so applying it to [`super::real::Dual`] pixels blurs the derivatives too.
pub fn blur<R: Real>(pixels: Vec<[R; 3]>, width: u32, height: u32, sigma: f64) -> Vec<[R; 3]> {
    if sigma <= 0.0 {
        return pixels;
    }
    let kernel = gaussian_kernel(sigma);
    let radius = (kernel.len() / 2) as i64;
    let (w, h) = (width as i64, height as i64);
    let pass = |src: &[[R; 3]], horizontal: bool| -> Vec<[R; 3]> {
        (0..h)
            .flat_map(|y| (0..w).map(move |x| (x, y)))
            .map(|(x, y)| {
                let mut acc = [R::constant(0.0), R::constant(0.0), R::constant(0.0)];
                for (k, &wk) in kernel.iter().enumerate() {
                    let o = k as i64 - radius;
                    let (sx, sy) = if horizontal {
                        ((x + o).clamp(0, w - 1), y)
                    } else {
                        (x, (y + o).clamp(0, h - 1))
                    };
                    let p = &src[(sy * w + sx) as usize];
                    acc = [0, 1, 2].map(|c| acc[c].clone() + p[c].scaled(wk));
                }
                acc
            })
            .collect()
    };
    pass(&pass(&pixels, true), false)
}

/// Adds N(0, σ²) noise to every channel, from a seeded generator.
pub fn add_noise(pixels: &mut [[f64; 3]], sigma: f64, seed: u64) {
    if sigma <= 0.0 {
        return;
    }
    let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
    let normal = Normal::new(0.0, sigma).expect("sigma > 0");
    for p in pixels {
        for c in p.iter_mut() {
            *c += normal.sample(&mut rng);
        }
    }
}
