//! Convex polygons of the plane, generic over [`Real`]: clipping by a half-plane and by a
//! convex polygon (Sutherland–Hodgman), subtraction of a convex polygon (into convex pieces),
//! area and centroid. Polygons are counter-clockwise (positive signed area).
//!
//! Clipping decides sides from values only: f = a·x + b·y + c at a vertex is evaluated on the
//! values of a, b, c, x, y (in f64 that is the value of the same sum in R, bit for bit), and
//! f in R — whose derivatives a cut point carries — is formed only at the ends of an edge that
//! is cut, the coefficients a, b, c in R only when some edge is. With [`super::real::Dual`]
//! numbers most clips cut nothing (a pixel band holding the whole piece, an occluder edge
//! missing it), and then no derivative arithmetic is done at all.

use std::cell::OnceCell;

use super::real::{LocalFn, Real, V2};

/// A convex polygon, counter-clockwise.
pub type Polygon<R> = Vec<V2<R>>;

/// Pieces smaller than this (in squared pixels / light-plane units) are dropped: slivers
/// left by nearly coincident edges, far below what any pixel can show.
pub const MIN_AREA: f64 = 1e-14;

/// The vertices relative to the first one, d_i = p_i − p_0 (empty for an empty polygon).
/// Area and centroid sum products of these: in absolute coordinates the terms p_i × p_{i+1}
/// are of size |p|², and at pixel coordinates ~10³ their rounding (~10⁻¹⁰) would swamp the
/// area of a small piece; relative to p_0 they are of the polygon's own size.
fn relative<R: Real>(poly: &[V2<R>]) -> Vec<V2<R>> {
    poly.iter().map(|p| p.sub(&poly[0])).collect()
}

/// Twice the signed area: Σ d_i × d_{i+1} over d_i = p_i − p_0 (the shoelace formula,
/// translated to p_0).
pub fn twice_signed_area<R: Real>(poly: &[V2<R>]) -> R {
    let d = relative(poly);
    let mut s = R::constant(0.0);
    for i in 1..d.len().saturating_sub(1) {
        s = s + d[i].cross(&d[i + 1]);
    }
    s
}

/// Area of a counter-clockwise polygon (negative for a clockwise one).
pub fn area<R: Real>(poly: &[V2<R>]) -> R {
    twice_signed_area(poly).scaled(0.5)
}

/// [`area`] of the vertices' values only: for decisions on size or orientation, which need no
/// derivatives (with [`super::real::Dual`] vertices, far cheaper than `area(…).value()`); the
/// same operations as [`twice_signed_area`] in f64, so the same value bit for bit.
pub fn area_value<R: Real>(poly: &[V2<R>]) -> f64 {
    let Some(p0) = poly.first().map(V2::value) else {
        return 0.0;
    };
    let d = |p: &V2<R>| p.value() - p0;
    let mut s = 0.0;
    for w in poly.windows(2).skip(1) {
        let (p, q) = (d(&w[0]), d(&w[1]));
        s += p.x * q.y - p.y * q.x;
    }
    s * 0.5
}

/// Centroid: p_0 + (1 / 6A) Σ (d_i + d_{i+1}) (d_i × d_{i+1}), d_i = p_i − p_0; the vertex
/// mean for a degenerate polygon.
pub fn centroid<R: Real>(poly: &[V2<R>]) -> V2<R> {
    area_and_centroid(poly).1
}

/// ([`area`], [`centroid`]) with the signed area computed once.
pub fn area_and_centroid<R: Real>(poly: &[V2<R>]) -> (R, V2<R>) {
    let n = poly.len();
    let a2 = twice_signed_area(poly);
    let area = a2.scaled(0.5);
    let mut s = V2::new(R::constant(0.0), R::constant(0.0));
    if a2.value().abs() < 1e-300 {
        let k = R::constant(1.0 / n.max(1) as f64);
        for p in poly {
            s = s.add(p);
        }
        return (area, s.mul(&k));
    }
    let d = relative(poly);
    for i in 1..n - 1 {
        let (p, q) = (&d[i], &d[i + 1]);
        s = s.add(&p.add(q).mul(&p.cross(q)));
    }
    let k = R::constant(1.0) / (a2.scaled(3.0));
    (area, poly[0].add(&s.mul(&k)))
}

