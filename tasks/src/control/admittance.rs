//! The mobile base's admittance (eqs. 6-7): the virtual joints `q_v = (x, y, yaw)` respond to
//! the torque on them as a mass-damper, and the base is commanded the velocity that results,
//! within the base's speed and acceleration limits.
//!
//! Discretised with `q''(t) = (q'(t) - q'(t-1)) / ts`, (6) gives (7):
//! `q'(t) = (M / ts + D)^-1 (tau(t) + M / ts q'(t-1))`, per axis since M and D are diagonal.
//! The limits are applied after the law, and the limited velocity is the `q'(t-1)` of the
//! next step, so that the law never winds up against a limit. Velocities are those of the
//! virtual joints, in the world frame; [`world_to_body`] turns them into the twist the base
//! takes.

use serde::Deserialize;

/// One mode's virtual inertia and damping, diagonal: x (kg), y (kg), yaw (kg m^2), and the
/// damping in N s/m, N s/m, N m s/rad.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AdmittanceGains {
    /// M_adm's diagonal.
    pub mass: [f64; 3],
    /// D_adm's diagonal.
    pub damping: [f64; 3],
}

/// The base's limits (REFERENCE.md, Robotnik's summit_xl_steel_omni_control.yaml).
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BaseLimits {
    /// Planar speed (m/s).
    pub linear_speed: f64,
    /// Planar acceleration (m/s^2).
    pub linear_acceleration: f64,
    /// Yaw rate (rad/s).
    pub angular_speed: f64,
    /// Yaw acceleration (rad/s^2).
    pub angular_acceleration: f64,
}

impl Default for BaseLimits {
    fn default() -> Self {
        Self {
            linear_speed: 1.5,
            linear_acceleration: 3.0,
            angular_speed: 3.0,
            angular_acceleration: 3.0,
        }
    }
}

/// The base controller's parameters (`[base]` in config/moca.toml).
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BaseControlConfig {
    /// The admittance in haptic guidance (Table I: M = diag{20, 20, 4}).
    pub haptic: AdmittanceGains,
    /// The admittance under the whole-body controller (Table I: M = diag{32.5, 32.5, 6.5}).
    pub whole_body: AdmittanceGains,
    /// The base's limits.
    #[serde(default)]
    pub limits: BaseLimits,
    /// The collision monitor in whole-body locomotion, where the robot drives itself.
    #[serde(default)]
    pub monitor: crate::planning::monitor::MonitorConfig,
    /// The collision monitor's margin in haptic guidance (m): the worker guides the base with
    /// their hand beside it, and must be able to bring it nearer a table or a stand than the
    /// margin the monitor keeps in whole-body locomotion.
    #[serde(default = "default_haptic_margin")]
    pub haptic_margin: f64,
}

fn default_haptic_margin() -> f64 {
    0.03
}

/// What one admittance step did.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct AdmittanceOutput {
    /// The commanded velocity of the virtual joints (world frame: m/s, m/s, rad/s).
    pub velocity: [f64; 3],
    /// The law's velocity before the limits.
    pub unlimited: [f64; 3],
    /// A limit cut the law's velocity this step.
    pub limited: bool,
    /// The input was not finite (or absent): the base decelerates to rest within its limits.
    pub safe_stop: bool,
}

/// The admittance of eq. (7) with its limits; one per base loop.
#[derive(Debug, Clone)]
pub struct BaseAdmittance {
    ts: f64,
    limits: BaseLimits,
    velocity: [f64; 3],
}

