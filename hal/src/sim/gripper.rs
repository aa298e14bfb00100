//! The simulated hand and the end-effector button. The hand closes and opens in configured
//! times; whether it closed on something is the world's call (the toolbox within reach of
//! the fingers when they shut).

use crate::devices::{Button, GripState, Gripper, HalError};
use serde::Deserialize;

/// The hand's parameters (`[gripper]` of a scenario).
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SimGripperConfig {
    /// Time to close (s).
    pub close_time: f64,
    /// Time to open (s).
    pub open_time: f64,
    /// The object is grasped if its grasp point is this close to the TCP when the hand shuts (m).
    pub grasp_tolerance: f64,
}

impl Default for SimGripperConfig {
    /// About the SoftHand's closing time; the tolerance is generous as an adaptive hand's is.
    /// Assumptions.
    fn default() -> Self {
        Self {
            close_time: 1.0,
            open_time: 1.0,
            grasp_tolerance: 0.08,
        }
    }
}

/// The simulated hand.
#[derive(Debug, Clone)]
pub struct SimGripper {
    cfg: SimGripperConfig,
    state: GripState,
    remaining: f64,
}

impl SimGripper {
    /// Open.
    pub fn new(cfg: SimGripperConfig) -> Self {
        Self {
            cfg,
            state: GripState::Open,
            remaining: 0.0,
        }
    }

    /// The parameters.
    pub fn config(&self) -> &SimGripperConfig {
        &self.cfg
    }

    /// Advances by `dt`; `object_in_reach` says whether closing now would grasp something.
    /// Returns the state after the step.
    pub fn step(&mut self, dt: f64, object_in_reach: bool) -> GripState {
        match self.state {
            GripState::Closing | GripState::Opening => {
                self.remaining -= dt;
                if self.remaining <= 0.0 {
                    self.state = match self.state {
                        GripState::Closing if object_in_reach => GripState::Holding,
                        GripState::Closing => GripState::ClosedEmpty,
                        _ => GripState::Open,
                    };
                }
            }
            _ => {}
        }
        self.state
    }
}

impl Gripper for SimGripper {
    fn close(&mut self) -> Result<(), HalError> {
        if matches!(self.state, GripState::Open | GripState::Opening) {
            self.state = GripState::Closing;
            self.remaining = self.cfg.close_time;
        }
        Ok(())
    }

    fn open(&mut self) -> Result<(), HalError> {
        if !matches!(self.state, GripState::Open | GripState::Opening) {
            self.state = GripState::Opening;
            self.remaining = self.cfg.open_time;
        }
        Ok(())
    }

    fn state(&mut self) -> Result<GripState, HalError> {
        Ok(self.state)
    }
}

/// The simulated button: the world's partner presses it.
#[derive(Debug, Clone, Default)]
pub struct SimButton {
    /// Pressed now.
    pub pressed: bool,
}

impl Button for SimButton {
    fn pressed(&mut self) -> Result<bool, HalError> {
        Ok(self.pressed)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn closes_in_its_time_and_holds_what_is_in_reach() {
        let mut g = SimGripper::new(SimGripperConfig::default());
        g.close().unwrap();
        let mut t = 0.0f64;
        while g.step(1e-3, true) == GripState::Closing {
            t += 1e-3;
        }
        assert!((t - 1.0).abs() < 2e-3, "{t}");
        assert_eq!(g.state().unwrap(), GripState::Holding);
        g.open().unwrap();
        for _ in 0..1001 {
            g.step(1e-3, false);
        }
        assert_eq!(g.state().unwrap(), GripState::Open);
        g.close().unwrap();
        for _ in 0..1001 {
            g.step(1e-3, false);
        }
        assert_eq!(g.state().unwrap(), GripState::ClosedEmpty);
    }
}