/// The polygon made counter-clockwise.
pub fn counter_clockwise<R: Real>(mut poly: Polygon<R>) -> Polygon<R> {
    if area_value(&poly) < 0.0 {
        poly.reverse();
    }
    poly
}

/// A polygon vertex that clipping can place on an edge: p + t (q − p), for t ∈ [0, 1].
pub trait Lerp<R> {
    fn lerp(&self, other: &Self, t: &R) -> Self;
}

/// One Sutherland–Hodgman step on the convex polygon `poly`, for an affine function f whose
/// values at the vertices are `values` (they decide the sides): (the part where f ≥ 0, with
/// `keep_outside` the part where f ≤ 0 — the part where −f ≥ 0 — else empty). A crossing edge
/// p_i → p_j is cut at `cut(p_i, p_j, i, j)`, the point p_i + t (p_j − p_i), t = f_i / (f_i − f_j)
/// in R (for −f the same t, bit for bit), called only there; fewer than 3 vertices left is the
/// empty polygon. A polygon wholly on one side comes back as it is, nothing copied.
pub fn cut_by_values<P: Clone>(
    poly: Vec<P>,
    values: &[f64],
    cut: impl Fn(&P, &P, usize, usize) -> P,
    keep_outside: bool,
) -> (Vec<P>, Vec<P>) {
    let n = poly.len();
    let uniform = |side: fn(f64) -> bool| {
        let count = values.iter().filter(|&&v| side(v)).count();
        (count == n, count == 0)
    };
    let (all_in, none_in) = uniform(|v| v >= 0.0);
    let (all_out, none_out) = uniform(|v| v <= 0.0);
    let whole = |keep: bool, poly: Vec<P>| if keep && n >= 3 { poly } else { Vec::new() };
    if (all_in || none_in) && (!keep_outside || all_out || none_out) {
        let outside = keep_outside && all_out;
        return if all_in && outside {
            (whole(true, poly.clone()), whole(true, poly))
        } else if all_in {
            (whole(true, poly), Vec::new())
        } else {
            (Vec::new(), whole(outside, poly))
        };
    }
    let mut inside = Vec::with_capacity(n + 1);
    let mut outside = Vec::with_capacity(if keep_outside { n + 1 } else { 0 });
    for i in 0..n {
        let j = (i + 1) % n;
        let (fi, fj) = (values[i], values[j]);
        let (in_i, out_i) = (fi >= 0.0, fi <= 0.0);
        let crosses_in = in_i != (fj >= 0.0);
        let crosses_out = keep_outside && out_i != (fj <= 0.0);
        let cut = (crosses_in || crosses_out).then(|| cut(&poly[i], &poly[j], i, j));
        if in_i {
            inside.push(poly[i].clone());
        }
        if crosses_in {
            inside.extend(cut.clone());
        }
        if keep_outside && out_i {
            outside.push(poly[i].clone());
        }
        if crosses_out {
            outside.extend(cut);
        }
    }
    for part in [&mut inside, &mut outside] {
        if part.len() < 3 {
            part.clear();
        }
    }
    (inside, outside)
}

/// The parts of `poly` where a·x + b·y + c ≥ 0 and (with `keep_outside`) ≤ 0, for the
/// coefficients' values `(a, b, c)`; `exact()` gives them in R, called at most once and only
/// when an edge is cut ([`cut_by_values`]).
pub(super) fn cut_by_line<R: Real>(
    poly: Polygon<R>,
    [a, b, c]: [f64; 3],
    exact: impl Fn() -> [R; 3],
    keep_outside: bool,
) -> (Polygon<R>, Polygon<R>) {
    let values: Vec<f64> = poly
        .iter()
        .map(|p| a * p.x.value() + b * p.y.value() + c)
        .collect();
    let coefficients = OnceCell::new();
    let cut = |p: &V2<R>, q: &V2<R>, _: usize, _: usize| {
        let [a, b, c] = coefficients.get_or_init(&exact);
        let f = |u: &V2<R>| {
            let [f] = R::apply(&LineValue, [&u.x, &u.y, a, b, c]);
            f
        };
        let [x, y] = R::apply(&LineCrossing, [&p.x, &p.y, &q.x, &q.y, &f(p), &f(q)]);
        V2::new(x, y)
    };
    cut_by_values(poly, &values, cut, keep_outside)
}