/// Parameters out of range, named.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum AdmittanceError {
    /// A parameter that must be finite and positive is not.
    #[error("{0} must be finite and > 0")]
    NotPositive(&'static str),
    /// A mass or damping outside what a base's admittance can be.
    #[error(transparent)]
    OutOfRange(#[from] moca_model::values::OutOfRange),
}

impl AdmittanceGains {
    /// Checks that every mass is within 0.1 to 10^4 (kg, or kg m^2 for yaw) and every damping
    /// within 0 to 10^5 (N s/m, N m s); an error names the key under `key` (`base.haptic`).
    pub fn validate(&self, key: &str) -> Result<(), AdmittanceError> {
        use moca_model::values::{within, Low::Closed, Low::Open};
        for (i, (m, d)) in self.mass.iter().zip(&self.damping).enumerate() {
            within(&format!("{key}.mass[{i}]"), *m, Closed(0.1), 1e4, "kg, kg m^2")?;
            within(&format!("{key}.damping[{i}]"), *d, Open(0.0), 1e5, "N s/m, N m s")?;
        }
        Ok(())
    }
}

impl BaseAdmittance {
    /// At rest, sampling time `ts` (s).
    pub fn new(ts: f64, limits: BaseLimits) -> Result<Self, AdmittanceError> {
        if !(ts.is_finite() && ts > 0.0) {
            return Err(AdmittanceError::NotPositive("sampling time"));
        }
        let l = &limits;
        for (name, v) in [
            ("linear_speed", l.linear_speed),
            ("linear_acceleration", l.linear_acceleration),
            ("angular_speed", l.angular_speed),
            ("angular_acceleration", l.angular_acceleration),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(AdmittanceError::NotPositive(name));
            }
        }
        Ok(Self {
            ts,
            limits,
            velocity: [0.0; 3],
        })
    }

    /// The velocity commanded last.
    pub fn velocity(&self) -> [f64; 3] {
        self.velocity
    }

    /// The velocity a later stage (the collision monitor) actually sent: the law goes on
    /// from it, not from what it asked for (no wind-up behind a stop). Non-finite is ignored.
    pub fn set_velocity(&mut self, velocity: [f64; 3]) {
        if velocity.iter().all(|v| v.is_finite()) {
            self.velocity = velocity;
        }
    }

    /// One step of (7) for the torque on the virtual joints (N, N, Nm; `None` when the input
    /// is stale), with `gains` (validated by the caller, see [`AdmittanceGains::validate`]).
    pub fn step(&mut self, tau: Option<&[f64; 3]>, gains: &AdmittanceGains) -> AdmittanceOutput {
        let tau = tau.filter(|t| t.iter().all(|v| v.is_finite()));
        let Some(tau) = tau else {
            let stop = self.limit([0.0; 3]);
            self.velocity = stop.0;
            return AdmittanceOutput {
                velocity: stop.0,
                unlimited: [0.0; 3],
                limited: stop.1,
                safe_stop: true,
            };
        };
        let mut law = [0.0; 3];
        for i in 0..3 {
            let m_ts = gains.mass[i] / self.ts;
            law[i] = (tau[i] + m_ts * self.velocity[i]) / (m_ts + gains.damping[i]);
        }
        let (velocity, limited) = self.limit(law);
        self.velocity = velocity;
        AdmittanceOutput {
            velocity,
            unlimited: law,
            limited,
            safe_stop: false,
        }
    }

    /// `target` within the speed limits and within one step's acceleration of the last
    /// velocity; planar parts scaled as a vector, so the direction is kept.
    fn limit(&self, target: [f64; 3]) -> ([f64; 3], bool) {
        let l = &self.limits;
        let mut limited = false;
        let (mut vx, mut vy) = (target[0], target[1]);
        let speed = vx.hypot(vy);
        if speed > l.linear_speed {
            let s = l.linear_speed / speed;
            (vx, vy) = (vx * s, vy * s);
            limited = true;
        }
        let (dx, dy) = (vx - self.velocity[0], vy - self.velocity[1]);
        let dv = dx.hypot(dy);
        let max_dv = l.linear_acceleration * self.ts;
        if dv > max_dv {
            let s = max_dv / dv;
            (vx, vy) = (self.velocity[0] + dx * s, self.velocity[1] + dy * s);
            limited = true;
        }
        let mut w = target[2].clamp(-l.angular_speed, l.angular_speed);
        let max_dw = l.angular_acceleration * self.ts;
        w = w.clamp(self.velocity[2] - max_dw, self.velocity[2] + max_dw);
        limited |= w != target[2];
        ([vx, vy, w], limited)
    }
}

/// The twist in the base's own frame (vx forward, vy left, yaw rate) of the virtual joints'
/// velocity, at base yaw `yaw`.
pub fn world_to_body(velocity: &[f64; 3], yaw: f64) -> [f64; 3] {
    let (s, c) = yaw.sin_cos();
    [
        c * velocity[0] + s * velocity[1],
        -s * velocity[0] + c * velocity[1],
        velocity[2],
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[allow(clippy::needless_range_loop)] // parallel arrays, indexed alike
    #[test]
    fn a_step_is_equation_seven() {
        let gains = AdmittanceGains {
            mass: [20.0, 20.0, 4.0],
            damping: [40.0, 40.0, 8.0],
        };
        let mut adm = BaseAdmittance::new(1e-3, BaseLimits::default()).unwrap();
        let tau = [10.0, -5.0, 1.0];
        let out = adm.step(Some(&tau), &gains);
        for i in 0..3 {
            let m_ts = gains.mass[i] / 1e-3;
            assert_eq!(out.unlimited[i], (tau[i] + m_ts * 0.0) / (m_ts + gains.damping[i]));
        }
        let prev = adm.velocity();
        let out = adm.step(Some(&tau), &gains);
        for i in 0..3 {
            let m_ts = gains.mass[i] / 1e-3;
            assert_eq!(out.unlimited[i], (tau[i] + m_ts * prev[i]) / (m_ts + gains.damping[i]));
        }
    }

    #[test]
    fn body_twist_rotates_by_the_yaw() {
        let b = world_to_body(&[1.0, 0.0, 0.5], std::f64::consts::FRAC_PI_2);
        assert!((b[0]).abs() < 1e-15 && (b[1] + 1.0).abs() < 1e-15 && b[2] == 0.5);
    }

    #[test]
    fn bad_parameters_are_named() {
        let e = BaseAdmittance::new(0.0, BaseLimits::default()).unwrap_err();
        assert!(e.to_string().contains("sampling time"));
        let limits = BaseLimits {
            angular_speed: f64::NAN,
            ..BaseLimits::default()
        };
        assert!(BaseAdmittance::new(1e-3, limits)
            .unwrap_err()
            .to_string()
            .contains("angular_speed"));
        let g = AdmittanceGains {
            mass: [20.0, 0.0, 4.0],
            damping: [1.0; 3],
        };
        assert!(g.validate("g").unwrap_err().to_string().contains("mass"));
    }
}
