//! The last stage of every arm command: joint-limit and velocity damping near the limits,
//! libfranka's optional first-order low-pass, the torque-rate limit and the torque limits.
//! Whatever comes in, what goes out is finite and within the limits: a non-finite state or
//! command yields the safe command (damping of the joint velocities, the robot holding its
//! own weight) and the fault flag.

use crate::control::filter::lowpass_gain;
use serde::Deserialize;

/// Number of arm joints.
const N: usize = 7;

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
    /// Distance from a position limit where its spring starts (rad).
    pub limit_margin: f64,
    /// Stiffness of that spring (Nm/rad).
    pub limit_stiffness: f64,
    /// Damping of the motion toward the limit inside the margin (Nm s/rad).
    pub limit_damping: f64,
    /// Share of the velocity limit above which the excess is damped.
    pub velocity_share: f64,
    /// Damping of the excess velocity (Nm s/rad).
    pub velocity_damping: f64,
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
            limit_margin: 0.1,
            limit_stiffness: 100.0,
            limit_damping: 10.0,
            velocity_share: 0.8,
            velocity_damping: 10.0,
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
    /// A joint is inside a position-limit margin or above the velocity share.
    pub near_limit: bool,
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
        for (key, v) in [
            ("limit_margin", cfg.limit_margin),
            ("limit_stiffness", cfg.limit_stiffness),
            ("limit_damping", cfg.limit_damping),
            ("velocity_damping", cfg.velocity_damping),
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

    /// The last command sent.
    pub fn last(&self) -> &[f64; N] {
        &self.last
    }

    /// The command to send for the desired torque `tau` at state `q`, `dq`.
    pub fn step(&mut self, q: &[f64; N], dq: &[f64; N], tau: &[f64; N]) -> ([f64; N], SafetyStatus) {
        let c = &self.cfg;
        let mut status = SafetyStatus::default();
        let finite = |v: &[f64; N]| v.iter().all(|x| x.is_finite());
        let mut cmd = [0.0; N];
        if finite(q) && finite(dq) && finite(tau) {
            for i in 0..N {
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
                let v_ok = c.velocity_share * c.dq_max[i];
                if dq[i].abs() > v_ok {
                    t -= c.velocity_damping * (dq[i] - v_ok.copysign(dq[i]));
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
        for ((t, last), max) in cmd.iter_mut().zip(&self.last).zip(&c.tau_max) {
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
        self.last = cmd;
        (cmd, status)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const READY: [f64; N] = [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785];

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
            let (cmd, status) = s.step(&READY, &[0.0; N], &step);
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
            (cmd, status) = s.step(&q, &dq, &[0.0; N]);
        }
        let want = -(cfg.limit_stiffness * 0.08 + cfg.limit_damping * 0.5);
        assert!(status.near_limit);
        assert!((cmd[3] - want).abs() < 1e-9, "{} vs {want}", cmd[3]);
        assert!(cmd.iter().enumerate().all(|(i, t)| i == 3 || *t == 0.0));
        // Above the velocity share, the excess is damped.
        let mut dq = [0.0; N];
        dq[5] = -2.5;
        for _ in 0..100 {
            (cmd, _) = s.step(&READY, &dq, &[0.0; N]);
        }
        assert!(
            (cmd[5] - cfg.velocity_damping * (2.5 - 0.8 * 2.61)).abs() < 1e-9,
            "{}",
            cmd[5]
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
    }
}
