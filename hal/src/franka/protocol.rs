//! The Panda's network protocol as libfranka 0.9 speaks it (protocol version 5, robot system
//! version 4): the command channel on TCP port 1337 and the 1 kHz exchange of `RobotState`
//! (2373 bytes) and `RobotCommand` (370 bytes) over UDP. The layouts are those of the public
//! `libfranka-common` headers (`research_interface/robot/{service_types,rbk_types,error}.h`),
//! packed, little-endian.
//!
//! A TCP message is a [`Header`] (command, command id, total size) and the command's payload;
//! the robot answers with the same command and id. A `Move` is answered twice: `MotionStarted`
//! when the motion begins, then `Success` or the reason it ended.

use crate::franka::wire::{wire_enum, wire_struct, Reader, Wire, WireError, Writer};

/// The protocol version of libfranka 0.9.x, the Panda's last.
pub const VERSION: u16 = 5;
/// The robot's TCP port (fixed in the clients).
pub const COMMAND_PORT: u16 = 1337;
/// Joints.
pub const DOF: usize = 7;
/// Bytes of a TCP message header.
pub const HEADER_SIZE: usize = 12;
/// Entries of the error and reflex-reason arrays.
pub const ERROR_COUNT: usize = 41;

wire_enum! {
    /// The TCP commands.
    pub enum Command: u32 {
        /// Opens the session: version check and the client's UDP port.
        Connect = 0,
        /// Starts a motion.
        Move = 1,
        /// Stops the motion.
        StopMove = 2,
        /// A virtual wall's geometry.
        GetCartesianLimit = 3,
        /// Contact and collision thresholds.
        SetCollisionBehavior = 4,
        /// The internal joint impedance.
        SetJointImpedance = 5,
        /// The internal Cartesian impedance.
        SetCartesianImpedance = 6,
        /// Guiding-mode axes.
        SetGuidingMode = 7,
        /// The stiffness frame in the end-effector frame.
        SetEEToK = 8,
        /// The end effector in the nominal end-effector frame.
        SetNEToEE = 9,
        /// The payload.
        SetLoad = 10,
        /// The robot's filters (deprecated on the Panda; accepted).
        SetFilters = 11,
        /// Clears a reflex.
        AutomaticErrorRecovery = 12,
        /// Asks for the dynamics model library.
        LoadModelLibrary = 13,
    }
}

impl Command {
    /// Its name in libfranka's messages.
    pub fn name(self) -> &'static str {
        match self {
            Command::Connect => "Connect",
            Command::Move => "Move",
            Command::StopMove => "Stop Move",
            Command::GetCartesianLimit => "Get Cartesian Limit",
            Command::SetCollisionBehavior => "Set Collision Behavior",
            Command::SetJointImpedance => "Set Joint Impedance",
            Command::SetCartesianImpedance => "Set Cartesian Impedance",
            Command::SetGuidingMode => "Set Guiding Mode",
            Command::SetEEToK => "Set EE to K",
            Command::SetNEToEE => "Set NE to EE",
            Command::SetLoad => "Set Load",
            Command::SetFilters => "Set Filters",
            Command::AutomaticErrorRecovery => "Automatic Error Recovery",
            Command::LoadModelLibrary => "Load Model Library",
        }
    }
}

wire_struct! {
    /// Every TCP message starts with this; `size` counts the header too.
    pub struct Header {
        /// The command.
        pub command: Command,
        /// The client's id for it, echoed in the answer.
        pub command_id: u32,
        /// Bytes of the whole message.
        pub size: u32,
    }
}

wire_enum! {
    /// The controller a `Move` asks for.
    pub enum MoveControllerMode: u32 {
        /// The robot's joint impedance.
        JointImpedance = 0,
        /// The robot's Cartesian impedance.
        CartesianImpedance = 1,
        /// The client's torques.
        ExternalController = 2,
    }
}

wire_enum! {
    /// The motion generator a `Move` asks for.
    pub enum MoveMotionGeneratorMode: u32 {
        /// Joint positions.
        JointPosition = 0,
        /// Joint velocities (libfranka's torque-only control runs this one with zeros).
        JointVelocity = 1,
        /// Cartesian poses.
        CartesianPosition = 2,
        /// Cartesian velocities.
        CartesianVelocity = 3,
    }
}

wire_struct! {
    /// `Connect`'s request.
    pub struct ConnectRequest {
        /// The client's protocol version.
        pub version: u16,
        /// Where the client receives the robot's states.
        pub udp_port: u16,
    }
}

wire_struct! {
    /// `Connect`'s answer.
    pub struct ConnectResponse {
        /// [`status::connect`].
        pub status: u8,
        /// The robot's protocol version.
        pub version: u16,
    }
}

wire_struct! {
    /// `Move`'s request.
    pub struct MoveRequest {
        /// The controller.
        pub controller_mode: MoveControllerMode,
        /// The motion generator.
        pub motion_generator_mode: MoveMotionGeneratorMode,
        /// Largest path deviation: translation, rotation, elbow.
        pub maximum_path_deviation: [f64; 3],
        /// Largest goal-pose deviation: translation, rotation, elbow.
        pub maximum_goal_pose_deviation: [f64; 3],
    }
}

wire_struct! {
    /// `GetCartesianLimit`'s request.
    pub struct CartesianLimitRequest {
        /// The wall's id.
        pub id: i32,
    }
}

wire_struct! {
    /// `GetCartesianLimit`'s answer.
    pub struct CartesianLimitResponse {
        /// [`status::getter_setter`].
        pub status: u8,
        /// The wall's size (m).
        pub object_world_size: [f64; 3],
        /// Its frame, column-major.
        pub object_frame: [f64; 16],
        /// Whether it is active.
        pub object_activation: bool,
    }
}

