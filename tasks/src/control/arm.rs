//! The arm's 1 kHz task: from the arm's and the base's state, the end effector's target and
//! the mode, the torque command of the Panda and the torque on the base's virtual joints.
//!
//! Per cycle: the whole-body model's terms at `q = (q_v, q_r)` with the base's velocity left
//! out of the dynamics (the paper's assumption that the base's motion does not affect the
//! arm, so `C dq` and `g` are the arm's own); the end effector's pose, twist and Jacobian
//! `J = [J_v J_r]`; the external wrench from the external torques; then
//!
//! - **decoupled** (haptic guidance): the arm's Cartesian impedance with the two-level null
//!   space (3)-(5), the z stiffness forced to 0 so that the hand floats (damped as for its
//!   nominal stiffness, so it does not drift on); the base gets
//!   `tau_v = J_v^T F_ext` for its admittance (6)-(7);
//! - **whole body**: the weighted whole-body impedance (8)-(14) over the 10 joints with
//!   `M = diag(M_adm, M_r)`; the arm gets its 7 rows, the base the other 3, `tau_v^vir`
//!   (a push on the hand reaches the base through the impedance, not a second time).
//!
//! The arm command is `tau_r + C_r dq_r` (the robot adds gravity itself, as the FCI does;
//! `gravity_in_command` adds it for a plant that does not), then [`TorqueSafety`].
//!
//! Online changes never step the torque: stiffness, the weights eta, the null-space scale
//! and the target approach their commanded values by a share `parameter_filter` per cycle
//! (franka_ros's 0.005), and a change of mode cross-fades the two laws' outputs over
//! `mode_blend_time`; the rate limit of the safety stage bounds what is left.

use crate::control::admittance::AdmittanceGains;
use crate::control::filter::{approach, approach_all};
use crate::control::impedance::{impedance_force, pose_error, ImpedanceGains, Pose};
use crate::control::safety::{ArmDynamics, SafetyConfig, SafetyConfigError, SafetyStatus, TorqueSafety};
use crate::control::weighted::weighted_torque;
use crate::control::wrench::WrenchEstimator;
use crate::planning::goal::Pose6;
use moca_model::algorithms::{frame_jacobian, frame_placement, ReferenceFrame};
use moca_model::terms::compute_all_terms;
use moca_model::{Data, Model};
use nalgebra::{Cholesky, Quaternion, SMatrix, SVector, UnitQuaternion, Vector3, Vector6};
use serde::Deserialize;

/// Arm joints.
pub const ARM_DOF: usize = 7;
/// Virtual joints of the base.
pub const BASE_DOF: usize = 3;
/// Whole-body joints.
pub const WB_DOF: usize = BASE_DOF + ARM_DOF;

/// The arm controller's parameters (`[arm]` in config/moca.toml); a key left out takes
/// its [`Default`].
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ArmControlConfig {
    /// The end-effector frame (a URDF link).
    pub frame: String,
    /// Cartesian stiffness at start, world axes: N/m (x, y, z) then Nm/rad.
    pub stiffness: [f64; 6],
    /// Damping ratio of the Cartesian impedance.
    pub damping_ratio: f64,
    /// Desired apparent inertia (kg, kg m^2); absent keeps the robot's own.
    pub desired_inertia: Option<[f64; 6]>,
    /// Bounds of the apparent inertia the damping is designed for (kg or kg m^2).
    pub apparent_mass_range: [f64; 2],
    /// Null-space joint stiffness K0 (Nm/rad).
    pub nullspace_stiffness: [f64; ARM_DOF],
    /// Null-space joint damping D0 (Nm s/rad).
    pub nullspace_damping: [f64; ARM_DOF],
    /// Null-space damping of the base's virtual joints in whole-body mode (N s/m, N s/m, N m s/rad),
    /// on the velocity error to the base reference when there is one.
    pub base_nullspace_damping: [f64; BASE_DOF],
    /// Null-space stiffness pulling the base's virtual joints toward the base reference in
    /// whole-body mode (N/m, N/m, N m/rad): the base keeps to its planned path while the end
    /// effector tracks its own.
    pub base_nullspace_stiffness: [f64; BASE_DOF],
    /// The posture q0 the null space pulls toward (rad).
    pub posture: [f64; ARM_DOF],
    /// Share per cycle by which parameters and target approach their commanded values.
    pub parameter_filter: f64,
    /// Duration of the cross-fade between the decoupled and the whole-body law (s).
    pub mode_blend_time: f64,
    /// Damping of the weighted least squares near singularities (1/kg).
    pub singularity_damping: f64,
    /// Damping of the wrench estimate's pseudo-inverse.
    pub wrench_damping: f64,
    /// Share per cycle of the wrench estimate's low-pass.
    pub wrench_filter: f64,
    /// Add g(q) to the command (for a plant that does not compensate gravity itself).
    pub gravity_in_command: bool,
    /// The most pose error the impedance acts on: position (m), orientation (rad). A target
    /// farther away pulls as hard as one this far (the error is scaled down to it).
    pub max_error: [f64; 2],
    /// The most velocity error the impedance acts on: linear (m/s), angular (rad/s).
    pub max_velocity_error: [f64; 2],
    /// The safety stage.
    pub safety: SafetyConfig,
}

