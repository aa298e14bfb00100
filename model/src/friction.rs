//! The Panda's joint friction model identified by Gaz et al. (RA-L 2019, supplementary
//! Table I): `tau_f = phi1 / (1 + exp(-phi2 (dq + phi3))) - phi1 / (1 + exp(-phi2 phi3))`,
//! a smoothed Coulomb-plus-offset law that is zero at rest.

/// Friction parameters of one joint.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointFriction {
    /// Amplitude (Nm).
    pub phi1: f64,
    /// Steepness (s/rad).
    pub phi2: f64,
    /// Velocity offset (rad/s).
    pub phi3: f64,
}

/// Gaz et al.'s identified parameters for joints 1..7.
pub const PANDA_FRICTION: [JointFriction; 7] = [
    JointFriction {
        phi1: 0.54615,
        phi2: 5.1181,
        phi3: 0.039533,
    },
    JointFriction {
        phi1: 0.87224,
        phi2: 9.0657,
        phi3: 0.025882,
    },
    JointFriction {
        phi1: 0.64068,
        phi2: 10.136,
        phi3: -0.04607,
    },
    JointFriction {
        phi1: 1.2794,
        phi2: 5.5903,
        phi3: 0.036194,
    },
    JointFriction {
        phi1: 0.83904,
        phi2: 8.3469,
        phi3: 0.026226,
    },
    JointFriction {
        phi1: 0.30301,
        phi2: 17.133,
        phi3: -0.021047,
    },
    JointFriction {
        phi1: 0.56489,
        phi2: 10.336,
        phi3: 0.0035526,
    },
];

impl JointFriction {
    /// Friction torque at joint velocity `dq` (Nm), opposing nothing by itself: the plant
    /// subtracts it, a compensator adds it.
    pub fn torque(&self, dq: f64) -> f64 {
        let s = |x: f64| 1.0 / (1.0 + (-self.phi2 * x).exp());
        self.phi1 * (s(dq + self.phi3) - s(self.phi3))
    }
}

/// Friction torques of every joint into `out`.
pub fn friction_torques(params: &[JointFriction], dq: &[f64], out: &mut [f64]) {
    for ((o, p), &v) in out.iter_mut().zip(params).zip(dq) {
        *o = p.torque(v);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn zero_at_rest_increasing_and_bounded() {
        for p in PANDA_FRICTION {
            assert_eq!(p.torque(0.0), 0.0);
            let mut last = p.torque(-3.0);
            for k in -299..=300 {
                let v = k as f64 * 0.01;
                let t = p.torque(v);
                // Never decreasing; strictly increasing where the logistic has not saturated.
                assert!(t >= last, "friction must not decrease with velocity");
                if v.abs() < 0.2 {
                    assert!(t > last, "friction must increase near rest");
                }
                last = t;
            }
            // Saturates at phi1 minus the offset term for fast motion either way.
            let off = p.phi1 / (1.0 + (-p.phi2 * p.phi3).exp());
            assert!((p.torque(100.0) - (p.phi1 - off)).abs() < 1e-9);
            assert!((p.torque(-100.0) + off).abs() < 1e-9);
        }
    }

    #[test]
    fn slope_at_rest_is_the_logistic_derivative() {
        // d/ddq at 0 = phi1 phi2 s(phi3) (1 - s(phi3)); checked by a central difference.
        let p = PANDA_FRICTION[3];
        let s = 1.0 / (1.0 + (-p.phi2 * p.phi3).exp());
        let slope = p.phi1 * p.phi2 * s * (1.0 - s);
        let h = 1e-6;
        let fd = (p.torque(h) - p.torque(-h)) / (2.0 * h);
        assert!((fd - slope).abs() < 1e-6, "{fd} vs {slope}");
    }
}
