//! The manipulation primitive's trajectories, in the base frame: from where the hand took the
//! object up, past the side of the base, over the carriage and down onto it; and back the same
//! way to the start posture.

use super::PrimitiveConfig;
use crate::planning::goal::Pose6;
use crate::planning::spline::{spline, Boundary};
use crate::planning::trajectory::Trajectory;

/// The placement from `from` (the hand's pose in the base frame) onto the carriage at
/// `carriage` (x, y, z of its surface in the base frame), starting at `now` (s); `None` when
/// the spline cannot be built (non-finite waypoints).
pub fn place_trajectory(cfg: &PrimitiveConfig, from: &Pose6, carriage: &[f64; 3], now: f64) -> Option<Trajectory> {
    let mut up = *from;
    up[2] += cfg.lift;
    let mut side = up;
    side[0] = cfg.side[0];
    side[1] = cfg.side[1];
    let mut over = side;
    over[0] = carriage[0];
    over[1] = carriage[1];
    let mut down = over;
    down[2] = carriage[2] + cfg.release_height;
    through(cfg, &[*from, up, side, over, down], now)
}

/// Back from `from` (above the carriage) to `to` (the start posture), the same way.
pub fn return_trajectory(cfg: &PrimitiveConfig, from: &Pose6, to: &Pose6, now: f64) -> Option<Trajectory> {
    let mut up = *from;
    up[2] = to[2] + cfg.lift;
    let mut side = up;
    side[0] = cfg.side[0];
    side[1] = cfg.side[1];
    let mut above = *to;
    above[2] += cfg.lift;
    through(cfg, &[*from, up, side, above, *to], now)
}

fn through(cfg: &PrimitiveConfig, waypoints: &[Pose6; 5], now: f64) -> Option<Trajectory> {
    let mut t = Trajectory::default();
    spline(&cfg.times, waypoints, &Boundary::default(), &mut t).ok()?;
    t.start_time = now;
    Some(t)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_placement_passes_its_waypoints_at_their_times_and_ends_above_the_carriage() {
        let cfg = PrimitiveConfig::default();
        let from = [0.6, 0.0, 0.5, 3.1, 0.0, 0.0];
        let carriage = [-0.15, 0.0, 0.45];
        let t = place_trajectory(&cfg, &from, &carriage, 10.0).unwrap();
        let at = |s: f64| t.sample(10.0 + s).unwrap();
        let close = |a: [f64; 6], b: [f64; 3]| (0..3).all(|k| (a[k] - b[k]).abs() < 1e-9);
        assert!(close(at(0.0).position, [0.6, 0.0, 0.5]));
        assert!(close(at(2.0).position, [0.6, 0.0, 0.75]));
        assert!(close(at(4.5).position, [0.1, 0.45, 0.75]));
        assert!(close(at(7.0).position, [-0.15, 0.0, 0.75]));
        let end = at(9.5);
        assert!(close(end.position, [-0.15, 0.0, 0.57]) && end.finished);
        let back = return_trajectory(&cfg, &end.position, &from, 20.0).unwrap();
        let last = back.sample(29.5).unwrap();
        assert!(close(last.position, [0.6, 0.0, 0.5]) && last.finished);
        assert!(place_trajectory(&cfg, &[f64::NAN; 6], &carriage, 0.0).is_none());
    }
}