impl Default for ArmControlConfig {
    /// franka_ros's Cartesian impedance example (REFERENCE.md): 200 N/m, 10 Nm/rad, damping
    /// 2 sqrt(k) (critical for a unit mass), null-space stiffness 0.5, filter 0.005.
    fn default() -> Self {
        Self {
            frame: "panda_hand_tcp".into(),
            stiffness: [200.0, 200.0, 200.0, 10.0, 10.0, 10.0],
            damping_ratio: 1.0,
            desired_inertia: None,
            apparent_mass_range: [0.05, 50.0],
            nullspace_stiffness: [0.5; ARM_DOF],
            nullspace_damping: [2.0 * 0.5f64.sqrt(); ARM_DOF],
            base_nullspace_damping: [0.0; BASE_DOF],
            base_nullspace_stiffness: [0.0; BASE_DOF],
            posture: [
                0.0,
                -std::f64::consts::FRAC_PI_4,
                0.0,
                -3.0 * std::f64::consts::FRAC_PI_4,
                0.0,
                std::f64::consts::FRAC_PI_2,
                std::f64::consts::FRAC_PI_4,
            ],
            parameter_filter: 0.005,
            mode_blend_time: 0.5,
            singularity_damping: 1e-6,
            wrench_damping: 0.01,
            wrench_filter: 0.1,
            gravity_in_command: false,
            max_error: [0.5, 1.0],
            max_velocity_error: [1.5, 3.0],
            safety: SafetyConfig::default(),
        }
    }
}

/// Which law runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum ControlMode {
    /// Cartesian impedance of the arm, base admittance to the hand's wrench (haptic guidance).
    #[default]
    Decoupled,
    /// Weighted whole-body impedance.
    WholeBody,
}

/// The frame a target is given in.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum TargetFrame {
    /// The world: the target stays where it is when the base moves (whole-body tasks).
    #[default]
    World,
    /// The base frame (x, y, yaw of the virtual joints): the target rides with the base, as
    /// the arm's own impedance does in haptic guidance; its twist is relative to the base.
    Base,
}

/// The end effector's target.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ArmTarget {
    /// Position (m).
    pub position: [f64; 3],
    /// Orientation quaternion `[x, y, z, w]` (need not be normalised; not zero).
    pub orientation: [f64; 4],
    /// Desired twist, linear then angular (m/s, rad/s).
    pub twist: [f64; 6],
    /// The frame of all three.
    pub frame: TargetFrame,
}

impl ArmTarget {
    /// A target at `pose` (x, y, z, roll, pitch, yaw) in `frame`, moving with the linear
    /// velocity and the yaw rate of `velocity` (its roll and pitch rates are left out).
    pub fn at(pose: &Pose6, velocity: &[f64; 6], frame: TargetFrame) -> Self {
        let q = UnitQuaternion::from_euler_angles(pose[3], pose[4], pose[5]);
        let q = q.quaternion();
        Self {
            position: [pose[0], pose[1], pose[2]],
            orientation: [q.i, q.j, q.k, q.w],
            twist: [velocity[0], velocity[1], velocity[2], 0.0, 0.0, velocity[5]],
            frame,
        }
    }
}

