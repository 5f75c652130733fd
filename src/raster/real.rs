//! The scalar the analytic renderer computes with: `f64` for images, or [`Dual`] — a forward-mode
//! dual number with a sparse gradient — for exact derivatives of the same computation. All
//! branch decisions (which side of a line, which triangle is nearer) use the value, so away
//! from degenerate configurations the derivative of the computed (exact) integral is exact.
//!
//! Small sub-computations that are done very often (a clipped polygon's new vertex) are
//! *preaccumulated* ([`Real::apply`], [`LocalFn`]): run on [`Local`] duals — dense partials with
//! respect to their own N inputs, on the stack — and each output's sparse gradient formed once,
//! by the chain rule ∇y = Σₖ (∂y/∂xₖ) ∇xₖ ([`combination`]), instead of one sparse merge (and
//! one allocation) per arithmetic operation. The value is the same f64 arithmetic either way.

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
    /// `f` at `inputs`: plainly for numbers without derivatives; preaccumulated (module doc)
    /// for [`Dual`]s — the same values, bit for bit.
    fn apply<F: LocalFn<N, M>, const N: usize, const M: usize>(
        f: &F,
        inputs: [&Self; N],
    ) -> [Self; M];
    /// Whether the type carries derivatives (without, callers need not compute partials).
    const DIFFERENTIATED: bool;
    /// The number of value `value` whose derivative is Σₖ wₖ ∇xₖ over `terms` (xₖ, wₖ): one
    /// chain-rule step whose partials wₖ = ∂value/∂xₖ the caller worked out.
    fn linear(value: f64, terms: &[(&Self, f64)]) -> Self;
}

/// A function of N reals to M, written once for any [`Real`] so that [`Real::apply`] can run
/// it on [`Local`] duals.
pub trait LocalFn<const N: usize, const M: usize> {
    fn eval<S: Real>(&self, x: [S; N]) -> [S; M];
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
    fn apply<F: LocalFn<N, M>, const N: usize, const M: usize>(
        f: &F,
        inputs: [&Self; N],
    ) -> [Self; M] {
        f.eval(inputs.map(|x| *x))
    }
    const DIFFERENTIATED: bool = false;
    fn linear(value: f64, _: &[(&Self, f64)]) -> Self {
        value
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
    merge_into(x, a, y, b, &mut out);
    out.retain(|e| e.1 != 0.0);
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
    fn apply<F: LocalFn<N, M>, const N: usize, const M: usize>(
        f: &F,
        inputs: [&Self; N],
    ) -> [Self; M] {
        let locals: [Local<N>; N] = std::array::from_fn(|k| Local::variable(inputs[k].re, k));
        f.eval(locals).map(|y| Dual {
            re: y.re,
            eps: combination(inputs.iter().zip(y.d).map(|(x, w)| (x.eps.as_slice(), w))),
        })
    }
    const DIFFERENTIATED: bool = true;
    fn linear(value: f64, terms: &[(&Self, f64)]) -> Self {
        Dual {
            re: value,
            eps: combination(terms.iter().map(|(x, w)| (x.eps.as_slice(), *w))),
        }
    }
}

/// Σₖ wₖ gₖ of sparse gradients gₖ (sorted by index), zero entries dropped, sorted: the
/// terms merged one after the other into a running sum (two buffers, swapped), so a
/// combination of k terms allocates twice, not k − 1 times.
pub fn combination<'a>(
    terms: impl IntoIterator<Item = (&'a [(u32, f64)], f64)>,
) -> Vec<(u32, f64)> {
    let mut terms = terms
        .into_iter()
        .filter(|(g, w)| !g.is_empty() && *w != 0.0);
    let Some((first, w0)) = terms.next() else {
        return Vec::new();
    };
    let Some((second, w1)) = terms.next() else {
        return combine(first, w0, &[], 0.0);
    };
    let mut sum = Vec::with_capacity(2 * (first.len() + second.len()));
    merge_into(first, w0, second, w1, &mut sum);
    let mut spare = Vec::with_capacity(sum.capacity());
    for (g, w) in terms {
        spare.clear();
        merge_into(&sum, 1.0, g, w, &mut spare);
        std::mem::swap(&mut sum, &mut spare);
    }
    sum.retain(|e| e.1 != 0.0);
    // The gradient lives on (in a fragment, a pixel): not with the merges' spare capacity.
    sum.shrink_to_fit();
    sum
}

/// out = a·x + b·y of sorted sparse gradients, zeros kept (the caller drops them at the end).
fn merge_into(x: &[(u32, f64)], a: f64, y: &[(u32, f64)], b: f64, out: &mut Vec<(u32, f64)>) {
    let (mut i, mut j) = (0, 0);
    while i < x.len() && j < y.len() {
        let ((kx, vx), (ky, vy)) = (x[i], y[j]);
        match kx.cmp(&ky) {
            std::cmp::Ordering::Less => {
                out.push((kx, a * vx));
                i += 1;
            }
            std::cmp::Ordering::Greater => {
                out.push((ky, b * vy));
                j += 1;
            }
            std::cmp::Ordering::Equal => {
                out.push((kx, a * vx + b * vy));
                i += 1;
                j += 1;
            }
        }
    }
    out.extend(x[i..].iter().map(|&(k, v)| (k, a * v)));
    out.extend(y[j..].iter().map(|&(k, v)| (k, b * v)));
}

/// A dual number with dense partials with respect to N local variables: what
/// [`Real::apply`] evaluates a [`LocalFn`] in (no allocation; N is small).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Local<const N: usize> {
    pub re: f64,
    pub d: [f64; N],
}