wire_struct! {
    /// `SetCollisionBehavior`'s request: contact (lower) and collision (upper) thresholds,
    /// while accelerating and nominal.
    pub struct CollisionBehavior {
        /// Joint torques, accelerating, contact (Nm).
        pub lower_torque_thresholds_acceleration: [f64; 7],
        /// Joint torques, accelerating, collision (Nm).
        pub upper_torque_thresholds_acceleration: [f64; 7],
        /// Joint torques, nominal, contact (Nm).
        pub lower_torque_thresholds_nominal: [f64; 7],
        /// Joint torques, nominal, collision (Nm).
        pub upper_torque_thresholds_nominal: [f64; 7],
        /// Wrench, accelerating, contact.
        pub lower_force_thresholds_acceleration: [f64; 6],
        /// Wrench, accelerating, collision.
        pub upper_force_thresholds_acceleration: [f64; 6],
        /// Wrench, nominal, contact.
        pub lower_force_thresholds_nominal: [f64; 6],
        /// Wrench, nominal, collision.
        pub upper_force_thresholds_nominal: [f64; 6],
    }
}

wire_struct! {
    /// `SetGuidingMode`'s request.
    pub struct GuidingMode {
        /// Free axes x, y, z, roll, pitch, yaw.
        pub guiding_mode: [bool; 6],
        /// Free null space.
        pub nullspace: bool,
    }
}

wire_struct! {
    /// `SetLoad`'s request.
    pub struct Load {
        /// Mass (kg).
        pub m_load: f64,
        /// Centre of mass in the flange frame (m).
        pub f_x_cload: [f64; 3],
        /// Inertia about it, column-major (kg m^2).
        pub i_load: [f64; 9],
    }
}

wire_struct! {
    /// `SetFilters`'s request (Hz).
    pub struct Filters {
        /// Joint positions.
        pub joint_position: f64,
        /// Joint velocities.
        pub joint_velocity: f64,
        /// Cartesian positions.
        pub cartesian_position: f64,
        /// Cartesian velocities.
        pub cartesian_velocity: f64,
        /// Controller.
        pub controller: f64,
    }
}

wire_struct! {
    /// `LoadModelLibrary`'s request.
    pub struct ModelLibraryRequest {
        /// x64, x86, ARM, ARM64.
        pub architecture: u8,
        /// Linux, Windows.
        pub system: u8,
    }
}

/// The status codes of the answers (`uint8_t` enums, success 0).
pub mod status {
    /// `Connect`.
    pub mod connect {
        /// Connected.
        pub const SUCCESS: u8 = 0;
        /// Another protocol version.
        pub const INCOMPATIBLE_LIBRARY_VERSION: u8 = 1;
    }
    /// `Move`.
    pub mod moves {
        /// The motion ended as asked.
        pub const SUCCESS: u8 = 0;
        /// The motion began.
        pub const MOTION_STARTED: u8 = 1;
        /// Another motion replaced it.
        pub const PREEMPTED: u8 = 2;
        /// Not possible in the robot's mode.
        pub const COMMAND_NOT_POSSIBLE_REJECTED: u8 = 3;
        /// Singular start.
        pub const START_AT_SINGULAR_POSE_REJECTED: u8 = 4;
        /// Deviations out of range.
        pub const INVALID_ARGUMENT_REJECTED: u8 = 5;
        /// A reflex ended it.
        pub const REFLEX_ABORTED: u8 = 6;
        /// The user stop ended it.
        pub const EMERGENCY_ABORTED: u8 = 7;
        /// Invalid input.
        pub const INPUT_ERROR_ABORTED: u8 = 8;
        /// Aborted.
        pub const ABORTED: u8 = 9;
    }
    /// `StopMove`.
    pub mod stop_move {
        /// Stopped.
        pub const SUCCESS: u8 = 0;
        /// Nothing to stop in the robot's mode.
        pub const COMMAND_NOT_POSSIBLE_REJECTED: u8 = 1;
        /// The user stop.
        pub const EMERGENCY_ABORTED: u8 = 2;
        /// A reflex.
        pub const REFLEX_ABORTED: u8 = 3;
        /// Aborted.
        pub const ABORTED: u8 = 4;
    }
    /// The getters and setters (`SetCollisionBehavior` ... `SetFilters`, `GetCartesianLimit`).
    pub mod getter_setter {
        /// Done.
        pub const SUCCESS: u8 = 0;
        /// Not possible in the robot's mode (a motion running).
        pub const COMMAND_NOT_POSSIBLE_REJECTED: u8 = 1;
        /// An argument out of range.
        pub const INVALID_ARGUMENT_REJECTED: u8 = 2;
    }
    /// `AutomaticErrorRecovery`.
    pub mod recovery {
        /// Recovered.
        pub const SUCCESS: u8 = 0;
        /// Not possible in the robot's mode.
        pub const COMMAND_NOT_POSSIBLE_REJECTED: u8 = 1;
        /// The error needs the operator.
        pub const MANUAL_ERROR_RECOVERY_REQUIRED_REJECTED: u8 = 2;
        /// A reflex.
        pub const REFLEX_ABORTED: u8 = 3;
        /// The user stop.
        pub const EMERGENCY_ABORTED: u8 = 4;
        /// Aborted.
        pub const ABORTED: u8 = 5;
    }
    /// `LoadModelLibrary`.
    pub mod model_library {
        /// The library follows.
        pub const SUCCESS: u8 = 0;
        /// No library.
        pub const ERROR: u8 = 1;
    }
}

