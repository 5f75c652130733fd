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
use rayon::prelude::*;

use super::plane::BarycentricFrame;
use super::polygon::{
    area_and_centroid, area_value, bounds, clip_convex, clip_halfplane_owned, Polygon, MIN_AREA,
};
use super::projection::Tri;
use super::real::{LocalFn, Real, V2};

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
///
/// Values are computed in f64 from the vertices' values (the pieces are cut into pixel cells
/// in f64: the same arithmetic as in R, bit for bit); derivatives, for an R that has them, by
/// the exact integrals' derivatives. Over a cell C = P ∩ S (a convex piece P, a pixel square
/// S) of shading triangle k the radiance L(x) = l·(x, y, 1) is affine, so
/// ∫_C L = l₀ Mx + l₁ My + l₂ A with the moments (A, Mx, My) = ∫_C (1, x, y), and moving P's
/// vertices moves only the part of C's boundary that is P's (S is fixed): by Reynolds'
/// transport theorem
///   ∇∫_C L = Mx ∇l₀ + My ∇l₁ + A ∇l₂ + Σᵢ ∫_{eᵢ ∩ S} L(x) (∇x · nᵢ) dℓ,
/// over P's edges eᵢ = pᵢ → pᵢ₊₁, d = pᵢ₊₁ − pᵢ, x(s) = pᵢ + s d, nᵢ dℓ = (d_y, −dₓ) ds
/// (outward for a counter-clockwise P) and ∇x(s) = (1 − s) ∇pᵢ + s ∇pᵢ₊₁. L is affine along
/// the edge, L(x(s)) = α + β s, so for the segment [s₀, s₁] of eᵢ inside S (Liang–Barsky)
///   ∫ L (1 − s) ds = α (I₀ − I₁) + β (I₁ − I₂),  ∫ L s ds = α I₁ + β I₂,  Iₖ = (s₁ᵏ⁺¹ − s₀ᵏ⁺¹)/(k+1),
/// the weights of ∇pᵢ · (d_y, −dₓ) and ∇pᵢ₊₁ · (d_y, −dₓ). The coverage is the case L = 1. One
/// sparse combination per fragment, of P's vertices and l, and no derivative arithmetic for
/// the cells at all.
pub(super) struct Surface<'t, R> {
    tri: &'t Tri<R>,
    /// Per shading triangle of `tri`, the albedo at its corners: Σⱼ wᵢⱼ albedoⱼ over the
    /// face's corners j.
    albedo: Vec<[[R; 3]; 3]>,
    /// Per shading triangle, its frame for barycentric coordinates, in values.
    frames: Vec<BarycentricFrame<f64>>,
    /// Per shading triangle (only for an R with derivatives), the barycentric coordinates as
    /// affine functions of the image point: bⱼ(x) = βⱼ·(x, y, 1).
    coefficients: Vec<[[R; 3]; 3]>,
    normal: DVec3,
}

/// The barycentric coordinates of a triangle q as affine functions of the image point,
/// bⱼ(p) = βⱼ·(pₓ, p_y, 1), from q's corners (q₀ₓ, q₀_y, q₁ₓ, q₁_y, q₂ₓ, q₂_y): with
/// e₁ = q₁ − q₀, e₂ = q₂ − q₀, s = e₁ × e₂ (as [`BarycentricFrame::at`]),
/// β₁ = (e₂_y, −e₂ₓ, q₀_y e₂ₓ − q₀ₓ e₂_y)/s, β₂ = (−e₁_y, e₁ₓ, e₁_y q₀ₓ − e₁ₓ q₀_y)/s,
/// β₀ = (0, 0, 1) − β₁ − β₂.
struct BarycentricCoefficients;