/// Parameters the follow-me task changes online; the controller approaches them smoothly.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GainTargets {
    /// Cartesian stiffness, world axes (N/m then Nm/rad).
    pub stiffness: [f64; 6],
    /// Base weight eta_B (14).
    pub eta_base: f64,
    /// Arm weight eta_A (14).
    pub eta_arm: f64,
    /// Multiplies K0 (0: no pull toward the posture, as in the paper's manipulation phase).
    pub nullspace_scale: f64,
}

/// One cycle's input.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ArmInput {
    /// Measured joint positions (rad).
    pub q: [f64; ARM_DOF],
    /// Measured joint velocities (rad/s).
    pub dq: [f64; ARM_DOF],
    /// External joint torques (the FCI's `tau_ext_hat_filtered`, or the sim's) (Nm).
    pub tau_ext: [f64; ARM_DOF],
    /// Base pose (x, y, yaw) in the world, from odometry.
    pub base_pose: [f64; BASE_DOF],
    /// Base velocity of the virtual joints (world frame).
    pub base_velocity: [f64; BASE_DOF],
    /// Where the end effector should be.
    pub target: ArmTarget,
    /// Which law.
    pub mode: ControlMode,
    /// Online parameters.
    pub gains: GainTargets,
    /// Where the base should be (whole-body mode's null space), if anywhere.
    pub base_reference: Option<BaseReference>,
}

/// The base's reference in the world: a pose (x, y, yaw) and its velocity.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct BaseReference {
    /// x, y (m), yaw (rad).
    pub pose: [f64; BASE_DOF],
    /// Their rates.
    pub velocity: [f64; BASE_DOF],
}

/// One cycle's output.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ArmOutput {
    /// The torque command (Nm), gravity excluded unless `gravity_in_command`.
    pub tau: [f64; ARM_DOF],
    /// The torque on the base's virtual joints, for its admittance (N, N, Nm): `J_v^T F_ext`
    /// when decoupled (plus `J_v^T` of `blocked_force`), the whole-body law's `tau_v^vir` in
    /// whole-body mode.
    pub base_torque: [f64; BASE_DOF],
    /// Decoupled: the share of the hand's force that joints at their limits' margins cannot
    /// give (world-aligned, N; no moment), which the base's admittance gets as well; zero
    /// elsewhere.
    pub blocked_force: [f64; 6],
    /// The estimated external wrench at the end effector, world-aligned (N, Nm).
    pub ee_wrench: [f64; 6],
    /// The end effector's position (m).
    pub ee_position: [f64; 3],
    /// Its orientation `[x, y, z, w]`.
    pub ee_orientation: [f64; 4],
    /// Its twist (m/s, rad/s).
    pub ee_twist: [f64; 6],
    /// `x_des - x` against the filtered target.
    pub pose_error: [f64; 6],
    /// 0 decoupled, 1 whole body, between while cross-fading.
    pub blend: f64,
    /// The law could not be computed (non-finite input, singular mass matrix): the safe
    /// command went out.
    pub law_failed: bool,
    /// What the safety stage did.
    pub safety: SafetyStatus,
}

impl ArmOutput {
    /// The end effector's pose (x, y, z, roll, pitch, yaw).
    pub fn ee_pose(&self) -> Pose6 {
        let [x, y, z, w] = self.ee_orientation;
        let q = UnitQuaternion::from_quaternion(Quaternion::new(w, x, y, z));
        let (r, p, yaw) = q.euler_angles();
        let e = self.ee_position;
        [e[0], e[1], e[2], r, p, yaw]
    }
}

/// A controller that cannot be built, with the reason.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ArmControlError {
    /// The model is not the whole body of a 7-joint arm.
    #[error("the controller needs the whole-body model (3 base + 7 arm joints); this one has {0}")]
    WrongModel(usize),
    /// The end-effector frame is not in the model.
    #[error("no frame `{0}` in the model")]
    UnknownFrame(String),
    /// A parameter out of range.
    #[error("arm `{key}`: {reason}")]
    Range {
        /// The key.
        key: &'static str,
        /// What it must be.
        reason: &'static str,
    },
    /// The safety stage's parameters.
    #[error(transparent)]
    Safety(#[from] SafetyConfigError),
}

/// Filtered parameters and target (the target in `frame`).
#[derive(Debug, Clone, Copy)]
struct Filtered {
    frame: TargetFrame,
    stiffness: [f64; 6],
    damping_stiffness: [f64; 6],
    eta: [f64; 2],
    nullspace_scale: f64,
    position: Vector3<f64>,
    orientation: UnitQuaternion<f64>,
}

