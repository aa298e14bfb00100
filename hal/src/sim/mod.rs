//! The simulated world (its plants and sensors, its people, its truth) and the sim backends of
//! the robot's devices, which reach it over the runtime's bus.
//!
//! - [`world`]: the scenario and the world the world node steps;
//! - [`arm`], [`base`], [`gripper`], [`camera`], [`laser`]: the plants and sensor models in it;
//! - [`link`]: the topics between the world and the backends;
//! - [`backend`]: the `sim` backend of each device.

pub mod arm;
pub mod backend;
pub mod base;
pub mod camera;
pub mod geometry;
pub mod gripper;
pub mod laser;
pub mod link;
/// The seeded randomness of the sim's noise (shared with the tasks that sample).
pub mod rng {
    pub use moca_model::rng::Rng;
}
pub mod world;

/// The 1 kHz clock a plant served on its own is stepped by: absolute deadlines on
/// CLOCK_MONOTONIC, late deadlines skipped (a stalled host does not make the plant rush).
pub fn millisecond_pacer(name: &str) -> moca_runtime::periodic::Pacer<moca_runtime::clock::MonotonicClock> {
    use moca_runtime::periodic::{OverrunPolicy, Pacer, PeriodicLoop};
    match PeriodicLoop::new(
        name,
        moca_runtime::clock::MonotonicClock,
        1_000_000,
        OverrunPolicy::SkipMissed,
    ) {
        Ok(l) => Pacer::new(l),
        Err(_) => unreachable!("a 1 ms period is not zero"),
    }
}