impl LocalFn<6, 9> for BarycentricCoefficients {
    fn eval<S: Real>(&self, [x0, y0, x1, y1, x2, y2]: [S; 6]) -> [S; 9] {
        let (e1x, e1y) = (x1.minus(&x0), y1.minus(&y0));
        let (e2x, e2y) = (x2.minus(&x0), y2.minus(&y0));
        let s = e1x.times(&e2y).minus(&e1y.times(&e2x));
        let b1 = [
            e2y.over(&s),
            (-e2x.clone()).over(&s),
            y0.times(&e2x).minus(&x0.times(&e2y)).over(&s),
        ];
        let b2 = [
            (-e1y.clone()).over(&s),
            e1x.over(&s),
            e1y.times(&x0).minus(&e1x.times(&y0)).over(&s),
        ];
        let one = [S::constant(0.0), S::constant(0.0), S::constant(1.0)];
        let b0: [S; 3] = std::array::from_fn(|m| one[m].minus(&b1[m]).minus(&b2[m]));
        let [b00, b01, b02] = b0;
        let [b10, b11, b12] = b1;
        let [b20, b21, b22] = b2;
        [b00, b01, b02, b10, b11, b12, b20, b21, b22]
    }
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
        let coefficients = if R::DIFFERENTIATED {
            tri.shading
                .iter()
                .map(|s| {
                    let [q0, q1, q2] = &s.corners;
                    let inputs = [&q0.x, &q0.y, &q1.x, &q1.y, &q2.x, &q2.y];
                    let [b00, b01, b02, b10, b11, b12, b20, b21, b22] =
                        R::apply(&BarycentricCoefficients, inputs);
                    [[b00, b01, b02], [b10, b11, b12], [b20, b21, b22]]
                })
                .collect()
        } else {
            Vec::new()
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
                .map(|s| BarycentricFrame::new(&s.corners.each_ref().map(V2::value_point)))
                .collect(),
            coefficients,
            normal: tri.normal.value(),
        }
    }

    /// The albedo's value at image point c of shading triangle k: Σ bᵢ(c) albedoᵢ, affine over
    /// it.
    fn albedo_at(&self, k: usize, c: &V2<f64>) -> [f64; 3] {
        let [b0, b1, b2] = self.frames[k].at(c);
        let albedo = &self.albedo[k];
        [0, 1, 2].map(|ch| {
            b0 * albedo[0][ch].value() + b1 * albedo[1][ch].value() + b2 * albedo[2][ch].value()
        })
    }

    /// The radiance albedo · `weight` over shading triangle k as affine functions of the image
    /// point, per channel: l = weight · Σⱼ albedoⱼ βⱼ (`coefficients`); empty without
    /// derivatives (the values do not need it).
    fn radiance_coefficients(&self, k: usize, weight: &R) -> Vec<[R; 3]> {
        if !R::DIFFERENTIATED {
            return Vec::new();
        }
        let (albedo, beta) = (&self.albedo[k], &self.coefficients[k]);
        let w = weight.value();
        (0..3)
            .map(|ch| {
                std::array::from_fn(|m| {
                    // l_m = w Σⱼ aⱼ βⱼₘ: ∂/∂w = Σⱼ aⱼ βⱼₘ, ∂/∂aⱼ = w βⱼₘ, ∂/∂βⱼₘ = w aⱼ.
                    let sum: f64 = (0..3)
                        .map(|j| albedo[j][ch].value() * beta[j][m].value())
                        .sum();
                    let mut terms = vec![(weight, sum)];
                    for j in 0..3 {
                        terms.push((&albedo[j][ch], w * beta[j][m].value()));
                        terms.push((&beta[j][m], w * albedo[j][ch].value()));
                    }
                    R::linear(w * sum, &terms)
                })
            })
            .collect()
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
        let radiance: Vec<Vec<[R; 3]>> = (0..self.tri.shading.len())
            .map(|k| self.radiance_coefficients(k, weight))
            .collect();
        let mut emit = |k: usize, piece: &[V2<R>]| {
            let shading = Shading {
                k,
                weight: weight.value(),
                radiance: &radiance[k],
                with_coverage,
            };
            let values: Polygon<f64> = piece.iter().map(V2::value_point).collect();
            for_each_pixel_cell(&values, size, |pixel, cell| {
                let square = (pixel % size.0, pixel / size.0);
                out.extend(self.fragment(&shading, piece, pixel, square, &cell));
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

    /// The fragment of `piece`'s `cell` (its part in pixel `square` = (column, row), in values)
    /// in one pixel: ∫_cell radiance = area × radiance at the centroid (and area, area × depth,
    /// area × normal); `None` for a sliver. Derivatives as the type's doc says.
    fn fragment(
        &self,
        shading: &Shading<R>,
        piece: &[V2<R>],
        pixel: u32,
        square: (u32, u32),
        cell: &[V2<f64>],
    ) -> Option<Fragment<R>> {
        if area_value(cell) <= MIN_AREA {
            return None;
        }
        let (av, c) = area_and_centroid(cell);
        let rgb_value = self
            .albedo_at(shading.k, &c)
            .map(|a| a * shading.weight * av);
        let (rgb, coverage) = if R::DIFFERENTIATED {
            let moments = [av * c.x, av * c.y, av];
            let edges = edge_segments(piece, square);
            let rgb = std::array::from_fn(|ch| {
                let l = &shading.radiance[ch];
                let lv = [l[0].value(), l[1].value(), l[2].value()];
                let radiance = |p: DVec2| lv[0] * p.x + lv[1] * p.y + lv[2];
                let mut terms: Vec<(&R, f64)> = l.iter().zip(moments).collect();
                boundary_terms(piece, &edges, radiance, &mut terms);
                R::linear(rgb_value[ch], &terms)
            });
            let coverage = shading.with_coverage.then(|| {
                let mut terms = Vec::with_capacity(2 * piece.len());
                boundary_terms(piece, &edges, |_| 1.0, &mut terms);
                R::linear(av, &terms)
            });
            (rgb, coverage)
        } else {
            (
                rgb_value.map(|v| R::linear(v, &[])),
                shading.with_coverage.then(|| R::linear(av, &[])),
            )
        };
        let with_coverage = shading.with_coverage;
        Some(Fragment {
            pixel,
            coverage,
            rgb,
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

/// A piece's edge i (pᵢ → pᵢ₊₁) where it crosses a pixel square: the part s ∈ [s₀, s₁] of
/// x(s) = pᵢ + s d inside it, as (i, d, I₀, I₁, I₂) with Iₖ = (s₁ᵏ⁺¹ − s₀ᵏ⁺¹)/(k+1).
struct EdgeSegment {
    i: usize,
    start: DVec2,
    d: DVec2,
    moments: [f64; 3],
}

/// The edges of the convex `piece` (values) that cross the pixel square (column, row) =
/// [col − ½, col + ½] × [row − ½, row + ½], each clipped to it by Liang–Barsky. The normal
/// is flipped for a clockwise piece (so it is outward either way).
fn edge_segments<R: Real>(piece: &[V2<R>], (col, row): (u32, u32)) -> Vec<EdgeSegment> {
    let n = piece.len();
    let orientation = area_value(piece).signum();
    let (lo, hi) = (
        DVec2::new(col as f64 - 0.5, row as f64 - 0.5),
        DVec2::new(col as f64 + 0.5, row as f64 + 0.5),
    );
    (0..n)
        .filter_map(|i| {
            let p = piece[i].value();
            let d = piece[(i + 1) % n].value() - p;
            let (mut s0, mut s1) = (0.0f64, 1.0f64);
            for (step, room) in [
                (-d.x, p.x - lo.x),
                (d.x, hi.x - p.x),
                (-d.y, p.y - lo.y),
                (d.y, hi.y - p.y),
            ] {
                if step == 0.0 {
                    if room < 0.0 {
                        return None;
                    }
                } else if step < 0.0 {
                    s0 = s0.max(room / step);
                } else {
                    s1 = s1.min(room / step);
                }
            }
            (s1 > s0).then(|| EdgeSegment {
                i,
                start: p,
                d: orientation * d,
                moments: [
                    s1 - s0,
                    (s1 * s1 - s0 * s0) / 2.0,
                    (s1 * s1 * s1 - s0 * s0 * s0) / 3.0,
                ],
            })
        })
        .collect()
}

/// Appends to `terms` the boundary part of ∇∫_cell L (the type doc of [`Surface`]) for the
/// radiance values `radiance(x)` at the piece's points: per edge segment, the weights of
/// ∇pᵢ and ∇pᵢ₊₁ along (d_y, −dₓ), summed per vertex (a vertex ends two edges) before they
/// become terms.
fn boundary_terms<'p, R: Real>(
    piece: &'p [V2<R>],
    edges: &[EdgeSegment],
    radiance: impl Fn(DVec2) -> f64,
    terms: &mut Vec<(&'p R, f64)>,
) {
    let n = piece.len();
    let mut weights = vec![DVec2::ZERO; n];
    for e in edges {
        let alpha = radiance(e.start);
        let beta = radiance(e.start + e.d) - alpha;
        let [i0, i1, i2] = e.moments;
        let w_start = alpha * (i0 - i1) + beta * (i1 - i2);
        let w_end = alpha * i1 + beta * i2;
        let normal = DVec2::new(e.d.y, -e.d.x);
        weights[e.i] += w_start * normal;
        weights[(e.i + 1) % n] += w_end * normal;
    }
    for (p, w) in piece.iter().zip(weights) {
        if w != DVec2::ZERO {
            terms.extend([(&p.x, w.x), (&p.y, w.y)]);
        }
    }
}

/// What a pass of [`Surface::rasterize`] shades with: shading triangle `k`, the weight's value,
/// the radiance as affine functions ([`Surface::radiance_coefficients`]) and whether coverage,
/// depth and normal are recorded.
struct Shading<'a, R> {
    k: usize,
    weight: f64,
    radiance: &'a [[R; 3]],
    with_coverage: bool,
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

/// Sums fragments per pixel: (rgb, coverage, depth, normal) images in R. The uncovered area
/// (1 − coverage) shows the background. Pixel by pixel in parallel, each pixel's fragments in
/// their order (so the values are the same sums, bit for bit, however it is scheduled) and
/// each derivative formed by one sparse combination of its fragments'.
pub(super) fn accumulate<R: Real + Send + Sync>(
    fragments: Vec<Fragment<R>>,
    width: u32,
    height: u32,
    background: [f64; 3],
) -> (Vec<[R; 3]>, Vec<R>, Rendered) {
    let n = (width * height) as usize;
    // The fragments grouped by pixel, in order (a counting sort).
    let mut start = vec![0usize; n + 1];
    for f in &fragments {
        start[f.pixel as usize + 1] += 1;
    }
    for p in 0..n {
        start[p + 1] += start[p];
    }
    let mut order = vec![0usize; fragments.len()];
    let mut next = start.clone();
    for (k, f) in fragments.iter().enumerate() {
        let p = f.pixel as usize;
        order[next[p]] = k;
        next[p] += 1;
    }
    let pixels: Vec<Pixel<R>> = (0..n)
        .into_par_iter()
        .map(|p| {
            let mine: Vec<&Fragment<R>> = order[start[p]..start[p + 1]]
                .iter()
                .map(|&k| &fragments[k])
                .collect();
            pixel_sum(&mine, background)
        })
        .collect();
    let rendered = Rendered {
        width,
        height,
        rgb: pixels
            .iter()
            .map(|p| p.rgb.each_ref().map(R::value))
            .collect(),
        coverage: pixels.iter().map(|p| p.coverage.value()).collect(),
        depth: pixels.iter().map(|p| p.depth).collect(),
        normal: pixels.iter().map(|p| p.normal).collect(),
    };
    let (rgb, coverage) = pixels.into_iter().map(|p| (p.rgb, p.coverage)).unzip();
    (rgb, coverage, rendered)
}

/// One pixel's sums ([`accumulate`]).
struct Pixel<R> {
    rgb: [R; 3],
    coverage: R,
    depth: f64,
    normal: DVec3,
}

/// The sums of one pixel's `fragments` (in order): rgb = Σ rgb_f + (1 − Σ coverage_f) ·
/// background, coverage, the coverage-weighted mean depth and the mean normal.
fn pixel_sum<R: Real>(fragments: &[&Fragment<R>], background: [f64; 3]) -> Pixel<R> {
    let covering = || fragments.iter().filter_map(|f| f.coverage.as_ref());
    let cov = covering().fold(0.0, |s, c| s + c.value());
    let coverage = if R::DIFFERENTIATED {
        let terms: Vec<(&R, f64)> = covering().map(|c| (c, 1.0)).collect();
        R::linear(cov, &terms)
    } else {
        R::linear(cov, &[])
    };
    let rgb = std::array::from_fn(|ch| {
        let sum = fragments.iter().fold(0.0, |s, f| s + f.rgb[ch].value());
        let value = sum + (1.0 - cov) * background[ch];
        if !R::DIFFERENTIATED {
            return R::linear(value, &[]);
        }
        let mut terms: Vec<(&R, f64)> = fragments.iter().map(|f| (&f.rgb[ch], 1.0)).collect();
        terms.extend(covering().map(|c| (c, -background[ch])));
        R::linear(value, &terms)
    });
    let (mut depth, mut normal) = (0.0, DVec3::ZERO);
    for f in fragments.iter().filter(|f| f.coverage.is_some()) {
        depth += f.depth_area;
        normal += f.normal_area;
    }
    if cov > 0.0 {
        depth /= cov;
        normal = normal.normalize_or_zero();
    }
    Pixel {
        rgb,
        coverage,
        depth,
        normal,
    }
}