/// A request on the command channel.
#[allow(clippy::large_enum_variant)] // one per TCP message, held by value: no allocation
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Request {
    /// Opens the session.
    Connect(ConnectRequest),
    /// Starts a motion.
    Move(MoveRequest),
    /// Stops it.
    StopMove,
    /// A virtual wall.
    GetCartesianLimit(CartesianLimitRequest),
    /// Thresholds.
    SetCollisionBehavior(CollisionBehavior),
    /// Joint stiffness (Nm/rad).
    SetJointImpedance([f64; 7]),
    /// Cartesian stiffness.
    SetCartesianImpedance([f64; 6]),
    /// Guiding axes.
    SetGuidingMode(GuidingMode),
    /// `EE_T_K`, column-major.
    SetEEToK([f64; 16]),
    /// `NE_T_EE`, column-major.
    SetNEToEE([f64; 16]),
    /// Payload.
    SetLoad(Load),
    /// Filters.
    SetFilters(Filters),
    /// Clears a reflex.
    AutomaticErrorRecovery,
    /// The model library.
    LoadModelLibrary(ModelLibraryRequest),
}

/// An answer on the command channel.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Response {
    /// `Connect`'s.
    Connect(ConnectResponse),
    /// `GetCartesianLimit`'s.
    CartesianLimit(CartesianLimitResponse),
    /// Every other command's: its status alone (`LoadModelLibrary`'s is followed by the
    /// library's bytes on success; none is served here).
    Status(Command, u8),
}

/// A TCP message that cannot be taken.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum MessageError {
    /// Its bytes do not decode.
    #[error(transparent)]
    Wire(#[from] WireError),
    /// The header's size is not the command's.
    #[error("{command}: the header says {got} bytes; the message has {expected}")]
    Size {
        /// The command.
        command: &'static str,
        /// Its size.
        expected: usize,
        /// The header's.
        got: u32,
    },
}

fn payload<T: Wire>(bytes: &[u8], what: &'static str) -> Result<T, WireError> {
    T::decode(bytes, what)
}

impl Request {
    /// The command it is.
    pub fn command(&self) -> Command {
        match self {
            Request::Connect(_) => Command::Connect,
            Request::Move(_) => Command::Move,
            Request::StopMove => Command::StopMove,
            Request::GetCartesianLimit(_) => Command::GetCartesianLimit,
            Request::SetCollisionBehavior(_) => Command::SetCollisionBehavior,
            Request::SetJointImpedance(_) => Command::SetJointImpedance,
            Request::SetCartesianImpedance(_) => Command::SetCartesianImpedance,
            Request::SetGuidingMode(_) => Command::SetGuidingMode,
            Request::SetEEToK(_) => Command::SetEEToK,
            Request::SetNEToEE(_) => Command::SetNEToEE,
            Request::SetLoad(_) => Command::SetLoad,
            Request::SetFilters(_) => Command::SetFilters,
            Request::AutomaticErrorRecovery => Command::AutomaticErrorRecovery,
            Request::LoadModelLibrary(_) => Command::LoadModelLibrary,
        }
    }

    /// Bytes of a command's request payload.
    pub fn payload_size(command: Command) -> usize {
        match command {
            Command::Connect => ConnectRequest::SIZE,
            Command::Move => MoveRequest::SIZE,
            Command::StopMove | Command::AutomaticErrorRecovery => 0,
            Command::GetCartesianLimit => CartesianLimitRequest::SIZE,
            Command::SetCollisionBehavior => CollisionBehavior::SIZE,
            Command::SetJointImpedance => <[f64; 7]>::SIZE,
            Command::SetCartesianImpedance => <[f64; 6]>::SIZE,
            Command::SetGuidingMode => GuidingMode::SIZE,
            Command::SetEEToK | Command::SetNEToEE => <[f64; 16]>::SIZE,
            Command::SetLoad => Load::SIZE,
            Command::SetFilters => Filters::SIZE,
            Command::LoadModelLibrary => ModelLibraryRequest::SIZE,
        }
    }

    /// The whole message with id `command_id`.
    pub fn encode(&self, command_id: u32) -> Vec<u8> {
        let command = self.command();
        let size = HEADER_SIZE + Self::payload_size(command);
        let mut out = vec![0u8; size];
        let mut w = Writer::new(&mut out);
        Header {
            command,
            command_id,
            size: size as u32,
        }
        .put(&mut w);
        match self {
            Request::Connect(p) => p.put(&mut w),
            Request::Move(p) => p.put(&mut w),
            Request::StopMove | Request::AutomaticErrorRecovery => {}
            Request::GetCartesianLimit(p) => p.put(&mut w),
            Request::SetCollisionBehavior(p) => p.put(&mut w),
            Request::SetJointImpedance(p) => p.put(&mut w),
            Request::SetCartesianImpedance(p) => p.put(&mut w),
            Request::SetGuidingMode(p) => p.put(&mut w),
            Request::SetEEToK(p) | Request::SetNEToEE(p) => p.put(&mut w),
            Request::SetLoad(p) => p.put(&mut w),
            Request::SetFilters(p) => p.put(&mut w),
            Request::LoadModelLibrary(p) => p.put(&mut w),
        }
        out
    }

    /// The request of `header` from its payload (the bytes after the header).
    pub fn decode(header: &Header, bytes: &[u8]) -> Result<Self, MessageError> {
        let expected = HEADER_SIZE + Self::payload_size(header.command);
        if header.size as usize != expected {
            return Err(MessageError::Size {
                command: header.command.name(),
                expected,
                got: header.size,
            });
        }
        let what = header.command.name();
        Ok(match header.command {
            Command::Connect => Request::Connect(payload(bytes, what)?),
            Command::Move => Request::Move(payload(bytes, what)?),
            Command::StopMove => {
                payload::<[u8; 0]>(bytes, what)?;
                Request::StopMove
            }
            Command::GetCartesianLimit => Request::GetCartesianLimit(payload(bytes, what)?),
            Command::SetCollisionBehavior => Request::SetCollisionBehavior(payload(bytes, what)?),
            Command::SetJointImpedance => Request::SetJointImpedance(payload(bytes, what)?),
            Command::SetCartesianImpedance => Request::SetCartesianImpedance(payload(bytes, what)?),
            Command::SetGuidingMode => Request::SetGuidingMode(payload(bytes, what)?),
            Command::SetEEToK => Request::SetEEToK(payload(bytes, what)?),
            Command::SetNEToEE => Request::SetNEToEE(payload(bytes, what)?),
            Command::SetLoad => Request::SetLoad(payload(bytes, what)?),
            Command::SetFilters => Request::SetFilters(payload(bytes, what)?),
            Command::AutomaticErrorRecovery => {
                payload::<[u8; 0]>(bytes, what)?;
                Request::AutomaticErrorRecovery
            }
            Command::LoadModelLibrary => Request::LoadModelLibrary(payload(bytes, what)?),
        })
    }
}

