//! The protective separation distance of ISO/TS 15066's speed and separation monitoring:
//! `S_p = S_h + S_r + S_s + C + Z_d + Z_r`, the distance the robot must keep from a person so
//! that it can stop before they meet, at the speeds of both now. The person walks on at their
//! speed toward the robot while the robot reacts and stops (`S_h = v_h (T_r + T_s)`); the robot
//! goes on at its speed toward them while it reacts (`S_r = v_r T_r`), then brakes at its
//! deceleration limit (`S_s = v_r^2 / 2a`, in `T_s = v_r / a`); `C` is the intrusion distance
//! (what of a person reaches ahead of where they are sensed: a hand, a stride), `Z_d` and `Z_r`
//! the uncertainties of the person's and the robot's positions. The person's speed is ISO's
//! 1.6 m/s unless the tracked speed is used.

use serde::Deserialize;

/// How the follow-me goal's distance from the partner is chosen (`[followme] separation`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum SeparationMode {
    /// The paper's fixed `delta_safety`.
    #[default]
    Fixed,
    /// ISO/TS 15066's protective separation distance, computed every cycle.
    #[serde(rename = "iso_ts_15066")]
    IsoTs15066,
}

/// The parameters of the protective separation distance (`[followme.iso_ts_15066]`).
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SeparationConfig {
    /// The person's speed toward the robot (m/s): ISO/TS 15066's 1.6 for a walking person.
    pub human_speed: f64,
    /// Use the tracked speed toward the robot instead, where the tracker has one (never less
    /// than `min_human_speed`).
    pub tracked_speed: bool,
    /// The least speed a tracked person is taken to approach at (m/s): a person standing
    /// still can start walking within the robot's reaction.
    pub min_human_speed: f64,
    /// The robot's reaction time (s): from the person's position sensed to the brakes
    /// applied (the camera's frame, the vision's and the planner's periods, the loops').
    pub reaction_time: f64,
    /// The base's deceleration when it stops (m/s^2).
    pub deceleration: f64,
    /// The intrusion distance C (m).
    pub intrusion: f64,
    /// The robot's position uncertainty Z_r when no localization estimates it (m): the
    /// odometry alone drifts without bound, so this is a choice, not a measure.
    pub odometry_uncertainty: f64,
}

impl Default for SeparationConfig {
    /// ISO/TS 15066's walking speed; a reaction of 0.25 s (a 25 Hz camera frame, the 10 Hz
    /// estimate, the 10 Hz replan and the 1 kHz loops); the Summit's 3 m/s^2 (REFERENCE.md);
    /// an intrusion of 0.2 m (a forearm reaching ahead of the body's axis the camera tracks).
    fn default() -> Self {
        Self {
            human_speed: 1.6,
            tracked_speed: false,
            min_human_speed: 0.3,
            reaction_time: 0.25,
            deceleration: 3.0,
            intrusion: 0.2,
            odometry_uncertainty: 0.1,
        }
    }
}

/// The terms of a protective separation distance (m).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ProtectiveSeparation {
    /// The person's motion while the robot reacts and stops.
    pub human_motion: f64,
    /// The robot's motion while it reacts.
    pub robot_reaction: f64,
    /// The robot's stopping distance.
    pub robot_stopping: f64,
    /// The intrusion distance.
    pub intrusion: f64,
    /// The person's position uncertainty.
    pub human_uncertainty: f64,
    /// The robot's position uncertainty.
    pub robot_uncertainty: f64,
}

impl ProtectiveSeparation {
    /// `S_p`, the sum of the terms (m).
    pub fn total(&self) -> f64 {
        self.human_motion
            + self.robot_reaction
            + self.robot_stopping
            + self.intrusion
            + self.human_uncertainty
            + self.robot_uncertainty
    }
}

/// A separation parameter out of its range.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("followme.{key}: {reason}")]
pub struct SeparationConfigError {
    /// The key (within `[followme]`).
    pub key: &'static str,
    /// What it must be.
    pub reason: &'static str,
}

