//! Spatial algebra on the stack: rigid transforms, motion and force 6-vectors, rigid-body
//! inertias, with Pinocchio's conventions (linear part first; a transform `M = (R, p)` maps
//! coordinates in the child frame to the parent frame).

use nalgebra::{Matrix3, Matrix6, Rotation3, Unit, Vector3, Vector6};

/// A rigid transform: `x_parent = rotation * x_child + translation`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Se3 {
    /// Rotation matrix.
    pub rotation: Matrix3<f64>,
    /// Translation.
    pub translation: Vector3<f64>,
}

impl Default for Se3 {
    fn default() -> Self {
        Self::identity()
    }
}

/// A spatial motion (twist or spatial acceleration): linear then angular.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Motion {
    /// Linear part (velocity of the point at the frame's origin).
    pub linear: Vector3<f64>,
    /// Angular part.
    pub angular: Vector3<f64>,
}

/// A spatial force (wrench): force then torque about the frame's origin.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Force {
    /// Force.
    pub linear: Vector3<f64>,
    /// Torque about the frame's origin.
    pub angular: Vector3<f64>,
}

/// A rigid body's inertia: mass, centre of mass and rotational inertia about the centre of
/// mass, all in the body's frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Inertia {
    /// Mass (kg).
    pub mass: f64,
    /// Centre of mass (m).
    pub com: Vector3<f64>,
    /// Rotational inertia about the centre of mass, axes of the body frame (kg m^2).
    pub inertia: Matrix3<f64>,
}

impl Default for Inertia {
    fn default() -> Self {
        Self::zero()
    }
}

impl Se3 {
    /// The identity.
    pub fn identity() -> Self {
        Self {
            rotation: Matrix3::identity(),
            translation: Vector3::zeros(),
        }
    }

    /// From URDF's `xyz` and `rpy` (fixed axes X, then Y, then Z: R = Rz(yaw) Ry(pitch) Rx(roll)).
    pub fn from_xyz_rpy(xyz: [f64; 3], rpy: [f64; 3]) -> Self {
        let r = Rotation3::from_euler_angles(rpy[0], rpy[1], rpy[2]);
        Self {
            rotation: *r.matrix(),
            translation: Vector3::from(xyz),
        }
    }

    /// A rotation by `angle` about the unit `axis`.
    pub fn rotation_about(axis: &Unit<Vector3<f64>>, angle: f64) -> Self {
        Self {
            rotation: *Rotation3::from_axis_angle(axis, angle).matrix(),
            translation: Vector3::zeros(),
        }
    }

    /// A translation.
    pub fn translation(t: Vector3<f64>) -> Self {
        Self {
            rotation: Matrix3::identity(),
            translation: t,
        }
    }

    /// `self * other`.
    #[inline]
    pub fn compose(&self, other: &Se3) -> Se3 {
        Se3 {
            rotation: self.rotation * other.rotation,
            translation: self.rotation * other.translation + self.translation,
        }
    }

    /// The inverse transform.
    #[inline]
    pub fn inverse(&self) -> Se3 {
        let rt = self.rotation.transpose();
        Se3 {
            rotation: rt,
            translation: -(rt * self.translation),
        }
    }

    /// A point in the child frame expressed in the parent frame.
    #[inline]
    pub fn act_point(&self, p: &Vector3<f64>) -> Vector3<f64> {
        self.rotation * p + self.translation
    }

    /// A motion in the child frame expressed in the parent frame.
    #[inline]
    pub fn act_motion(&self, v: &Motion) -> Motion {
        let angular = self.rotation * v.angular;
        Motion {
            linear: self.rotation * v.linear + self.translation.cross(&angular),
            angular,
        }
    }

    /// A motion in the parent frame expressed in the child frame.
    #[inline]
    pub fn act_inv_motion(&self, v: &Motion) -> Motion {
        let rt = self.rotation.transpose();
        Motion {
            linear: rt * (v.linear - self.translation.cross(&v.angular)),
            angular: rt * v.angular,
        }
    }

    /// A force in the child frame expressed in the parent frame.
    #[inline]
    pub fn act_force(&self, f: &Force) -> Force {
        let linear = self.rotation * f.linear;
        Force {
            linear,
            angular: self.rotation * f.angular + self.translation.cross(&linear),
        }
    }

    /// An inertia in the child frame expressed in the parent frame.
    #[inline]
    pub fn act_inertia(&self, y: &Inertia) -> Inertia {
        Inertia {
            mass: y.mass,
            com: self.act_point(&y.com),
            inertia: self.rotation * y.inertia * self.rotation.transpose(),
        }
    }
}