impl Response {
    /// The command it answers.
    pub fn command(&self) -> Command {
        match self {
            Response::Connect(_) => Command::Connect,
            Response::CartesianLimit(_) => Command::GetCartesianLimit,
            Response::Status(c, _) => *c,
        }
    }

    /// The answer to `command` that carries only `status`: for `Connect` and
    /// `GetCartesianLimit` their own answer with the rest zero.
    pub fn with_status(command: Command, status: u8) -> Self {
        match command {
            Command::Connect => Response::Connect(ConnectResponse {
                status,
                version: VERSION,
            }),
            Command::GetCartesianLimit => Response::CartesianLimit(CartesianLimitResponse {
                status,
                ..CartesianLimitResponse::default()
            }),
            c => Response::Status(c, status),
        }
    }

    /// Its status code.
    pub fn status(&self) -> u8 {
        match self {
            Response::Connect(r) => r.status,
            Response::CartesianLimit(r) => r.status,
            Response::Status(_, s) => *s,
        }
    }

    /// Bytes of a command's answer payload.
    pub fn payload_size(command: Command) -> usize {
        match command {
            Command::Connect => ConnectResponse::SIZE,
            Command::GetCartesianLimit => CartesianLimitResponse::SIZE,
            _ => 1,
        }
    }

    /// The whole message answering id `command_id` (build a bare status with
    /// [`Response::with_status`], which gives `Connect` and `GetCartesianLimit` their own).
    pub fn encode(&self, command_id: u32) -> Vec<u8> {
        let command = self.command();
        let size = HEADER_SIZE
            + match self {
                Response::Connect(_) => ConnectResponse::SIZE,
                Response::CartesianLimit(_) => CartesianLimitResponse::SIZE,
                Response::Status(..) => 1,
            };
        let mut out = vec![0u8; size];
        let mut w = Writer::new(&mut out);
        Header {
            command,
            command_id,
            size: size as u32,
        }
        .put(&mut w);
        match self {
            Response::Connect(r) => r.put(&mut w),
            Response::CartesianLimit(r) => r.put(&mut w),
            Response::Status(_, s) => s.put(&mut w),
        }
        out
    }

    /// The answer of `header` from its payload. A `LoadModelLibrary` success carries the
    /// library after its status: only the status is read.
    pub fn decode(header: &Header, bytes: &[u8]) -> Result<Self, MessageError> {
        let expected = HEADER_SIZE + Self::payload_size(header.command);
        let variable = header.command == Command::LoadModelLibrary;
        if header.size as usize != expected && !(variable && header.size as usize > expected) {
            return Err(MessageError::Size {
                command: header.command.name(),
                expected,
                got: header.size,
            });
        }
        let what = header.command.name();
        Ok(match header.command {
            Command::Connect => Response::Connect(payload(bytes, what)?),
            Command::GetCartesianLimit => Response::CartesianLimit(payload(bytes, what)?),
            c if variable => Response::Status(c, u8::get(&mut Reader::new(bytes, what))?),
            c => Response::Status(c, payload(bytes, what)?),
        })
    }
}

wire_enum! {
    /// The motion generator running, as the state reports it.
    pub enum MotionGeneratorMode: u8 {
        /// None.
        Idle = 0,
        /// Joint positions.
        JointPosition = 1,
        /// Joint velocities.
        JointVelocity = 2,
        /// Cartesian poses.
        CartesianPosition = 3,
        /// Cartesian velocities.
        CartesianVelocity = 4,
    }
}

wire_enum! {
    /// The controller running, as the state reports it.
    pub enum ControllerMode: u8 {
        /// Joint impedance.
        JointImpedance = 0,
        /// Cartesian impedance.
        CartesianImpedance = 1,
        /// The client's torques.
        ExternalController = 2,
        /// Another (none running).
        Other = 3,
    }
}

wire_enum! {
    /// The robot's mode.
    pub enum RobotMode: u8 {
        /// Brakes closed, or not ready.
        Other = 0,
        /// Ready for a motion.
        Idle = 1,
        /// A motion running.
        Move = 2,
        /// Guided by hand.
        Guiding = 3,
        /// A reflex stopped it: recover.
        Reflex = 4,
        /// The user stop is pressed.
        UserStopped = 5,
        /// Recovering.
        AutomaticErrorRecovery = 6,
    }
}

