//! The external wrench on the end effector from the external joint torques, for the sim and
//! for drivers that give joint torques only: `F = (J J^T + lambda^2 I)^-1 J tau_ext`, the
//! damped pseudo-inverse of `J^T` (it stays bounded at singularities), then a first-order
//! low-pass `F_f += alpha (F - F_f)`.

use nalgebra::{Cholesky, SMatrix, SVector, Vector6};

/// The estimator and its filter state.
#[derive(Debug, Clone)]
pub struct WrenchEstimator {
    damping: f64,
    alpha: f64,
    filtered: Vector6<f64>,
}

impl WrenchEstimator {
    /// With damping `lambda` (> 0) and filter share `alpha` in (0, 1].
    pub fn new(lambda: f64, alpha: f64) -> Option<Self> {
        (lambda.is_finite() && lambda > 0.0 && alpha > 0.0 && alpha <= 1.0).then_some(Self {
            damping: lambda,
            alpha,
            filtered: Vector6::zeros(),
        })
    }

    /// The filtered estimate last computed.
    pub fn wrench(&self) -> &Vector6<f64> {
        &self.filtered
    }

    /// One step for the world-aligned Jacobian of the end effector and the external torques.
    /// A non-finite input leaves the estimate unchanged and returns `false`.
    pub fn step<const N: usize>(&mut self, jacobian: &SMatrix<f64, 6, N>, tau_ext: &SVector<f64, N>) -> bool {
        if !(jacobian.iter().all(|v| v.is_finite()) && tau_ext.iter().all(|v| v.is_finite())) {
            return false;
        }
        let mut g = jacobian * jacobian.transpose();
        for i in 0..6 {
            g[(i, i)] += self.damping * self.damping;
        }
        let Some(ch) = Cholesky::new(g) else {
            return false;
        };
        let f = ch.solve(&(jacobian * tau_ext));
        self.filtered += (f - self.filtered) * self.alpha;
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_wrench_comes_back_from_its_torques() {
        let j =
            SMatrix::<f64, 6, 7>::from_fn(|r, c| ((r * 3 + c * 5) % 7) as f64 * 0.1 + if r == c { 0.5 } else { 0.0 });
        let f = Vector6::new(5.0, -3.0, 10.0, 0.5, -0.2, 0.1);
        let tau = j.transpose() * f;
        let mut est = WrenchEstimator::new(1e-4, 1.0).unwrap();
        assert!(est.step(&j, &tau));
        assert!((est.wrench() - f).norm() < 1e-5 * f.norm(), "{}", est.wrench());
        let mut bad = tau;
        bad[3] = f64::NAN;
        assert!(!est.step(&j, &bad));
        assert!(est.wrench().iter().all(|v| v.is_finite()));
    }
}
