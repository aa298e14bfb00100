//! moca-runtime: what moves data and keeps time between moca's processes.
//!
//! - [`msg`]: the fixed-size messages and their header;
//! - [`topic`]: typed iceoryx2 ports (latest value, queued, events) and dead-node clean-up;
//! - [`clock`]: CLOCK_MONOTONIC and a virtual clock for lockstep runs;
//! - [`periodic`]: the absolute-deadline loop with its overrun policy;
//! - [`stats`]: per-loop hdrhistogram statistics and the exit table;
//! - [`process`]: one periodic task on its own real-time thread, statistics published;
//! - [`rt`]: SCHED_FIFO, pinning, memory locking, stack pre-faulting;
//! - [`signals`]: SIGINT/SIGTERM as a stop flag;
//! - [`supervisor`]: starts, watches, stops and restarts processes;
//! - [`check`]: `moca check-rt`.
#![warn(missing_docs)]

pub mod check;
pub mod clock;
pub mod msg;
pub mod periodic;
pub mod process;
pub mod rt;
pub mod signals;
pub mod stats;
pub mod supervisor;
pub mod topic;
