//! The scalar the analytic renderer computes with: `f64` for images, or [`Dual`] — a forward-mode
//! dual number with a sparse gradient — for exact derivatives of the same computation. All
//! branch decisions (which side of a line, which triangle is nearer) use the value, so away
//! from degenerate configurations the derivative of the computed (exact) integral is exact.

use std::fmt::Debug;
use std::ops::{Add, Div, Mul, Neg, Sub};

/// A real number type for the renderer.
pub trait Real:
    Clone
    + Debug
    + Add<Output = Self>
    + Sub<Output = Self>
    + Mul<Output = Self>
    + Div<Output = Self>
    + Neg<Output = Self>
{
    fn constant(v: f64) -> Self;
    fn value(&self) -> f64;
    fn sqrt(&self) -> Self;
    /// self · k.
    fn scaled(&self, k: f64) -> Self;
    /// self + o, by reference (the operators take their operands by value: a [`Dual`]'s
    /// gradient would be cloned, i.e. allocated, for every use of a shared operand).
    fn plus(&self, o: &Self) -> Self;
    /// self − o, by reference.
    fn minus(&self, o: &Self) -> Self;
    /// self · o, by reference.
    fn times(&self, o: &Self) -> Self;
    /// self / o, by reference.
    fn over(&self, o: &Self) -> Self;
}

impl Real for f64 {
    fn constant(v: f64) -> Self {
        v
    }
    fn value(&self) -> f64 {
        *self
    }
    fn sqrt(&self) -> Self {
        f64::sqrt(*self)
    }
    fn scaled(&self, k: f64) -> Self {
        self * k
    }
    fn plus(&self, o: &Self) -> Self {
        self + o
    }
    fn minus(&self, o: &Self) -> Self {
        self - o
    }
    fn times(&self, o: &Self) -> Self {
        self * o
    }
    fn over(&self, o: &Self) -> Self {
        self / o
    }
}

/// re + Σ eps_i ε_i with the ε's of distinct parameters; `eps` is sorted by parameter index.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Dual {
    pub re: f64,
    pub eps: Vec<(u32, f64)>,
}

impl Dual {
    /// The parameter `index` itself, at value `re`.
    pub fn variable(re: f64, index: u32) -> Dual {
        Dual {
            re,
            eps: vec![(index, 1.0)],
        }
    }

    /// ∂/∂ parameter `index` (0 if absent).
    pub fn derivative(&self, index: u32) -> f64 {
        self.eps
            .binary_search_by_key(&index, |e| e.0)
            .map_or(0.0, |k| self.eps[k].1)
    }
}

/// a·x + b·y over sparse gradients (zero entries dropped).
fn combine(x: &[(u32, f64)], a: f64, y: &[(u32, f64)], b: f64) -> Vec<(u32, f64)> {
    let scaled = |g: &[(u32, f64)], k: f64| -> Vec<(u32, f64)> {
        if k == 0.0 {
            return Vec::new();
        }
        g.iter()
            .map(|&(i, v)| (i, k * v))
            .filter(|e| e.1 != 0.0)
            .collect()
    };
    if y.is_empty() || b == 0.0 {
        return scaled(x, a);
    }
    if x.is_empty() || a == 0.0 {
        return scaled(y, b);
    }
    let mut out = Vec::with_capacity(x.len() + y.len());
    let (mut i, mut j) = (0, 0);
    while i < x.len() && j < y.len() {
        let ((kx, vx), (ky, vy)) = (x[i], y[j]);
        let (k, v) = match kx.cmp(&ky) {
            std::cmp::Ordering::Less => {
                i += 1;
                (kx, a * vx)
            }
            std::cmp::Ordering::Greater => {
                j += 1;
                (ky, b * vy)
            }
            std::cmp::Ordering::Equal => {
                i += 1;
                j += 1;
                (kx, a * vx + b * vy)
            }
        };
        if v != 0.0 {
            out.push((k, v));
        }
    }
    for (tail, k) in [(&x[i..], a), (&y[j..], b)] {
        out.extend(tail.iter().map(|&(i, v)| (i, k * v)).filter(|e| e.1 != 0.0));
    }
    out
}

impl Add for Dual {
    type Output = Dual;
    fn add(self, o: Dual) -> Dual {
        self.plus(&o)
    }
}

impl Sub for Dual {
    type Output = Dual;
    fn sub(self, o: Dual) -> Dual {
        self.minus(&o)
    }
}

impl Mul for Dual {
    type Output = Dual;
    fn mul(self, o: Dual) -> Dual {
        self.times(&o)
    }
}

impl Div for Dual {
    type Output = Dual;
    fn div(self, o: Dual) -> Dual {
        self.over(&o)
    }
}

impl Neg for Dual {
    type Output = Dual;
    fn neg(self) -> Dual {
        Dual {
            re: -self.re,
            eps: self.eps.into_iter().map(|(k, v)| (k, -v)).collect(),
        }
    }
}