impl Motion {
    /// The zero motion.
    pub fn zero() -> Self {
        Self::default()
    }

    /// From linear and angular parts.
    pub fn new(linear: Vector3<f64>, angular: Vector3<f64>) -> Self {
        Self { linear, angular }
    }

    /// `self + other`.
    #[inline]
    pub fn add(&self, other: &Motion) -> Motion {
        Motion {
            linear: self.linear + other.linear,
            angular: self.angular + other.angular,
        }
    }

    /// `self * s`.
    #[inline]
    pub fn scale(&self, s: f64) -> Motion {
        Motion {
            linear: self.linear * s,
            angular: self.angular * s,
        }
    }

    /// The motion cross product `self x other` (the derivative of `other` carried by `self`).
    #[inline]
    pub fn cross_motion(&self, other: &Motion) -> Motion {
        Motion {
            linear: self.angular.cross(&other.linear) + self.linear.cross(&other.angular),
            angular: self.angular.cross(&other.angular),
        }
    }

    /// The force cross product `self x* f`.
    #[inline]
    pub fn cross_force(&self, f: &Force) -> Force {
        Force {
            linear: self.angular.cross(&f.linear),
            angular: self.angular.cross(&f.angular) + self.linear.cross(&f.linear),
        }
    }

    /// The power `self . f`.
    #[inline]
    pub fn dot(&self, f: &Force) -> f64 {
        self.linear.dot(&f.linear) + self.angular.dot(&f.angular)
    }
}

impl Force {
    /// The zero force.
    pub fn zero() -> Self {
        Self::default()
    }

    /// `self + other`.
    #[inline]
    pub fn add(&self, other: &Force) -> Force {
        Force {
            linear: self.linear + other.linear,
            angular: self.angular + other.angular,
        }
    }
}

impl Inertia {
    /// No mass.
    pub fn zero() -> Self {
        Self {
            mass: 0.0,
            com: Vector3::zeros(),
            inertia: Matrix3::zeros(),
        }
    }

    /// The momentum `I v` of a body moving with `v`.
    #[inline]
    pub fn mul_motion(&self, v: &Motion) -> Force {
        let linear = (v.linear - self.com.cross(&v.angular)) * self.mass;
        Force {
            linear,
            angular: self.inertia * v.angular + self.com.cross(&linear),
        }
    }

    /// The inertia of two bodies rigidly joined, both expressed in the same frame.
    #[inline]
    pub fn add(&self, other: &Inertia) -> Inertia {
        let mass = self.mass + other.mass;
        if mass <= 0.0 {
            return Inertia::zero();
        }
        let com = (self.com * self.mass + other.com * other.mass) / mass;
        let shift = |m: f64, d: Vector3<f64>| (Matrix3::identity() * d.norm_squared() - d * d.transpose()) * m;
        Inertia {
            mass,
            com,
            inertia: self.inertia
                + other.inertia
                + shift(self.mass, self.com - com)
                + shift(other.mass, other.com - com),
        }
    }
}

/// The mass moments of a body or a set of bodies about one frame's origin: mass, first
/// moment `m c` and second moment (rotational inertia about the origin). Unlike [`Inertia`],
/// these add by plain sums, which makes composite inertias of bodies already expressed in a
/// common frame (the world) one addition each.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MassMoments {
    /// Mass (kg).
    pub mass: f64,
    /// First moment `m c` (kg m).
    pub first: Vector3<f64>,
    /// Rotational inertia about the frame's origin (kg m^2).
    pub second: Matrix3<f64>,
}

impl Default for MassMoments {
    fn default() -> Self {
        Self::zero()
    }
}

impl MassMoments {
    /// No mass.
    pub fn zero() -> Self {
        Self {
            mass: 0.0,
            first: Vector3::zeros(),
            second: Matrix3::zeros(),
        }
    }

    /// The moments of `body` (in a child frame placed by `placement`) about the parent's origin.
    #[inline]
    pub fn of(placement: &Se3, body: &Inertia) -> Self {
        let c = placement.act_point(&body.com);
        let r = &placement.rotation;
        Self {
            mass: body.mass,
            first: c * body.mass,
            second: r * body.inertia * r.transpose()
                + (Matrix3::identity() * c.norm_squared() - c * c.transpose()) * body.mass,
        }
    }

