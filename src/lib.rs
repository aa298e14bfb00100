//! The `moca` package's library: what the binary's subcommands, the end-to-end tests and the
//! benches share: the configs and the lockstep runner.
#![warn(missing_docs)]

pub mod config;
pub mod lockstep;
pub mod wire;
