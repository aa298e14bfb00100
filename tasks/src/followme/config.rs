//! The follow-me task's parameters (`[followme]`): Table I's thresholds and weights, and the
//! parameters of what drives the machine (the goal's facing, the search for a lost partner,
//! the manipulation primitive's waypoints).

use super::separation::{SeparationConfig, SeparationMode};
use serde::Deserialize;

/// The machine's parameters (`[followme]`); defaults are Table I.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FollowMeConfig {
    /// Human interaction zone (m).
    pub delta_human: f64,
    /// Safety distance: the goal's distance from the partner (m).
    pub delta_safety: f64,
    /// Update-goal distance (m).
    pub delta_goal: f64,
    /// Contact force threshold during placement (N).
    pub f_th: f64,
    /// Base weight for whole-body manipulation.
    pub eta_base_manipulation: f64,
    /// Base weight for whole-body locomotion.
    pub eta_base_locomotion: f64,
    /// Arm weight.
    pub eta_arm: f64,
    /// The robot is still when the hand is slower than this (m/s) ...
    pub still_hand_speed: f64,
    /// ... and the base slower than this (m/s, rad/s).
    pub still_base_speed: f64,
    /// In visual guidance, the partner must be missing for this many steps (100 Hz) in a row
    /// before the robot stops: a detector's dropped frame is not a loss.
    pub loss_debounce_steps: u32,
    /// Not in the paper: a partner who has stood within `settle_radius` (m) for
    /// `settle_steps` steps gets a goal even if they moved less than `delta_goal` since the
    /// last one, when they are more than `settle_goal_change` (m) from where that goal was
    /// computed. With the paper's rule alone a partner who stops just short of `delta_goal`
    /// past the last goal leaves the robot up to `delta_goal + delta_safety` away.
    pub settle_radius: f64,
    /// See `settle_radius`.
    pub settle_steps: u32,
    /// See `settle_radius`.
    pub settle_goal_change: f64,
    /// A partner the camera has not seen for `arrival_unseen` in visual guidance, last placed
    /// closer than this to the end effector (m, on the floor), has been reached (and haptic
    /// guidance entered from following gives way to visual again only once they are seen
    /// farther than this: a worker standing where the robot came to rest, at the camera's
    /// near edge, is not walking off): the goal's
    /// tolerance, delta_safety + 0.3 m (the experiment's bound at the end), where the camera
    /// may no longer see them (it loses a standing worker's neck within about 1 m and sees no
    /// one within 0.6 m of itself). Farther off, the robot follows them on the laser's track,
    /// and searches when that is lost too.
    pub arrival_range: f64,
    /// The interaction zone is entered when the partner is in it or will be within this time
    /// (s) at their tracked speed: the vision's delay (a frame, the estimate's period) and the
    /// tracker's lag behind a worker who starts to walk (about 0.2 s) would otherwise let them
    /// walk 0.1-0.15 m into it before the robot gives them the hand.
    pub zone_lookahead: f64,
    /// See `arrival_range` (s): longer than a frame or two the detector drops.
    pub arrival_unseen: f64,
    /// How long a search for a lost partner lasts before haptic guidance (s).
    pub search_timeout: f64,
    /// A lost partner is re-acquired among the people who appear within this distance (m) of
    /// the hand (the worker who stood at it and stepped back into the camera's view) or of
    /// where they were last seen (the worker the camera lost while following them).
    pub reacquire_radius: f64,
    /// How far from the partner the goal keeps, and whether the base slows for them: the
    /// paper's fixed `delta_safety`, or ISO/TS 15066's protective separation distance.
    pub separation: SeparationMode,
    /// The protective separation distance's parameters.
    pub iso_ts_15066: SeparationConfig,
    /// The manipulation primitive's waypoints.
    pub primitive: PrimitiveConfig,
}

/// The manipulation primitive's path in the base frame (`[followme.primitive]`): up from
/// where the hand took the object, over to the side of the base, over the carriage, down onto
/// it; and back the same way.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PrimitiveConfig {
    /// How far the hand lifts the object first (m).
    pub lift: f64,
    /// The waypoint beside the base it passes (x, y in the base frame, m).
    pub side: [f64; 2],
    /// How high above the carriage's surface the hand lets go (m).
    pub release_height: f64,
    /// When each of the five waypoints is reached, from the start (s, increasing from 0).
    pub times: [f64; 5],
}

