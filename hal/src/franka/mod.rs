//! The Panda over its own network protocol, the Franka Control Interface of libfranka 0.9:
//! the wire format ([`protocol`], on [`wire`]'s packed encoding), the robot's side
//! ([`server`]: the virtual Panda, with its hand in [`hand`]) and the HAL's client
//! ([`client`]: the `franka` arm backend).

pub mod client;
pub mod hand;
pub mod protocol;
pub mod server;
pub mod wire;

use moca_model::Model;
use protocol::DOF;

/// The arm's joint limits, as the robot enforces them.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointLimits {
    /// Lower position limits (rad).
    pub q_min: [f64; DOF],
    /// Upper position limits (rad).
    pub q_max: [f64; DOF],
    /// Velocity limits (rad/s).
    pub dq_max: [f64; DOF],
    /// Torque limits (Nm).
    pub tau_max: [f64; DOF],
    /// Torque rate limit (Nm/s), the same on every joint.
    pub dtau_max: f64,
}

impl JointLimits {
    /// The limits of the first seven joints of `model` (its URDF's `<limit>`s) with the Panda's
    /// 1000 Nm/s torque rate; `None` if the model has fewer joints or a limit is not finite.
    pub fn of_model(model: &Model) -> Option<Self> {
        let joints = model.joints.get(1..=DOF)?;
        let mut l = JointLimits {
            q_min: [0.0; DOF],
            q_max: [0.0; DOF],
            dq_max: [0.0; DOF],
            tau_max: [0.0; DOF],
            dtau_max: 1000.0,
        };
        for (i, j) in joints.iter().enumerate() {
            l.q_min[i] = j.position_limits.0;
            l.q_max[i] = j.position_limits.1;
            l.dq_max[i] = j.velocity_limit;
            l.tau_max[i] = j.effort_limit;
        }
        let all = [l.q_min, l.q_max, l.dq_max, l.tau_max];
        all.iter().flatten().all(|v| v.is_finite()).then_some(l)
    }
}

/// Waits up to `timeout_ns` for `fd` to be readable (`ppoll`, nanosecond timeout); false on
/// timeout or error.
pub fn ppoll_readable(fd: std::os::fd::RawFd, timeout_ns: u64) -> bool {
    let mut pfd = libc::pollfd {
        fd,
        events: libc::POLLIN,
        revents: 0,
    };
    let ts = libc::timespec {
        tv_sec: (timeout_ns / 1_000_000_000) as libc::time_t,
        tv_nsec: (timeout_ns % 1_000_000_000) as libc::c_long,
    };
    // SAFETY: one valid pollfd, a valid timespec, no signal mask.
    let rc = unsafe { libc::ppoll(&mut pfd, 1, &ts, std::ptr::null()) };
    rc > 0 && pfd.revents & libc::POLLIN != 0
}
