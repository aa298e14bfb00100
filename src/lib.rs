//! The `moca` package's library: what the binary's subcommands, the end-to-end tests and the
//! benches share: the configs, the arm and base cycles, the lockstep runner and the run's report.
#![warn(missing_docs)]

pub mod arm;
pub mod base;
pub mod config;
pub mod followme;
pub mod lockstep;
pub mod mcap_log;
pub mod node;
pub mod planner;
pub mod run_record;
pub mod run_report;
pub mod sim;
pub mod svg;
pub mod topics;
pub mod vision;
pub mod wire;
