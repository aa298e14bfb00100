//! The base's 1 kHz task: the admittance of eq. (7) on the torque of the law that drives the
//! base (the whole-body law's virtual torque, or the hand's force in haptic guidance), within
//! the base's limits; a brake that brings it to rest at its deceleration limit (visual guidance
//! ended); the collision monitor of that law, so the base never drives into what the robot
//! sees. No torque (stale, never written) brings the base to rest within its limits.

use crate::control::admittance::{
    world_to_body, AdmittanceError, AdmittanceGains, BaseAdmittance, BaseControlConfig, BaseLimits,
};
use crate::planning::monitor::{CollisionMonitor, MonitorConfig};
use crate::planning::obstacles::ObstacleField;

/// The torque on the base's virtual joints, and which law it comes from.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BaseTorque {
    /// On x (N), y (N), yaw (Nm).
    pub tau: [f64; 3],
    /// From the whole-body law (its gains and monitor), else haptic guidance.
    pub whole_body: bool,
}

/// One cycle's output.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct BaseControlOutput {
    /// The velocity command in the base frame (vx, vy, yaw rate).
    pub twist: [f64; 3],
    /// There was no torque: the base comes to rest.
    pub stale_input: bool,
    /// A velocity or acceleration limit clipped the command.
    pub limited: bool,
    /// The base is braking to rest before it follows its torque again.
    pub braking: bool,
    /// The share of the admittance's velocity the collision monitor kept (1: all).
    pub kept: f64,
    /// The command was past a speed limit before the last check, which brought it within, or
    /// sped up faster than the acceleration limits allow.
    pub past_limits: bool,
    /// The approach limit slowed the base's speed toward the person it keeps its separation
    /// from.
    pub separation_limited: bool,
}

/// A limit on the base's speed toward a point: ISO/TS 15066's speed and separation
/// monitoring, toward the person.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ApproachLimit {
    /// The point (world x, y; m).
    pub toward: [f64; 2],
    /// The fastest the base may move toward it (m/s, at least 0).
    pub speed: f64,
}

/// `velocity` (world vx, vy, yaw rate) of a base at `pose` with its component toward
/// `limit.toward` brought down to `limit.speed`, no faster than `deceleration` (m/s^2) over
/// `ts` from `before`'s component (the base brakes at its limit, as the protective separation
/// assumes); the motion across and away is kept. A NaN speed is 0; a point that is not finite
/// brakes the whole planar motion. Whether it slowed.
pub fn limit_approach(
    velocity: [f64; 3],
    before: [f64; 3],
    pose: &[f64; 3],
    limit: &ApproachLimit,
    deceleration: f64,
    ts: f64,
) -> ([f64; 3], bool) {
    let (dx, dy) = (limit.toward[0] - pose[0], limit.toward[1] - pose[1]);
    let d = dx.hypot(dy);
    if !d.is_finite() {
        // No point to keep away from (a malformed limit): the base brakes to rest.
        let (speed, was) = (velocity[0].hypot(velocity[1]), before[0].hypot(before[1]));
        let allowed = (was - deceleration * ts).max(0.0);
        if speed <= allowed {
            return (velocity, false);
        }
        let k = allowed / speed;
        return ([velocity[0] * k, velocity[1] * k, velocity[2]], true);
    }
    if d <= 1e-9 || limit.speed == f64::INFINITY {
        return (velocity, false);
    }
    let u = [dx / d, dy / d];
    let toward = velocity[0] * u[0] + velocity[1] * u[1];
    let was = before[0] * u[0] + before[1] * u[1];
    // An unknown limit is no approach at all.
    let speed = if limit.speed.is_nan() {
        0.0
    } else {
        limit.speed.max(0.0)
    };
    let allowed = speed.max(was - deceleration * ts);
    if toward <= allowed {
        return (velocity, false);
    }
    let cut = toward - allowed;
    ([velocity[0] - cut * u[0], velocity[1] - cut * u[1], velocity[2]], true)
}

/// How far past a speed limit a velocity may read before it counts as past it (a share of the
/// limit): the odometry's rounding and noise.
const LIMIT_TOLERANCE: f64 = 0.01;