impl Real for Dual {
    fn constant(v: f64) -> Self {
        Dual {
            re: v,
            eps: Vec::new(),
        }
    }
    fn value(&self) -> f64 {
        self.re
    }
    fn sqrt(&self) -> Self {
        let s = self.re.sqrt();
        let k = if s > 0.0 { 0.5 / s } else { 0.0 };
        Dual {
            re: s,
            eps: self.eps.iter().map(|&(i, v)| (i, v * k)).collect(),
        }
    }
    fn plus(&self, o: &Self) -> Self {
        Dual {
            re: self.re + o.re,
            eps: combine(&self.eps, 1.0, &o.eps, 1.0),
        }
    }
    fn minus(&self, o: &Self) -> Self {
        Dual {
            re: self.re - o.re,
            eps: combine(&self.eps, 1.0, &o.eps, -1.0),
        }
    }
    fn times(&self, o: &Self) -> Self {
        Dual {
            re: self.re * o.re,
            eps: combine(&self.eps, o.re, &o.eps, self.re),
        }
    }
    /// (a/b)' = (a' − (a/b) b') / b.
    fn over(&self, o: &Self) -> Self {
        let q = self.re / o.re;
        Dual {
            re: q,
            eps: combine(&self.eps, 1.0 / o.re, &o.eps, -q / o.re),
        }
    }
    fn scaled(&self, k: f64) -> Self {
        Dual {
            re: self.re * k,
            eps: self
                .eps
                .iter()
                .map(|&(i, v)| (i, v * k))
                .filter(|e| e.1 != 0.0)
                .collect(),
        }
    }
}

/// A 2-D point of the image or light plane.
#[derive(Clone, Debug)]
pub struct V2<R> {
    pub x: R,
    pub y: R,
}

/// A 3-D point or vector.
#[derive(Clone, Debug)]
pub struct V3<R> {
    pub x: R,
    pub y: R,
    pub z: R,
}

impl<R: Real> V2<R> {
    pub fn new(x: R, y: R) -> Self {
        V2 { x, y }
    }
    pub fn sub(&self, o: &V2<R>) -> V2<R> {
        V2::new(self.x.minus(&o.x), self.y.minus(&o.y))
    }
    pub fn add(&self, o: &V2<R>) -> V2<R> {
        V2::new(self.x.plus(&o.x), self.y.plus(&o.y))
    }
    pub fn mul(&self, k: &R) -> V2<R> {
        V2::new(self.x.times(k), self.y.times(k))
    }
    /// The z component of the cross product.
    pub fn cross(&self, o: &V2<R>) -> R {
        self.x.times(&o.y).minus(&self.y.times(&o.x))
    }
    pub fn value(&self) -> glam::DVec2 {
        glam::DVec2::new(self.x.value(), self.y.value())
    }
}

impl<R: Real> V3<R> {
    pub fn new(x: R, y: R, z: R) -> Self {
        V3 { x, y, z }
    }
    pub fn constant(v: glam::DVec3) -> Self {
        V3::new(R::constant(v.x), R::constant(v.y), R::constant(v.z))
    }
    pub fn sub(&self, o: &V3<R>) -> V3<R> {
        V3::new(self.x.minus(&o.x), self.y.minus(&o.y), self.z.minus(&o.z))
    }
    pub fn add(&self, o: &V3<R>) -> V3<R> {
        V3::new(self.x.plus(&o.x), self.y.plus(&o.y), self.z.plus(&o.z))
    }
    pub fn mul(&self, k: &R) -> V3<R> {
        V3::new(self.x.times(k), self.y.times(k), self.z.times(k))
    }
    pub fn dot(&self, o: &V3<R>) -> R {
        self.x
            .times(&o.x)
            .plus(&self.y.times(&o.y))
            .plus(&self.z.times(&o.z))
    }
    pub fn cross(&self, o: &V3<R>) -> V3<R> {
        V3::new(
            self.y.times(&o.z).minus(&self.z.times(&o.y)),
            self.z.times(&o.x).minus(&self.x.times(&o.z)),
            self.x.times(&o.y).minus(&self.y.times(&o.x)),
        )
    }
    /// Unit vector (a zero vector stays zero).
    pub fn normalized(&self) -> V3<R> {
        let n = self.dot(self).sqrt();
        if n.value() == 0.0 {
            return self.clone();
        }
        V3::new(self.x.over(&n), self.y.over(&n), self.z.over(&n))
    }
    /// M · self for a constant matrix.
    pub fn transformed(&self, m: &glam::DMat3) -> V3<R> {
        let row = |r: glam::DVec3| {
            self.x
                .scaled(r.x)
                .plus(&self.y.scaled(r.y))
                .plus(&self.z.scaled(r.z))
        };
        let t = m.transpose();
        V3::new(row(t.x_axis), row(t.y_axis), row(t.z_axis))
    }
    pub fn value(&self) -> glam::DVec3 {
        glam::DVec3::new(self.x.value(), self.y.value(), self.z.value())
    }
}