impl<const N: usize> Local<N> {
    /// Local variable k at value `re`.
    pub fn variable(re: f64, k: usize) -> Self {
        let mut d = [0.0; N];
        d[k] = 1.0;
        Local { re, d }
    }
    /// a·self + b·o, the partials only.
    fn mix(&self, a: f64, o: &Self, b: f64) -> [f64; N] {
        std::array::from_fn(|k| a * self.d[k] + b * o.d[k])
    }
}

impl<const N: usize> Add for Local<N> {
    type Output = Self;
    fn add(self, o: Self) -> Self {
        self.plus(&o)
    }
}

impl<const N: usize> Sub for Local<N> {
    type Output = Self;
    fn sub(self, o: Self) -> Self {
        self.minus(&o)
    }
}

impl<const N: usize> Mul for Local<N> {
    type Output = Self;
    fn mul(self, o: Self) -> Self {
        self.times(&o)
    }
}

impl<const N: usize> Div for Local<N> {
    type Output = Self;
    fn div(self, o: Self) -> Self {
        self.over(&o)
    }
}

impl<const N: usize> Neg for Local<N> {
    type Output = Self;
    fn neg(self) -> Self {
        Local {
            re: -self.re,
            d: self.d.map(|v| -v),
        }
    }
}

impl<const N: usize> Real for Local<N> {
    fn constant(v: f64) -> Self {
        Local { re: v, d: [0.0; N] }
    }
    fn value(&self) -> f64 {
        self.re
    }
    fn sqrt(&self) -> Self {
        let s = self.re.sqrt();
        let k = if s > 0.0 { 0.5 / s } else { 0.0 };
        Local {
            re: s,
            d: self.d.map(|v| v * k),
        }
    }
    fn scaled(&self, k: f64) -> Self {
        Local {
            re: self.re * k,
            d: self.d.map(|v| v * k),
        }
    }
    fn plus(&self, o: &Self) -> Self {
        Local {
            re: self.re + o.re,
            d: self.mix(1.0, o, 1.0),
        }
    }
    fn minus(&self, o: &Self) -> Self {
        Local {
            re: self.re - o.re,
            d: self.mix(1.0, o, -1.0),
        }
    }
    fn times(&self, o: &Self) -> Self {
        Local {
            re: self.re * o.re,
            d: self.mix(o.re, o, self.re),
        }
    }
    /// (a/b)' = (a' − (a/b) b') / b, as [`Dual`]'s.
    fn over(&self, o: &Self) -> Self {
        let q = self.re / o.re;
        Local {
            re: q,
            d: self.mix(1.0 / o.re, o, -q / o.re),
        }
    }
    fn apply<F: LocalFn<K, M>, const K: usize, const M: usize>(
        f: &F,
        inputs: [&Self; K],
    ) -> [Self; M] {
        // Nested: evaluate in K local variables, then chain onto these N.
        let locals: [Local<K>; K] = std::array::from_fn(|k| Local::variable(inputs[k].re, k));
        f.eval(locals).map(|y| Local {
            re: y.re,
            d: std::array::from_fn(|n| (0..K).map(|k| y.d[k] * inputs[k].d[n]).sum()),
        })
    }
    const DIFFERENTIATED: bool = true;
    fn linear(value: f64, terms: &[(&Self, f64)]) -> Self {
        Local {
            re: value,
            d: std::array::from_fn(|n| terms.iter().map(|(x, w)| w * x.d[n]).sum()),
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
    /// The point of the values, as a [`V2`] of f64.
    pub fn value_point(&self) -> V2<f64> {
        V2::new(self.x.value(), self.y.value())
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

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    /// A cut point's arithmetic (as `polygon.rs` once did it in one step).
    struct Crossing;
    impl LocalFn<7, 2> for Crossing {
        fn eval<S: Real>(&self, [px, py, qx, qy, a, b, c]: [S; 7]) -> [S; 2] {
            let f = |x: &S, y: &S| a.times(x).plus(&b.times(y)).plus(&c);
            let (fp, fq) = (f(&px, &py), f(&qx, &qy));
            let t = fp.over(&fp.minus(&fq));
            [
                px.plus(&qx.minus(&px).times(&t)),
                py.plus(&qy.minus(&py).times(&t)),
            ]
        }
    }

    /// A random sparse dual over parameters 0..40.
    fn random_dual(rng: &mut impl Rng) -> Dual {
        let mut idx: Vec<u32> = (0..rng.random_range(0..6))
            .map(|_| rng.random_range(0..40))
            .collect();
        idx.sort_unstable();
        idx.dedup();
        Dual {
            re: rng.random_range(-2.0..2.0),
            eps: idx
                .into_iter()
                .map(|i| (i, rng.random_range(-1.0..1.0)))
                .collect(),
        }
    }

    #[test]
    fn preaccumulation_matches_the_operation_by_operation_duals() {
        let mut rng = rand::rngs::StdRng::seed_from_u64(3);
        for round in 0..2000 {
            let x: Vec<Dual> = (0..7).map(|_| random_dual(&mut rng)).collect();
            let direct = Crossing.eval(std::array::from_fn(|k| x[k].clone()));
            let applied = Dual::apply(&Crossing, std::array::from_fn(|k| &x[k]));
            // Nested: Local inputs evaluated through apply chain to the same partials.
            let inputs: [Local<7>; 7] = std::array::from_fn(|k| Local::variable(x[k].re, k));
            let nested = Local::apply(&Crossing, inputs.each_ref());
            let plain = Crossing.eval(inputs);
            for k in 0..2 {
                assert_eq!(direct[k].re, applied[k].re, "the same value, bit for bit");
                assert_eq!(direct[k].re, nested[k].re);
                for n in 0..7 {
                    assert!(
                        (nested[k].d[n] - plain[k].d[n]).abs()
                            <= 1e-9 * (1.0 + plain[k].d[n].abs())
                    );
                }
                assert!(applied[k].eps.windows(2).all(|w| w[0].0 < w[1].0), "sorted");
                for i in 0..40 {
                    let (u, v) = (direct[k].derivative(i), applied[k].derivative(i));
                    assert!(
                        (u - v).abs() <= 1e-9 * (1.0 + u.abs()),
                        "round {round} output {k} parameter {i}: {u} vs {v}"
                    );
                }
            }
        }
    }

    #[test]
    fn combination_sums_many_terms_and_drops_cancelled_entries() {
        let g = [
            vec![(1, 1.0), (4, 2.0)],
            vec![(1, -1.0), (3, 1.0)],
            vec![(1, 0.5), (9, 1.0)],
        ];
        let out = combination(g.iter().map(|g| (g.as_slice(), 2.0)));
        assert_eq!(out, vec![(1, 1.0), (3, 2.0), (4, 4.0), (9, 2.0)]);
        // 1 cancels to exactly zero after two terms and comes back with the third.
        let cancelled = combination([(&g[0][..], 1.0), (&g[1][..], 1.0), (&g[0][..], -1.0)]);
        assert_eq!(cancelled, vec![(1, -1.0), (3, 1.0)]);
        assert!(combination(std::iter::empty()).is_empty());
    }
}
