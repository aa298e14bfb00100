//! The arm process's 1 kHz cycle: the arm's state and the base's odometry in, the controller,
//! the torque command, the end-effector wrench and the base's virtual torque out, as messages.
//! It is the cycle `moca latency control` times and the allocation test counts.

use moca_hal::devices::ArmState as DeviceArmState;
use moca_model::config::{MobileBaseConfig, DEFAULT_MOBILE_BASE, PANDA_URDF};
use moca_model::Model;
use moca_runtime::msg::{ArmCommand, BaseState, BaseVirtualTorque, EeWrench};
use moca_tasks::control::arm::{ArmController, ArmInput, ArmOutput, ArmTarget, ControlMode, GainTargets};

use crate::config::MocaConfig;

/// What one arm cycle sends.
#[derive(Debug, Clone, Copy, Default)]
pub struct ArmCycleOutput {
    /// The torque command for the robot.
    pub command: ArmCommand,
    /// The estimated wrench at the end effector.
    pub wrench: EeWrench,
    /// The torque on the base's virtual joints, for the base process's admittance.
    pub base_torque: BaseVirtualTorque,
    /// Everything the controller computed (pose, errors, safety status).
    pub controller: ArmOutput,
}

/// The arm's controller with the conversions between messages and its input and output.
pub struct ArmCycle {
    controller: ArmController,
}

/// The target, law and gains of one cycle: what the follow-me process decides.
#[derive(Debug, Clone, Copy)]
pub struct ArmCommandSource {
    /// Where the end effector should be.
    pub target: ArmTarget,
    /// Which law.
    pub mode: ControlMode,
    /// Online parameters.
    pub gains: GainTargets,
}

impl ArmCycle {
    /// The cycle of the project's Panda on its mobile base with `config`'s parameters, at
    /// sampling time `ts` (s).
    pub fn new(config: &MocaConfig, ts: f64) -> anyhow::Result<Self> {
        let arm = Model::from_urdf_str(PANDA_URDF)?;
        let base = MobileBaseConfig::parse(DEFAULT_MOBILE_BASE)?.mobile_base();
        let controller = ArmController::new(
            arm.on_mobile_base(&base)?,
            config.arm.clone(),
            &config.base.whole_body,
            ts,
        )?;
        Ok(Self { controller })
    }

    /// One cycle. `state` is what the arm reported, `odometry` the base's latest pose and
    /// velocity. Allocates nothing; on bad input the controller's safe command goes out and
    /// `command.fault` says so.
    pub fn step(&mut self, state: &DeviceArmState, odometry: &BaseState, source: &ArmCommandSource) -> ArmCycleOutput {
        let (s, c) = odometry.pose[2].sin_cos();
        let t = odometry.twist;
        let input = ArmInput {
            q: state.q,
            dq: state.dq,
            tau_ext: state.tau_ext_hat_filtered,
            base_pose: odometry.pose,
            base_velocity: [c * t[0] - s * t[1], s * t[0] + c * t[1], t[2]],
            target: source.target,
            mode: source.mode,
            gains: source.gains,
            base_reference: None,
        };
        let out = self.controller.step(&input);
        let mut cycle = ArmCycleOutput {
            controller: out,
            ..ArmCycleOutput::default()
        };
        cycle.command.tau = out.tau;
        cycle.command.fault = u32::from(out.law_failed || out.safety.fault);
        cycle.wrench.wrench = out.ee_wrench;
        cycle.base_torque.tau = out.base_torque;
        cycle.base_torque.active = u32::from(source.mode == ControlMode::WholeBody);
        cycle
    }
}
