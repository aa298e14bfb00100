//! The `moca` package's library: the graph of nodes the binary runs and what the binary's
//! subcommands, the end-to-end tests and the benches share:
//!
//! - [`config`]: `config/moca.toml` and `moca up`'s process list;
//! - [`graph`]: the one description of the nodes (rates, phases, pacing) and their topics;
//! - [`nodes`]: each node (its task, typed input and output, step) and its edge (ports and
//!   devices);
//! - [`exec`]: the two executors, lockstep and processes, and the run's recorder;
//! - [`readers`]: every reader of outside input as a function of bytes, for the fuzzers.
#![warn(missing_docs)]

pub mod config;
pub mod exec;
pub mod graph;
pub mod nodes;
pub mod readers;
