//! The torque closest to a posture torque in a weighted norm that produces a given
//! operational force: problem (10) of the paper, solved as (11)-(12).
//!
//! `min 1/2 |tau - tau0|_W^2  s.t.  Jbar^T tau = F`, with `Jbar^T = Lambda J M^-1` the
//! dynamically consistent pseudo-inverse and `Lambda = (J M^-1 J^T)^-1`. Writing
//! `A = J M^-1`, the constraint is `A tau = Lambda^-1 F` and the minimum is
//! `tau = tau0 + W^-1 A^T (A W^-1 A^T)^-1 (Lambda^-1 F - A tau0)`, which is (11) with
//! `Lambda_W = (A W^-1 A^T)^-1`.
//!
//! Nothing is inverted explicitly. `M = L L^T` (Cholesky) gives `A^T = M^-1 J^T` by two
//! triangular solves and `Lambda^-1 F = J (A^T F)` by products. With `W^-1 = N N^T` (for the
//! paper's `W = H^T M^-1 H`, `N = H^-1 L`, no further factorisation), `A W^-1 A^T = C^T C`
//! with `C = N^T A^T` (n x 6); the Householder QR of `C` gives `R` with `R^T R = C^T C`
//! without squaring `C`'s condition number. Near a singularity of `J`, `C` loses rank; a
//! damping `lambda` (damped least squares) replaces `C^T C` by `C^T C + lambda I`, through
//! the QR of `[C; sqrt(lambda) I]`. With `lambda = 0` the constraint holds exactly. Up to 10
//! joints.
//!
//! With `W = M^-1` (`N = L`) the result is the classic two-level law (3):
//! `tau = J^T F + (I - J^T Lambda J M^-1) tau0`.

use crate::control::dense::{damped_qr_r, qr_r, solve_normal};
use nalgebra::{Cholesky, Const, Matrix6, SMatrix, SVector};

/// The solution of (10), with its two parts.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WeightedTorque<const N: usize> {
    /// The torque `tau = task + tau0`.
    pub tau: SVector<f64, N>,
    /// The share that realises the operational force, `W^-1 A^T (A W^-1 A^T)^-1 (Lambda^-1 F - A tau0)`.
    pub task: SVector<f64, N>,
}

/// `A^T = M^-1 J^T` and `Lambda^-1 = J M^-1 J^T` from the Cholesky of M: what both the
/// impedance (its damping design) and [`weighted_torque`] need.
pub fn task_space<const N: usize>(
    mass: &Cholesky<f64, Const<N>>,
    jacobian: &SMatrix<f64, 6, N>,
) -> (SMatrix<f64, N, 6>, Matrix6<f64>) {
    let at = mass.solve(&jacobian.transpose());
    let lambda_inv = jacobian * at;
    (at, lambda_inv)
}

/// Solves (10) given a factor `w_inv_factor` with `W^-1 = N N^T`, the task Jacobian, `at`
/// (`M^-1 J^T`, from [`task_space`]), the operational force and the posture torque. `None`
/// when the problem is rank-deficient and `damping` is 0.
pub fn weighted_torque<const N: usize>(
    w_inv_factor: &SMatrix<f64, N, N>,
    jacobian: &SMatrix<f64, 6, N>,
    at: &SMatrix<f64, N, 6>,
    force: &SVector<f64, 6>,
    tau0: &SVector<f64, N>,
    damping: f64,
) -> Option<WeightedTorque<N>> {
    let lambda_inv_f = jacobian * (at * force);
    let residual = lambda_inv_f - at.transpose() * tau0;
    let c: SMatrix<f64, N, 6> = w_inv_factor.transpose() * at;
    let r = if damping > 0.0 {
        damped_qr_r(&c, damping)
    } else {
        qr_r(c)
    };
    let y = solve_normal(&r, &residual)?;
    let task = w_inv_factor * (c * y);
    Some(WeightedTorque { tau: task + tau0, task })
}

/// The factor `N = H^-1 L` of the paper's `W^-1 = H^-1 M H^-1` (13) for a diagonal `H`
/// (`weights`, all > 0) and `M = L L^T`.
pub fn paper_weight_factor<const N: usize>(
    mass: &Cholesky<f64, Const<N>>,
    weights: &SVector<f64, N>,
) -> SMatrix<f64, N, N> {
    let mut n = mass.l();
    for r in 0..N {
        let s = 1.0 / weights[r];
        n.row_mut(r).scale_mut(s);
    }
    n
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::SMatrix;

    /// A fixed SPD matrix and full-rank Jacobian, for the unit tests (the property tests with
    /// random states are in tests/control.rs).
    fn problem() -> (SMatrix<f64, 7, 7>, SMatrix<f64, 6, 7>) {
        let b =
            SMatrix::<f64, 7, 7>::from_fn(|r, c| ((r * 5 + c * 3) % 7) as f64 * 0.1 + if r == c { 1.0 } else { 0.0 });
        let m = b * b.transpose();
        let j = SMatrix::<f64, 6, 7>::from_fn(|r, c| {
            ((r * 3 + c * 2) % 5) as f64 * 0.2 - 0.4 + if r == c { 1.0 } else { 0.0 }
        });
        (m, j)
    }

    #[test]
    fn w_equal_to_m_inverse_is_the_two_level_law() {
        let (m, j) = problem();
        let chol = Cholesky::new(m).unwrap();
        let f = SVector::<f64, 6>::from_fn(|i, _| i as f64 - 2.0);
        let tau0 = SVector::<f64, 7>::from_fn(|i, _| 0.3 * i as f64 - 1.0);
        let got = weighted_torque(&chol.l(), &j, &task_space(&chol, &j).0, &f, &tau0, 0.0).unwrap();
        // Reference by explicit inverses (fine for this well-conditioned fixture).
        let mi = m.try_inverse().unwrap();
        let lambda = (j * mi * j.transpose()).try_inverse().unwrap();
        let want = j.transpose() * f + (SMatrix::<f64, 7, 7>::identity() - j.transpose() * lambda * j * mi) * tau0;
        assert!((got.tau - want).norm() < 1e-9 * want.norm(), "{} vs {}", got.tau, want);
    }

    #[test]
    fn damping_keeps_a_rank_deficient_task_finite_and_is_invisible_when_small() {
        let (m, mut j) = problem();
        let chol = Cholesky::new(m).unwrap();
        let f = SVector::<f64, 6>::from_fn(|i, _| i as f64);
        let tau0 = SVector::<f64, 7>::from_fn(|i, _| 0.5 - 0.1 * i as f64);
        let exact = weighted_torque(&chol.l(), &j, &task_space(&chol, &j).0, &f, &tau0, 0.0).unwrap();
        let damped = weighted_torque(&chol.l(), &j, &task_space(&chol, &j).0, &f, &tau0, 1e-10).unwrap();
        assert!((exact.tau - damped.tau).norm() < 1e-6 * exact.tau.norm());
        j.row_mut(5).fill(0.0); // a task direction the arm cannot move in
        let damped = weighted_torque(&chol.l(), &j, &task_space(&chol, &j).0, &f, &tau0, 1e-4).unwrap();
        assert!(damped.tau.iter().all(|v| v.is_finite()), "{}", damped.tau);
        assert!(weighted_torque(&chol.l(), &j, &task_space(&chol, &j).0, &f, &tau0, 0.0).is_none());
    }
}