/// f(u) = a·uₓ + b·u_y + c; inputs (uₓ, u_y, a, b, c). A step of its own (not folded into
/// [`LineCrossing`]): where the cut point is ill-conditioned (an edge nearly along the line)
/// ∂(cut)/∂(a, b, c) are large and cancel, which ∇f's sum at the size of the coefficients'
/// gradients keeps exact; chained in one step, the cancellation would happen at their product.
struct LineValue;

impl LocalFn<5, 1> for LineValue {
    fn eval<S: Real>(&self, [x, y, a, b, c]: [S; 5]) -> [S; 1] {
        [a.times(&x).plus(&b.times(&y)).plus(&c)]
    }
}

/// Where the segment p → q crosses the zero of an affine f: p + t (q − p) with
/// t = f(p) / (f(p) − f(q)); inputs (pₓ, p_y, qₓ, q_y, f(p), f(q)).
struct LineCrossing;

impl LocalFn<6, 2> for LineCrossing {
    fn eval<S: Real>(&self, [px, py, qx, qy, fp, fq]: [S; 6]) -> [S; 2] {
        let t = fp.over(&fp.minus(&fq));
        [
            px.plus(&qx.minus(&px).times(&t)),
            py.plus(&qy.minus(&py).times(&t)),
        ]
    }
}

/// The part of `poly` where a·x + b·y + c ≥ 0.
pub fn clip_halfplane<R: Real>(poly: &[V2<R>], a: &R, b: &R, c: &R) -> Polygon<R> {
    clip_halfplane_owned(poly.to_vec(), a, b, c)
}

/// [`clip_halfplane`] of an owned polygon (returned as it is when wholly inside).
pub fn clip_halfplane_owned<R: Real>(poly: Polygon<R>, a: &R, b: &R, c: &R) -> Polygon<R> {
    let values = [a.value(), b.value(), c.value()];
    cut_by_line(poly, values, || [a.clone(), b.clone(), c.clone()], false).0
}

/// The line of a directed edge p → q whose half-plane to the left (inside of a
/// counter-clockwise polygon) is a·x + b·y + c ≥ 0: a = −d.y, b = d.x, c = d.y·p.x − d.x·p.y
/// for d = q − p, i.e. cross(d, x − p) ≥ 0.
struct EdgeLine<'p, R> {
    p: &'p V2<R>,
    q: &'p V2<R>,
    /// The values of (a, b, c).
    values: [f64; 3],
}

impl<'p, R: Real> EdgeLine<'p, R> {
    /// `None` for an edge too short to define a line (its coefficients would be rounding
    /// noise, and both sides would keep everything).
    fn new(p: &'p V2<R>, q: &'p V2<R>) -> Option<Self> {
        let (pv, qv) = (p.value(), q.value());
        let d = qv - pv;
        let scale = 1.0 + pv.abs().max_element().max(qv.abs().max_element());
        if d.length() <= 1e-12 * scale {
            return None;
        }
        Some(EdgeLine {
            p,
            q,
            values: [-d.y, d.x, d.y * pv.x - d.x * pv.y],
        })
    }

    /// (a, b, c) in R.
    fn coefficients(&self) -> [R; 3] {
        let d = self.q.sub(self.p);
        let c = d.y.times(&self.p.x).minus(&d.x.times(&self.p.y));
        [-d.y, d.x, c]
    }