wire_struct! {
    /// The robot's state, one every 1 ms; `message_id` counts milliseconds (libfranka's
    /// `time`). Poses are column-major 4x4.
    pub struct RobotState {
        /// Its id: the robot's time in ms.
        pub message_id: u64,
        /// End effector in the base frame.
        pub o_t_ee: [f64; 16],
        /// Its desired pose.
        pub o_t_ee_d: [f64; 16],
        /// End effector in the flange frame.
        pub f_t_ee: [f64; 16],
        /// Stiffness frame in the end-effector frame.
        pub ee_t_k: [f64; 16],
        /// Nominal end effector in the flange frame.
        pub f_t_ne: [f64; 16],
        /// End effector in the nominal end-effector frame.
        pub ne_t_ee: [f64; 16],
        /// End effector's mass (kg).
        pub m_ee: f64,
        /// Its inertia, column-major.
        pub i_ee: [f64; 9],
        /// Its centre of mass in the flange frame.
        pub f_x_cee: [f64; 3],
        /// Payload mass (kg).
        pub m_load: f64,
        /// Its inertia.
        pub i_load: [f64; 9],
        /// Its centre of mass.
        pub f_x_cload: [f64; 3],
        /// Elbow configuration.
        pub elbow: [f64; 2],
        /// Desired elbow.
        pub elbow_d: [f64; 2],
        /// Measured link-side torques (Nm).
        pub tau_j: [f64; 7],
        /// Desired torques without gravity: the last command applied (Nm).
        pub tau_j_d: [f64; 7],
        /// Their derivative (Nm/s).
        pub dtau_j: [f64; 7],
        /// Joint positions (rad).
        pub q: [f64; 7],
        /// Desired joint positions.
        pub q_d: [f64; 7],
        /// Joint velocities (rad/s).
        pub dq: [f64; 7],
        /// Desired joint velocities.
        pub dq_d: [f64; 7],
        /// Desired joint accelerations.
        pub ddq_d: [f64; 7],
        /// Contact per joint.
        pub joint_contact: [f64; 7],
        /// Contact per Cartesian axis.
        pub cartesian_contact: [f64; 6],
        /// Collision per joint.
        pub joint_collision: [f64; 7],
        /// Collision per Cartesian axis.
        pub cartesian_collision: [f64; 6],
        /// Filtered external torque estimate (Nm).
        pub tau_ext_hat_filtered: [f64; 7],
        /// External wrench on the stiffness frame, in the base frame.
        pub o_f_ext_hat_k: [f64; 6],
        /// The same in the stiffness frame.
        pub k_f_ext_hat_k: [f64; 6],
        /// Desired end-effector twist.
        pub o_dp_ee_d: [f64; 6],
        /// The base's linear acceleration (gravity).
        pub o_ddp_o: [f64; 3],
        /// Commanded elbow.
        pub elbow_c: [f64; 2],
        /// Its velocity.
        pub delbow_c: [f64; 2],
        /// Its acceleration.
        pub ddelbow_c: [f64; 2],
        /// Commanded pose.
        pub o_t_ee_c: [f64; 16],
        /// Commanded twist.
        pub o_dp_ee_c: [f64; 6],
        /// Commanded acceleration.
        pub o_ddp_ee_c: [f64; 6],
        /// Motor positions.
        pub theta: [f64; 7],
        /// Motor velocities.
        pub dtheta: [f64; 7],
        /// The motion generator running.
        pub motion_generator_mode: MotionGeneratorMode,
        /// The controller running.
        pub controller_mode: ControllerMode,
        /// The errors now ([`ERROR_NAMES`]).
        pub errors: [bool; ERROR_COUNT],
        /// The errors that ended the last motion.
        pub reflex_reason: [bool; ERROR_COUNT],
        /// The robot's mode.
        pub robot_mode: RobotMode,
        /// Share of the last 100 commands that arrived in time.
        pub control_command_success_rate: f64,
    }
}

wire_struct! {
    /// The motion generator's part of a command.
    pub struct MotionGeneratorCommand {
        /// Joint positions.
        pub q_c: [f64; 7],
        /// Joint velocities.
        pub dq_c: [f64; 7],
        /// Pose.
        pub o_t_ee_c: [f64; 16],
        /// Twist.
        pub o_dp_ee_c: [f64; 6],
        /// Elbow.
        pub elbow_c: [f64; 2],
        /// Whether `elbow_c` holds.
        pub valid_elbow: bool,
        /// The client ends the motion.
        pub motion_generation_finished: bool,
    }
}

wire_struct! {
    /// One command answering one state: `message_id` is the id of the state it answers.
    pub struct RobotCommand {
        /// The state it answers.
        pub message_id: u64,
        /// The motion generator's values.
        pub motion: MotionGeneratorCommand,
        /// Desired torques without gravity (Nm).
        pub tau_j_d: [f64; 7],
    }
}

/// Bytes of a state datagram.
pub const STATE_SIZE: usize = RobotState::SIZE;
/// Bytes of a command datagram.
pub const COMMAND_SIZE: usize = RobotCommand::SIZE;

/// The errors' names, in their order in the state (libfranka's `Errors`).
pub const ERROR_NAMES: [&str; ERROR_COUNT] = [
    "joint_position_limits_violation",
    "cartesian_position_limits_violation",
    "self_collision_avoidance_violation",
    "joint_velocity_violation",
    "cartesian_velocity_violation",
    "force_control_safety_violation",
    "joint_reflex",
    "cartesian_reflex",
    "max_goal_pose_deviation_violation",
    "max_path_pose_deviation_violation",
    "cartesian_velocity_profile_safety_violation",
    "joint_position_motion_generator_start_pose_invalid",
    "joint_motion_generator_position_limits_violation",
    "joint_motion_generator_velocity_limits_violation",
    "joint_motion_generator_velocity_discontinuity",
    "joint_motion_generator_acceleration_discontinuity",
    "cartesian_position_motion_generator_start_pose_invalid",
    "cartesian_motion_generator_elbow_limit_violation",
    "cartesian_motion_generator_velocity_limits_violation",
    "cartesian_motion_generator_velocity_discontinuity",
    "cartesian_motion_generator_acceleration_discontinuity",
    "cartesian_motion_generator_elbow_sign_inconsistent",
    "cartesian_motion_generator_start_elbow_invalid",
    "force_controller_desired_force_tolerance_violation",
    "start_elbow_sign_inconsistent",
    "communication_constraints_violation",
    "power_limit_violation",
    "cartesian_motion_generator_joint_position_limits_violation",
    "cartesian_motion_generator_joint_velocity_limits_violation",
    "cartesian_motion_generator_joint_velocity_discontinuity",
    "cartesian_motion_generator_joint_acceleration_discontinuity",
    "cartesian_position_motion_generator_invalid_frame_flag",
    "controller_torque_discontinuity",
    "joint_p2p_insufficient_torque_for_planning",
    "tau_J_range_violation",
    "instability_detected",
    "joint_move_in_wrong_direction",
    "cartesian_spline_motion_generator_violation",
    "joint_via_motion_generator_planning_joint_limit_violation",
    "base_acceleration_initialization_timeout",
    "base_acceleration_invalid_reading",
];

