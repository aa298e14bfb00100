//! The Panda's plant in the sim world: the arm's rigid-body dynamics from `moca-model` with Gaz et al.'s
//! joint friction and stiff joint-limit stops, integrated by RK4 in sub-steps with the torque
//! command held over the cycle. Like the real robot it compensates gravity itself (with its
//! nominal model: a payload it was not told about sags the arm and shows in its estimate),
//! and it reports the external wrench the way the FCI does: estimated from the joint
//! torques, with the estimator's own errors (a share of the friction it does not model,
//! noise) and a first-order filter, not the true force.

use crate::devices::HalError;
use crate::sim::rng::Rng;
use moca_model::algorithms::{frame_jacobian, frame_placement, ReferenceFrame};
use moca_model::friction::{friction_torques, PANDA_FRICTION};
use moca_model::spatial::{Inertia, Se3};
use moca_model::terms::compute_all_terms;
use moca_model::{Data, Model};
use moca_msgs::{ArmState, ARM_DOF};
use nalgebra::{Cholesky, Matrix3, SMatrix, SVector, Vector3};
use serde::Deserialize;
use std::f64::consts::{FRAC_PI_2, FRAC_PI_4};

/// The plant's parameters (`[arm]` of a scenario); a key left out takes its default.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ArmPlantConfig {
    /// Joint positions at start (rad).
    pub initial_q: [f64; ARM_DOF],
    /// Apply Gaz et al.'s joint friction.
    pub friction: bool,
    /// RK4 sub-steps per cycle.
    pub substeps: usize,
    /// Stiffness of the joint-limit stops (Nm/rad).
    pub stop_stiffness: f64,
    /// Damping of the stops (Nm s/rad).
    pub stop_damping: f64,
    /// Standard deviation of the noise on the external-torque estimate (Nm).
    pub estimate_noise: f64,
    /// Share of the friction torque the robot's estimator does not model.
    pub estimate_friction_residual: f64,
    /// Cutoff of the estimator's filter (Hz).
    pub estimate_cutoff_hz: f64,
    /// The robot is told the payload once grasped (libfranka's `setLoad`): it compensates its
    /// weight and leaves it out of the wrench estimate. Not told, the arm sags under it and
    /// the estimate shows its weight.
    pub knows_payload: bool,
    /// The robot adds its gravity model to the command, as the Panda does; off, the command
    /// must hold the arm up itself.
    pub compensates_gravity: bool,
}

impl Default for ArmPlantConfig {
    fn default() -> Self {
        Self {
            initial_q: [0.0, -FRAC_PI_4, 0.0, -3.0 * FRAC_PI_4, 0.0, FRAC_PI_2, FRAC_PI_4],
            friction: true,
            substeps: 4,
            stop_stiffness: 5000.0,
            stop_damping: 20.0,
            estimate_noise: 0.05,
            estimate_friction_residual: 0.2,
            estimate_cutoff_hz: 20.0,
            knows_payload: true,
            compensates_gravity: true,
        }
    }
}

/// The arm plant. `step` advances it by one cycle with the last command.
pub struct ArmPlant {
    cfg: ArmPlantConfig,
    nominal: Model,
    loaded: Option<Model>,
    holding: bool,
    data: Data,
    nominal_data: Data,
    tcp: usize,
    q: SVector<f64, ARM_DOF>,
    dq: SVector<f64, ARM_DOF>,
    tau_cmd: [f64; ARM_DOF],
    commanded_since_step: bool,
    on_time: u128,
    wrench: [f64; 6],
    tau_ext_filtered: [f64; ARM_DOF],
    last_tau_j: [f64; ARM_DOF],
    dtau_j: [f64; ARM_DOF],
    time_ns: u64,
    rng: Rng,
}

/// A plant that cannot be built.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ArmPlantError {
    /// The model is not a 7-joint arm with the frame.
    #[error("the sim arm needs a 7-joint arm model with frame `{0}`")]
    Model(String),
    /// A parameter out of range.
    #[error("sim arm `{0}` out of range")]
    Range(&'static str),
}