/// The arm controller: built once, stepped every cycle; allocates nothing in `step`.
pub struct ArmController {
    model: Model,
    data: Data,
    frame: usize,
    cfg: ArmControlConfig,
    admittance_mass: [f64; BASE_DOF],
    admittance_damping: [f64; BASE_DOF],
    blend_step: f64,
    safety: TorqueSafety,
    /// The arm's dynamics at the last law's state, for the safety stage.
    dynamics: ArmDynamics,
    wrench: WrenchEstimator,
    filtered: Option<Filtered>,
    blend: f64,
}

impl ArmController {
    /// How much of a torque `tau` on joint `i` at `q` a position limit resists: 0 outside the
    /// safety stage's limit margin, rising to 1 at the limit, for a torque toward it only.
    fn limit_share(&self, i: usize, q: f64, tau: f64) -> f64 {
        let c = &self.cfg.safety;
        let depth = if tau < 0.0 {
            c.q_min[i] + c.limit_margin - q
        } else {
            q - (c.q_max[i] - c.limit_margin)
        };
        (depth / c.limit_margin).clamp(0.0, 1.0)
    }

    /// What the arm cannot give of the hand's force `f` at `q`: for each joint at its limit's
    /// margin that the force turns toward the limit, the force's component along the way that
    /// joint moves the hand (the linear part of its Jacobian column), by its `limit_share`;
    /// never more than the force itself. The base's admittance gets it besides the force, so
    /// that the base takes the motion instead.
    fn blocked_force(&self, q: &[f64; ARM_DOF], j_r: &SMatrix<f64, 6, ARM_DOF>, f: &Vector6<f64>) -> Vector6<f64> {
        let push = Vector3::new(f[0], f[1], f[2]);
        let mut blocked = Vector3::zeros();
        for i in 0..ARM_DOF {
            let way = Vector3::new(j_r[(0, i)], j_r[(1, i)], j_r[(2, i)]);
            let norm = way.norm();
            if norm < 1e-6 {
                continue;
            }
            let along = push.dot(&way) / norm;
            let share = self.limit_share(i, q[i], along);
            blocked += way * (share * along / norm);
        }
        let most = push.norm();
        if blocked.norm() > most {
            blocked *= most / blocked.norm();
        }
        Vector6::new(blocked.x, blocked.y, blocked.z, 0.0, 0.0, 0.0)
    }
}

fn dqr_of(dq: &[f64; ARM_DOF]) -> SVector<f64, ARM_DOF> {
    SVector::from_column_slice(dq)
}

fn diag6(v: &[f64; 6]) -> Vector6<f64> {
    Vector6::from_column_slice(v)
}

/// `v` (linear then angular) with each half scaled down to at most its bound's norm.
fn saturated(v: &Vector6<f64>, max: &[f64; 2]) -> Vector6<f64> {
    let mut out = *v;
    for (half, bound) in max.iter().enumerate() {
        let norm = v.fixed_rows::<3>(3 * half).norm();
        if norm > *bound {
            out.fixed_rows_mut::<3>(3 * half).scale_mut(bound / norm);
        }
    }
    out
}

