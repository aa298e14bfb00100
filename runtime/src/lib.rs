//! moca-runtime: what moves data and keeps time between moca's nodes.
//!
//! - [`msg`]: the message mechanism (header, the `Message` contract) and the runtime's own
//!   messages;
//! - [`port`]: typed topic descriptors and the port traits, whatever the transport;
//! - [`topic`]: the ports over iceoryx2 shared memory, between processes;
//! - [`memory`]: the ports in memory, for the lockstep executor;
//! - [`clock`]: CLOCK_MONOTONIC and a virtual clock for lockstep runs;
//! - [`periodic`]: the absolute-deadline loop with its overrun policy, and device pacing;
//! - [`stats`]: per-loop hdrhistogram statistics and the exit table;
//! - [`process`]: one loop on its own real-time thread, statistics published;
//! - [`rt`]: SCHED_FIFO, pinning, memory locking, stack pre-faulting;
//! - [`signals`]: SIGINT/SIGTERM as a stop flag;
//! - [`slot`]: a lock-free latest-value slot between two threads of one process;
//! - [`supervisor`]: starts, watches, stops and restarts processes;
//! - [`home`]: moca's own directory of this user's, for its locks and the bus's files;
//! - [`instance`]: one run per instance, the supervisor holding its lock;
//! - [`check`]: `moca check-rt`.
#![warn(missing_docs)]

pub mod check;
pub mod clock;
pub mod home;
pub mod instance;
pub mod memory;
pub mod msg;
pub mod periodic;
pub mod port;
pub mod process;
pub mod rt;
pub mod signals;
pub mod slot;
pub mod stats;
pub mod supervisor;
pub mod topic;