    /// The parts of `poly` left of the line and (with `keep_outside`) right of it.
    fn cut(&self, poly: Polygon<R>, keep_outside: bool) -> (Polygon<R>, Polygon<R>) {
        cut_by_line(poly, self.values, || self.coefficients(), keep_outside)
    }
}

/// The lines of a convex counter-clockwise polygon's edges, edges too short to define a line
/// left out; fewer than three means the polygon has no area to speak of (its edges are all
/// below rounding, or it is a segment).
fn edge_lines<R: Real>(poly: &[V2<R>]) -> Vec<EdgeLine<'_, R>> {
    let n = poly.len();
    (0..n)
        .filter_map(|i| EdgeLine::new(&poly[i], &poly[(i + 1) % n]))
        .collect()
}

/// subject ∩ clipper (both convex, the clipper counter-clockwise); empty for a clipper without
/// three edges that define lines.
pub fn clip_convex<R: Real>(subject: &[V2<R>], clipper: &[V2<R>]) -> Polygon<R> {
    let lines = edge_lines(clipper);
    if lines.len() < 3 {
        return Vec::new();
    }
    let mut out = subject.to_vec();
    for line in &lines {
        if out.is_empty() {
            break;
        }
        out = line.cut(out, false).0;
    }
    out
}

/// Pieces minus a convex cutter (counter-clockwise): each piece is split by the cutter's edges,
/// the parts outside each edge kept, the part inside the cutter dropped. The result is a set of
/// disjoint convex pieces. A cutter without three edges that define lines removes nothing.
pub fn subtract_convex<R: Real>(pieces: Vec<Polygon<R>>, cutter: &[V2<R>]) -> Vec<Polygon<R>> {
    let lines = edge_lines(cutter);
    if lines.len() < 3 {
        return pieces;
    }
    let cb = bounds(cutter);
    let mut out = Vec::with_capacity(pieces.len());
    for piece in pieces {
        let pb = bounds(&piece);
        if pb[0] > cb[2] || cb[0] > pb[2] || pb[1] > cb[3] || cb[1] > pb[3] {
            out.push(piece);
            continue;
        }
        let mut rest = piece;
        for line in &lines {
            let (inside, outside) = line.cut(rest, true);
            if !outside.is_empty() && area_value(&outside) > MIN_AREA {
                out.push(outside);
            }
            rest = inside;
            if rest.is_empty() || area_value(&rest) <= MIN_AREA {
                rest.clear();
                break;
            }
        }
        // `rest` now lies inside the cutter: removed.
    }
    out
}

/// Axis-aligned bounds (min x, min y, max x, max y) of the values.
pub fn bounds<R: Real>(poly: &[V2<R>]) -> [f64; 4] {
    poly.iter().fold(
        [
            f64::INFINITY,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::NEG_INFINITY,
        ],
        |b, p| {
            let (x, y) = (p.x.value(), p.y.value());
            [b[0].min(x), b[1].min(y), b[2].max(x), b[3].max(y)]
        },
    )
}

#[cfg(test)]
mod tests {
    //! Area conservation of clipping and subtraction, A = (A ∖ B) + (A ∩ B), on random and
    //! on special configurations (nested, disjoint, sharing an edge, coincident), and
    //! degenerate input.

    use super::*;
    use rand::rngs::StdRng;
    use rand::{Rng, SeedableRng};

    fn poly(points: &[(f64, f64)]) -> Polygon<f64> {
        points.iter().map(|&(x, y)| V2::new(x, y)).collect()
    }