/// Indices of the errors the virtual Panda raises.
pub mod error {
    /// A joint beyond its position limit.
    pub const JOINT_POSITION_LIMITS_VIOLATION: usize = 0;
    /// A joint beyond its velocity limit.
    pub const JOINT_VELOCITY_VIOLATION: usize = 3;
    /// Commands lost in a row beyond the robot's limit.
    pub const COMMUNICATION_CONSTRAINTS_VIOLATION: usize = 25;
    /// The commanded torque changed faster than the robot allows.
    pub const CONTROLLER_TORQUE_DISCONTINUITY: usize = 32;
    /// A commanded torque beyond the joint's range, or not finite.
    pub const TAU_J_RANGE_VIOLATION: usize = 34;
}

/// The names of the errors set in `errors`, comma-separated (libfranka's `Errors` printing).
pub fn error_names(errors: &[bool; ERROR_COUNT]) -> String {
    let set: Vec<&str> = ERROR_NAMES
        .iter()
        .zip(errors)
        .filter(|(_, on)| **on)
        .map(|(n, _)| *n)
        .collect();
    set.join(", ")
}

/// The Franka Hand's protocol (TCP port 1338, version 3): its header's command is 16 bits and
/// its statuses too; its state comes over UDP.
pub mod gripper {
    use crate::franka::wire::{wire_enum, wire_struct, Wire, WireError, Writer};

    /// The hand's protocol version in libfranka 0.9.
    pub const VERSION: u16 = 3;
    /// Its TCP port.
    pub const COMMAND_PORT: u16 = 1338;
    /// Bytes of its header.
    pub const HEADER_SIZE: usize = 10;

    wire_enum! {
        /// The hand's commands.
        pub enum Command: u16 {
            /// Opens the session.
            Connect = 0,
            /// Calibrates the width.
            Homing = 1,
            /// Grasps.
            Grasp = 2,
            /// Moves the fingers.
            Move = 3,
            /// Stops.
            Stop = 4,
        }
    }

    wire_struct! {
        /// The hand's message header.
        pub struct Header {
            /// The command.
            pub command: Command,
            /// The client's id for it.
            pub command_id: u32,
            /// Bytes of the whole message.
            pub size: u32,
        }
    }

    wire_struct! {
        /// `Grasp`'s request.
        pub struct GraspRequest {
            /// Width to grasp at (m).
            pub width: f64,
            /// Tolerance inward (m).
            pub epsilon_inner: f64,
            /// Tolerance outward (m).
            pub epsilon_outer: f64,
            /// Speed (m/s).
            pub speed: f64,
            /// Force (N).
            pub force: f64,
        }
    }

    wire_struct! {
        /// `Move`'s request.
        pub struct MoveRequest {
            /// Width (m).
            pub width: f64,
            /// Speed (m/s).
            pub speed: f64,
        }
    }

    wire_struct! {
        /// The hand's state datagram.
        pub struct GripperState {
            /// Its id: the hand's time in ms.
            pub message_id: u32,
            /// Opening (m).
            pub width: f64,
            /// Largest opening, from homing (m).
            pub max_width: f64,
            /// An object is held.
            pub is_grasped: bool,
            /// Temperature (deg C).
            pub temperature: u16,
        }
    }

    /// Status codes (`uint16_t`).
    pub mod status {
        /// Done.
        pub const SUCCESS: u16 = 0;
        /// Failed.
        pub const FAIL: u16 = 1;
        /// Ran, without the outcome asked (a grasp on nothing).
        pub const UNSUCCESSFUL: u16 = 2;
        /// Aborted.
        pub const ABORTED: u16 = 3;
        /// `Connect`: another protocol version.
        pub const INCOMPATIBLE_LIBRARY_VERSION: u16 = 1;
    }

    /// A request to the hand.
    #[derive(Debug, Clone, Copy, PartialEq)]
    pub enum Request {
        /// Opens the session: version and the client's UDP port.
        Connect {
            /// Protocol version.
            version: u16,
            /// The client's UDP port.
            udp_port: u16,
        },
        /// Homing.
        Homing,
        /// Grasp.
        Grasp(GraspRequest),
        /// Move.
        Move(MoveRequest),
        /// Stop.
        Stop,
    }

    impl Request {
        /// Its command.
        pub fn command(&self) -> Command {
            match self {
                Request::Connect { .. } => Command::Connect,
                Request::Homing => Command::Homing,
                Request::Grasp(_) => Command::Grasp,
                Request::Move(_) => Command::Move,
                Request::Stop => Command::Stop,
            }
        }

        /// Bytes of a command's request payload.
        pub fn payload_size(command: Command) -> usize {
            match command {
                Command::Connect => 4,
                Command::Homing | Command::Stop => 0,
                Command::Grasp => GraspRequest::SIZE,
                Command::Move => MoveRequest::SIZE,
            }
        }

        /// The whole message with id `command_id`.
        pub fn encode(&self, command_id: u32) -> Vec<u8> {
            let command = self.command();
            let size = HEADER_SIZE + Self::payload_size(command);
            let mut out = vec![0u8; size];
            let mut w = Writer::new(&mut out);
            Header {
                command,
                command_id,
                size: size as u32,
            }
            .put(&mut w);
            match self {
                Request::Connect { version, udp_port } => {
                    version.put(&mut w);
                    udp_port.put(&mut w);
                }
                Request::Homing | Request::Stop => {}
                Request::Grasp(g) => g.put(&mut w),
                Request::Move(m) => m.put(&mut w),
            }
            out
        }

