//! The last stage of every arm command: the joints kept within their position and velocity
//! limits, libfranka's optional first-order low-pass, the torque-rate limit and the torque
//! limits. Whatever comes in, what goes out is finite and within the limits: a non-finite state
//! or command yields the safe command (damping of the joint velocities, the robot holding its
//! own weight) and the fault flag.
//!
//! Each joint has a velocity ceiling each way: `velocity_share` of its limit `dq_max`, and
//! toward a position limit of the speed from which `ddq_brake` stops it 5 mrad inside,
//! `sqrt(2 ddq_brake d)`, and past that point a speed back, `velocity_gain d`. The stage
//! predicts the joints' accelerations from the command with the arm's dynamics
//! (`M ddq = tau - C dq`, the robot compensating gravity) and bounds each joint's: with room `r`
//! to its ceiling, at most `velocity_gain r` (it closes the gap with that time constant) and
//! `sqrt(2 r dtau_max / (n max_k |M_ki|))` (the acceleration that rate-limited torques can take
//! back before the ceiling, when the law's command has `n` joints past their bounds at once,
//! sharing the rate limit); past the ceiling, the excess decays at `velocity_gain`. The command sent is the one nearest the law's, within the rate and torque
//! limits, that meets these bounds (or misses them least, when the limits leave none that
//! meets them all). Inside the position margin a spring pushes the joint back. A joint past a
//! position or velocity limit is a limit violation, reported (the Panda's own reflex would stop
//! it there).

use crate::control::filter::lowpass_gain;
use nalgebra::{SMatrix, SVector};
use serde::Deserialize;

/// Number of arm joints.
const N: usize = 7;

/// How far inside a position limit the velocity ceiling stops a joint (rad): a cycle's step
/// and the state's noise carry it on by less.
const STOP_INSIDE: f64 = 0.005;

/// How much more an acceleration past its bound weighs than a change of the command
/// ((Nm)^2 per (rad/s^2)^2): the bounds come first, the nearest command second.
const BOUND_PRIORITY: f64 = 1e6;

/// Newton steps that bound the joints' accelerations.
const NEWTON_STEPS: usize = 12;

/// The arm's joint-space dynamics at the state the command is for.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ArmDynamics {
    /// The arm's mass matrix (kg m^2).
    pub mass: [[f64; N]; N],
    /// The Coriolis and centrifugal torques `C(q, dq) dq` (Nm).
    pub coriolis: [f64; N],
}

impl ArmDynamics {
    /// Joints that do not couple, of inertias `inertia`, with no Coriolis torques.
    pub fn uncoupled(inertia: &[f64; N]) -> Self {
        let mut mass = [[0.0; N]; N];
        for (i, m) in inertia.iter().enumerate() {
            mass[i][i] = *m;
        }
        Self {
            mass,
            coriolis: [0.0; N],
        }
    }
}

/// The limits and the damping near them (defaults: the Panda's, REFERENCE.md); a key left
/// out takes its default.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SafetyConfig {
    /// Torque limits (Nm).
    pub tau_max: [f64; N],
    /// Torque-rate limit (Nm/s); libfranka's is 1000.
    pub dtau_max: f64,
    /// Cutoff of the first-order low-pass (Hz); none when absent (libfranka's default is 100).
    pub lowpass_cutoff_hz: Option<f64>,
    /// Lower joint limits (rad).
    pub q_min: [f64; N],
    /// Upper joint limits (rad).
    pub q_max: [f64; N],
    /// Velocity limits (rad/s).
    pub dq_max: [f64; N],
    /// Deceleration that stops a joint at a position limit (rad/s^2): the Panda's ddq_max.
    pub ddq_brake: [f64; N],
    /// Distance from a position limit where its spring starts (rad).
    pub limit_margin: f64,
    /// Stiffness of that spring (Nm/rad).
    pub limit_stiffness: f64,
    /// Damping of the motion toward the limit inside the margin (Nm s/rad).
    pub limit_damping: f64,
    /// Share of a joint's velocity ceiling above which the excess is damped.
    pub velocity_share: f64,
    /// Damping of the excess velocity per unit of the joint's inertia (1/s): the excess decays
    /// with time constant 1 / velocity_gain.
    pub velocity_gain: f64,
    /// Joint damping of the safe command (Nm s/rad).
    pub safe_damping: [f64; N],
}

