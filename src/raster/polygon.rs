//! Convex polygons of the plane, generic over [`Real`]: clipping by a half-plane and by a
//! convex polygon (Sutherland–Hodgman), subtraction of a convex polygon (into convex pieces),
//! area and centroid. Polygons are counter-clockwise (positive signed area).

use super::real::{Real, V2};

/// A convex polygon, counter-clockwise.
pub type Polygon<R> = Vec<V2<R>>;

/// Pieces smaller than this (in squared pixels / light-plane units) are dropped: slivers
/// left by nearly coincident edges, far below what any pixel can show.
pub const MIN_AREA: f64 = 1e-14;

/// Twice the signed area: Σ p_i × p_{i+1}.
pub fn twice_signed_area<R: Real>(poly: &[V2<R>]) -> R {
    let n = poly.len();
    let mut s = R::constant(0.0);
    for i in 0..n {
        s = s + poly[i].cross(&poly[(i + 1) % n]);
    }
    s
}

/// Area of a counter-clockwise polygon.
pub fn area<R: Real>(poly: &[V2<R>]) -> R {
    twice_signed_area(poly).scaled(0.5)
}

/// Centroid: (1 / 6A) Σ (p_i + p_{i+1}) (p_i × p_{i+1}); the vertex mean for a degenerate one.
pub fn centroid<R: Real>(poly: &[V2<R>]) -> V2<R> {
    let n = poly.len();
    let a2 = twice_signed_area(poly);
    if a2.value().abs() < 1e-300 {
        let k = R::constant(1.0 / n.max(1) as f64);
        let mut s = V2::new(R::constant(0.0), R::constant(0.0));
        for p in poly {
            s = s.add(p);
        }
        return s.mul(&k);
    }
    let mut s = V2::new(R::constant(0.0), R::constant(0.0));
    for i in 0..n {
        let (p, q) = (&poly[i], &poly[(i + 1) % n]);
        s = s.add(&p.add(q).mul(&p.cross(q)));
    }
    let k = R::constant(1.0) / (a2.scaled(3.0));
    s.mul(&k)
}

/// The polygon made counter-clockwise.
pub fn counter_clockwise<R: Real>(mut poly: Polygon<R>) -> Polygon<R> {
    if twice_signed_area(&poly).value() < 0.0 {
        poly.reverse();
    }
    poly
}

/// The part of `poly` where a·x + b·y + c ≥ 0.
pub fn clip_halfplane<R: Real>(poly: &[V2<R>], a: &R, b: &R, c: &R) -> Polygon<R> {
    let f = |p: &V2<R>| a.clone() * p.x.clone() + b.clone() * p.y.clone() + c.clone();
    let values: Vec<R> = poly.iter().map(f).collect();
    let mut out = Vec::with_capacity(poly.len() + 1);
    let n = poly.len();
    for i in 0..n {
        let j = (i + 1) % n;
        let (fi, fj) = (&values[i], &values[j]);
        let (inside_i, inside_j) = (fi.value() >= 0.0, fj.value() >= 0.0);
        if inside_i {
            out.push(poly[i].clone());
        }
        if inside_i != inside_j {
            // p_i + t (p_j − p_i), t = f_i / (f_i − f_j).
            let t = fi.clone() / (fi.clone() - fj.clone());
            out.push(poly[i].add(&poly[j].sub(&poly[i]).mul(&t)));
        }
    }
    if out.len() < 3 {
        out.clear();
    }
    out
}

/// The half-plane to the left of the directed edge p → q (inside of a counter-clockwise
/// polygon): (a, b, c) with a·x + b·y + c ≥ 0 on the left; `None` for an edge too short to
/// define a line (its coefficients would be rounding noise, and both sides would keep
/// everything).
fn left_of<R: Real>(p: &V2<R>, q: &V2<R>) -> Option<(R, R, R)> {
    let d = q.sub(p);
    let (pv, qv) = (p.value(), q.value());
    let scale = 1.0 + pv.abs().max_element().max(qv.abs().max_element());
    if d.value().length() <= 1e-12 * scale {
        return None;
    }
    // cross(d, x − p) ≥ 0  ⇔  −d.y·x + d.x·y + (d.y·p.x − d.x·p.y) ≥ 0.
    let a = -d.y.clone();
    let b = d.x.clone();
    let c = d.y.clone() * p.x.clone() - d.x.clone() * p.y.clone();
    Some((a, b, c))
}

/// subject ∩ clipper (both convex, the clipper counter-clockwise).
pub fn clip_convex<R: Real>(subject: &[V2<R>], clipper: &[V2<R>]) -> Polygon<R> {
    let mut out = subject.to_vec();
    let n = clipper.len();
    for i in 0..n {
        if out.is_empty() {
            break;
        }
        if let Some((a, b, c)) = left_of(&clipper[i], &clipper[(i + 1) % n]) {
            out = clip_halfplane(&out, &a, &b, &c);
        }
    }
    out
}

/// Pieces minus a convex cutter (counter-clockwise): each piece is split by the cutter's edges,
/// the parts outside each edge kept, the part inside the cutter dropped. The result is a set of
/// disjoint convex pieces.
pub fn subtract_convex<R: Real>(pieces: Vec<Polygon<R>>, cutter: &[V2<R>]) -> Vec<Polygon<R>> {
    let n = cutter.len();
    let cb = bounds(cutter);
    let mut out = Vec::with_capacity(pieces.len());
    for piece in pieces {
        let pb = bounds(&piece);
        if pb[0] > cb[2] || cb[0] > pb[2] || pb[1] > cb[3] || cb[1] > pb[3] {
            out.push(piece);
            continue;
        }
        let mut rest = piece;
        for i in 0..n {
            let Some((a, b, c)) = left_of(&cutter[i], &cutter[(i + 1) % n]) else {
                continue;
            };
            let outside = clip_halfplane(&rest, &-a.clone(), &-b.clone(), &-c.clone());
            if !outside.is_empty() && area(&outside).value() > MIN_AREA {
                out.push(outside);
            }
            rest = clip_halfplane(&rest, &a, &b, &c);
            if rest.is_empty() || area(&rest).value() <= MIN_AREA {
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
