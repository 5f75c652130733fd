//! Shading: the radiance of a piece of a triangle, L = albedo · weight (weight = ambient for
//! the visible pieces, direct · max(0, n·ℓ) for the lit ones), its exact integral over every
//! pixel square the piece touches (one fragment per piece and pixel), and the sum of the
//! fragments into the image ([`Rendered`]).
//!
//! The albedo is interpolated affinely over T's image (so its integral over a convex piece is
//! area × albedo(centroid), exactly); this is the screen-space approximation of the
//! perspective-correct interpolation, exact for per-face albedo. A face clipped to the guard
//! frustum (`projection.rs`) is interpolated piecewise, over the fan of its clipped polygon,
//! whose corners carry the albedo of their point on the face.

use glam::{DVec2, DVec3};

use super::plane::BarycentricFrame;
use super::polygon::{
    area_and_centroid, area_value, bounds, clip_convex, clip_halfplane_owned, Polygon, MIN_AREA,
};
use super::projection::Tri;
use super::real::{Real, V2};

/// A rendered view. Per pixel: RGB, covered area (the soft mask, in [0, 1]), the mean depth
/// of the visible surface (0 where none) and its mean normal (zero where none).
#[derive(Clone, Debug)]
pub struct Rendered {
    pub width: u32,
    pub height: u32,
    pub rgb: Vec<[f64; 3]>,
    pub coverage: Vec<f64>,
    pub depth: Vec<f64>,
    pub normal: Vec<DVec3>,
}

/// One piece's share of one pixel.
pub(super) struct Fragment<R> {
    pixel: u32,
    coverage: Option<R>,
    rgb: [R; 3],
    depth_area: f64,
    normal_area: DVec3,
}

/// A triangle's surface as shading sees it: how a piece's area turns into a pixel's value —
/// radiance per unit area at an image point and, for the visible (not only lit) pieces, the
/// coverage, depth and normal it adds.
pub(super) struct Surface<'t, R> {
    tri: &'t Tri<R>,
    /// Per shading triangle of `tri`, the albedo at its corners: Σⱼ wᵢⱼ albedoⱼ over the
    /// face's corners j.
    albedo: Vec<[[R; 3]; 3]>,
    /// Per shading triangle, its frame for barycentric coordinates.
    frames: Vec<BarycentricFrame<R>>,
    normal: DVec3,
}

impl<'t, R: Real> Surface<'t, R> {
    /// `albedo`: at the face's corners, in face order.
    pub(super) fn new(tri: &'t Tri<R>, albedo: [&'t [R; 3]; 3]) -> Self {
        let at = |w: &[R; 3]| {
            [0, 1, 2].map(|ch| {
                w[0].times(&albedo[0][ch])
                    .plus(&w[1].times(&albedo[1][ch]))
                    .plus(&w[2].times(&albedo[2][ch]))
            })
        };
        Surface {
            tri,
            albedo: tri
                .shading
                .iter()
                .map(|s| s.weights.each_ref().map(at))
                .collect(),
            frames: tri
                .shading
                .iter()
                .map(|s| BarycentricFrame::new(&s.corners))
                .collect(),
            normal: tri.normal.value(),
        }
    }

    /// The albedo at image point c of shading triangle k: Σ bᵢ(c) albedoᵢ, affine over it.
    fn albedo_at(&self, k: usize, c: &V2<R>) -> [R; 3] {
        let [b0, b1, b2] = self.frames[k].at(c);
        let albedo = &self.albedo[k];
        [0, 1, 2].map(|ch| {
            b0.times(&albedo[0][ch])
                .plus(&b1.times(&albedo[1][ch]))
                .plus(&b2.times(&albedo[2][ch]))
        })
    }

    /// Camera depth z = 1/(1/z) at image point u (0 where 1/z ≤ 0).
    fn depth_at(&self, u: DVec2) -> f64 {
        let inv_depth = &self.tri.inv_depth;
        let w = inv_depth[0].value() * u.x + inv_depth[1].value() * u.y + inv_depth[2].value();
        if w > 0.0 {
            1.0 / w
        } else {
            0.0
        }
    }

    /// Emits one fragment per (piece, pixel) of a width × height image for pieces lit with
    /// radiance albedo · weight; `with_coverage` (the ambient pass) also records coverage,
    /// depth and normal. With several shading triangles, each piece is split among them.
    pub(super) fn rasterize(
        &self,
        pieces: &[Polygon<R>],
        size: (u32, u32),
        weight: &R,
        with_coverage: bool,
        out: &mut Vec<Fragment<R>>,
    ) {
        let mut emit = |k: usize, part: &[V2<R>]| {
            for_each_pixel_cell(part, size, |pixel, cell| {
                out.extend(self.fragment(k, pixel, &cell, weight, with_coverage));
            });
        };
        for piece in pieces {
            if self.tri.shading.len() == 1 {
                emit(0, piece);
                continue;
            }
            for (k, s) in self.tri.shading.iter().enumerate() {
                let part = clip_convex(piece, &s.corners);
                if !part.is_empty() {
                    emit(k, &part);
                }
            }
        }
    }

    /// The fragment of a piece's `cell` (in shading triangle k) in one pixel: area × radiance
    /// at the centroid (and area, area × depth, area × normal); `None` for a sliver.
    fn fragment(
        &self,
        k: usize,
        pixel: u32,
        cell: &[V2<R>],
        weight: &R,
        with_coverage: bool,
    ) -> Option<Fragment<R>> {
        if area_value(cell) <= MIN_AREA {
            return None;
        }
        let (a, c) = area_and_centroid(cell);
        let rad = self.albedo_at(k, &c).map(|a| a.times(weight));
        let av = a.value();
        Some(Fragment {
            pixel,
            coverage: with_coverage.then(|| a.clone()),
            rgb: rad.map(|r| r.times(&a)),
            depth_area: if with_coverage {
                av * self.depth_at(c.value())
            } else {
                0.0
            },
            normal_area: if with_coverage {
                av * self.normal
            } else {
                DVec3::ZERO
            },
        })
    }
}