        /// The request of `header` from its payload.
        pub fn decode(header: &Header, bytes: &[u8]) -> Result<Self, super::MessageError> {
            let expected = HEADER_SIZE + Self::payload_size(header.command);
            if header.size as usize != expected {
                return Err(super::MessageError::Size {
                    command: "gripper command",
                    expected,
                    got: header.size,
                });
            }
            Ok(match header.command {
                Command::Connect => {
                    let [version, udp_port] = <[u16; 2]>::decode(bytes, "gripper Connect")?;
                    Request::Connect { version, udp_port }
                }
                Command::Homing => Request::Homing,
                Command::Grasp => Request::Grasp(GraspRequest::decode(bytes, "gripper Grasp")?),
                Command::Move => Request::Move(MoveRequest::decode(bytes, "gripper Move")?),
                Command::Stop => Request::Stop,
            })
        }
    }

    /// An answer: its status, and for `Connect` the hand's version.
    pub fn encode_response(command: Command, command_id: u32, status: u16) -> Vec<u8> {
        let connect = command == Command::Connect;
        let size = HEADER_SIZE + 2 + if connect { 2 } else { 0 };
        let mut out = vec![0u8; size];
        let mut w = Writer::new(&mut out);
        Header {
            command,
            command_id,
            size: size as u32,
        }
        .put(&mut w);
        status.put(&mut w);
        if connect {
            VERSION.put(&mut w);
        }
        out
    }