    /// `self + other` (both about the same origin).
    #[inline]
    pub fn add(&self, other: &MassMoments) -> MassMoments {
        MassMoments {
            mass: self.mass + other.mass,
            first: self.first + other.first,
            second: self.second + other.second,
        }
    }

    /// The momentum of the bodies moving rigidly with `v`.
    #[inline]
    pub fn mul_motion(&self, v: &Motion) -> Force {
        Force {
            linear: v.linear * self.mass + v.angular.cross(&self.first),
            angular: self.second * v.angular + self.first.cross(&v.linear),
        }
    }

    /// The 6x6 spatial inertia matrix (linear rows first): `mul_motion` as a matrix.
    pub fn matrix(&self) -> Matrix6<f64> {
        let mut m = Matrix6::zeros();
        let h = skew(&self.first);
        m.fixed_view_mut::<3, 3>(0, 0)
            .copy_from(&(Matrix3::identity() * self.mass));
        m.fixed_view_mut::<3, 3>(0, 3).copy_from(&(-h));
        m.fixed_view_mut::<3, 3>(3, 0).copy_from(&h);
        m.fixed_view_mut::<3, 3>(3, 3).copy_from(&self.second);
        m
    }
}

/// The cross-product matrix: `skew(a) b = a x b`.
pub fn skew(a: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -a.z, a.y, a.z, 0.0, -a.x, -a.y, a.x, 0.0)
}

impl Motion {
    /// As a 6-vector, linear part first.
    pub fn vector(&self) -> Vector6<f64> {
        Vector6::new(
            self.linear.x,
            self.linear.y,
            self.linear.z,
            self.angular.x,
            self.angular.y,
            self.angular.z,
        )
    }

    /// The matrix of `self x *` on forces (`v x* f`).
    pub fn cross_force_matrix(&self) -> Matrix6<f64> {
        let w = skew(&self.angular);
        let mut m = Matrix6::zeros();
        m.fixed_view_mut::<3, 3>(0, 0).copy_from(&w);
        m.fixed_view_mut::<3, 3>(3, 0).copy_from(&skew(&self.linear));
        m.fixed_view_mut::<3, 3>(3, 3).copy_from(&w);
        m
    }

    /// The matrix of `self x` on motions (`v x m`).
    pub fn cross_motion_matrix(&self) -> Matrix6<f64> {
        let w = skew(&self.angular);
        let mut m = Matrix6::zeros();
        m.fixed_view_mut::<3, 3>(0, 0).copy_from(&w);
        m.fixed_view_mut::<3, 3>(0, 3).copy_from(&skew(&self.linear));
        m.fixed_view_mut::<3, 3>(3, 3).copy_from(&w);
        m
    }
}

impl Force {
    /// As a 6-vector, force first.
    pub fn vector(&self) -> Vector6<f64> {
        Vector6::new(
            self.linear.x,
            self.linear.y,
            self.linear.z,
            self.angular.x,
            self.angular.y,
            self.angular.z,
        )
    }