impl SeparationConfig {
    /// Checks every key's range; the error names the key.
    pub fn validate(&self) -> Result<(), SeparationConfigError> {
        let check = |key, v: f64, ok: bool| {
            if v.is_finite() && ok {
                Ok(())
            } else {
                Err(SeparationConfigError {
                    key,
                    reason: "must be a finite number in range (speeds, times and distances >= 0, deceleration > 0)",
                })
            }
        };
        check("iso_ts_15066.human_speed", self.human_speed, self.human_speed >= 0.0)?;
        check(
            "iso_ts_15066.min_human_speed",
            self.min_human_speed,
            self.min_human_speed >= 0.0,
        )?;
        check(
            "iso_ts_15066.reaction_time",
            self.reaction_time,
            self.reaction_time >= 0.0,
        )?;
        check("iso_ts_15066.deceleration", self.deceleration, self.deceleration > 0.0)?;
        check("iso_ts_15066.intrusion", self.intrusion, self.intrusion >= 0.0)?;
        check(
            "iso_ts_15066.odometry_uncertainty",
            self.odometry_uncertainty,
            self.odometry_uncertainty >= 0.0,
        )
    }

    /// The person's speed toward the robot: ISO's, or the tracked speed (at least the floor)
    /// when asked for and known.
    fn person_speed(&self, tracked: Option<f64>) -> f64 {
        match tracked.filter(|v| self.tracked_speed && v.is_finite()) {
            Some(v) => v.max(self.min_human_speed),
            None => self.human_speed,
        }
    }

    /// The fastest the robot may approach a person `separation` away (m/s) with `S_p` still
    /// within it: the root of `S_p(v) = separation` (with the person's speed as
    /// [`Self::protective`] takes it), 0 when even a robot at rest is too close or the
    /// separation is unknown.
    pub fn approach_limit(
        &self,
        tracked: Option<f64>,
        separation: f64,
        human_uncertainty: f64,
        robot_uncertainty: f64,
    ) -> f64 {
        let at_rest = self.protective(tracked, 0.0, human_uncertainty, robot_uncertainty);
        let v_h = self.person_speed(tracked);
        let slack = separation - at_rest.total();
        if slack.is_nan() || slack <= 0.0 {
            return 0.0;
        }
        // v^2 / 2a + v (v_h / a + T_r) = slack.
        let (a, b) = (0.5 / self.deceleration, v_h / self.deceleration + self.reaction_time);
        (2.0 * slack) / (b + (b * b + 4.0 * a * slack).sqrt())
    }