impl Default for PrimitiveConfig {
    /// A 25 cm lift, past (0.1, 0.45) on the left of the base, the object let go 12 cm above
    /// the carriage, 9 s each way.
    fn default() -> Self {
        Self {
            lift: 0.25,
            side: [0.1, 0.45],
            release_height: 0.12,
            times: [0.0, 2.0, 4.5, 7.0, 9.0],
        }
    }
}

impl Default for FollowMeConfig {
    fn default() -> Self {
        Self {
            delta_human: 0.5,
            delta_safety: 0.7,
            delta_goal: 1.5,
            f_th: 7.0,
            eta_base_manipulation: 8f64.sqrt(),
            eta_base_locomotion: 1.0,
            eta_arm: 1.0,
            still_hand_speed: 0.02,
            still_base_speed: 0.02,
            loss_debounce_steps: 50,
            settle_radius: 0.1,
            settle_steps: 100,
            settle_goal_change: 0.3,
            reacquire_radius: 1.7,
            arrival_range: 1.0,
            zone_lookahead: 0.3,
            arrival_unseen: 0.3,
            search_timeout: 10.0,
            separation: SeparationMode::Fixed,
            iso_ts_15066: SeparationConfig::default(),
            primitive: PrimitiveConfig::default(),
        }
    }
}

/// A follow-me parameter out of its range.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("followme.{key}: {reason}")]
pub struct FollowMeConfigError {
    /// The key.
    pub key: &'static str,
    /// What it must be.
    pub reason: &'static str,
}

impl FollowMeConfig {
    /// Checks every range; the error names the key.
    pub fn validate(&self) -> Result<(), FollowMeConfigError> {
        let positive = |key, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(FollowMeConfigError {
                    key,
                    reason: "must be a finite number > 0",
                })
            }
        };
        positive("delta_human", self.delta_human)?;
        positive("delta_safety", self.delta_safety)?;
        positive("delta_goal", self.delta_goal)?;
        positive("f_th", self.f_th)?;
        positive("eta_base_manipulation", self.eta_base_manipulation)?;
        positive("eta_base_locomotion", self.eta_base_locomotion)?;
        positive("eta_arm", self.eta_arm)?;
        positive("still_hand_speed", self.still_hand_speed)?;
        positive("still_base_speed", self.still_base_speed)?;
        positive("settle_radius", self.settle_radius)?;
        positive("settle_goal_change", self.settle_goal_change)?;
        positive("reacquire_radius", self.reacquire_radius)?;
        positive("arrival_range", self.arrival_range)?;
        if !(self.zone_lookahead.is_finite() && (0.0..=2.0).contains(&self.zone_lookahead)) {
            return Err(FollowMeConfigError {
                key: "zone_lookahead",
                reason: "must be a finite number of seconds from 0 to 2",
            });
        }
        positive("arrival_unseen", self.arrival_unseen)?;
        positive("search_timeout", self.search_timeout)?;
        let p = &self.primitive;
        positive("primitive.lift", p.lift)?;
        positive("primitive.release_height", p.release_height)?;
        if !p.side.iter().all(|v| v.is_finite()) {
            return Err(FollowMeConfigError {
                key: "primitive.side",
                reason: "must be finite",
            });
        }
        if p.times[0] != 0.0 || !p.times.windows(2).all(|w| w[1] > w[0]) || !p.times[4].is_finite() {
            return Err(FollowMeConfigError {
                key: "primitive.times",
                reason: "must start at 0 and increase, finite",
            });
        }
        if self.delta_safety <= self.delta_human {
            return Err(FollowMeConfigError {
                key: "delta_safety",
                reason: "must exceed delta_human: the goal lies outside the interaction zone",
            });
        }
        self.iso_ts_15066.validate().map_err(|e| FollowMeConfigError {
            key: e.key,
            reason: e.reason,
        })?;
        if self.settle_steps == 0 {
            return Err(FollowMeConfigError {
                key: "settle_steps",
                reason: "must be at least 1",
            });
        }
        Ok(())
    }
}