impl Default for SafetyConfig {
    fn default() -> Self {
        Self {
            tau_max: [87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0],
            dtau_max: 1000.0,
            lowpass_cutoff_hz: None,
            q_min: [-2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973],
            q_max: [2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973],
            dq_max: [2.175, 2.175, 2.175, 2.175, 2.61, 2.61, 2.61],
            ddq_brake: [15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0],
            limit_margin: 0.1,
            limit_stiffness: 100.0,
            limit_damping: 10.0,
            velocity_share: 0.8,
            velocity_gain: 100.0,
            safe_damping: [20.0, 20.0, 20.0, 20.0, 5.0, 5.0, 5.0],
        }
    }
}

/// What the safety stage did to a command.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct SafetyStatus {
    /// A non-finite state or command: the safe command was sent.
    pub fault: bool,
    /// A torque limit cut the command.
    pub torque_limited: bool,
    /// The rate limit cut the command.
    pub rate_limited: bool,
    /// A joint is inside a position-limit margin or above the share of its velocity ceiling.
    pub near_limit: bool,
    /// A joint is past a position or velocity limit.
    pub limit_violated: bool,
}

/// A configuration value out of range, named.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("safety `{key}`: {reason}")]
pub struct SafetyConfigError {
    /// The key.
    pub key: &'static str,
    /// What is wrong.
    pub reason: &'static str,
}

/// The safety stage, with the state the rate limit and the low-pass keep.
#[derive(Debug, Clone)]
pub struct TorqueSafety {
    cfg: SafetyConfig,
    max_step: f64,
    lowpass: Option<f64>,
    filtered: [f64; N],
    last: [f64; N],
}

