//! Lens distortion of COLMAP's (and OpenCV's) models and the undistortion of images and masks
//! to a pinhole camera, so that every reader hands the trainer plain pinhole views.
//!
//! Distortion acts on normalised camera coordinates n = (u, v) = (x/z, y/z): with r² = u² + v²,
//! radial = k₁ r² + k₂ r⁴,
//!   u' = u (1 + radial) + 2 p₁ u v + p₂ (r² + 2u²),
//!   v' = v (1 + radial) + 2 p₂ u v + p₁ (r² + 2v²),
//! and the distorted pixel is K (u', v', 1)ᵀ. SIMPLE_RADIAL is k₁ = k alone, RADIAL k₁, k₂,
//! OPENCV all four (COLMAP's `OpenCVCameraModel`, nerfstudio's `OPENCV`).
//!
//! Undistortion keeps the size and K (focal lengths, principal point): output pixel p (integer
//! = pixel centre, [`crate::camera`]) takes the source value at q = K d(K⁻¹ p), bilinearly
//! interpolated; masks interpolate 0/1 and keep > ½. Pixels whose q falls outside the source
//! image are black and background. The resulting camera is exactly the pinhole (K, pose).

use glam::{DMat3, DVec2, DVec3};

use super::image::{Grid, Mask, RgbImage};

/// Brown–Conrady coefficients (radial k₁, k₂; tangential p₁, p₂), all zero for a pinhole.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Distortion {
    pub k1: f64,
    pub k2: f64,
    pub p1: f64,
    pub p2: f64,
}

impl Distortion {
    pub fn is_zero(&self) -> bool {
        [self.k1, self.k2, self.p1, self.p2]
            .iter()
            .all(|&c| c == 0.0)
    }

    /// The distorted normalised coordinates of `n` (see the module doc).
    pub fn distort(&self, n: DVec2) -> DVec2 {
        let (u, v) = (n.x, n.y);
        let r2 = u * u + v * v;
        let radial = self.k1 * r2 + self.k2 * r2 * r2;
        DVec2::new(
            u * (1.0 + radial) + 2.0 * self.p1 * u * v + self.p2 * (r2 + 2.0 * u * u),
            v * (1.0 + radial) + 2.0 * self.p2 * u * v + self.p1 * (r2 + 2.0 * v * v),
        )
    }
}

/// The source position of every output pixel of one camera, computed once and applied to its
/// image and its mask.
pub struct Undistortion {
    width: u32,
    height: u32,
    /// Row-major; `None` where the source position falls outside the image.
    source: Vec<Option<DVec2>>,
}

impl Undistortion {
    /// The map for a width × height image of a camera with intrinsics `k` and `distortion`.
    pub fn new(k: &DMat3, distortion: &Distortion, width: u32, height: u32) -> Self {
        let k_inv = k.inverse();
        let (w, h) = (width as f64 - 0.5, height as f64 - 0.5);
        let source = (0..height)
            .flat_map(|row| (0..width).map(move |col| (col, row)))
            .map(|(col, row)| {
                let n = k_inv * DVec3::new(col as f64, row as f64, 1.0);
                let d = distortion.distort(DVec2::new(n.x / n.z, n.y / n.z));
                let q = *k * d.extend(1.0);
                let q = DVec2::new(q.x / q.z, q.y / q.z);
                (q.x >= -0.5 && q.y >= -0.5 && q.x <= w && q.y <= h).then_some(q)
            })
            .collect();
        Undistortion {
            width,
            height,
            source,
        }
    }

    /// The undistorted image (`image` must have the map's size).
    pub fn image(&self, image: &RgbImage) -> RgbImage {
        self.remap(|q| bilinear(image, q, |p| p), [0.0; 3])
    }

    /// The undistorted mask: interpolated coverage above ½.
    pub fn mask(&self, mask: &Mask) -> Mask {
        self.remap(
            |q| bilinear(mask, q, |m| [if m { 1.0 } else { 0.0 }])[0] > 0.5,
            false,
        )
    }

    fn remap<T: Copy>(&self, sample: impl Fn(DVec2) -> T, outside: T) -> Grid<T> {
        Grid {
            width: self.width,
            height: self.height,
            data: self
                .source
                .iter()
                .map(|q| q.map_or(outside, &sample))
                .collect(),
        }
    }
}

/// Bilinear interpolation of `grid` at `q` (pixel-centre coordinates, clamped to the outer
/// pixel centres), each pixel read through `value`.
fn bilinear<T: Copy, const N: usize>(
    grid: &Grid<T>,
    q: DVec2,
    value: impl Fn(T) -> [f32; N],
) -> [f32; N] {
    let x = q.x.clamp(0.0, grid.width as f64 - 1.0);
    let y = q.y.clamp(0.0, grid.height as f64 - 1.0);
    let (x0, y0) = (x.floor() as u32, y.floor() as u32);
    let (x1, y1) = ((x0 + 1).min(grid.width - 1), (y0 + 1).min(grid.height - 1));
    let (fx, fy) = ((x - x0 as f64) as f32, (y - y0 as f64) as f32);
    let corners = [
        (x0, y0, (1.0 - fx) * (1.0 - fy)),
        (x1, y0, fx * (1.0 - fy)),
        (x0, y1, (1.0 - fx) * fy),
        (x1, y1, fx * fy),
    ];
    let mut out = [0.0f32; N];
    for (col, row, weight) in corners {
        let v = value(grid.get(col, row));
        for c in 0..N {
            out[c] += weight * v[c];
        }
    }
    out
}