impl ArmController {
    /// For the whole-body `model`, sampling time `ts` (s), and the whole-body admittance's
    /// virtual mass (the M_adm of eq. 8).
    pub fn new(
        model: Model,
        cfg: ArmControlConfig,
        whole_body_admittance: &AdmittanceGains,
        ts: f64,
    ) -> Result<Self, ArmControlError> {
        if model.nv() != WB_DOF {
            return Err(ArmControlError::WrongModel(model.nv()));
        }
        let frame = model
            .frame_id(&cfg.frame)
            .map_err(|_| ArmControlError::UnknownFrame(cfg.frame.clone()))?;
        let range = |key, reason| Err(ArmControlError::Range { key, reason });
        let finite_nonneg = |v: &[f64]| v.iter().all(|x| x.is_finite() && *x >= 0.0);
        if !finite_nonneg(&cfg.stiffness) {
            return range("stiffness", "must be finite and >= 0");
        }
        if !(cfg.damping_ratio.is_finite() && cfg.damping_ratio >= 0.0) {
            return range("damping_ratio", "must be finite and >= 0");
        }
        if let Some(m) = &cfg.desired_inertia {
            if !m.iter().all(|x| x.is_finite() && *x > 0.0) {
                return range("desired_inertia", "must be finite and > 0");
            }
        }
        let [lo, hi] = cfg.apparent_mass_range;
        if !(lo.is_finite() && hi.is_finite() && lo > 0.0 && lo <= hi) {
            return range("apparent_mass_range", "must be [lo, hi] with 0 < lo <= hi");
        }
        if !finite_nonneg(&cfg.nullspace_stiffness)
            || !finite_nonneg(&cfg.nullspace_damping)
            || !finite_nonneg(&cfg.base_nullspace_damping)
            || !finite_nonneg(&cfg.base_nullspace_stiffness)
        {
            return range("nullspace_stiffness/damping", "must be finite and >= 0");
        }
        if !cfg.posture.iter().all(|x| x.is_finite()) {
            return range("posture", "must be finite");
        }
        if !(cfg.parameter_filter > 0.0 && cfg.parameter_filter <= 1.0) {
            return range("parameter_filter", "must be in (0, 1]");
        }
        if !cfg.max_error.iter().all(|v| v.is_finite() && *v > 0.0) {
            return range("max_error", "must be finite and > 0");
        }
        if !cfg.max_velocity_error.iter().all(|v| v.is_finite() && *v > 0.0) {
            return range("max_velocity_error", "must be finite and > 0");
        }
        if !(cfg.mode_blend_time.is_finite() && cfg.mode_blend_time >= 0.0) {
            return range("mode_blend_time", "must be finite and >= 0");
        }
        if !(cfg.singularity_damping.is_finite() && cfg.singularity_damping >= 0.0) {
            return range("singularity_damping", "must be finite and >= 0");
        }
        if whole_body_admittance.validate("whole_body").is_err() {
            return range("whole-body admittance", "mass and damping must be finite and > 0");
        }
        let wrench = WrenchEstimator::new(cfg.wrench_damping, cfg.wrench_filter).ok_or(ArmControlError::Range {
            key: "wrench_damping/wrench_filter",
            reason: "damping must be > 0 and the filter share in (0, 1]",
        })?;
        let safety = TorqueSafety::new(cfg.safety, ts)?;
        let blend_step = if cfg.mode_blend_time > 0.0 {
            ts / cfg.mode_blend_time
        } else {
            1.0
        };
        Ok(Self {
            data: Data::new(&model),
            model,
            frame,
            admittance_mass: whole_body_admittance.mass,
            admittance_damping: whole_body_admittance.damping,
            blend_step,
            safety,
            dynamics: ArmDynamics::uncoupled(&[0.0; ARM_DOF]),
            wrench,
            filtered: None,
            blend: 0.0,
            cfg,
        })
    }

    /// The model the controller runs on.
    pub fn model(&self) -> &Model {
        &self.model
    }

    /// The safety stage's safe command at joint velocities `dq` (see [`TorqueSafety::safe`]),
    /// for a cycle whose law cannot run.
    pub fn safe_command(&mut self, dq: &[f64; ARM_DOF]) -> [f64; ARM_DOF] {
        self.safety.safe(dq)
    }

    /// One control cycle.
    pub fn step(&mut self, input: &ArmInput) -> ArmOutput {
        let mut out = ArmOutput {
            blend: self.blend,
            ..ArmOutput::default()
        };
        match self.law(input, &mut out) {
            Some(tau) => {
                let (cmd, status) = self.safety.step(&input.q, &input.dq, &tau, &self.dynamics);
                out.tau = cmd;
                out.safety = status;
            }
            None => {
                out.law_failed = true;
                out.base_torque = [0.0; BASE_DOF];
                // Non-finite desired torque: the safety stage sends its safe command.
                let (cmd, status) = self
                    .safety
                    .step(&input.q, &input.dq, &[f64::NAN; ARM_DOF], &self.dynamics);
                out.tau = cmd;
                out.safety = status;
            }
        }
        out
    }