/// Whether the base-frame velocity `twist` is past `limits`' planar speed or yaw rate (a
/// velocity's magnitude is the same in every frame).
pub fn past_limits(limits: &BaseLimits, twist: &[f64; 3]) -> bool {
    let over = |v: f64, max: f64| v.is_nan() || v > max * (1.0 + LIMIT_TOLERANCE);
    over(twist[0].hypot(twist[1]), limits.linear_speed) || over(twist[2].abs(), limits.angular_speed)
}

/// Whether the world-frame velocity went from `before` to `after` in `ts` speeding up faster
/// than `limits`' accelerations allow (planar speed or yaw rate). Slowing down faster is the
/// collision monitor's stop, which the drive takes at its deceleration limit.
fn sped_up_past_limits(limits: &BaseLimits, before: &[f64; 3], after: &[f64; 3], ts: f64) -> bool {
    let over = |gain: f64, max: f64| gain > max * ts * (1.0 + LIMIT_TOLERANCE);
    over(
        after[0].hypot(after[1]) - before[0].hypot(before[1]),
        limits.linear_acceleration,
    ) || over(after[2].abs() - before[2].abs(), limits.angular_acceleration)
}

/// The last check of a command: `twist` within `limits`' speeds (the planar part scaled, the yaw
/// rate clamped; a non-finite one zero); whether it was past them.
fn within_limits(limits: &BaseLimits, twist: &mut [f64; 3]) -> bool {
    if !twist.iter().all(|v| v.is_finite()) {
        *twist = [0.0; 3];
        return true;
    }
    let past = past_limits(limits, twist);
    let speed = twist[0].hypot(twist[1]);
    if speed > limits.linear_speed {
        let k = limits.linear_speed / speed;
        twist[0] *= k;
        twist[1] *= k;
    }
    twist[2] = twist[2].clamp(-limits.angular_speed, limits.angular_speed);
    past
}

/// The base controller.
#[derive(Debug, Clone)]
pub struct BaseController {
    admittance: BaseAdmittance,
    haptic: AdmittanceGains,
    whole_body: AdmittanceGains,
    whole_body_monitor: CollisionMonitor,
    haptic_monitor: CollisionMonitor,
    limits: BaseLimits,
    ts: f64,
    braking: bool,
    approach: Option<ApproachLimit>,
}

impl BaseController {
    /// With `config`'s gains, limits and monitors, at sampling time `ts` (s).
    pub fn new(config: &BaseControlConfig, ts: f64) -> Result<Self, AdmittanceError> {
        config.haptic.validate("haptic")?;
        config.whole_body.validate("whole_body")?;
        Ok(Self {
            admittance: BaseAdmittance::new(ts, config.limits)?,
            haptic: config.haptic,
            whole_body: config.whole_body,
            whole_body_monitor: CollisionMonitor::new(config.monitor),
            haptic_monitor: CollisionMonitor::new(MonitorConfig {
                margin: config.haptic_margin,
                ..config.monitor
            }),
            limits: config.limits,
            ts,
            braking: false,
            approach: None,
        })
    }

    /// Brings the base to rest at its deceleration limit before it follows the torque again.
    pub fn brake(&mut self) {
        self.braking = true;
    }

    /// One cycle for the base at `pose` (x, y, yaw in the map's frame) with the obstacles of
    /// `map`: the admittance's velocity on `torque`, limited by the monitor of its law so the
    /// footprint keeps its margin, in the base frame; the admittance goes on from what was
    /// sent. Allocates nothing.
    pub fn step(
        &mut self,
        torque: Option<&BaseTorque>,
        pose: &[f64; 3],
        map: &impl ObstacleField,
    ) -> BaseControlOutput {
        let before = self.admittance.velocity();
        let mut out = self.law(torque);
        let monitor = match torque {
            Some(t) if t.whole_body => &self.whole_body_monitor,
            _ => &self.haptic_monitor,
        };
        let mut velocity = self.admittance.velocity();
        if let Some(limit) = &self.approach {
            (velocity, out.separation_limited) =
                limit_approach(velocity, before, pose, limit, self.limits.linear_acceleration, self.ts);
        }
        let limited = monitor.limit(map, *pose, velocity);
        self.admittance.set_velocity(limited.velocity);
        out.twist = world_to_body(&limited.velocity, pose[2]);
        out.kept = limited.scale;
        out.past_limits = sped_up_past_limits(&self.limits, &before, &limited.velocity, self.ts)
            | within_limits(&self.limits, &mut out.twist);
        out
    }