/// A pixel square's pair of sides: columns (along x) or rows (along y).
#[derive(Clone, Copy)]
enum Axis {
    X,
    Y,
}

/// The part of `poly` within ½ of the integer `centre` along `axis` (pixel (col, row) is the
/// square [col − ½, col + ½] × [row − ½, row + ½]): e.g. x ≥ col − ½ and x ≤ col + ½.
fn clip_band<R: Real>(poly: Polygon<R>, axis: Axis, centre: i64) -> Polygon<R> {
    let half = R::constant(0.5);
    let t = R::constant(centre as f64);
    // (a, b) of a·x + b·y + c ≥ 0: the lower side, then the upper one.
    let (lower, upper) = match axis {
        Axis::X => ((1.0, 0.0), (-1.0, 0.0)),
        Axis::Y => ((0.0, 1.0), (0.0, -1.0)),
    };
    let side = |p: Polygon<R>, (a, b): (f64, f64), c: R| {
        clip_halfplane_owned(p, &R::constant(a), &R::constant(b), &c)
    };
    let band = side(poly, lower, half.minus(&t));
    side(band, upper, t + half)
}

/// Calls `emit(pixel, cell)` for every pixel square of a width × height image that the
/// convex `piece` meets, with cell = piece ∩ square (non-empty), column by column.
fn for_each_pixel_cell<R: Real>(
    piece: &[V2<R>],
    (width, height): (u32, u32),
    mut emit: impl FnMut(u32, Polygon<R>),
) {
    let b = bounds(piece);
    let (c0, c1) = (
        (b[0] + 0.5).floor().max(0.0) as i64,
        ((b[2] + 0.5).floor() as i64).min(width as i64 - 1),
    );
    let (r0, r1) = (
        (b[1] + 0.5).floor().max(0.0) as i64,
        ((b[3] + 0.5).floor() as i64).min(height as i64 - 1),
    );
    for col in c0..=c1 {
        let strip = clip_band(piece.to_vec(), Axis::X, col);
        if strip.is_empty() {
            continue;
        }
        for row in r0..=r1 {
            let cell = clip_band(strip.clone(), Axis::Y, row);
            if cell.is_empty() {
                continue;
            }
            emit((row as u32) * width + col as u32, cell);
        }
    }
}

/// Sums fragments per pixel: (rgb, coverage, depth, normal) images in R.
pub(super) fn accumulate<R: Real>(
    fragments: Vec<Fragment<R>>,
    width: u32,
    height: u32,
    background: [f64; 3],
) -> (Vec<[R; 3]>, Vec<R>, Rendered) {
    let n = (width * height) as usize;
    let zero = || R::constant(0.0);
    let mut rgb: Vec<[R; 3]> = (0..n).map(|_| [zero(), zero(), zero()]).collect();
    let mut coverage: Vec<R> = (0..n).map(|_| zero()).collect();
    let mut depth = vec![0.0; n];
    let mut normal = vec![DVec3::ZERO; n];
    for f in fragments {
        let p = f.pixel as usize;
        let [r, g, b] = f.rgb;
        let old = std::mem::replace(&mut rgb[p], [zero(), zero(), zero()]);
        rgb[p] = [old[0].plus(&r), old[1].plus(&g), old[2].plus(&b)];
        if let Some(c) = f.coverage {
            let old = std::mem::replace(&mut coverage[p], zero());
            coverage[p] = old + c;
            depth[p] += f.depth_area;
            normal[p] += f.normal_area;
        }
    }
    // Uncovered area shows the background.
    for p in 0..n {
        let uncovered = R::constant(1.0).minus(&coverage[p]);
        let old = std::mem::replace(&mut rgb[p], [zero(), zero(), zero()]);
        rgb[p] = [0, 1, 2].map(|c| old[c].plus(&uncovered.scaled(background[c])));
    }
    let cov: Vec<f64> = coverage.iter().map(|c| c.value()).collect();
    for p in 0..n {
        if cov[p] > 0.0 {
            depth[p] /= cov[p];
            normal[p] = normal[p].normalize_or_zero();
        }
    }
    let rendered = Rendered {
        width,
        height,
        rgb: rgb.iter().map(|c| c.clone().map(|v| v.value())).collect(),
        coverage: cov,
        depth,
        normal,
    };
    (rgb, coverage, rendered)
}