impl ArmPlant {
    /// The plant of `model` (the arm alone, with its hand), TCP frame `tcp`, payload
    /// `payload` (mass in kg at the TCP) carried when [`ArmPlant::set_holding`] says so.
    pub fn new(model: Model, tcp: &str, payload: f64, cfg: ArmPlantConfig, seed: u64) -> Result<Self, ArmPlantError> {
        let tcp_id = model.frame_id(tcp).map_err(|_| ArmPlantError::Model(tcp.into()))?;
        if model.nv() != ARM_DOF {
            return Err(ArmPlantError::Model(tcp.into()));
        }
        if cfg.substeps == 0 || cfg.substeps > 100 {
            return Err(ArmPlantError::Range("substeps"));
        }
        for (key, v) in [
            ("stop_stiffness", cfg.stop_stiffness),
            ("stop_damping", cfg.stop_damping),
            ("estimate_noise", cfg.estimate_noise),
            ("estimate_friction_residual", cfg.estimate_friction_residual),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(ArmPlantError::Range(key));
            }
        }
        if !(cfg.estimate_cutoff_hz.is_finite() && cfg.estimate_cutoff_hz > 0.0) {
            return Err(ArmPlantError::Range("estimate_cutoff_hz"));
        }
        if !(payload.is_finite() && payload >= 0.0) {
            return Err(ArmPlantError::Range("payload"));
        }
        let loaded = (payload > 0.0).then(|| {
            let mut m = model.clone();
            let frame = &m.frames[tcp_id];
            let point = Inertia {
                mass: payload,
                com: Vector3::zeros(),
                inertia: Matrix3::zeros(),
            };
            let j = frame.joint;
            let carried = frame.placement.act_inertia(&point);
            m.joints[j].inertia = m.joints[j].inertia.add(&carried);
            m
        });
        Ok(Self {
            data: Data::new(&model),
            nominal_data: Data::new(&model),
            tcp: tcp_id,
            nominal: model,
            loaded,
            holding: false,
            q: SVector::from_column_slice(&cfg.initial_q),
            dq: SVector::zeros(),
            tau_cmd: [0.0; ARM_DOF],
            commanded_since_step: true,
            on_time: u128::MAX,
            wrench: [0.0; 6],
            tau_ext_filtered: [0.0; ARM_DOF],
            last_tau_j: [0.0; ARM_DOF],
            dtau_j: [0.0; ARM_DOF],
            time_ns: 0,
            rng: Rng::new(seed, 0xA53),
            cfg,
        })
    }

    /// The external wrench the world applies at the TCP, in the arm base's axes (N, Nm).
    pub fn set_external_wrench(&mut self, wrench: [f64; 6]) {
        self.wrench = wrench;
    }

    /// Whether the hand carries the payload.
    pub fn set_holding(&mut self, holding: bool) {
        self.holding = holding && self.loaded.is_some();
    }

    /// Joint positions and velocities.
    pub fn joints(&self) -> ([f64; ARM_DOF], [f64; ARM_DOF]) {
        let mut q = [0.0; ARM_DOF];
        let mut dq = [0.0; ARM_DOF];
        q.copy_from_slice(self.q.as_slice());
        dq.copy_from_slice(self.dq.as_slice());
        (q, dq)
    }

    /// Sets the joint state (tests, scenario start).
    pub fn set_joints(&mut self, q: &[f64; ARM_DOF], dq: &[f64; ARM_DOF]) {
        self.q = SVector::from_column_slice(q);
        self.dq = SVector::from_column_slice(dq);
    }

    /// The TCP's placement in the arm base frame at the current state.
    pub fn tcp_placement(&mut self) -> Se3 {
        moca_model::algorithms::forward_kinematics(&self.nominal, &mut self.nominal_data, self.q.as_slice());
        frame_placement(&self.nominal, &self.nominal_data, self.tcp)
    }

    /// Kinetic plus potential energy of the arm (with the payload when held).
    pub fn energy(&mut self) -> f64 {
        let model = match (&self.loaded, self.holding) {
            (Some(m), true) => m,
            _ => &self.nominal,
        };
        let t = moca_model::algorithms::kinetic_energy(model, &mut self.data, self.q.as_slice(), self.dq.as_slice());
        t + moca_model::algorithms::potential_energy(model, &self.data)
    }

    /// The joint accelerations at (q, dq) under the held command, and the external joint
    /// torque as the robot's estimator sees it (the world's wrench, plus the payload's weight
    /// unless the estimator knows the payload).
    fn acceleration(
        &mut self,
        q: &SVector<f64, ARM_DOF>,
        dq: &SVector<f64, ARM_DOF>,
    ) -> (SVector<f64, ARM_DOF>, SVector<f64, ARM_DOF>) {
        let model = match (&self.loaded, self.holding) {
            (Some(m), true) => m,
            _ => &self.nominal,
        };
        compute_all_terms(model, &mut self.data, q.as_slice(), dq.as_slice());
        frame_jacobian(model, &mut self.data, self.tcp, ReferenceFrame::WorldAligned);
        let j = SMatrix::<f64, 6, ARM_DOF>::from_fn(|r, c| self.data.jacobian[(r, c)]);
        let m = SMatrix::<f64, ARM_DOF, ARM_DOF>::from_fn(|r, c| self.data.mass_matrix[(r, c)]);
        let g_true = SVector::<f64, ARM_DOF>::from_fn(|r, _| self.data.gravity_torque[r]);
        let c_dq = SVector::<f64, ARM_DOF>::from_fn(|r, _| self.data.coriolis_torque[r]);
        // The robot's own gravity compensation uses its nominal model.
        let g_comp = if !self.cfg.compensates_gravity {
            SVector::zeros()
        } else if self.holding && !self.cfg.knows_payload {
            moca_model::algorithms::gravity(&self.nominal, &mut self.nominal_data, q.as_slice(), &[0.0; ARM_DOF]);
            SVector::<f64, ARM_DOF>::from_fn(|r, _| self.nominal_data.tau[r])
        } else {
            g_true
        };
        let external = j.transpose() * SVector::<f64, 6>::from_column_slice(&self.wrench);
        let mut tau = SVector::<f64, ARM_DOF>::from_column_slice(&self.tau_cmd) + g_comp - g_true + external - c_dq;
        if self.cfg.friction {
            let mut f = [0.0; ARM_DOF];
            friction_torques(&PANDA_FRICTION, dq.as_slice(), &mut f);
            tau -= SVector::<f64, ARM_DOF>::from_column_slice(&f);
        }
        for (i, limit) in self.nominal.joints[1..].iter().enumerate() {
            let (lo, hi) = limit.position_limits;
            if q[i] > hi {
                tau[i] -= self.cfg.stop_stiffness * (q[i] - hi) + self.cfg.stop_damping * dq[i].max(0.0);
            } else if q[i] < lo {
                tau[i] += self.cfg.stop_stiffness * (lo - q[i]) - self.cfg.stop_damping * dq[i].min(0.0);
            }
        }
        let ddq = Cholesky::new(m).map(|c| c.solve(&tau)).unwrap_or_else(SVector::zeros);
        // Whatever the robot's model does not explain shows in its estimate.
        let seen = if self.cfg.compensates_gravity {
            external + g_comp - g_true
        } else {
            external
        };
        (ddq, seen)
    }

    /// Advances the plant by `dt` seconds with the command held.
    pub fn step(&mut self, dt: f64) {
        let h = dt / self.cfg.substeps as f64;
        let mut seen = SVector::<f64, ARM_DOF>::zeros();
        for _ in 0..self.cfg.substeps {
            let (q0, v0) = (self.q, self.dq);
            let (a1, ext) = self.acceleration(&q0, &v0);
            seen = ext;
            let (a2, _) = self.acceleration(&(q0 + v0 * (h / 2.0)), &(v0 + a1 * (h / 2.0)));
            let v2 = v0 + a1 * (h / 2.0);
            let (a3, _) = self.acceleration(&(q0 + v2 * (h / 2.0)), &(v0 + a2 * (h / 2.0)));
            let v3 = v0 + a2 * (h / 2.0);
            let v4 = v0 + a3 * h;
            let (a4, _) = self.acceleration(&(q0 + v3 * h), &v4);
            self.q = q0 + (v0 + v2 * 2.0 + v3 * 2.0 + v4) * (h / 6.0);
            self.dq = v0 + (a1 + a2 * 2.0 + a3 * 2.0 + a4) * (h / 6.0);
        }
        // The robot's estimate: the external torque it sees, what of the friction it does not
        // model, noise; first-order filtered.
        let mut friction = [0.0; ARM_DOF];
        if self.cfg.friction {
            friction_torques(&PANDA_FRICTION, self.dq.as_slice(), &mut friction);
        }
        let gain = dt / (dt + 1.0 / (2.0 * std::f64::consts::PI * self.cfg.estimate_cutoff_hz));
        for i in 0..ARM_DOF {
            let raw =
                seen[i] - self.cfg.estimate_friction_residual * friction[i] + self.rng.normal(self.cfg.estimate_noise);
            self.tau_ext_filtered[i] += gain * (raw - self.tau_ext_filtered[i]);
        }
        // Link-side torque: what the motors apply (command plus the robot's gravity model).
        moca_model::algorithms::gravity(
            &self.nominal,
            &mut self.nominal_data,
            self.q.as_slice(),
            &[0.0; ARM_DOF],
        );
        let comp = if self.cfg.compensates_gravity { 1.0 } else { 0.0 };
        for i in 0..ARM_DOF {
            let tau_j = self.tau_cmd[i] + comp * self.nominal_data.tau[i];
            self.dtau_j[i] = (tau_j - self.last_tau_j[i]) / dt;
            self.last_tau_j[i] = tau_j;
        }
        self.on_time = (self.on_time << 1) | u128::from(self.commanded_since_step);
        self.commanded_since_step = false;
        self.time_ns += (dt * 1e9).round() as u64;
    }
}

