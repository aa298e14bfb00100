//! moca-report: what a run records and reports, whichever executor ran it.
//!
//! - [`record`]: the observer that turns what the robot and the world showed into the
//!   recording's rows, the plots' trace and the report's figures;
//! - [`mcap`]: the recording as MCAP, one topic per group of signals (Foxglove opens it);
//! - [`document`]: the run directory's `report.md`, its checks of the paper's experiment and
//!   its plots (`paths.svg`, `signals.svg`);
//! - [`svg`]: the small SVG writer the plots are drawn with.
#![warn(missing_docs)]

pub mod document;
pub mod foxglove;
pub mod mcap;
pub mod record;
pub mod svg;