    /// A random convex polygon: 3 to 8 points at sorted random angles on a rotated ellipse
    /// (centre in [−1, 1]², semi-axes in [0.05, 1.5]), scaled by `scale` about `offset`.
    fn random_convex(rng: &mut StdRng, scale: f64, offset: f64) -> Polygon<f64> {
        let n = rng.random_range(3..=8);
        let (cx, cy) = (rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0));
        let (ra, rb) = (rng.random_range(0.05..1.5), rng.random_range(0.05..1.5));
        let tilt: f64 = rng.random_range(0.0..std::f64::consts::PI);
        let mut angles: Vec<f64> = (0..n)
            .map(|_| rng.random_range(0.0..std::f64::consts::TAU))
            .collect();
        angles.sort_by(f64::total_cmp);
        angles
            .iter()
            .map(|&t| {
                let (x, y) = (ra * t.cos(), rb * t.sin());
                let (x, y) = (
                    x * tilt.cos() - y * tilt.sin(),
                    x * tilt.sin() + y * tilt.cos(),
                );
                V2::new(offset + scale * (cx + x), offset + scale * (cy + y))
            })
            .collect()
    }

    fn total_area(pieces: &[Polygon<f64>]) -> f64 {
        pieces.iter().map(|p| area(p)).sum()
    }

    /// Checks A = (A ∖ B) + (A ∩ B) to `tol` · max(1, area A), that A ∖ B misses B and that its
    /// pieces are convex, counter-clockwise and pairwise disjoint; returns (area of A ∖ B,
    /// area of A ∩ B).
    fn conserves(a: &Polygon<f64>, b: &Polygon<f64>, tol: f64) -> (f64, f64) {
        let rest = subtract_convex(vec![a.clone()], b);
        let both = clip_convex(a, b);
        let (ra, ba) = (total_area(&rest), area(&both));
        let bound = tol * area(a).max(1.0);
        assert!(
            (area(a) - ra - ba).abs() <= bound,
            "A = {a:?}, B = {b:?}: {} vs {ra} + {ba}",
            area(a)
        );
        for (i, p) in rest.iter().enumerate() {
            assert!(
                twice_signed_area(p) > 0.0,
                "piece {p:?} not counter-clockwise"
            );
            for k in 0..p.len() {
                let (u, v, w) = (&p[k], &p[(k + 1) % p.len()], &p[(k + 2) % p.len()]);
                let turn = v.sub(u).cross(&w.sub(v));
                assert!(turn >= -bound, "piece {p:?} not convex");
            }
            assert!(area(&clip_convex(p, b)) <= bound, "piece {p:?} meets B");
            for q in &rest[i + 1..] {
                assert!(area(&clip_convex(p, q)) <= bound, "pieces overlap");
            }
        }
        (ra, ba)
    }

    #[test]
    fn subtraction_conserves_area_on_random_convex_polygons() {
        let mut rng = StdRng::seed_from_u64(17);
        // Unit scale, and pixel scale far from the origin (rounding relative to 1e3).
        for (scale, offset, tol) in [(1.0, 0.0, 1e-12), (40.0, 1e3, 1e-12)] {
            let mut overlapping = 0;
            for _ in 0..3000 {
                let a = random_convex(&mut rng, scale, offset);
                let b = random_convex(&mut rng, scale, offset);
                let (_, both) = conserves(&a, &b, tol);
                overlapping += usize::from(both > 0.0);
            }
            assert!(
                overlapping > 1000,
                "only {overlapping} of 3000 pairs overlap"
            );
        }
    }

    #[test]
    fn halfplane_clipping_conserves_area() {
        let mut rng = StdRng::seed_from_u64(5);
        for _ in 0..3000 {
            let p = random_convex(&mut rng, 1.0, 0.0);
            let t: f64 = rng.random_range(0.0..std::f64::consts::TAU);
            let (a, b, c) = (t.cos(), t.sin(), rng.random_range(-1.5..1.5));
            let (inside, outside) = (
                clip_halfplane(&p, &a, &b, &c),
                clip_halfplane(&p, &-a, &-b, &-c),
            );
            let sum = area(&inside) + area(&outside);
            assert!((sum - area(&p)).abs() <= 1e-12, "{sum} vs {}", area(&p));
        }
    }

    #[test]
    fn nested_disjoint_edge_sharing_and_coincident_polygons() {
        let square =
            |x: f64, y: f64, s: f64| poly(&[(x, y), (x + s, y), (x + s, y + s), (x, y + s)]);
        let a = square(0.0, 0.0, 2.0);
        // B inside A: A ∖ B is a frame of area 4 − 1.
        let (rest, both) = conserves(&a, &square(0.5, 0.5, 1.0), 1e-12);
        assert!((rest - 3.0).abs() < 1e-12 && (both - 1.0).abs() < 1e-12);
        // A inside B: nothing left.
        let (rest, both) = conserves(&square(0.5, 0.5, 1.0), &a, 1e-12);
        assert!(rest == 0.0 && (both - 1.0).abs() < 1e-12);
        // Disjoint: A untouched, as one piece.
        let far = square(5.0, 5.0, 1.0);
        assert_eq!(subtract_convex(vec![a.clone()], &far).len(), 1);
        let (rest, both) = conserves(&a, &far, 1e-12);
        assert!(rest == 4.0 && both == 0.0);
        // Sharing an edge (a square beside A, a triangle on A's diagonal): A ∖ B = A.
        for b in [
            square(2.0, 0.0, 2.0),
            poly(&[(0.0, 0.0), (2.0, 2.0), (0.0, 2.0)]),
            poly(&[(2.0, 0.0), (3.0, 1.0), (2.0, 2.0)]),
        ] {
            let (rest, both) = conserves(&a, &b, 1e-12);
            let expected = 4.0 - area(&clip_convex(&b, &a));
            assert!((rest - expected).abs() < 1e-12, "{rest} vs {expected}");
            assert!((both - (4.0 - expected)).abs() < 1e-12);
        }
        // Coincident, also with the vertices renumbered or doubled: nothing left.
        let shifted: Polygon<f64> = (0..4).map(|k| a[(k + 1) % 4].clone()).collect();
        let doubled: Polygon<f64> = a.iter().flat_map(|p| [p.clone(), p.clone()]).collect();
        for b in [a.clone(), shifted, doubled] {
            let (rest, both) = conserves(&a, &b, 1e-12);
            assert!(
                rest <= 1e-12 && (both - 4.0).abs() < 1e-12,
                "{rest}, {both}"
            );
        }
    }

    #[test]
    fn degenerate_polygons_have_zero_area_and_cut_nothing() {
        let a = poly(&[(0.0, 0.0), (1.0, 0.0), (1.0, 1.0), (0.0, 1.0)]);
        let degenerate = [
            poly(&[]),
            poly(&[(0.5, 0.5)]),
            poly(&[(0.2, 0.5), (0.8, 0.5)]),
            poly(&[(0.5, 0.5), (0.5, 0.5), (0.5, 0.5)]),
            poly(&[(0.1, 0.1), (0.5, 0.5), (0.9, 0.9)]),
            poly(&[(0.1, 0.1), (0.9, 0.9), (0.5, 0.5), (0.1, 0.1)]),
        ];
        for d in &degenerate {
            assert_eq!(area(d), 0.0, "{d:?}");
            let c = centroid(d);
            assert!(c.x.is_finite() && c.y.is_finite(), "centroid of {d:?}");
            // As a cutter it removes nothing; as a subject it leaves nothing of area.
            let (rest, both) = conserves(&a, d, 1e-15);
            assert!(rest == 1.0 && both == 0.0, "{d:?}: {rest}, {both}");
            assert_eq!(total_area(&subtract_convex(vec![d.clone()], &a)), 0.0);
            assert_eq!(area(&clip_convex(d, &a)), 0.0);
        }
        // A clipper with a repeated vertex still clips along its other edges.
        let half = poly(&[(0.0, 0.0), (2.0, 0.0), (2.0, 0.0), (0.0, 2.0)]);
        assert!((area(&clip_convex(&a, &half)) - 1.0).abs() < 1e-15);
        let tri = poly(&[(0.0, 0.0), (1.0, 0.0), (0.0, 1.0)]);
        assert!((area(&clip_convex(&a, &tri)) - 0.5).abs() < 1e-15);
        let c = centroid(&a);
        assert!((c.x - 0.5).abs() < 1e-15 && (c.y - 0.5).abs() < 1e-15);
    }
}
