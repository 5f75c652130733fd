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

/// a·x + b·y over sparse gradients.
fn combine(x: &[(u32, f64)], a: f64, y: &[(u32, f64)], b: f64) -> Vec<(u32, f64)> {
    let mut out = Vec::with_capacity(x.len() + y.len());
    let (mut i, mut j) = (0, 0);
    while i < x.len() || j < y.len() {
        let take_x = j == y.len() || (i < x.len() && x[i].0 < y[j].0);
        let take_y = i == x.len() || (j < y.len() && y[j].0 < x[i].0);
        let (k, v) = if take_x {
            i += 1;
            (x[i - 1].0, a * x[i - 1].1)
        } else if take_y {
            j += 1;
            (y[j - 1].0, b * y[j - 1].1)
        } else {
            i += 1;
            j += 1;
            (x[i - 1].0, a * x[i - 1].1 + b * y[j - 1].1)
        };
        if v != 0.0 {
            out.push((k, v));
        }
    }
    out
}

impl Add for Dual {
    type Output = Dual;
    fn add(self, o: Dual) -> Dual {
        Dual {
            re: self.re + o.re,
            eps: combine(&self.eps, 1.0, &o.eps, 1.0),
        }
    }
}

impl Sub for Dual {
    type Output = Dual;
    fn sub(self, o: Dual) -> Dual {
        Dual {
            re: self.re - o.re,
            eps: combine(&self.eps, 1.0, &o.eps, -1.0),
        }
    }
}

impl Mul for Dual {
    type Output = Dual;
    fn mul(self, o: Dual) -> Dual {
        Dual {
            re: self.re * o.re,
            eps: combine(&self.eps, o.re, &o.eps, self.re),
        }
    }
}

impl Div for Dual {
    type Output = Dual;
    /// (a/b)' = (a' − (a/b) b') / b.
    fn div(self, o: Dual) -> Dual {
        let q = self.re / o.re;
        Dual {
            re: q,
            eps: combine(&self.eps, 1.0 / o.re, &o.eps, -q / o.re),
        }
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
        V2::new(self.x.clone() - o.x.clone(), self.y.clone() - o.y.clone())
    }
    pub fn add(&self, o: &V2<R>) -> V2<R> {
        V2::new(self.x.clone() + o.x.clone(), self.y.clone() + o.y.clone())
    }
    pub fn mul(&self, k: &R) -> V2<R> {
        V2::new(self.x.clone() * k.clone(), self.y.clone() * k.clone())
    }
    /// The z component of the cross product.
    pub fn cross(&self, o: &V2<R>) -> R {
        self.x.clone() * o.y.clone() - self.y.clone() * o.x.clone()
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
        V3::new(
            self.x.clone() - o.x.clone(),
            self.y.clone() - o.y.clone(),
            self.z.clone() - o.z.clone(),
        )
    }
    pub fn add(&self, o: &V3<R>) -> V3<R> {
        V3::new(
            self.x.clone() + o.x.clone(),
            self.y.clone() + o.y.clone(),
            self.z.clone() + o.z.clone(),
        )
    }
    pub fn mul(&self, k: &R) -> V3<R> {
        V3::new(
            self.x.clone() * k.clone(),
            self.y.clone() * k.clone(),
            self.z.clone() * k.clone(),
        )
    }
    pub fn dot(&self, o: &V3<R>) -> R {
        self.x.clone() * o.x.clone() + self.y.clone() * o.y.clone() + self.z.clone() * o.z.clone()
    }
    pub fn cross(&self, o: &V3<R>) -> V3<R> {
        V3::new(
            self.y.clone() * o.z.clone() - self.z.clone() * o.y.clone(),
            self.z.clone() * o.x.clone() - self.x.clone() * o.z.clone(),
            self.x.clone() * o.y.clone() - self.y.clone() * o.x.clone(),
        )
    }
    /// Unit vector (a zero vector stays zero).
    pub fn normalized(&self) -> V3<R> {
        let n = self.dot(self).sqrt();
        if n.value() == 0.0 {
            return self.clone();
        }
        V3::new(
            self.x.clone() / n.clone(),
            self.y.clone() / n.clone(),
            self.z.clone() / n,
        )
    }
    /// M · self for a constant matrix.
    pub fn transformed(&self, m: &glam::DMat3) -> V3<R> {
        let row = |r: glam::DVec3| self.x.scaled(r.x) + self.y.scaled(r.y) + self.z.scaled(r.z);
        let t = m.transpose();
        V3::new(row(t.x_axis), row(t.y_axis), row(t.z_axis))
    }
    pub fn value(&self) -> glam::DVec3 {
        glam::DVec3::new(self.x.value(), self.y.value(), self.z.value())
    }
}
