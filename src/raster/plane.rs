//! Affine functions over a plane — f(u) = a·x + b·y + c, fitted through a triangle's corners
//! (the inverse depth over the image, the light height over the light plane) — and
//! barycentric coordinates, generic over [`Real`].

use super::real::{Real, V2};

/// Solves [x_i y_i 1]·(a, b, c) = f_i (Cramer); `None` for collinear points.
pub(super) fn affine_plane<R: Real>(p: &[V2<R>; 3], f: [R; 3]) -> Option<[R; 3]> {
    let e1 = p[1].sub(&p[0]);
    let e2 = p[2].sub(&p[0]);
    let det = e1.cross(&e2);
    if det.value().abs() < 1e-300 {
        return None;
    }
    let (d1, d2) = (f[1].minus(&f[0]), f[2].minus(&f[0]));
    // a·e1 + b·e1y... : [e1x e1y; e2x e2y] (a, b) = (d1, d2).
    let a = d1.times(&e2.y).minus(&d2.times(&e1.y)).over(&det);
    let b = d2.times(&e1.x).minus(&d1.times(&e2.x)).over(&det);
    let c = f[0].minus(&a.times(&p[0].x)).minus(&b.times(&p[0].y));
    Some([a, b, c])
}

/// a·x + b·y + c at p.
pub(super) fn eval_affine<R: Real>(plane: &[R; 3], p: &V2<R>) -> R {
    plane[0]
        .times(&p.x)
        .plus(&plane[1].times(&p.y))
        .plus(&plane[2])
}

/// Barycentric coordinates of p in the triangle q (affine in p).
pub(super) fn barycentric<R: Real>(p: &V2<R>, q: &[V2<R>; 3]) -> [R; 3] {
    BarycentricFrame::new(q).at(p)
}

/// What the barycentric coordinates in a triangle q need of q, for many points:
/// q₀, e₁ = q₁ − q₀, e₂ = q₂ − q₀ and s = e₁ × e₂.
pub(super) struct BarycentricFrame<R> {
    q0: V2<R>,
    e1: V2<R>,
    e2: V2<R>,
    s: R,
}

impl<R: Real> BarycentricFrame<R> {
    pub(super) fn new(q: &[V2<R>; 3]) -> Self {
        let (e1, e2) = (q[1].sub(&q[0]), q[2].sub(&q[0]));
        let s = e1.cross(&e2);
        BarycentricFrame {
            q0: q[0].clone(),
            e1,
            e2,
            s,
        }
    }

    /// b₁ = (p − q₀) × e₂ / s, b₂ = e₁ × (p − q₀) / s, b₀ = 1 − b₁ − b₂.
    pub(super) fn at(&self, p: &V2<R>) -> [R; 3] {
        let rel = p.sub(&self.q0);
        let b1 = rel.cross(&self.e2).over(&self.s);
        let b2 = self.e1.cross(&rel).over(&self.s);
        let b0 = R::constant(1.0).minus(&b1).minus(&b2);
        [b0, b1, b2]
    }
}