    /// The matrix of `v -> v x* self` (Echeandia and Wensing's `self x-bar*`), skew-symmetric.
    pub fn cross_bar_matrix(&self) -> Matrix6<f64> {
        let fl = skew(&self.linear);
        let mut m = Matrix6::zeros();
        m.fixed_view_mut::<3, 3>(0, 3).copy_from(&(-fl));
        m.fixed_view_mut::<3, 3>(3, 0).copy_from(&(-fl));
        m.fixed_view_mut::<3, 3>(3, 3).copy_from(&(-skew(&self.angular)));
        m
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample_se3() -> Se3 {
        Se3::from_xyz_rpy([0.1, -0.2, 0.3], [0.4, -0.5, 0.6])
    }

    #[test]
    fn transforms_compose_and_invert() {
        let m = sample_se3();
        let id = m.compose(&m.inverse());
        assert!((id.rotation - Matrix3::identity()).norm() < 1e-15);
        assert!(id.translation.norm() < 1e-15);
    }

    #[test]
    fn power_is_frame_independent() {
        let m = sample_se3();
        let v = Motion::new(Vector3::new(1.0, 2.0, 3.0), Vector3::new(-0.5, 0.2, 0.7));
        let f = Force {
            linear: Vector3::new(0.3, -1.0, 2.0),
            angular: Vector3::new(1.5, 0.1, -0.4),
        };
        // v_parent . f_parent = v_child . f_child when both are carried by the same transform.
        let p1 = m.act_motion(&v).dot(&m.act_force(&f));
        assert!((p1 - v.dot(&f)).abs() < 1e-12);
        let back = m.act_inv_motion(&m.act_motion(&v));
        assert!((back.linear - v.linear).norm() < 1e-14 && (back.angular - v.angular).norm() < 1e-14);
    }

    #[test]
    fn kinetic_energy_is_frame_independent() {
        let m = sample_se3();
        let y = Inertia {
            mass: 2.0,
            com: Vector3::new(0.1, 0.0, -0.2),
            inertia: Matrix3::new(0.3, 0.01, 0.0, 0.01, 0.2, 0.02, 0.0, 0.02, 0.1),
        };
        let v = Motion::new(Vector3::new(1.0, 2.0, 3.0), Vector3::new(-0.5, 0.2, 0.7));
        let e_child = v.dot(&y.mul_motion(&v));
        let e_parent = m.act_motion(&v).dot(&m.act_inertia(&y).mul_motion(&m.act_motion(&v)));
        assert!((e_child - e_parent).abs() < 1e-12);
        // A point mass at the COM moving with the body's COM velocity has energy m |v_c|^2.
        let pm = Inertia {
            mass: 3.0,
            com: Vector3::new(0.2, 0.1, 0.0),
            inertia: Matrix3::zeros(),
        };
        let vc = v.linear + v.angular.cross(&pm.com);
        assert!((v.dot(&pm.mul_motion(&v)) - 3.0 * vc.norm_squared()).abs() < 1e-12);
    }

    #[test]
    fn adding_inertias_adds_momenta() {
        let a = Inertia {
            mass: 1.0,
            com: Vector3::new(0.1, 0.2, 0.3),
            inertia: Matrix3::from_diagonal(&Vector3::new(0.1, 0.2, 0.3)),
        };
        let b = Inertia {
            mass: 2.5,
            com: Vector3::new(-0.3, 0.0, 0.1),
            inertia: Matrix3::from_diagonal(&Vector3::new(0.05, 0.04, 0.03)),
        };
        let v = Motion::new(Vector3::new(0.3, -0.1, 0.2), Vector3::new(1.0, -2.0, 0.5));
        let sum = a.add(&b).mul_motion(&v);
        let parts = a.mul_motion(&v).add(&b.mul_motion(&v));
        assert!((sum.linear - parts.linear).norm() < 1e-13 && (sum.angular - parts.angular).norm() < 1e-13);
    }

    fn sample_motion() -> Motion {
        Motion::new(Vector3::new(1.0, 2.0, 3.0), Vector3::new(-0.5, 0.2, 0.7))
    }

    fn sample_force() -> Force {
        Force {
            linear: Vector3::new(0.3, -1.0, 2.0),
            angular: Vector3::new(1.5, 0.1, -0.4),
        }
    }

    #[test]
    fn cross_matrices_match_the_cross_products() {
        let v = sample_motion();
        let m = Motion::new(Vector3::new(-0.2, 0.4, 0.1), Vector3::new(0.9, -0.3, 0.5));
        let f = sample_force();
        assert!((v.cross_motion_matrix() * m.vector() - v.cross_motion(&m).vector()).norm() < 1e-14);
        assert!((v.cross_force_matrix() * f.vector() - v.cross_force(&f).vector()).norm() < 1e-14);
        let bar = f.cross_bar_matrix();
        assert!((bar * v.vector() - v.cross_force(&f).vector()).norm() < 1e-14);
        assert!((bar + bar.transpose()).norm() < 1e-15, "f x-bar* must be skew");
        // Featherstone: v x* = -(v x)^T.
        assert!((v.cross_force_matrix() + v.cross_motion_matrix().transpose()).norm() < 1e-15);
    }

    #[test]
    fn mass_moments_agree_with_the_inertia_they_come_from() {
        let m = sample_se3();
        let y = Inertia {
            mass: 2.0,
            com: Vector3::new(0.1, 0.0, -0.2),
            inertia: Matrix3::new(0.3, 0.01, 0.0, 0.01, 0.2, 0.02, 0.0, 0.02, 0.1),
        };
        let v = sample_motion();
        let moments = MassMoments::of(&m, &y);
        let want = m.act_inertia(&y).mul_motion(&v);
        let got = moments.mul_motion(&v);
        assert!((got.vector() - want.vector()).norm() < 1e-13);
        assert!((moments.matrix() * v.vector() - want.vector()).norm() < 1e-13);
        let sum = moments.add(&moments).mul_motion(&v);
        assert!((sum.vector() - want.vector() * 2.0).norm() < 1e-13);
    }
}
