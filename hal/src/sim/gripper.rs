//! The hand's plant in the sim world. It closes and opens in configured times; whether it closed on something is the world's call (the toolbox within reach of
//! the fingers when they shut).

use crate::devices::GripState;
use serde::Deserialize;

/// The hand's parameters (`[gripper]` of a scenario).
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GripperPlantConfig {
    /// Time to close (s).
    pub close_time: f64,
    /// Time to open (s).
    pub open_time: f64,
    /// The object is grasped if its grasp point is this close to the TCP when the hand shuts (m).
    pub grasp_tolerance: f64,
}

impl Default for GripperPlantConfig {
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
pub struct GripperPlant {
    cfg: GripperPlantConfig,
    state: GripState,
    remaining: f64,
}

impl GripperPlant {
    /// Open.
    pub fn new(cfg: GripperPlantConfig) -> Self {
        Self {
            cfg,
            state: GripState::Open,
            remaining: 0.0,
        }
    }

    /// The parameters.
    pub fn config(&self) -> &GripperPlantConfig {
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

impl GripperPlant {
    /// Starts closing (an open or opening hand).
    pub fn close(&mut self) {
        if matches!(self.state, GripState::Open | GripState::Opening) {
            self.state = GripState::Closing;
            self.remaining = self.cfg.close_time;
        }
    }

    /// Starts opening (a closed or closing hand).
    pub fn open(&mut self) {
        if !matches!(self.state, GripState::Open | GripState::Opening) {
            self.state = GripState::Opening;
            self.remaining = self.cfg.open_time;
        }
    }

    /// Its state now.
    pub fn state(&self) -> GripState {
        self.state
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn closes_in_its_time_and_holds_what_is_in_reach() {
        let mut g = GripperPlant::new(GripperPlantConfig::default());
        g.close();
        let mut t = 0.0f64;
        while g.step(1e-3, true) == GripState::Closing {
            t += 1e-3;
        }
        assert!((t - 1.0).abs() < 2e-3, "{t}");
        assert_eq!(g.state(), GripState::Holding);
        g.open();
        for _ in 0..1001 {
            g.step(1e-3, false);
        }
        assert_eq!(g.state(), GripState::Open);
        g.close();
        for _ in 0..1001 {
            g.step(1e-3, false);
        }
        assert_eq!(g.state(), GripState::ClosedEmpty);
    }
}