impl TorqueSafety {
    /// For sampling time `ts` (s); the last command starts at zero.
    pub fn new(cfg: SafetyConfig, ts: f64) -> Result<Self, SafetyConfigError> {
        let err = |key, reason| Err(SafetyConfigError { key, reason });
        let positive = |v: f64| v.is_finite() && v > 0.0;
        if !positive(ts) {
            return err("sampling time", "must be finite and > 0");
        }
        if !cfg.tau_max.iter().all(|v| positive(*v)) {
            return err("tau_max", "every limit must be finite and > 0");
        }
        if !positive(cfg.dtau_max) {
            return err("dtau_max", "must be finite and > 0");
        }
        if let Some(fc) = cfg.lowpass_cutoff_hz {
            if !positive(fc) {
                return err("lowpass_cutoff_hz", "must be finite and > 0");
            }
        }
        if !(0..N).all(|i| cfg.q_min[i].is_finite() && cfg.q_max[i].is_finite() && cfg.q_min[i] < cfg.q_max[i]) {
            return err("q_min/q_max", "every joint needs finite limits with q_min < q_max");
        }
        if !cfg.dq_max.iter().all(|v| positive(*v)) {
            return err("dq_max", "every limit must be finite and > 0");
        }
        if !cfg.ddq_brake.iter().all(|v| positive(*v)) {
            return err("ddq_brake", "every deceleration must be finite and > 0");
        }
        if !(positive(cfg.velocity_gain) && cfg.velocity_gain * ts < 1.0) {
            return err(
                "velocity_gain",
                "must be finite, > 0 and below the loop's rate (the excess decays within a cycle at most)",
            );
        }
        for (key, v) in [
            ("limit_margin", cfg.limit_margin),
            ("limit_stiffness", cfg.limit_stiffness),
            ("limit_damping", cfg.limit_damping),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return err(key, "must be finite and >= 0");
            }
        }
        if !(cfg.velocity_share > 0.0 && cfg.velocity_share <= 1.0) {
            return err("velocity_share", "must be in (0, 1]");
        }
        if !cfg.safe_damping.iter().all(|v| v.is_finite() && *v >= 0.0) {
            return err("safe_damping", "must be finite and >= 0");
        }
        Ok(Self {
            cfg,
            max_step: cfg.dtau_max * ts,
            lowpass: cfg.lowpass_cutoff_hz.map(|fc| lowpass_gain(ts, fc)),
            filtered: [0.0; N],
            last: [0.0; N],
        })
    }

    /// The command nearest `cmd` (already within the rate and torque limits) whose predicted
    /// joint accelerations at `q`, `dq` stay within their bounds (see the module), the rate and
    /// torque limits kept. Where no command within the limits meets every bound, the one that
    /// misses them least. Whether `cmd` changed. Dynamics that are not finite or not positive
    /// definite leave `cmd` as it is.
    fn bound_accelerations(&self, q: &[f64; N], dq: &[f64; N], dynamics: &ArmDynamics, cmd: &mut [f64; N]) -> bool {
        let c = &self.cfg;
        let m = SMatrix::<f64, N, N>::from_fn(|r, k| dynamics.mass[r][k]);
        let coriolis = SVector::<f64, N>::from_column_slice(&dynamics.coriolis);
        if !(m.iter().all(|v| v.is_finite()) && coriolis.iter().all(|v| v.is_finite())) {
            return false;
        }
        let Some(chol) = m.cholesky() else {
            return false;
        };
        let minv = chol.inverse();
        // Each joint's bounds on its acceleration, lo <= (M^-1 (tau - C dq))_i <= hi, when
        // `sharing` joints need theirs taken back at once.
        let bounds = |sharing: f64| {
            let mut lo = [0.0; N];
            let mut hi = [0.0; N];
            for i in 0..N {
                // Past the point where it should stop, a joint is to move back, at
                // velocity_gain times how far past it is (a load the model does not know would
                // push it on).
                let ceiling = |room: f64| {
                    if room >= 0.0 {
                        c.dq_max[i].min((2.0 * c.ddq_brake[i] * room).sqrt())
                    } else {
                        c.velocity_gain * room
                    }
                };
                let room_up = c.velocity_share * ceiling(c.q_max[i] - STOP_INSIDE - q[i]) - dq[i];
                let room_down = dq[i] + c.velocity_share * ceiling(q[i] - c.q_min[i] - STOP_INSIDE);
                // Taking back an acceleration of joint i takes the torques `M e_i` per rad/s^2;
                // at the rate limit, the largest of them sets how fast, and joints taking theirs
                // back at once share the limit.
                let stiffest = m.column(i).iter().fold(0.0_f64, |a, v| a.max(v.abs())) * sharing;
                // The most acceleration that `room` (rad/s, negative past the ceiling) allows.
                let allowed = |room: f64| {
                    if room > 0.0 {
                        (c.velocity_gain * room).min((2.0 * room * c.dtau_max / stiffest).sqrt())
                    } else {
                        c.velocity_gain * room
                    }
                };
                (lo[i], hi[i]) = (-allowed(room_down), allowed(room_up));
                if lo[i] > hi[i] {
                    let mid = 0.5 * (lo[i] + hi[i]);
                    (lo[i], hi[i]) = (mid, mid);
                }
            }
            (lo, hi)
        };
        let (mut lo, mut hi) = bounds(1.0);
        // The joints whose accelerations under `cmd` are past their bounds are the ones to take
        // back: when several are, they share the rate limit (which only tightens the bounds).
        let x0 = SVector::<f64, N>::from_column_slice(cmd);
        let a0 = minv * (x0 - coriolis);
        let past = (0..N).filter(|&i| a0[i] < lo[i] - 1e-9 || a0[i] > hi[i] + 1e-9).count();
        match past {
            0 => return false,
            1 => {}
            n => (lo, hi) = bounds(n as f64),
        }
        // The box: the rate limit around the last command, within the torque limits.
        let (box_lo, box_hi): (SVector<f64, N>, SVector<f64, N>) = (
            SVector::from_fn(|i, _| (self.last[i] - self.max_step).max(-c.tau_max[i])),
            SVector::from_fn(|i, _| (self.last[i] + self.max_step).min(c.tau_max[i])),
        );
        // The bounds first, then the nearest command: over the box, the minimum of
        // |x - x0|^2 + BOUND_PRIORITY |excess|^2, the excess being how far each joint's
        // acceleration is past its bounds. Convex and quadratic on each pattern of bounds met:
        // projected Newton steps, each along the free coordinates, backtracked on the box.
        let clamp = |x: SVector<f64, N>| x.zip_zip_map(&box_lo, &box_hi, |v, l, h| v.clamp(l, h));
        let excess = |x: &SVector<f64, N>| {
            let a = minv * (x - coriolis);
            SVector::<f64, N>::from_fn(|i, _| (a[i] - hi[i]).max(0.0) + (a[i] - lo[i]).min(0.0))
        };
        let cost = |x: &SVector<f64, N>| (x - x0).norm_squared() + BOUND_PRIORITY * excess(x).norm_squared();
        let mut x = clamp(x0);
        for _ in 0..NEWTON_STEPS {
            let e = excess(&x);
            let mut g = x - x0;
            let mut h = SMatrix::<f64, N, N>::identity();
            for i in (0..N).filter(|i| e[*i] != 0.0) {
                let r = minv.row(i).transpose();
                g += r * (BOUND_PRIORITY * e[i]);
                h += r * r.transpose() * BOUND_PRIORITY;
            }
            // A coordinate at a side of the box that the gradient pushes against stays there.
            for i in 0..N {
                let held = (x[i] <= box_lo[i] && g[i] > 0.0) || (x[i] >= box_hi[i] && g[i] < 0.0);
                if held {
                    g[i] = 0.0;
                    for k in 0..N {
                        h[(i, k)] = 0.0;
                        h[(k, i)] = 0.0;
                    }
                    h[(i, i)] = 1.0;
                }
            }
            let Some(ch) = h.cholesky() else {
                break;
            };
            let step = -ch.solve(&g);
            if step.norm() < 1e-9 {
                break;
            }
            let before = cost(&x);
            let mut t = 1.0;
            let better = loop {
                let y = clamp(x + step * t);
                if cost(&y) < before {
                    break Some(y);
                }
                t *= 0.5;
                if t < 1e-6 {
                    break None;
                }
            };
            match better {
                Some(y) => x = y,
                None => break,
            }
        }
        cmd.copy_from_slice(x.as_slice());
        true
    }

    /// The last command sent.
    pub fn last(&self) -> &[f64; N] {
        &self.last
    }

    /// The safe command for joint velocities `dq`, within the rate and torque limits: damping
    /// of the joints, the robot holding its own weight (zero where `dq` is not finite). For a
    /// cycle with no law to run (no state of the base yet); not a fault.
    pub fn safe(&mut self, dq: &[f64; N]) -> [f64; N] {
        let mut cmd = [0.0; N];
        for i in 0..N {
            if dq[i].is_finite() {
                cmd[i] = -self.cfg.safe_damping[i] * dq[i];
            }
        }
        let mut status = SafetyStatus::default();
        self.limit_torques(&mut cmd, &mut status);
        self.last = cmd;
        cmd
    }

    /// The command to send for the desired torque `tau` at state `q`, `dq`, the arm's dynamics
    /// there being `dynamics`.
    pub fn step(
        &mut self,
        q: &[f64; N],
        dq: &[f64; N],
        tau: &[f64; N],
        dynamics: &ArmDynamics,
    ) -> ([f64; N], SafetyStatus) {
        let c = &self.cfg;
        let mut status = SafetyStatus::default();
        let finite = |v: &[f64; N]| v.iter().all(|x| x.is_finite());
        let mut cmd = [0.0; N];
        if finite(q) && finite(dq) && finite(tau) {
            for i in 0..N {
                status.limit_violated |= q[i] < c.q_min[i] || q[i] > c.q_max[i] || dq[i].abs() > c.dq_max[i];
                let mut t = tau[i];
                let lower = c.q_min[i] + c.limit_margin;
                let upper = c.q_max[i] - c.limit_margin;
                if q[i] < lower {
                    t += c.limit_stiffness * (lower - q[i]) - c.limit_damping * dq[i].min(0.0);
                    status.near_limit = true;
                } else if q[i] > upper {
                    t -= c.limit_stiffness * (q[i] - upper) + c.limit_damping * dq[i].max(0.0);
                    status.near_limit = true;
                }
                cmd[i] = t;
            }
        } else {
            status.fault = true;
            if finite(dq) {
                for i in 0..N {
                    cmd[i] = -c.safe_damping[i] * dq[i];
                }
            }
        }
        if !finite(&cmd) {
            // Finite inputs can still overflow (e.g. 1e308 * 10).
            status.fault = true;
            cmd = [0.0; N];
        }
        if let Some(g) = self.lowpass {
            for (f, c) in self.filtered.iter_mut().zip(cmd.iter_mut()) {
                *f += g * (*c - *f);
                *c = *f;
            }
        }
        self.limit_torques(&mut cmd, &mut status);
        // The accelerations are bounded on what will be sent (within the rate and torque
        // limits), and what bounds them is limited again.
        if !status.fault && self.bound_accelerations(q, dq, dynamics, &mut cmd) {
            status.near_limit = true;
        }
        self.last = cmd;
        (cmd, status)
    }

    /// `cmd` within the rate limit from the last command and within the torque limits.
    fn limit_torques(&self, cmd: &mut [f64; N], status: &mut SafetyStatus) {
        for ((t, last), max) in cmd.iter_mut().zip(&self.last).zip(&self.cfg.tau_max) {
            let (lo, hi) = (last - self.max_step, last + self.max_step);
            if *t < lo || *t > hi {
                *t = t.clamp(lo, hi);
                status.rate_limited = true;
            }
            if t.abs() > *max {
                *t = t.clamp(-max, *max);
                status.torque_limited = true;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const READY: [f64; N] = [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785];
    /// About the Panda's joint inertias at the ready pose (kg m^2).
    const INERTIA: [f64; N] = [0.6, 1.6, 0.6, 0.7, 0.05, 0.05, 0.01];

    #[test]
    fn the_lowpass_is_libfrankas_first_order_filter() {
        let cfg = SafetyConfig {
            lowpass_cutoff_hz: Some(100.0),
            ..SafetyConfig::default()
        };
        let mut s = TorqueSafety::new(cfg, 1e-3).unwrap();
        let g = lowpass_gain(1e-3, 100.0);
        let step = [0.5; N]; // below the 1 Nm per cycle rate limit
        for k in 1..=20 {
            let (cmd, status) = s.step(&READY, &[0.0; N], &step, &ArmDynamics::uncoupled(&INERTIA));
            let want = 0.5 * (1.0 - (1.0 - g).powi(k));
            assert!((cmd[0] - want).abs() < 1e-12 && !status.rate_limited, "step {k}");
        }
    }

    #[test]
    fn a_joint_near_its_limit_is_pushed_back_and_damped() {
        let cfg = SafetyConfig::default();
        let mut s = TorqueSafety::new(cfg, 1e-3).unwrap();
        let mut q = READY;
        q[3] = cfg.q_max[3] - 0.02; // 0.08 rad into the 0.1 rad margin
        let mut dq = [0.0; N];
        dq[3] = 0.5; // moving toward the limit
        let mut cmd = [0.0; N];
        let mut status = SafetyStatus::default();
        for _ in 0..100 {
            (cmd, status) = s.step(&q, &dq, &[0.0; N], &ArmDynamics::uncoupled(&INERTIA));
        }
        let want = -(cfg.limit_stiffness * 0.08 + cfg.limit_damping * 0.5);
        assert!(status.near_limit);
        assert!((cmd[3] - want).abs() < 1e-9, "{} vs {want}", cmd[3]);
        assert!(cmd.iter().enumerate().all(|(i, t)| i == 3 || *t == 0.0));
        // Above the velocity share, the excess is damped.
        let mut dq = [0.0; N];
        dq[5] = -2.5;
        for _ in 0..100 {
            (cmd, _) = s.step(&READY, &dq, &[0.0; N], &ArmDynamics::uncoupled(&INERTIA));
        }
        assert!(
            // The bounds are met to within the command's change over BOUND_PRIORITY.
            (cmd[5] - cfg.velocity_gain * INERTIA[5] * (2.5 - 0.8 * 2.61)).abs() < 1e-5,
            "{}",
            cmd[5]
        );
    }

    #[test]
    fn a_joint_fast_toward_a_limit_loses_the_push_and_is_braked_and_a_violation_is_flagged() {
        let cfg = SafetyConfig::default();
        let mut s = TorqueSafety::new(cfg, 1e-3).unwrap();
        let mut q = READY;
        q[0] = cfg.q_max[0] - 0.12; // outside the margin: no spring
        let mut dq = [0.0; N];
        dq[0] = 1.6; // under dq_max, over what stops it in 0.12 rad at 15 rad/s^2 (1.90 * 0.8)
        let mut push = [0.0; N];
        push[0] = 50.0;
        let mut cmd = [0.0; N];
        let mut status = SafetyStatus::default();
        for _ in 0..200 {
            (cmd, status) = s.step(&q, &dq, &push, &ArmDynamics::uncoupled(&INERTIA));
        }
        let ceiling = 0.8 * (2.0 * cfg.ddq_brake[0] * (0.12 - STOP_INSIDE)).sqrt();
        let want = -cfg.velocity_gain * INERTIA[0] * (1.6 - ceiling);
        assert!(status.near_limit && !status.limit_violated);
        assert!(
            (cmd[0] - want).abs() < 1e-5,
            "{} vs {want}: the push dropped, the excess braked",
            cmd[0]
        );
        // Moving away from the limit, under the share of dq_max: the push goes through.
        dq[0] = -1.5;
        push[0] = -5.0;
        for _ in 0..200 {
            (cmd, status) = s.step(&q, &dq, &push, &ArmDynamics::uncoupled(&INERTIA));
        }
        assert_eq!(cmd[0], -5.0);
        assert!(!status.near_limit);
        // Past a velocity limit, or a position limit: a violation.
        dq[0] = -2.2;
        assert!(
            s.step(&q, &dq, &push, &ArmDynamics::uncoupled(&INERTIA))
                .1
                .limit_violated
        );
        dq[0] = 0.0;
        q[6] = cfg.q_min[6] - 0.01;
        assert!(
            s.step(&q, &dq, &push, &ArmDynamics::uncoupled(&INERTIA))
                .1
                .limit_violated
        );
    }

    #[test]
    fn bad_limits_are_named() {
        let cfg = SafetyConfig {
            dtau_max: 0.0,
            ..SafetyConfig::default()
        };
        assert_eq!(TorqueSafety::new(cfg, 1e-3).unwrap_err().key, "dtau_max");
        let mut cfg = SafetyConfig::default();
        cfg.q_min[2] = 3.0;
        assert_eq!(TorqueSafety::new(cfg, 1e-3).unwrap_err().key, "q_min/q_max");
        for gain in [0.0, f64::NAN, 1000.0] {
            let cfg = SafetyConfig {
                velocity_gain: gain,
                ..SafetyConfig::default()
            };
            assert_eq!(TorqueSafety::new(cfg, 1e-3).unwrap_err().key, "velocity_gain");
        }
        let mut cfg = SafetyConfig::default();
        cfg.ddq_brake[4] = -1.0;
        assert_eq!(TorqueSafety::new(cfg, 1e-3).unwrap_err().key, "ddq_brake");
    }
}