impl ArmPlant {
    /// What the robot reports now, as the FCI does (header left for its writer).
    pub fn state(&mut self) -> ArmState {
        let pose = self.tcp_placement();
        let mut s = ArmState {
            robot_time_ns: self.time_ns,
            ..ArmState::default()
        };
        s.q.copy_from_slice(self.q.as_slice());
        s.dq.copy_from_slice(self.dq.as_slice());
        s.tau_j = self.last_tau_j;
        s.dtau_j = self.dtau_j;
        s.tau_ext_hat_filtered = self.tau_ext_filtered;
        for c in 0..3 {
            for r in 0..3 {
                s.o_t_ee[c * 4 + r] = pose.rotation[(r, c)];
            }
        }
        s.o_t_ee[12..15].copy_from_slice(pose.translation.as_slice());
        s.o_t_ee[15] = 1.0;
        // O_F_ext_hat_K: the estimate through the damped pseudo-inverse of J^T.
        frame_jacobian(
            &self.nominal,
            &mut self.nominal_data,
            self.tcp,
            ReferenceFrame::WorldAligned,
        );
        let j = SMatrix::<f64, 6, ARM_DOF>::from_fn(|r, c| self.nominal_data.jacobian[(r, c)]);
        let mut jjt = j * j.transpose();
        for i in 0..6 {
            jjt[(i, i)] += 1e-4;
        }
        if let Some(ch) = Cholesky::new(jjt) {
            let f = ch.solve(&(j * SVector::<f64, ARM_DOF>::from_column_slice(&self.tau_ext_filtered)));
            s.o_f_ext_hat_k.copy_from_slice(f.as_slice());
        }
        let window = self.on_time & ((1u128 << 100) - 1);
        s.control_command_success_rate = f64::from(window.count_ones()) / 100.0;
        s
    }

