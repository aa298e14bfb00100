//! The Cartesian impedance of eq. (4): the operational force that pulls the end effector to
//! its desired pose with a stiffness and a damping, and optionally shapes its apparent inertia.
//!
//! The pose error `x~ = x_des - x` is the position difference and, for the orientation, the
//! rotation vector (axis times angle, the shortest way: angle in [0, pi]) of
//! `R_des R^T`, both in world axes. Damping per axis is `D_i = 2 zeta sqrt(K_i m_i)` with
//! `m_i` the desired inertia when one is set, else the end effector's apparent inertia
//! `Lambda_ii` along that axis (the other axes held), clamped to `mass_range`, and `K_i` the
//! `damping_stiffness`: normally the stiffness itself, but an axis let free (stiffness 0, as
//! z in haptic guidance) keeps the damping of its nominal stiffness, so that it floats
//! without drifting on.
//!
//! Inertia shaping needs the external force: with `Lambda_d` set, the law is
//! `F = Lambda Lambda_d^-1 (K x~ + D x~' + F_ext) - F_ext` (the closed loop is then
//! `Lambda_d x~'' + D x~' + K x~ = -F_ext`, eq. 4 with the sign of the error). Without it,
//! `F = K x~ + D x~'` and the apparent inertia stays the robot's own (as franka_ros does).

use crate::control::dense::inverse_diagonal;
use nalgebra::{Cholesky, Const, Matrix3, Rotation3, SVector, UnitQuaternion, Vector3, Vector6};

/// The end effector's pose and twist.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pose {
    /// Position in the world (m).
    pub position: Vector3<f64>,
    /// Orientation in the world.
    pub orientation: UnitQuaternion<f64>,
}

impl Pose {
    /// From a rotation matrix and a position.
    pub fn from_rotation(position: Vector3<f64>, rotation: &Matrix3<f64>) -> Self {
        Self {
            position,
            orientation: UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(*rotation)),
        }
    }
}

/// `x_des - x`: position difference, then the rotation vector of `R_des R^T` (world axes,
/// angle in [0, pi]).
pub fn pose_error(desired: &Pose, actual: &Pose) -> Vector6<f64> {
    let dp = desired.position - actual.position;
    let mut q = desired.orientation * actual.orientation.inverse();
    // The shortest way: q and -q are the same rotation; take the one with w >= 0.
    if q.w < 0.0 {
        q = UnitQuaternion::new_unchecked(-q.into_inner());
    }
    let w = q.scaled_axis();
    Vector6::new(dp.x, dp.y, dp.z, w.x, w.y, w.z)
}

/// Stiffness, damping ratio and optional desired inertia of the impedance.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ImpedanceGains {
    /// Translational (N/m) then rotational (Nm/rad) stiffness, world axes.
    pub stiffness: Vector6<f64>,
    /// The stiffness the damping is designed for (see the module's documentation).
    pub damping_stiffness: Vector6<f64>,
    /// Damping ratio zeta (1: critical).
    pub damping_ratio: f64,
    /// Desired apparent inertia (kg, kg m^2), diagonal; `None` keeps the robot's own.
    pub desired_inertia: Option<Vector6<f64>>,
    /// Bounds of the inertia used to design the damping when none is desired.
    pub mass_range: (f64, f64),
}

/// The operational force of the impedance (world-aligned at the end effector, force first).
/// `lambda_inv` is `J M^-1 J^T` (its Cholesky is taken only for inertia shaping);
/// `velocity_error` is `x_des' - x'`; `external` the estimated external wrench.
pub fn impedance_force(
    gains: &ImpedanceGains,
    error: &Vector6<f64>,
    velocity_error: &Vector6<f64>,
    lambda_inv: &nalgebra::Matrix6<f64>,
    external: &Vector6<f64>,
) -> Vector6<f64> {
    let (lo, hi) = gains.mass_range;
    let lambda_inv_chol = Cholesky::<f64, Const<6>>::new(*lambda_inv);
    // Lambda's diagonal, only to design the damping: at a singularity it is unbounded and
    // the clamp takes over.
    let apparent = match (&gains.desired_inertia, &lambda_inv_chol) {
        (Some(m), _) => *m,
        (None, Some(ch)) => inverse_diagonal(&ch.l()).map(|m| if m.is_finite() { m.clamp(lo, hi) } else { hi }),
        (None, None) => Vector6::repeat(hi),
    };
    let damping =
        Vector6::from_fn(|i, _| 2.0 * gains.damping_ratio * (gains.damping_stiffness[i] * apparent[i]).sqrt());
    let spring_damper = gains.stiffness.component_mul(error) + damping.component_mul(velocity_error);
    match &gains.desired_inertia {
        None => spring_damper,
        Some(m) => {
            let z: SVector<f64, 6> = (spring_damper + external).component_div(m);
            // Lambda z = (Lambda^-1)^-1 z, by Cholesky; if Lambda^-1 is singular, no shaping.
            match &lambda_inv_chol {
                Some(ch) => ch.solve(&z) - external,
                None => spring_damper,
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    #[test]
    fn orientation_error_is_the_rotation_vector_the_short_way() {
        let actual = Pose {
            position: Vector3::new(0.1, 0.2, 0.3),
            orientation: UnitQuaternion::from_euler_angles(0.1, -0.2, 0.3),
        };
        let turn = UnitQuaternion::from_scaled_axis(Vector3::new(0.0, 0.0, 0.4));
        let desired = Pose {
            position: Vector3::new(0.2, 0.2, 0.1),
            orientation: turn * actual.orientation,
        };
        let e = pose_error(&desired, &actual);
        assert!((e.fixed_rows::<3>(0) - Vector3::new(0.1, 0.0, -0.2)).norm() < 1e-15);
        assert!((e.fixed_rows::<3>(3) - Vector3::new(0.0, 0.0, 0.4)).norm() < 1e-12);
        // The same desired orientation written as -q gives the same error.
        let flipped = Pose {
            orientation: UnitQuaternion::new_unchecked(-desired.orientation.into_inner()),
            ..desired
        };
        assert!((pose_error(&flipped, &actual) - e).norm() < 1e-12);
        // A turn of 1.9 pi is a turn of -0.1 pi.
        let far = Pose {
            orientation: UnitQuaternion::from_scaled_axis(Vector3::new(1.9 * PI, 0.0, 0.0)) * actual.orientation,
            ..actual
        };
        let e = pose_error(&far, &actual);
        assert!((e[3] + 0.1 * PI).abs() < 1e-9, "{e}");
    }

    #[test]
    fn desired_inertia_shapes_the_response() {
        let gains = ImpedanceGains {
            stiffness: Vector6::repeat(100.0),
            damping_stiffness: Vector6::repeat(100.0),
            damping_ratio: 1.0,
            desired_inertia: Some(Vector6::repeat(2.0)),
            mass_range: (0.1, 100.0),
        };
        let lambda_inv = nalgebra::Matrix6::from_diagonal(&Vector6::repeat(0.25)); // Lambda = 4 kg
        let fext = Vector6::new(1.0, 0.0, 0.0, 0.0, 0.0, 0.0);
        let f = impedance_force(&gains, &Vector6::zeros(), &Vector6::zeros(), &lambda_inv, &fext);
        // The robot accelerates as Lambda^-1 (F + F_ext) = F_ext / Lambda_d = 0.5 m/s^2.
        let accel = lambda_inv * (f + fext);
        assert!((accel[0] - 0.5).abs() < 1e-12, "{accel}");
    }
}