    /// The law's torque before the safety stage; fills the rest of `out`. `None` when it
    /// cannot be computed.
    fn law(&mut self, input: &ArmInput, out: &mut ArmOutput) -> Option<[f64; ARM_DOF]> {
        let finite = |v: &[f64]| v.iter().all(|x| x.is_finite());
        let t = &input.target;
        let g = &input.gains;
        if !(finite(&input.q)
            && finite(&input.dq)
            && finite(&input.base_pose)
            && finite(&input.base_velocity)
            && finite(&t.position)
            && finite(&t.orientation)
            && finite(&t.twist)
            && finite(&g.stiffness)
            && g.stiffness.iter().all(|k| *k >= 0.0)
            && g.eta_base.is_finite()
            && g.eta_base > 0.0
            && g.eta_arm.is_finite()
            && g.eta_arm > 0.0
            && g.nullspace_scale.is_finite()
            && g.nullspace_scale >= 0.0
            && input
                .base_reference
                .is_none_or(|r| finite(&r.pose) && finite(&r.velocity)))
        {
            return None;
        }
        let target_q = Quaternion::new(t.orientation[3], t.orientation[0], t.orientation[1], t.orientation[2]);
        if target_q.norm() < 1e-9 {
            return None;
        }
        let target_orientation = UnitQuaternion::from_quaternion(target_q);

        // The model at q = (q_v, q_r), the base's velocity left out of the dynamics.
        let mut q = [0.0; WB_DOF];
        let mut dq_dyn = [0.0; WB_DOF];
        let mut dq = [0.0; WB_DOF];
        q[..BASE_DOF].copy_from_slice(&input.base_pose);
        q[BASE_DOF..].copy_from_slice(&input.q);
        dq[..BASE_DOF].copy_from_slice(&input.base_velocity);
        dq[BASE_DOF..].copy_from_slice(&input.dq);
        dq_dyn[BASE_DOF..].copy_from_slice(&input.dq);
        compute_all_terms(&self.model, &mut self.data, &q, &dq_dyn);
        for r in 0..ARM_DOF {
            for c in 0..ARM_DOF {
                self.dynamics.mass[r][c] = self.data.mass_matrix[(r + BASE_DOF, c + BASE_DOF)];
            }
            self.dynamics.coriolis[r] = self.data.coriolis_torque[r + BASE_DOF];
        }
        let placement = frame_placement(&self.model, &self.data, self.frame);
        frame_jacobian(&self.model, &mut self.data, self.frame, ReferenceFrame::WorldAligned);
        let d = &self.data;
        let j = SMatrix::<f64, 6, WB_DOF>::from_fn(|r, c| d.jacobian[(r, c)]);
        let j_r: SMatrix<f64, 6, ARM_DOF> = j.fixed_view::<6, ARM_DOF>(0, BASE_DOF).into_owned();
        let j_v: SMatrix<f64, 6, BASE_DOF> = j.fixed_view::<6, BASE_DOF>(0, 0).into_owned();
        let m_r = SMatrix::<f64, ARM_DOF, ARM_DOF>::from_fn(|r, c| d.mass_matrix[(r + BASE_DOF, c + BASE_DOF)]);
        let arm_terms = |v: &nalgebra::DVector<f64>| SVector::<f64, ARM_DOF>::from_fn(|r, _| v[r + BASE_DOF]);
        let coriolis = arm_terms(&d.coriolis_torque);
        let gravity = arm_terms(&d.gravity_torque);

        let actual = Pose::from_rotation(placement.translation, &placement.rotation);
        let twist = j * SVector::<f64, WB_DOF>::from_column_slice(&dq);
        let tau_ext = SVector::<f64, ARM_DOF>::from_column_slice(&input.tau_ext);
        self.wrench.step(&j_r, &tau_ext);
        let f_ext = *self.wrench.wrench();

        // Parameters and target approach their commanded values; the first cycle starts
        // from the commanded parameters and from the pose the end effector is at.
        let alpha = self.cfg.parameter_filter;
        let mut stiffness_target = g.stiffness;
        if input.mode == ControlMode::Decoupled {
            stiffness_target[2] = 0.0;
        }
        // The base's planar pose as a rotation about z and a translation.
        let base_rotation = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), input.base_pose[2]);
        let base_origin = Vector3::new(input.base_pose[0], input.base_pose[1], 0.0);
        let to_world = |p: &Vector3<f64>, o: &UnitQuaternion<f64>| (base_rotation * p + base_origin, base_rotation * o);
        let to_base = |p: &Vector3<f64>, o: &UnitQuaternion<f64>| {
            (base_rotation.inverse() * (p - base_origin), base_rotation.inverse() * o)
        };
        let (start_position, start_orientation) = match t.frame {
            TargetFrame::World => (actual.position, actual.orientation),
            TargetFrame::Base => to_base(&actual.position, &actual.orientation),
        };
        let f = self.filtered.get_or_insert(Filtered {
            frame: t.frame,
            stiffness: stiffness_target,
            damping_stiffness: g.stiffness,
            eta: [g.eta_base, g.eta_arm],
            nullspace_scale: g.nullspace_scale,
            position: start_position,
            orientation: start_orientation,
        });
        if f.frame != t.frame {
            // Re-express the filtered target in the new frame: no jump.
            (f.position, f.orientation) = match t.frame {
                TargetFrame::World => to_world(&f.position, &f.orientation),
                TargetFrame::Base => to_base(&f.position, &f.orientation),
            };
            f.frame = t.frame;
        }
        approach_all(&mut f.stiffness, &stiffness_target, alpha);
        approach_all(&mut f.damping_stiffness, &g.stiffness, alpha);
        approach_all(&mut f.eta, &[g.eta_base, g.eta_arm], alpha);
        approach(&mut f.nullspace_scale, g.nullspace_scale, alpha);
        f.position += (Vector3::from(t.position) - f.position) * alpha;
        f.orientation = f
            .orientation
            .try_slerp(&target_orientation, alpha, 1e-9)
            .unwrap_or(target_orientation);
        let f = *f;
        let (position, orientation) = match f.frame {
            TargetFrame::World => (f.position, f.orientation),
            TargetFrame::Base => to_world(&f.position, &f.orientation),
        };
        let desired = Pose { position, orientation };
        let error = saturated(&pose_error(&desired, &actual), &self.cfg.max_error);
        let velocity_error = match f.frame {
            TargetFrame::World => Vector6::from_column_slice(&t.twist) - twist,
            TargetFrame::Base => {
                // Relative to the base: the arm's own share of the twist.
                let lin = base_rotation * Vector3::new(t.twist[0], t.twist[1], t.twist[2]);
                let ang = base_rotation * Vector3::new(t.twist[3], t.twist[4], t.twist[5]);
                let arm_twist = j_r * dqr_of(&input.dq);
                Vector6::new(lin.x, lin.y, lin.z, ang.x, ang.y, ang.z) - arm_twist
            }
        };
        let velocity_error = saturated(&velocity_error, &self.cfg.max_velocity_error);
        let gains = ImpedanceGains {
            stiffness: diag6(&f.stiffness),
            damping_stiffness: diag6(&f.damping_stiffness),
            damping_ratio: self.cfg.damping_ratio,
            desired_inertia: self.cfg.desired_inertia.as_ref().map(diag6),
            mass_range: (self.cfg.apparent_mass_range[0], self.cfg.apparent_mass_range[1]),
        };
        let qr = SVector::<f64, ARM_DOF>::from_column_slice(&input.q);
        let dqr = SVector::<f64, ARM_DOF>::from_column_slice(&input.dq);
        let k0 = SVector::<f64, ARM_DOF>::from_column_slice(&self.cfg.nullspace_stiffness) * f.nullspace_scale;
        let d0 = SVector::<f64, ARM_DOF>::from_column_slice(&self.cfg.nullspace_damping);
        let q0 = SVector::<f64, ARM_DOF>::from_column_slice(&self.cfg.posture);
        let tau0_arm = -d0.component_mul(&dqr) - k0.component_mul(&(qr - q0));

        let blend_target = if input.mode == ControlMode::WholeBody { 1.0 } else { 0.0 };
        self.blend = if self.blend < blend_target {
            (self.blend + self.blend_step).min(blend_target)
        } else {
            (self.blend - self.blend_step).max(blend_target)
        };
        let blend = self.blend;
        let damping = self.cfg.singularity_damping;
        let mut tau_r = SVector::<f64, ARM_DOF>::zeros();
        let mut tau_v = SVector::<f64, BASE_DOF>::zeros();
        // M_r = L_r L_r^T once; the whole-body M = diag(M_adm, M_r) is block-diagonal, so its
        // factor is diag(sqrt(M_adm), L_r) and M^-1 J^T is [J_v^T / M_adm; M_r^-1 J_r^T].
        let chol = Cholesky::new(m_r)?;
        let l_r = chol.l();
        let at_r: SMatrix<f64, ARM_DOF, 6> = chol.solve(&j_r.transpose());
        let lambda_inv_r = j_r * at_r;
        if blend < 1.0 {
            let force = impedance_force(&gains, &error, &velocity_error, &lambda_inv_r, &f_ext);
            let solved = weighted_torque(&l_r, &j_r, &at_r, &force, &tau0_arm, damping)?;
            tau_r += solved.tau * (1.0 - blend);
        }
        if blend > 0.0 {
            let mut at = SMatrix::<f64, WB_DOF, 6>::zeros();
            let mut n = SMatrix::<f64, WB_DOF, WB_DOF>::zeros();
            for i in 0..BASE_DOF {
                let m = self.admittance_mass[i];
                at.set_row(i, &(j_v.column(i).transpose() / m));
                n[(i, i)] = m.sqrt() / f.eta[0];
            }
            at.fixed_view_mut::<ARM_DOF, 6>(BASE_DOF, 0).copy_from(&at_r);
            // N = H^-1 L: W^-1 = H^-1 M H^-1 (13) with H = diag(eta_B I, eta_A I) (14).
            n.fixed_view_mut::<ARM_DOF, ARM_DOF>(BASE_DOF, BASE_DOF)
                .copy_from(&(l_r / f.eta[1]));
            let lambda_inv = lambda_inv_r + j_v * at.fixed_view::<BASE_DOF, 6>(0, 0);
            let force = impedance_force(&gains, &error, &velocity_error, &lambda_inv, &f_ext);
            let mut tau0 = SVector::<f64, WB_DOF>::zeros();
            let (pose_error, velocity_ref) = match input.base_reference {
                Some(r) => {
                    let mut e: [f64; BASE_DOF] = std::array::from_fn(|i| r.pose[i] - input.base_pose[i]);
                    e[2] = (e[2] + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI;
                    (e, r.velocity)
                }
                None => ([0.0; BASE_DOF], [0.0; BASE_DOF]),
            };
            // A spring and damper to the reference, plus the admittance's own damping at the
            // reference velocity (the base's drag, known exactly: ours), so the base keeps up.
            for i in 0..BASE_DOF {
                tau0[i] = self.cfg.base_nullspace_stiffness[i] * pose_error[i]
                    + self.cfg.base_nullspace_damping[i] * (velocity_ref[i] - input.base_velocity[i])
                    + self.admittance_damping[i] * velocity_ref[i];
            }
            tau0.fixed_rows_mut::<ARM_DOF>(BASE_DOF).copy_from(&tau0_arm);
            let solved = weighted_torque(&n, &j, &at, &force, &tau0, damping)?;
            tau_r += solved.tau.fixed_rows::<ARM_DOF>(BASE_DOF) * blend;
            if input.mode == ControlMode::WholeBody {
                tau_v += solved.tau.fixed_rows::<BASE_DOF>(0) * blend;
            }
        }
        // The base's torque fades in with the whole-body law; fading out, the base is in
        // haptic guidance at once (its admittance follows the hand, and what the arm's limits
        // cannot give of it, not what is left of the whole-body law's share, which would drift
        // it after a brake).
        let hand_force = if input.mode == ControlMode::WholeBody {
            f_ext * (1.0 - blend)
        } else {
            let blocked = self.blocked_force(&input.q, &j_r, &f_ext);
            out.blocked_force.copy_from_slice(blocked.as_slice());
            f_ext + blocked
        };
        tau_v += j_v.transpose() * hand_force;
        let mut tau = tau_r + coriolis;
        if self.cfg.gravity_in_command {
            tau += gravity;
        }

        out.base_torque.copy_from_slice(tau_v.as_slice());
        out.ee_wrench.copy_from_slice(f_ext.as_slice());
        out.ee_position.copy_from_slice(actual.position.as_slice());
        let oq = actual.orientation.quaternion();
        out.ee_orientation = [oq.i, oq.j, oq.k, oq.w];
        out.ee_twist.copy_from_slice(twist.as_slice());
        out.pose_error.copy_from_slice(error.as_slice());
        out.blend = blend;
        let mut result = [0.0; ARM_DOF];
        result.copy_from_slice(tau.as_slice());
        Some(result)
    }
}