    /// Limits the base's speed toward a person from the next cycle on (none: no limit).
    pub fn set_approach_limit(&mut self, limit: Option<ApproachLimit>) {
        self.approach = limit;
    }

    /// One cycle without a map (nothing to avoid): the command in the base frame for a base at
    /// heading `yaw`. Allocates nothing.
    pub fn step_unmonitored(&mut self, torque: Option<&BaseTorque>, yaw: f64) -> BaseControlOutput {
        let before = self.admittance.velocity();
        let mut out = self.law(torque);
        let after = self.admittance.velocity();
        out.twist = world_to_body(&after, yaw);
        out.past_limits =
            sped_up_past_limits(&self.limits, &before, &after, self.ts) | within_limits(&self.limits, &mut out.twist);
        out
    }

    /// The admittance's step; its velocity (world frame) stays in the admittance.
    fn law(&mut self, torque: Option<&BaseTorque>) -> BaseControlOutput {
        let gains = match torque {
            Some(t) if t.whole_body => &self.whole_body,
            _ => &self.haptic,
        };
        let mut out = BaseControlOutput {
            stale_input: torque.is_none(),
            kept: 1.0,
            ..BaseControlOutput::default()
        };
        let step = if self.braking {
            let step = self.admittance.step(None, gains);
            let v = step.velocity;
            self.braking = v[0].hypot(v[1]) > 1e-3 || v[2].abs() > 1e-3;
            out.braking = true;
            step
        } else {
            let step = self.admittance.step(torque.map(|t| &t.tau), gains);
            out.stale_input |= step.safe_stop;
            step
        };
        out.limited = step.limited;
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn config() -> BaseControlConfig {
        let gains = |m: f64, d: f64| AdmittanceGains {
            mass: [m, m, m / 5.0],
            damping: [d, d, d / 5.0],
        };
        BaseControlConfig {
            haptic: gains(20.0, 40.0),
            whole_body: gains(32.5, 65.0),
            limits: Default::default(),
            monitor: Default::default(),
            haptic_margin: 0.03,
        }
    }

    fn push(tau: f64) -> BaseTorque {
        BaseTorque {
            tau: [tau, 0.0, 0.0],
            whole_body: false,
        }
    }

    #[test]
    fn only_the_speed_toward_the_point_is_cut_and_no_faster_than_the_brakes() {
        let limit = ApproachLimit {
            toward: [3.0, 4.0],
            speed: 0.2,
        };
        let u = [0.6, 0.8];
        let toward = |v: [f64; 3]| v[0] * u[0] + v[1] * u[1];
        let across = |v: [f64; 3]| -v[0] * u[1] + v[1] * u[0];
        let v = [1.0, 0.5, 0.3];
        // Braking from 1.0 m/s toward it at 3 m/s^2 over 1 ms.
        let (out, slowed) = limit_approach(v, v, &[0.0; 3], &limit, 3.0, 0.001);
        assert!(slowed);
        assert!((toward(out) - (toward(v) - 0.003)).abs() < 1e-12, "{out:?}");
        assert!((across(out) - across(v)).abs() < 1e-12 && out[2] == 0.3);
        // Long braked already: at the limit.
        let (out, _) = limit_approach(v, [0.0; 3], &[0.0; 3], &limit, 3.0, 0.001);
        assert!((toward(out) - 0.2).abs() < 1e-12, "{out:?}");
        // Moving away, or slower than the limit: untouched; an unknown limit stops the approach.
        let away = [-0.5, -0.2, 0.0];
        assert_eq!(limit_approach(away, away, &[0.0; 3], &limit, 3.0, 0.001), (away, false));
        let nan = ApproachLimit {
            speed: f64::NAN,
            ..limit
        };
        let (out, _) = limit_approach(v, [0.0; 3], &[0.0; 3], &nan, 3.0, 0.001);
        assert!(toward(out).abs() < 1e-12);
    }

    #[test]
    fn a_brake_stops_the_base_at_its_deceleration_limit_then_it_follows_again() {
        let cfg = config();
        let mut base = BaseController::new(&cfg, 1e-3).unwrap();
        // A 10 N push for 2 s: the haptic admittance (D = 40 N s/m) nears 0.25 m/s.
        let mut v = 0.0;
        for _ in 0..2000 {
            v = base.step_unmonitored(Some(&push(10.0)), 0.0).twist[0];
        }
        assert!(v > 0.2, "{v}");
        base.brake();
        let decel = cfg.limits.linear_acceleration;
        let mut cycles = 0;
        loop {
            let c = base.step_unmonitored(Some(&push(10.0)), 0.0);
            cycles += 1;
            if !c.braking {
                break;
            }
            assert!(cycles < 1000, "never stopped");
            let dv = v - c.twist[0];
            assert!(dv <= decel * 1e-3 + 1e-12, "decelerated {dv} in a cycle");
            v = c.twist[0];
        }
        // Braking took v / decel, to the cycle; then the push moves it again.
        assert!(v.abs() < 1e-3);
        assert!((cycles as f64 * 1e-3 - 0.25 / decel).abs() < 0.05, "{cycles} cycles");
        for _ in 0..500 {
            v = base.step_unmonitored(Some(&push(10.0)), 0.0).twist[0];
        }
        assert!(v > 0.1, "following again: {v}");
    }

    #[test]
    fn without_a_torque_the_base_comes_to_rest_and_says_so() {
        let mut base = BaseController::new(&config(), 1e-3).unwrap();
        for _ in 0..1000 {
            base.step_unmonitored(Some(&push(10.0)), 0.0);
        }
        let mut out = base.step_unmonitored(None, 0.0);
        assert!(out.stale_input);
        for _ in 0..1000 {
            out = base.step_unmonitored(None, 0.0);
        }
        assert!(out.twist.iter().all(|v| v.abs() < 1e-9), "{:?}", out.twist);
    }

    #[test]
    fn a_velocity_past_the_speed_limits_is_a_fault_and_the_command_is_brought_within() {
        let limits = BaseLimits::default();
        // At the limits, in any direction, is not past them; 2 % over is.
        let diagonal = limits.linear_speed / 2f64.sqrt();
        assert!(!past_limits(&limits, &[diagonal, -diagonal, limits.angular_speed]));
        assert!(past_limits(&limits, &[1.02 * limits.linear_speed, 0.0, 0.0]));
        assert!(past_limits(&limits, &[0.0, 0.0, -1.02 * limits.angular_speed]));
        assert!(past_limits(&limits, &[f64::NAN, 0.0, 0.0]));
        let mut twist = [3.0, 4.0, -9.0];
        assert!(within_limits(&limits, &mut twist));
        assert!((twist[0].hypot(twist[1]) - limits.linear_speed).abs() < 1e-12);
        assert!(
            (twist[1] / twist[0] - 4.0 / 3.0).abs() < 1e-12,
            "the direction kept: {twist:?}"
        );
        assert_eq!(twist[2], -limits.angular_speed);
        let mut bad = [f64::INFINITY, 0.0, 0.0];
        assert!(within_limits(&limits, &mut bad));
        assert_eq!(bad, [0.0; 3]);
        let mut fine = [0.5, 0.1, 0.2];
        assert!(!within_limits(&limits, &mut fine));
        assert_eq!(fine, [0.5, 0.1, 0.2]);
        // Speeding up at the acceleration limits is within them, faster is not; any stop is.
        let ts = 1e-3;
        let step = limits.linear_acceleration * ts;
        assert!(!sped_up_past_limits(
            &limits,
            &[0.3, 0.0, 0.0],
            &[0.0, 0.3 + step, 0.0],
            ts
        ));
        assert!(sped_up_past_limits(
            &limits,
            &[0.3, 0.0, 0.0],
            &[0.3 + 1.1 * step, 0.0, 0.0],
            ts
        ));
        assert!(sped_up_past_limits(
            &limits,
            &[0.0; 3],
            &[0.0, 0.0, -1.1 * limits.angular_acceleration * ts],
            ts
        ));
        assert!(!sped_up_past_limits(&limits, &[1.0, 0.0, 1.0], &[0.0; 3], ts));
    }
}
