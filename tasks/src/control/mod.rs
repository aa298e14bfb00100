//! The 1 kHz control laws of the paper's section II: the arm's Cartesian impedance with a
//! two-level priority null space (eqs. 2-5), the base admittance (6-7), the weighted
//! whole-body impedance (8-14), the torque safety every arm command passes, and the
//! external-wrench estimate.

pub mod admittance;
pub mod arm;
pub mod base;
pub mod dense;
pub mod filter;
pub mod impedance;
pub mod safety;
pub mod weighted;
pub mod wrench;
