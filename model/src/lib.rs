//! moca-model: the robot model, Pinocchio-style. An immutable [`Model`] built from a URDF, a
//! preallocated [`Data`] workspace per thread, and the algorithms as functions of both; and
//! the seeded randomness ([`rng`]) the simulated world and the sampling tasks share.
#![warn(missing_docs)]

pub mod algorithms;
pub mod config;
pub mod friction;
pub mod model;
pub mod rng;
pub mod spatial;
pub mod terms;
pub mod values;

pub use algorithms::Data;
pub use model::{MobileBase, Model, ModelError};