    /// The protective separation for a person approaching at `tracked` (their tracked speed
    /// toward the robot, m/s, when known) and a robot approaching them at `robot_speed` (m/s;
    /// negative when moving away, which counts as 0), with the position uncertainties
    /// `human_uncertainty` and `robot_uncertainty` (m). Unknown input counts as the worst: a
    /// non-finite tracked speed as ISO's, a NaN robot speed or uncertainty as unbounded.
    pub fn protective(
        &self,
        tracked: Option<f64>,
        robot_speed: f64,
        human_uncertainty: f64,
        robot_uncertainty: f64,
    ) -> ProtectiveSeparation {
        let v_h = self.person_speed(tracked);
        let v_r = if robot_speed.is_nan() {
            f64::INFINITY
        } else {
            robot_speed.max(0.0)
        };
        let t_s = v_r / self.deceleration;
        let positive = |v: f64| if v.is_nan() { f64::INFINITY } else { v.max(0.0) };
        ProtectiveSeparation {
            human_motion: v_h * (self.reaction_time + t_s),
            robot_reaction: v_r * self.reaction_time,
            robot_stopping: v_r * v_r / (2.0 * self.deceleration),
            intrusion: self.intrusion,
            human_uncertainty: positive(human_uncertainty),
            robot_uncertainty: positive(robot_uncertainty),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Against a simulation of the approach the distance is meant for: a person walks at a
    /// constant speed toward a robot that comes on at its speed, reacts after the reaction
    /// time and brakes at its deceleration. Started S_p apart less the margins (C, Z_d, Z_r),
    /// they are just touching when the robot has stopped: S_p is the least safe start.
    #[test]
    fn started_s_p_apart_the_robot_stops_just_as_they_meet() {
        let cfg = SeparationConfig::default();
        for (v_h, v_r) in [(1.6, 0.0), (1.6, 0.5), (1.0, 1.2), (0.3, 0.8)] {
            let s = SeparationConfig {
                human_speed: v_h,
                ..cfg
            }
            .protective(None, v_r, 0.1, 0.05);
            let margins = s.intrusion + s.human_uncertainty + s.robot_uncertainty;
            let mut gap = s.total() - margins;
            let (mut t, mut v, dt) = (0.0, v_r, 1e-5);
            while v > 0.0 || t < cfg.reaction_time {
                if t >= cfg.reaction_time {
                    v = (v - cfg.deceleration * dt).max(0.0);
                }
                gap -= (v_h + v) * dt;
                t += dt;
            }
            assert!(gap.abs() < 1e-3, "v_h {v_h}, v_r {v_r}: {gap} m left");
        }
    }

    #[test]
    fn at_the_approach_limit_the_protective_separation_is_the_separation() {
        for cfg in [
            SeparationConfig::default(),
            SeparationConfig {
                tracked_speed: true,
                ..SeparationConfig::default()
            },
            SeparationConfig {
                reaction_time: 0.0,
                ..SeparationConfig::default()
            },
        ] {
            for (tracked, d) in [(None, 1.2), (Some(0.8), 2.5), (Some(0.1), 0.9), (None, 4.0)] {
                let v = cfg.approach_limit(tracked, d, 0.08, 0.03);
                let s = cfg.protective(tracked, v, 0.08, 0.03).total();
                assert!(
                    v > 0.0 && (s - d).abs() < 1e-9,
                    "{tracked:?} at {d} m: {v} m/s gives S_p {s}"
                );
            }
            // Closer than S_p at rest, or not known: no approach.
            let rest = cfg.protective(None, 0.0, 0.08, 0.03).total();
            assert_eq!(cfg.approach_limit(None, rest - 0.01, 0.08, 0.03), 0.0);
            assert_eq!(cfg.approach_limit(None, f64::NAN, 0.08, 0.03), 0.0);
            assert_eq!(cfg.approach_limit(None, 2.0, f64::NAN, 0.03), 0.0);
        }
    }

    #[test]
    fn the_tracked_speed_is_used_only_when_asked_and_never_below_its_floor() {
        let iso = SeparationConfig::default();
        let tracked = SeparationConfig {
            tracked_speed: true,
            ..iso
        };
        let at = |c: &SeparationConfig, v| c.protective(v, 0.0, 0.0, 0.0).human_motion;
        assert_eq!(at(&iso, Some(0.5)), 1.6 * 0.25);
        assert_eq!(at(&tracked, Some(0.5)), 0.5 * 0.25);
        assert_eq!(at(&tracked, Some(0.0)), 0.3 * 0.25);
        assert_eq!(at(&tracked, None), 1.6 * 0.25);
        assert_eq!(at(&tracked, Some(f64::NAN)), 1.6 * 0.25);
        // Moving away counts as still; an unknown uncertainty or robot speed as unbounded.
        let s = iso.protective(None, -1.0, f64::NAN, 0.02);
        assert_eq!((s.robot_reaction, s.robot_stopping), (0.0, 0.0));
        assert!(s.total().is_infinite());
        assert!(iso.protective(None, f64::NAN, 0.0, 0.0).total().is_infinite());
        assert!(SeparationConfig {
            deceleration: 0.0,
            ..iso
        }
        .validate()
        .is_err_and(|e| e.to_string().contains("deceleration")));
    }
}
