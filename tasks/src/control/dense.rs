//! Small dense linear algebra on the stack for the control laws: the triangular factor of a
//! Householder QR, which lets a least-squares problem be solved without forming (and
//! squaring the condition number of) its normal matrix.

use nalgebra::{SMatrix, SVector};

/// The upper-triangular `R` of `A = Q R` for a tall `A` (rows >= 6), by Householder
/// reflections; `R^T R = A^T A`. Signs of R's rows are whatever the reflections give.
pub fn qr_r<const ROWS: usize>(mut a: SMatrix<f64, ROWS, 6>) -> SMatrix<f64, 6, 6> {
    debug_assert!(ROWS >= 6);
    for k in 0..6 {
        let mut norm = 0.0;
        for r in k..ROWS {
            norm += a[(r, k)] * a[(r, k)];
        }
        let norm = norm.sqrt();
        if norm == 0.0 {
            continue;
        }
        let alpha = if a[(k, k)] > 0.0 { -norm } else { norm };
        // v = x - alpha e_k, stored in column k below the diagonal; H = I - 2 v v^T / (v^T v).
        let v0 = a[(k, k)] - alpha;
        let mut vtv = v0 * v0;
        for r in k + 1..ROWS {
            vtv += a[(r, k)] * a[(r, k)];
        }
        for c in k + 1..6 {
            let mut dot = v0 * a[(k, c)];
            for r in k + 1..ROWS {
                dot += a[(r, k)] * a[(r, c)];
            }
            let f = 2.0 * dot / vtv;
            a[(k, c)] -= f * v0;
            for r in k + 1..ROWS {
                let vr = a[(r, k)];
                a[(r, c)] -= f * vr;
            }
        }
        a[(k, k)] = alpha;
    }
    SMatrix::<f64, 6, 6>::from_fn(|r, c| if r <= c { a[(r, c)] } else { 0.0 })
}

/// The `R` of the damped least-squares problem: `R^T R = A^T A + lambda I` for `A` with at
/// most 10 rows, by one QR of `[A; sqrt(lambda) I]` (rows beyond them zero, which leave R
/// unchanged).
pub fn damped_qr_r<const ROWS: usize>(a: &SMatrix<f64, ROWS, 6>, lambda: f64) -> SMatrix<f64, 6, 6> {
    const CAP: usize = 16;
    assert!(ROWS + 6 <= CAP, "damped_qr_r takes at most {} rows", CAP - 6);
    let mut stacked = SMatrix::<f64, CAP, 6>::zeros();
    stacked.fixed_view_mut::<ROWS, 6>(0, 0).copy_from(a);
    let s = lambda.sqrt();
    for k in 0..6 {
        stacked[(ROWS + k, k)] = s;
    }
    qr_r(stacked)
}

/// The diagonal of `(L L^T)^-1` for a lower-triangular `L`: `|L^-1 e_i|^2`, by forward
/// substitution, without forming the inverse.
pub fn inverse_diagonal(l: &SMatrix<f64, 6, 6>) -> SVector<f64, 6> {
    let mut d = SVector::<f64, 6>::zeros();
    for i in 0..6 {
        // y = L^-1 e_i has zeros above row i.
        let mut y = [0.0; 6];
        let mut sum = 0.0;
        for r in i..6 {
            let mut s = if r == i { 1.0 } else { 0.0 };
            for (k, yk) in y.iter().enumerate().take(r).skip(i) {
                s -= l[(r, k)] * yk;
            }
            y[r] = s / l[(r, r)];
            sum += y[r] * y[r];
        }
        d[i] = sum;
    }
    d
}

/// Solves `R^T R x = b` for an upper-triangular `R` (two triangular solves). A zero on R's
/// diagonal (a rank-deficient problem without damping) gives `None`.
pub fn solve_normal(r: &SMatrix<f64, 6, 6>, b: &SVector<f64, 6>) -> Option<SVector<f64, 6>> {
    let mut y = *b;
    // R^T y = b (forward).
    for i in 0..6 {
        let mut s = y[i];
        for k in 0..i {
            s -= r[(k, i)] * y[k];
        }
        if r[(i, i)] == 0.0 {
            return None;
        }
        y[i] = s / r[(i, i)];
    }
    // R x = y (backward).
    for i in (0..6).rev() {
        let mut s = y[i];
        for k in i + 1..6 {
            s -= r[(i, k)] * y[k];
        }
        y[i] = s / r[(i, i)];
    }
    Some(y)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> SMatrix<f64, 10, 6> {
        SMatrix::<f64, 10, 6>::from_fn(|r, c| ((r * 7 + c * 3) % 11) as f64 - 5.0 + 0.1 * (r as f64) * (c as f64))
    }

    #[test]
    fn r_reproduces_the_normal_matrix() {
        let a = sample();
        let r = qr_r(a);
        let err = (r.transpose() * r - a.transpose() * a).norm();
        assert!(err < 1e-10 * (a.transpose() * a).norm(), "{err}");
        for i in 0..6 {
            for j in 0..i {
                assert_eq!(r[(i, j)], 0.0);
            }
        }
    }

    #[test]
    fn damping_adds_to_the_normal_matrix() {
        let a = sample();
        let r = damped_qr_r(&a, 0.5);
        let want = a.transpose() * a + SMatrix::<f64, 6, 6>::identity() * 0.5;
        assert!((r.transpose() * r - want).norm() < 1e-10 * want.norm());
    }

    #[test]
    fn the_inverse_diagonal_is_the_inverses() {
        let a = sample();
        let n = a.transpose() * a + SMatrix::<f64, 6, 6>::identity();
        let l = n.cholesky().unwrap().l();
        let want = n.try_inverse().unwrap().diagonal();
        assert!((inverse_diagonal(&l) - want).norm() < 1e-12 * want.norm());
    }

    #[test]
    fn normal_equations_are_solved() {
        let a = sample();
        let b = SVector::<f64, 6>::from_fn(|i, _| i as f64 - 2.5);
        let x = solve_normal(&qr_r(a), &b).unwrap();
        let n = a.transpose() * a;
        assert!((n * x - b).norm() < 1e-9 * b.norm());
        // A rank-deficient matrix (a zero column) is reported, not divided by zero.
        let mut d = a;
        d.column_mut(2).fill(0.0);
        assert!(solve_normal(&qr_r(d), &b).is_none());
    }
}