    /// The status of an answer's payload.
    pub fn decode_status(bytes: &[u8]) -> Result<u16, WireError> {
        u16::get(&mut crate::franka::wire::Reader::new(bytes, "gripper answer"))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_datagrams_have_the_sizes_of_protocol_5() {
        assert_eq!(STATE_SIZE, 2373);
        assert_eq!(COMMAND_SIZE, 370);
        assert_eq!(Header::SIZE, HEADER_SIZE);
        assert_eq!(gripper::Header::SIZE, gripper::HEADER_SIZE);
        assert_eq!(gripper::GripperState::SIZE, 23);
        // Payload sizes of the C structs, counted from the headers by hand.
        assert_eq!(MoveRequest::SIZE, 4 + 4 + 6 * 8);
        assert_eq!(CollisionBehavior::SIZE, (4 * 7 + 4 * 6) * 8);
        assert_eq!(CartesianLimitResponse::SIZE, 1 + 19 * 8 + 1);
        assert_eq!(Load::SIZE, 13 * 8);
        assert_eq!(GuidingMode::SIZE, 7);
    }

    /// A value whose every field differs from its neighbours, so that a field read at the
    /// wrong offset cannot round-trip.
    fn counting_state() -> RobotState {
        let mut bytes = [0u8; STATE_SIZE];
        let mut x = 1.0f64;
        let mut w = Writer::new(&mut bytes);
        w.put(&42u64.to_le_bytes());
        // The 284 doubles from O_T_EE to dtheta (the success rate is the 285th, after the modes).
        for _ in 0..284 {
            w.put(&x.to_le_bytes());
            x += 0.5;
        }
        w.put(&[2, 2]);
        for i in 0..2 * ERROR_COUNT {
            w.put(&[u8::from(i % 3 == 0)]);
        }
        w.put(&[4]);
        w.put(&0.93f64.to_le_bytes());
        RobotState::decode(&bytes, "state").unwrap()
    }

    #[test]
    fn a_state_round_trips_and_its_fields_sit_where_libfranka_reads_them() {
        let s = counting_state();
        assert_eq!(s.message_id, 42);
        assert_eq!(s.o_t_ee[0], 1.0);
        // 6 matrices, m_ee, I_ee, F_x_Cee, m_load, I_load, F_x_Cload, elbow, elbow_d: the
        // doubles before tau_J: 96 + 1 + 9 + 3 + 1 + 9 + 3 + 2 + 2 = 126.
        assert_eq!(s.tau_j[0], 1.0 + 0.5 * 126.0);
        assert_eq!(s.q[0], 1.0 + 0.5 * (126.0 + 21.0));
        assert_eq!(s.motion_generator_mode, MotionGeneratorMode::JointVelocity);
        assert_eq!(s.controller_mode, ControllerMode::ExternalController);
        assert_eq!(s.robot_mode, RobotMode::Reflex);
        assert!(s.errors[0] && !s.errors[1] && s.reflex_reason[1]); // 41 + 1 is a multiple of 3
        assert_eq!(s.control_command_success_rate, 0.93);
        let mut out = [0u8; STATE_SIZE];
        assert_eq!(s.encode(&mut out), Ok(STATE_SIZE));
        assert_eq!(RobotState::decode(&out, "state").unwrap(), s);
    }

    #[test]
    fn a_command_round_trips() {
        let mut c = RobotCommand {
            message_id: 7,
            ..RobotCommand::default()
        };
        for i in 0..7 {
            c.tau_j_d[i] = i as f64 - 3.25;
            c.motion.dq_c[i] = 0.1 * i as f64;
        }
        c.motion.motion_generation_finished = true;
        let mut out = [0u8; COMMAND_SIZE];
        c.encode(&mut out).unwrap();
        // tau_J_d is the last 56 bytes; motion_generation_finished the byte before them.
        assert_eq!(&out[COMMAND_SIZE - 56..COMMAND_SIZE - 48], &(-3.25f64).to_le_bytes());
        assert_eq!(out[COMMAND_SIZE - 57], 1);
        assert_eq!(RobotCommand::decode(&out, "command").unwrap(), c);
    }

    #[test]
    fn every_request_and_answer_round_trips() {
        let m16: [f64; 16] = std::array::from_fn(|i| i as f64 * 0.25);
        let requests = [
            Request::Connect(ConnectRequest {
                version: VERSION,
                udp_port: 40000,
            }),
            Request::Move(MoveRequest {
                controller_mode: MoveControllerMode::ExternalController,
                motion_generator_mode: MoveMotionGeneratorMode::JointVelocity,
                maximum_path_deviation: [0.1, 0.2, 0.3],
                maximum_goal_pose_deviation: [0.4, 0.5, 0.6],
            }),
            Request::StopMove,
            Request::GetCartesianLimit(CartesianLimitRequest { id: -3 }),
            Request::SetCollisionBehavior(CollisionBehavior {
                upper_force_thresholds_nominal: [9.0; 6],
                lower_torque_thresholds_acceleration: [1.5; 7],
                ..CollisionBehavior::default()
            }),
            Request::SetJointImpedance([3000.0, 3000.0, 3000.0, 2500.0, 2500.0, 2000.0, 2000.0]),
            Request::SetCartesianImpedance([3000.0, 3000.0, 3000.0, 300.0, 300.0, 300.0]),
            Request::SetGuidingMode(GuidingMode {
                guiding_mode: [true, false, true, false, false, true],
                nullspace: true,
            }),
            Request::SetEEToK(m16),
            Request::SetNEToEE(m16),
            Request::SetLoad(Load {
                m_load: 1.8,
                f_x_cload: [0.0, 0.0, 0.1],
                i_load: [0.01, 0.0, 0.0, 0.0, 0.01, 0.0, 0.0, 0.0, 0.01],
            }),
            Request::SetFilters(Filters {
                joint_position: 100.0,
                joint_velocity: 200.0,
                cartesian_position: 300.0,
                cartesian_velocity: 400.0,
                controller: 500.0,
            }),
            Request::AutomaticErrorRecovery,
            Request::LoadModelLibrary(ModelLibraryRequest {
                architecture: 0,
                system: 0,
            }),
        ];
        for (id, r) in requests.iter().enumerate() {
            let bytes = r.encode(id as u32);
            let h = Header::decode(&bytes[..HEADER_SIZE], "header").unwrap();
            assert_eq!(
                (h.command, h.command_id, h.size as usize),
                (r.command(), id as u32, bytes.len())
            );
            assert_eq!(Request::decode(&h, &bytes[HEADER_SIZE..]).unwrap(), *r);
        }
        let answers = [
            Response::Connect(ConnectResponse {
                status: status::connect::INCOMPATIBLE_LIBRARY_VERSION,
                version: VERSION,
            }),
            Response::CartesianLimit(CartesianLimitResponse {
                status: 0,
                object_world_size: [1.0, 2.0, 3.0],
                object_frame: m16,
                object_activation: true,
            }),
            Response::Status(Command::Move, status::moves::REFLEX_ABORTED),
            Response::Status(Command::AutomaticErrorRecovery, status::recovery::SUCCESS),
        ];
        for a in answers {
            let bytes = a.encode(9);
            let h = Header::decode(&bytes[..HEADER_SIZE], "header").unwrap();
            assert_eq!(Response::decode(&h, &bytes[HEADER_SIZE..]).unwrap(), a);
        }
        // The hand's messages.
        for r in [
            gripper::Request::Connect {
                version: gripper::VERSION,
                udp_port: 1234,
            },
            gripper::Request::Homing,
            gripper::Request::Grasp(gripper::GraspRequest {
                width: 0.02,
                epsilon_inner: 0.005,
                epsilon_outer: 0.006,
                speed: 0.1,
                force: 20.0,
            }),
            gripper::Request::Move(gripper::MoveRequest {
                width: 0.08,
                speed: 0.1,
            }),
            gripper::Request::Stop,
        ] {
            let bytes = r.encode(3);
            let h = gripper::Header::decode(&bytes[..gripper::HEADER_SIZE], "header").unwrap();
            assert_eq!(gripper::Request::decode(&h, &bytes[gripper::HEADER_SIZE..]).unwrap(), r);
        }
        let bytes = gripper::encode_response(gripper::Command::Grasp, 5, gripper::status::UNSUCCESSFUL);
        assert_eq!(
            gripper::decode_status(&bytes[gripper::HEADER_SIZE..]),
            Ok(gripper::status::UNSUCCESSFUL)
        );
        let s = gripper::GripperState {
            message_id: 11,
            width: 0.079,
            max_width: 0.08,
            is_grasped: true,
            temperature: 31,
        };
        let mut out = [0u8; 23];
        s.encode(&mut out).unwrap();
        assert_eq!(gripper::GripperState::decode(&out, "hand state").unwrap(), s);
    }

    #[test]
    fn bad_bytes_are_named_errors() {
        let short = [0u8; STATE_SIZE - 1];
        assert!(matches!(
            RobotState::decode(&short, "state"),
            Err(WireError::Size {
                expected: 2373,
                got: 2372,
                ..
            })
        ));
        let long = [0u8; COMMAND_SIZE + 1];
        assert!(RobotCommand::decode(&long, "command").is_err());
        let mut h = [0u8; HEADER_SIZE];
        h[0] = 99;
        let e = Header::decode(&h, "header").unwrap_err();
        assert_eq!(e.to_string(), "Command: no value 99");
        let mut s = [0u8; STATE_SIZE];
        counting_state().encode(&mut s).unwrap();
        s[STATE_SIZE - 9] = 17; // robot_mode
        assert!(RobotState::decode(&s, "state").is_err());
        let wrong = Header {
            command: Command::Move,
            command_id: 0,
            size: 20,
        };
        assert!(matches!(
            Request::decode(&wrong, &[0; 8]),
            Err(MessageError::Size { .. })
        ));
    }
}
