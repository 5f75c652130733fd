//! Preconditioned conjugate gradient for A x = b with A symmetric positive (semi)definite,
//! matrix-free (A given as a function x ↦ A x), with a diagonal (Jacobi) preconditioner M:
//!
//!   r₀ = b − A x₀, z₀ = M⁻¹ r₀, p₀ = z₀;
//!   α_k = r_kᵀ z_k / p_kᵀ A p_k,  x_{k+1} = x_k + α_k p_k,  r_{k+1} = r_k − α_k A p_k,
//!   β_k = r_{k+1}ᵀ z_{k+1} / r_kᵀ z_k,  p_{k+1} = z_{k+1} + β_k p_k,
//!
//! stopped when ‖r‖ ≤ tolerance · ‖b‖ or after `max_iterations`. A direction of zero or
//! negative curvature (p ᵀA p ≤ 0: A singular along p, or rounding) ends the iteration with the
//! current x rather than dividing by it.

/// The result of a solve.
#[derive(Clone, Debug, PartialEq)]
pub struct CgSolution {
    pub x: Vec<f64>,
    pub iterations: usize,
    /// ‖b − A x‖ / ‖b‖ (0 for b = 0).
    pub relative_residual: f64,
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// Solves A x = b from x = 0; `diagonal` is diag(A) (entries ≤ 0 or not finite are taken as 1).
pub fn conjugate_gradient(
    apply: impl Fn(&[f64]) -> Vec<f64>,
    b: &[f64],
    diagonal: &[f64],
    max_iterations: usize,
    tolerance: f64,
) -> CgSolution {
    let n = b.len();
    let inv_m: Vec<f64> = diagonal
        .iter()
        .map(|&d| {
            if d > 0.0 && d.is_finite() {
                1.0 / d
            } else {
                1.0
            }
        })
        .collect();
    let b_norm = dot(b, b).sqrt();
    let mut x = vec![0.0; n];
    if b_norm == 0.0 {
        return CgSolution {
            x,
            iterations: 0,
            relative_residual: 0.0,
        };
    }
    let mut r = b.to_vec();
    let mut z: Vec<f64> = r.iter().zip(&inv_m).map(|(r, m)| r * m).collect();
    let mut p = z.clone();
    let mut rz = dot(&r, &z);
    let mut iterations = 0;
    while iterations < max_iterations && dot(&r, &r).sqrt() > tolerance * b_norm {
        let ap = apply(&p);
        let curvature = dot(&p, &ap);
        if !(curvature > 0.0 && curvature.is_finite()) {
            break;
        }
        let alpha = rz / curvature;
        for i in 0..n {
            x[i] += alpha * p[i];
            r[i] -= alpha * ap[i];
        }
        for i in 0..n {
            z[i] = r[i] * inv_m[i];
        }
        let rz_next = dot(&r, &z);
        let beta = rz_next / rz;
        rz = rz_next;
        for i in 0..n {
            p[i] = z[i] + beta * p[i];
        }
        iterations += 1;
    }
    CgSolution {
        relative_residual: dot(&r, &r).sqrt() / b_norm,
        x,
        iterations,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A = tridiag(−1, 4, −1) + a spread diagonal: SPD, badly scaled.
    fn apply(x: &[f64]) -> Vec<f64> {
        let n = x.len();
        (0..n)
            .map(|i| {
                let d = 4.0 + 100.0 * i as f64;
                let mut v = d * x[i];
                if i > 0 {
                    v -= x[i - 1];
                }
                if i + 1 < n {
                    v -= x[i + 1];
                }
                v
            })
            .collect()
    }

    #[test]
    fn solves_a_spd_system_to_its_tolerance() {
        let n = 50;
        let truth: Vec<f64> = (0..n).map(|i| (i as f64 * 0.7).sin()).collect();
        let b = apply(&truth);
        let diagonal: Vec<f64> = (0..n).map(|i| 4.0 + 100.0 * i as f64).collect();
        let s = conjugate_gradient(apply, &b, &diagonal, 200, 1e-12);
        assert!(s.relative_residual <= 1e-12, "{}", s.relative_residual);
        assert!(s.iterations < n, "Jacobi makes it quick: {}", s.iterations);
        for (x, t) in s.x.iter().zip(&truth) {
            assert!((x - t).abs() < 1e-10);
        }
    }

    #[test]
    fn zero_rhs_and_singular_directions_do_not_divide_by_zero() {
        let zero = conjugate_gradient(apply, &[0.0; 5], &[1.0; 5], 10, 1e-9);
        assert_eq!(zero.x, vec![0.0; 5]);
        assert_eq!(zero.relative_residual, 0.0);
        // A = 0 (fully singular): the first curvature is 0, so x stays 0, finite.
        let s = conjugate_gradient(|x| vec![0.0; x.len()], &[1.0, 2.0], &[0.0, -1.0], 10, 1e-9);
        assert_eq!(s.iterations, 0);
        assert!(s.x.iter().all(|v| v.is_finite()));
        assert!((s.relative_residual - 1.0).abs() < 1e-15);
    }
}