    /// A torque command (Nm, gravity excluded) for the next step: it counts as on time.
    pub fn command(&mut self, tau: &[f64; ARM_DOF]) -> Result<(), HalError> {
        if !tau.iter().all(|t| t.is_finite()) {
            // The real robot rejects such a command and stops; the sim keeps the last one
            // and says so.
            return Err(HalError::Fault {
                device: "sim arm",
                reason: "non-finite torque command".into(),
            });
        }
        self.tau_cmd = *tau;
        self.commanded_since_step = true;
        Ok(())
    }

    /// No command for too long: the torque goes to zero (the robot's reflex stops the arm; it
    /// holds itself against gravity and its friction brakes it).
    pub fn stop(&mut self) {
        self.tau_cmd = [0.0; ARM_DOF];
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use moca_model::config::PANDA_URDF;

    fn plant(cfg: ArmPlantConfig) -> ArmPlant {
        ArmPlant::new(Model::from_urdf_str(PANDA_URDF).unwrap(), "panda_hand_tcp", 1.8, cfg, 1).unwrap()
    }

    #[test]
    fn with_no_torque_and_no_friction_energy_is_conserved() {
        for compensates_gravity in [true, false] {
            let mut arm = plant(ArmPlantConfig {
                friction: false,
                compensates_gravity,
                ..ArmPlantConfig::default()
            });
            let (q, _) = arm.joints();
            arm.set_joints(&q, &[0.4, -0.3, 0.5, 0.2, -0.6, 0.4, 0.8]);
            // With the robot's compensation the arm moves as in zero gravity: only the
            // kinetic energy counts; without it, the arm falls and trades potential energy.
            let energy = |arm: &mut ArmPlant| {
                if compensates_gravity {
                    let (q, dq) = arm.joints();
                    moca_model::algorithms::kinetic_energy(&arm.nominal, &mut arm.data, &q, &dq)
                } else {
                    arm.energy()
                }
            };
            let e0 = energy(&mut arm);
            let mut worst = 0.0f64;
            for _ in 0..1000 {
                arm.step(1e-3);
                let (q, _) = arm.joints();
                let inside = arm.nominal.joints[1..]
                    .iter()
                    .zip(q)
                    .all(|(j, q)| q > j.position_limits.0 && q < j.position_limits.1);
                if !inside {
                    break; // a stop is not conservative by design
                }
                worst = worst.max((energy(&mut arm) - e0).abs());
            }
            assert!(
                worst < 1e-6 * (1.0 + e0.abs()),
                "compensation {compensates_gravity}: drift {worst} of {e0} J"
            );
        }
    }

    #[test]
    fn the_robots_own_compensation_holds_the_arm_with_no_command() {
        let mut arm = plant(ArmPlantConfig::default());
        let (q0, _) = arm.joints();
        for _ in 0..2000 {
            arm.command(&[0.0; ARM_DOF]).unwrap();
            arm.step(1e-3);
        }
        let (q, dq) = arm.joints();
        for i in 0..ARM_DOF {
            assert!((q[i] - q0[i]).abs() < 1e-9 && dq[i].abs() < 1e-9, "joint {i} moved");
        }
        // Told the payload (setLoad), the robot holds it too.
        arm.set_holding(true);
        for _ in 0..500 {
            arm.command(&[0.0; ARM_DOF]).unwrap();
            arm.step(1e-3);
        }
        assert!((arm.joints().0[1] - q0[1]).abs() < 1e-9);
        // Not told, the 1.8 kg pull the arm down and show in the estimate as about 17.7 N down.
        let mut arm = plant(ArmPlantConfig {
            knows_payload: false,
            ..ArmPlantConfig::default()
        });
        arm.set_holding(true);
        for _ in 0..300 {
            arm.command(&[0.0; ARM_DOF]).unwrap();
            arm.step(1e-3);
            arm.set_joints(&q0, &[0.0; ARM_DOF]);
        }
        let fz = arm.state().o_f_ext_hat_k[2];
        assert!((fz + 1.8 * 9.80665).abs() < 1.0, "{fz}");
        arm.step(1e-3);
        arm.step(1e-3);
        assert!(
            arm.joints().1.iter().any(|v| v.abs() > 1e-4),
            "the payload must pull the arm"
        );
    }

    #[test]
    fn commanding_gravity_holds_an_arm_that_does_not_compensate_it() {
        let mut arm = plant(ArmPlantConfig {
            compensates_gravity: false,
            ..ArmPlantConfig::default()
        });
        let (q0, _) = arm.joints();
        let mut g = [0.0; ARM_DOF];
        for _ in 0..2000 {
            let (q, _) = arm.joints();
            moca_model::algorithms::gravity(&arm.nominal, &mut arm.nominal_data, &q, &[0.0; ARM_DOF]);
            g.copy_from_slice(arm.nominal_data.tau.as_slice());
            arm.command(&g).unwrap();
            arm.step(1e-3);
        }
        let (q, dq) = arm.joints();
        for i in 0..ARM_DOF {
            assert!((q[i] - q0[i]).abs() < 1e-6 && dq[i].abs() < 1e-6, "joint {i} moved");
        }
        // The same arm with no command falls.
        arm.command(&[0.0; ARM_DOF]).unwrap();
        for _ in 0..200 {
            arm.step(1e-3);
        }
        assert!((arm.joints().0[1] - q0[1]).abs() > 0.01);
    }

    #[allow(clippy::needless_range_loop)] // parallel arrays, indexed alike
    #[test]
    fn the_reported_wrench_is_an_estimate_of_the_true_one() {
        let mut arm = plant(ArmPlantConfig::default());
        let push = [8.0, -3.0, 0.0, 0.0, 0.0, 0.0];
        let (q0, _) = arm.joints();
        for _ in 0..300 {
            arm.set_external_wrench(push);
            arm.command(&[0.0; ARM_DOF]).unwrap();
            arm.step(1e-3);
            // Held in place (as by a stiff controller), so that only the estimate is tested.
            arm.set_joints(&q0, &[0.0; ARM_DOF]);
        }
        let s = arm.state();
        for i in 0..3 {
            assert!((s.o_f_ext_hat_k[i] - push[i]).abs() < 1.0, "{:?}", s.o_f_ext_hat_k);
        }
        assert!(s.o_f_ext_hat_k != push, "an estimate, not the true force");
        assert_eq!(s.control_command_success_rate, 1.0);
        assert!(arm.command(&[f64::NAN; ARM_DOF]).is_err());
    }
}
