//! The control laws against independent facts: the KKT conditions of problem (10) for random
//! SPD weights, the limits of the weights (14), the discrete admittance against its closed
//! form, the impedance in closed loop on a plant that integrates the arm's dynamics, and the
//! safety stage on adversarial input.

use moca_model::config::{MobileBaseConfig, DEFAULT_MOBILE_BASE, PANDA_URDF};
use moca_model::{Data, Model};
use moca_tasks::control::admittance::{AdmittanceGains, BaseAdmittance, BaseControlConfig, BaseLimits};
use moca_tasks::control::arm::{
    ArmControlConfig, ArmController, ArmInput, ArmOutput, ArmTarget, ControlMode, GainTargets, TargetFrame, ARM_DOF,
    BASE_DOF, WB_DOF,
};
use moca_tasks::control::safety::{ArmDynamics, SafetyConfig, TorqueSafety};
use moca_tasks::control::weighted::{paper_weight_factor, task_space, weighted_torque};
use moca_testkit::SplitMix64 as Rng;
use nalgebra::{Cholesky, SMatrix, SVector};
use std::f64::consts::{FRAC_PI_2, FRAC_PI_4};

fn whole_body() -> Model {
    let arm = Model::from_urdf_str(PANDA_URDF).unwrap();
    let base = MobileBaseConfig::parse(DEFAULT_MOBILE_BASE).unwrap().mobile_base();
    arm.on_mobile_base(&base).unwrap()
}

const ADMITTANCE_WB: [f64; 3] = [32.5, 32.5, 6.5];

/// The paper's whole-body M = diag(M_adm, M_r) and J = [J_v J_r] at a random state.
fn random_problem(model: &Model, data: &mut Data, rng: &mut Rng) -> (SMatrix<f64, 10, 10>, SMatrix<f64, 6, 10>) {
    let mut q = vec![rng.uniform(-3.0, 3.0), rng.uniform(-3.0, 3.0), rng.uniform(-3.1, 3.1)];
    for j in &model.joints[4..] {
        let (lo, hi) = j.position_limits;
        // Away from the limits, where the arm is rarely singular.
        q.push(rng.uniform(lo + 0.2 * (hi - lo), hi - 0.2 * (hi - lo)));
    }
    moca_model::terms::compute_all_terms(model, data, &q, &[0.0; 10]);
    let tcp = model.frame_id("panda_hand_tcp").unwrap();
    moca_model::algorithms::frame_jacobian(model, data, tcp, moca_model::algorithms::ReferenceFrame::WorldAligned);
    let mut m = SMatrix::<f64, 10, 10>::zeros();
    for i in 0..3 {
        m[(i, i)] = ADMITTANCE_WB[i];
    }
    for r in 3..10 {
        for c in 3..10 {
            m[(r, c)] = data.mass_matrix[(r, c)];
        }
    }
    (m, SMatrix::from_fn(|r, c| data.jacobian[(r, c)]))
}

fn random_vector<const N: usize>(rng: &mut Rng, scale: f64) -> SVector<f64, N> {
    SVector::from_fn(|_, _| rng.uniform(-scale, scale))
}

#[test]
fn the_weighted_torque_is_the_constrained_minimum_for_random_spd_weights() {
    let model = whole_body();
    let mut data = Data::new(&model);
    let mut rng = Rng(11);
    for case in 0..50 {
        let (m, j) = random_problem(&model, &mut data, &mut rng);
        let b = SMatrix::<f64, 10, 10>::from_fn(|_, _| rng.uniform(-1.0, 1.0));
        let w = b * b.transpose() + SMatrix::<f64, 10, 10>::identity() * 0.1;
        let w_inv = w.try_inverse().unwrap();
        let n = Cholesky::new(w_inv).unwrap().l();
        let f = random_vector::<6>(&mut rng, 20.0);
        let tau0 = random_vector::<10>(&mut rng, 5.0);
        let chol = Cholesky::new(m).unwrap();
        let (at, _) = task_space(&chol, &j);
        let tau = weighted_torque(&n, &j, &at, &f, &tau0, 0.0).unwrap().tau;

        // Independent check with explicit inverses: the constraint Jbar^T tau = F ...
        let m_inv = m.try_inverse().unwrap();
        let lambda = (j * m_inv * j.transpose()).try_inverse().unwrap();
        let jbar_t = lambda * j * m_inv;
        let err = (jbar_t * tau - f).norm();
        assert!(err < 1e-8 * (1.0 + f.norm()), "case {case}: |Jbar^T tau - F| = {err}");
        // ... and stationarity: W (tau - tau0) is orthogonal to every feasible direction,
        // i.e. to the null space of A = J M^-1 (its basis from the SVD).
        let a = j * m_inv;
        // The null space of A: the eigenvectors of A^T A with the four zero eigenvalues.
        let eig = (a.transpose() * a).symmetric_eigen();
        let mut order: Vec<usize> = (0..10).collect();
        order.sort_by(|x, y| eig.eigenvalues[*x].total_cmp(&eig.eigenvalues[*y]));
        let null: Vec<SVector<f64, 10>> = order[..4]
            .iter()
            .map(|k| eig.eigenvectors.column(*k).into_owned())
            .collect();
        let g = w * (tau - tau0);
        for (k, z) in null.iter().enumerate() {
            let z = *z;
            assert!((a * z).norm() < 1e-9, "null-space basis");
            let dot = z.dot(&g);
            assert!(
                dot.abs() < 1e-8 * (1.0 + g.norm()),
                "case {case}: gradient along null direction {k}: {dot}"
            );
        }
        // A feasible perturbation never lowers the cost.
        let cost = |t: &SVector<f64, 10>| 0.5 * (t - tau0).dot(&(w * (t - tau0)));
        for z in &null {
            let z = z * 0.3;
            assert!(cost(&(tau + z)) >= cost(&tau) - 1e-12 && cost(&(tau - z)) >= cost(&tau) - 1e-12);
        }
    }
}

#[test]
fn a_heavy_base_weight_leaves_the_task_to_the_arm_and_a_heavy_arm_weight_to_the_base() {
    let model = whole_body();
    let mut data = Data::new(&model);
    let mut rng = Rng(12);
    for case in 0..20 {
        let (m, j) = random_problem(&model, &mut data, &mut rng);
        let chol = Cholesky::new(m).unwrap();
        let (at, lambda_inv) = task_space(&chol, &j);
        let f = random_vector::<6>(&mut rng, 20.0);
        let mut tau0 = random_vector::<10>(&mut rng, 3.0);
        tau0.fixed_rows_mut::<3>(0).fill(0.0);
        let solve = |eta_b: f64, eta_a: f64| {
            let mut weights = SVector::<f64, 10>::repeat(eta_a);
            weights.fixed_rows_mut::<3>(0).fill(eta_b);
            let n = paper_weight_factor(&chol, &weights);
            weighted_torque(&n, &j, &at, &f, &tau0, 0.0).unwrap()
        };

        // eta_B -> infinity: the base's share goes to zero and the arm's torque tends to the
        // arm-only law (3) for the wrench that gives the end effector the same acceleration
        // (the constraint still holds): F_r = Lambda_r Lambda^-1 F.
        let m_r: SMatrix<f64, 7, 7> = m.fixed_view::<7, 7>(3, 3).into_owned();
        let j_r: SMatrix<f64, 6, 7> = j.fixed_view::<6, 7>(0, 3).into_owned();
        let mr_inv = m_r.try_inverse().unwrap();
        let lambda_r = (j_r * mr_inv * j_r.transpose()).try_inverse().unwrap();
        let f_r = lambda_r * lambda_inv * f;
        let tau0_r: SVector<f64, 7> = tau0.fixed_rows::<7>(3).into_owned();
        let arm_only = j_r.transpose() * f_r
            + (SMatrix::<f64, 7, 7>::identity() - j_r.transpose() * lambda_r * j_r * mr_inv) * tau0_r;
        let mut last_base = f64::INFINITY;
        let mut last_gap = f64::INFINITY;
        for eta_b in [1.0, 10.0, 100.0, 1000.0] {
            let t = solve(eta_b, 1.0);
            let base = t.task.fixed_rows::<3>(0).norm();
            let gap = (t.tau.fixed_rows::<7>(3) - arm_only).norm();
            assert!(
                base <= last_base && gap <= last_gap,
                "case {case}: not converging at eta_B {eta_b}"
            );
            (last_base, last_gap) = (base, gap);
        }
        assert!(
            last_base < 1e-5 * (1.0 + f.norm()),
            "case {case}: base share {last_base}"
        );
        assert!(
            last_gap < 1e-4 * (1.0 + arm_only.norm()),
            "case {case}: arm gap {last_gap}"
        );

        // eta_A -> infinity: the arm's share goes to zero for a task the base can do alone
        // (an end-effector acceleration in the range of J_v: the base moves x, y and yaw only;
        // the rest of a task stays the arm's whatever its weight).
        let j_v: SMatrix<f64, 6, 3> = j.fixed_view::<6, 3>(0, 0).into_owned();
        let accel = j_v * random_vector::<3>(&mut rng, 1.0);
        let f_base = lambda_inv.cholesky().unwrap().solve(&accel);
        let shares: Vec<f64> = [1.0, 10.0, 100.0, 1000.0]
            .iter()
            .map(|eta_a| {
                let mut weights = SVector::<f64, 10>::repeat(*eta_a);
                weights.fixed_rows_mut::<3>(0).fill(1.0);
                let n = paper_weight_factor(&chol, &weights);
                let zero = SVector::<f64, 10>::zeros();
                weighted_torque(&n, &j, &at, &f_base, &zero, 0.0)
                    .unwrap()
                    .task
                    .fixed_rows::<7>(3)
                    .norm()
            })
            .collect();
        assert!(shares.windows(2).all(|w| w[1] <= w[0]), "case {case}: {shares:?}");
        assert!(
            shares[3] < 1e-4 * (1.0 + shares[0]),
            "case {case}: arm share {shares:?}"
        );
    }
}

#[test]
fn the_discrete_admittance_follows_its_closed_form() {
    let ts = 1e-3;
    let gains = AdmittanceGains {
        mass: [20.0, 20.0, 4.0],
        damping: [40.0, 40.0, 8.0],
    };
    let mut adm = BaseAdmittance::new(ts, BaseLimits::default()).unwrap();
    let tau = [10.0, -6.0, 1.5];
    let steps = 3000; // 3 s = 6 time constants
    let mut worst = [0.0f64; 3];
    let mut crossed = [None; 3];
    for k in 1..=steps {
        let out = adm.step(Some(&tau), &gains);
        assert!(!out.limited, "the limits must stay out of this test");
        let t = k as f64 * ts;
        for i in 0..3 {
            let (m, d) = (gains.mass[i], gains.damping[i]);
            let steady = tau[i] / d;
            // Backward Euler of M v' + D v = tau: v_k = v_inf (1 - (1 + ts D / M)^-k) exactly.
            let discrete = steady * (1.0 - (1.0 + ts * d / m).powi(-k));
            assert!(
                (out.velocity[i] - discrete).abs() < 1e-12 * (1.0 + steady.abs()),
                "eq. 7 at step {k}"
            );
            let continuous = steady * (1.0 - (-t * d / m).exp());
            worst[i] = worst[i].max((out.velocity[i] - continuous).abs() / steady.abs());
            if crossed[i].is_none() && out.velocity[i].abs() >= steady.abs() * (1.0 - (-1.0f64).exp()) {
                crossed[i] = Some(t);
            }
        }
    }
    for i in 0..3 {
        let (m, d) = (gains.mass[i], gains.damping[i]);
        assert!(
            (adm.velocity()[i] - tau[i] / d).abs() < 0.01 * (tau[i] / d).abs(),
            "steady state D^-1 F"
        );
        // The sampling error of backward Euler is about ts D / (2 M) of the step.
        assert!(
            worst[i] < ts * d / m,
            "axis {i}: {:.2e} from the continuous response",
            worst[i]
        );
        let tc = crossed[i].unwrap();
        assert!(
            (tc - m / d).abs() <= 2.0 * ts,
            "axis {i}: 63% at {tc} s, M/D = {} s",
            m / d
        );
    }
}

#[test]
fn the_admittance_keeps_the_base_limits_and_stops_on_bad_input() {
    let ts = 1e-3;
    let gains = AdmittanceGains {
        mass: [1.0, 1.0, 0.1],
        damping: [1.0, 1.0, 0.1],
    };
    let limits = BaseLimits::default();
    let mut adm = BaseAdmittance::new(ts, limits).unwrap();
    let mut rng = Rng(13);
    let mut last = [0.0; 3];
    for k in 0..5000 {
        let tau = match k % 500 {
            0..=99 => [f64::NAN, 0.0, 0.0],
            100..=199 => [1e6, -1e6, 1e5],
            _ => [
                rng.uniform(-500.0, 500.0),
                rng.uniform(-500.0, 500.0),
                rng.uniform(-50.0, 50.0),
            ],
        };
        let out = adm.step(Some(&tau), &gains);
        assert_eq!(out.safe_stop, k % 500 < 100);
        let v = out.velocity;
        assert!(v.iter().all(|x| x.is_finite()));
        assert!(v[0].hypot(v[1]) <= limits.linear_speed + 1e-12);
        assert!(v[2].abs() <= limits.angular_speed + 1e-12);
        assert!((v[0] - last[0]).hypot(v[1] - last[1]) <= limits.linear_acceleration * ts + 1e-12);
        assert!((v[2] - last[2]).abs() <= limits.angular_acceleration * ts + 1e-12);
        last = v;
    }
    // Stale input: decelerate to rest within the limits, and stay there.
    for _ in 0..1000 {
        adm.step(None, &gains);
    }
    assert_eq!(adm.velocity(), [0.0; 3]);
}

/// The arm on a fixed base as a plant: M(q) ddq + C(q, dq) dq = tau_cmd (the robot
/// compensates gravity itself), semi-implicit Euler at 1 kHz with 10 substeps.
struct ArmPlant {
    model: Model,
    data: Data,
    q: [f64; ARM_DOF],
    dq: [f64; ARM_DOF],
}

impl ArmPlant {
    /// The Panda at rest in its ready posture.
    fn at_ready() -> Self {
        let model = Model::from_urdf_str(PANDA_URDF).unwrap();
        Self {
            data: Data::new(&model),
            model,
            q: READY,
            dq: [0.0; 7],
        }
    }

    fn step(&mut self, tau: &[f64; ARM_DOF], dt: f64) {
        let sub = 10;
        let h = dt / sub as f64;
        for _ in 0..sub {
            moca_model::terms::compute_all_terms(&self.model, &mut self.data, &self.q, &self.dq);
            let m = SMatrix::<f64, 7, 7>::from_fn(|r, c| self.data.mass_matrix[(r, c)]);
            let rhs = SVector::<f64, 7>::from_fn(|r, _| tau[r] - self.data.coriolis_torque[r]);
            let ddq = Cholesky::new(m).unwrap().solve(&rhs);
            for i in 0..ARM_DOF {
                self.dq[i] += h * ddq[i];
                self.q[i] += h * self.dq[i];
            }
        }
    }
}

fn controller(cfg: ArmControlConfig) -> ArmController {
    let wb = AdmittanceGains {
        mass: ADMITTANCE_WB,
        damping: [65.0, 65.0, 13.0],
    };
    ArmController::new(whole_body(), cfg, &wb, 1e-3).unwrap()
}

const READY: [f64; 7] = [0.0, -FRAC_PI_4, 0.0, -3.0 * FRAC_PI_4, 0.0, FRAC_PI_2, FRAC_PI_4];

fn input_at(plant: &ArmPlant, target: ArmTarget, stiffness: [f64; 6], scale: f64) -> ArmInput {
    ArmInput {
        q: plant.q,
        dq: plant.dq,
        tau_ext: [0.0; 7],
        base_pose: [0.0; 3],
        base_velocity: [0.0; 3],
        target,
        mode: ControlMode::Decoupled,
        gains: GainTargets {
            stiffness,
            eta_base: 1.0,
            eta_arm: 1.0,
            nullspace_scale: scale,
        },
        base_reference: None,
    }
}

/// Runs the impedance from READY toward the pose 10 cm along `axis` (x or y); returns the
/// final distance to the target in the stiff axes and the largest overshoot past the target
/// along `axis` (m). In the decoupled mode z is free (stiffness 0) and is not counted; in the
/// whole-body mode the base is held by a huge eta_B and every axis is stiff.
fn step_response(mode: ControlMode, damping_ratio: f64, axis: usize) -> (f64, f64) {
    let cfg = ArmControlConfig {
        damping_ratio,
        parameter_filter: 1.0,
        nullspace_stiffness: [0.0; 7],
        ..ArmControlConfig::default()
    };
    let mut plant = ArmPlant::at_ready();
    // A first cycle of a throw-away controller says where the end effector is.
    let probe = controller(cfg.clone()).step(&input_at(
        &plant,
        ArmTarget {
            position: [0.0; 3],
            orientation: [0.0, 0.0, 0.0, 1.0],
            twist: [0.0; 6],
            frame: TargetFrame::World,
        },
        [0.0; 6],
        0.0,
    ));
    let mut target = ArmTarget {
        position: probe.ee_position,
        orientation: probe.ee_orientation,
        twist: [0.0; 6],
        frame: TargetFrame::World,
    };
    let goal = target.position[axis] + 0.1;
    target.position[axis] = goal;
    let mut ctl = controller(cfg);
    let stiffness = [300.0, 300.0, 300.0, 30.0, 30.0, 30.0];
    let mut overshoot = 0.0f64;
    let mut out = Default::default();
    for _ in 0..4000 {
        let mut input = input_at(&plant, target, stiffness, 0.0);
        input.mode = mode;
        input.gains.eta_base = 1e6;
        out = ctl.step(&input);
        assert!(!out.law_failed && !out.safety.fault);
        plant.step(&out.tau, 1e-3);
        overshoot = overshoot.max(out.ee_position[axis] - goal);
    }
    let stiff_axes = if mode == ControlMode::Decoupled { 2 } else { 3 };
    let err = (0..stiff_axes)
        .map(|i| (out.ee_position[i] - target.position[i]).powi(2))
        .sum::<f64>()
        .sqrt();
    (err, overshoot)
}

#[test]
fn the_impedance_converges_without_more_overshoot_than_its_damping_predicts() {
    for mode in [ControlMode::Decoupled, ControlMode::WholeBody] {
        for axis in [0, 1] {
            let (err, overshoot) = step_response(mode, 1.0, axis);
            assert!(err < 1e-3, "{mode:?} axis {axis}: {err} m from the target after 4 s");
            // Critical damping: no overshoot (1 mm for the axes' coupling and the rate limit).
            assert!(
                overshoot < 1e-3,
                "{mode:?} axis {axis}: overshoot {overshoot} m at zeta = 1"
            );
            // zeta = 0.5 predicts exp(-pi zeta / sqrt(1 - zeta^2)) = 16.3 % of the 10 cm step.
            eprintln!("{mode:?} axis {axis} zeta 1: error {err:.2e} m, overshoot {overshoot:.2e} m");
            let (err, overshoot) = step_response(mode, 0.5, axis);
            eprintln!("{mode:?} axis {axis} zeta 0.5: error {err:.2e} m, overshoot {overshoot:.2e} m");
            assert!(err < 2e-3, "{mode:?} axis {axis}: {err} m");
            assert!(
                (overshoot - 0.0163).abs() < 0.005,
                "{mode:?} axis {axis}: overshoot {overshoot} m at zeta = 0.5, 16.3 mm predicted"
            );
        }
    }
}

#[test]
fn null_space_motion_leaves_the_end_effector_still() {
    let mut plant = ArmPlant::at_ready();
    // Pull the posture 0.5 rad away on joints 1, 3 and 5; the end effector must hold.
    let mut posture = READY;
    posture[0] += 0.5;
    posture[2] -= 0.5;
    posture[4] += 0.5;
    let mut ctl = controller(ArmControlConfig {
        posture,
        nullspace_stiffness: [10.0; 7],
        nullspace_damping: [3.0; 7],
        parameter_filter: 1.0,
        ..ArmControlConfig::default()
    });
    let stiffness = [1000.0, 1000.0, 1000.0, 50.0, 50.0, 50.0];
    let mut target = ArmTarget {
        position: [0.0; 3],
        orientation: [0.0, 0.0, 0.0, 1.0],
        twist: [0.0; 6],
        frame: TargetFrame::World,
    };
    let mut first = None;
    let mut worst = 0.0f64;
    for k in 0..3000 {
        let mut input = input_at(&plant, target, stiffness, 1.0);
        input.mode = ControlMode::WholeBody;
        input.gains.eta_base = 1e6; // the base does not move: the arm alone, z stiff too
        let out = ctl.step(&input);
        if k == 0 {
            target.position = out.ee_position;
            target.orientation = out.ee_orientation;
            first = Some(out.ee_position);
        }
        plant.step(&out.tau, 1e-3);
        let p0 = first.unwrap();
        let d: f64 = (0..3).map(|i| (out.ee_position[i] - p0[i]).powi(2)).sum::<f64>().sqrt();
        worst = worst.max(d);
    }
    let moved: f64 = (0..7).map(|i| (plant.q[i] - READY[i]).abs()).fold(0.0, f64::max);
    assert!(moved > 0.1, "the null space did not move the joints ({moved} rad)");
    eprintln!("null space: joints moved up to {moved:.3} rad, the end effector {worst:.2e} m");
    assert!(
        worst < 2e-3,
        "the end effector moved {worst} m during null-space motion"
    );
}

#[test]
fn rate_and_torque_limits_hold_on_adversarial_input() {
    let cfg = SafetyConfig::default();
    let mut safety = TorqueSafety::new(cfg, 1e-3).unwrap();
    let mut rng = Rng(14);
    let mut last = [0.0; 7];
    for k in 0..20_000 {
        let mut q = READY;
        let mut dq = [0.0; 7];
        let mut tau = [0.0; 7];
        for i in 0..7 {
            q[i] += rng.uniform(-3.0, 3.0);
            dq[i] = rng.uniform(-5.0, 5.0);
            tau[i] = match k % 7 {
                0 => rng.uniform(-1e9, 1e9),
                1 => f64::NAN,
                2 => f64::INFINITY,
                3 => 1e308,
                _ => rng.uniform(-200.0, 200.0),
            };
        }
        if k % 11 == 0 {
            dq[3] = f64::NAN;
        }
        let (cmd, status) = safety.step(&q, &dq, &tau, &ArmDynamics::uncoupled(&[rng.uniform(0.01, 3.0); 7]));
        for i in 0..7 {
            assert!(cmd[i].is_finite(), "step {k}: non-finite command");
            assert!(cmd[i].abs() <= cfg.tau_max[i] + 1e-12, "step {k}: torque limit");
            assert!(
                (cmd[i] - last[i]).abs() <= 1.0 + 1e-9,
                "step {k}: rate limit (1000 Nm/s at 1 kHz)"
            );
        }
        if matches!(k % 7, 1 | 2) || k % 11 == 0 {
            assert!(status.fault, "step {k}: bad input must raise the fault flag");
        }
        last = cmd;
    }
}

#[allow(clippy::needless_range_loop)] // parallel arrays, indexed alike
#[test]
fn the_arm_controller_sends_the_safe_command_on_nan_and_recovers() {
    let mut ctl = controller(ArmControlConfig::default());
    let target = ArmTarget {
        position: [0.5, 0.0, 0.5],
        orientation: [1.0, 0.0, 0.0, 0.0],
        twist: [0.0; 6],
        frame: TargetFrame::World,
    };
    let good = ArmInput {
        q: READY,
        dq: [0.1; 7],
        tau_ext: [0.0; 7],
        base_pose: [0.0; 3],
        base_velocity: [0.0; 3],
        target,
        mode: ControlMode::WholeBody,
        gains: GainTargets {
            stiffness: [200.0, 200.0, 200.0, 10.0, 10.0, 10.0],
            eta_base: 8f64.sqrt(),
            eta_arm: 1.0,
            nullspace_scale: 1.0,
        },
        base_reference: None,
    };
    for _ in 0..100 {
        let out = ctl.step(&good);
        assert!(!out.law_failed && !out.safety.fault);
    }
    let mut bad = good;
    bad.q[2] = f64::NAN;
    let out = ctl.step(&bad);
    assert!(out.law_failed && out.safety.fault);
    assert!(out.tau.iter().all(|t| t.is_finite()));
    assert_eq!(out.base_torque, [0.0; BASE_DOF]);
    let mut bad = good;
    bad.target.orientation = [0.0; 4];
    assert!(ctl.step(&bad).law_failed);
    let mut bad = good;
    bad.gains.eta_base = -1.0;
    assert!(ctl.step(&bad).law_failed);
    let out = ctl.step(&good);
    assert!(!out.law_failed && !out.safety.fault);
    // A target 100 m away and a stiffness of 1e6: torques saturate, stay finite and rate-limited.
    let mut far = good;
    far.target.position = [100.0, -50.0, 30.0];
    far.gains.stiffness = [1e6; 6];
    let cfg = ArmControlConfig::default();
    let mut last = out.tau;
    for _ in 0..2000 {
        let out = ctl.step(&far);
        for i in 0..ARM_DOF {
            assert!(out.tau[i].is_finite() && out.tau[i].abs() <= cfg.safety.tau_max[i]);
            assert!((out.tau[i] - last[i]).abs() <= 1.0 + 1e-9);
        }
        assert!(out.base_torque.iter().all(|t| t.is_finite()));
        last = out.tau;
    }
}

#[test]
fn a_mode_change_does_not_step_the_torque() {
    let mut ctl = controller(ArmControlConfig::default());
    let mut input = ArmInput {
        q: READY,
        dq: [0.0; 7],
        tau_ext: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        base_pose: [1.0, 2.0, 0.3],
        base_velocity: [0.0; 3],
        target: ArmTarget {
            position: [1.6, 2.2, 0.8],
            orientation: [1.0, 0.0, 0.0, 0.0],
            twist: [0.0; 6],
            frame: TargetFrame::World,
        },
        mode: ControlMode::Decoupled,
        gains: GainTargets {
            stiffness: [200.0, 200.0, 200.0, 10.0, 10.0, 10.0],
            eta_base: 1.0,
            eta_arm: 1.0,
            nullspace_scale: 1.0,
        },
        base_reference: None,
    };
    // Hold the pose the end effector is at, 2 cm off in x: a small, steady task.
    let mut last = ctl.step(&input);
    input.target.position = last.ee_position;
    input.target.position[0] += 0.02;
    input.target.orientation = last.ee_orientation;
    let mut worst_base = 0.0f64;
    for k in 0..3000 {
        if k == 1000 {
            input.mode = ControlMode::WholeBody;
        }
        if k == 2000 {
            input.gains.eta_base = 8f64.sqrt();
            input.gains.stiffness = [800.0, 800.0, 800.0, 30.0, 30.0, 30.0];
        }
        let out = ctl.step(&input);
        assert!(!out.law_failed);
        // The law's own torque moves by less than the 1 Nm per cycle the rate limit allows.
        assert!(!out.safety.rate_limited, "cycle {k}: the arm torque stepped");
        for i in 0..BASE_DOF {
            worst_base = worst_base.max((out.base_torque[i] - last.base_torque[i]).abs());
        }
        last = out;
    }
    assert_eq!(last.blend, 1.0);
    // The virtual torque changes by a small step per cycle (the cross-fade and the filters),
    // never by the jump of switching laws.
    assert!(worst_base < 0.5, "base torque stepped by {worst_base} in one cycle");
}

#[test]
fn the_project_config_holds_table_one() {
    #[derive(serde::Deserialize)]
    #[allow(dead_code)]
    struct File {
        arm: ArmControlConfig,
        base: BaseControlConfig,
    }
    let text = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../config/moca.toml")).unwrap();
    let file: File = toml::from_str(&text).unwrap();
    assert_eq!(file.base.haptic.mass, [20.0, 20.0, 4.0]);
    assert_eq!(file.base.whole_body.mass, [32.5, 32.5, 6.5]);
    assert_eq!(file.arm.safety.dtau_max, 1000.0);
    let wb = AdmittanceGains {
        mass: file.base.whole_body.mass,
        damping: file.base.whole_body.damping,
    };
    assert_eq!(wb.mass.len() + 7, WB_DOF);
    ArmController::new(whole_body(), file.arm, &wb, 1e-3).unwrap();
    let bad = text.replace("damping_ratio = 1.0", "damping_ratio = 1.0\nstifness = 3");
    let e = toml::from_str::<File>(&bad).err().unwrap().to_string();
    assert!(e.contains("stifness"), "{e}");
}

/// The arm at `q` on a base at `base_pose` in haptic guidance, its hand pushed with `push`
/// (world axes) for 0.2 s: the controller's output, `J_v^T push`, and the whole-body `J`
/// there. The wrench estimate is near the push (within 4 %: the outstretched arm is near a
/// singularity).
fn pushed_in_haptic_guidance(q: [f64; 7], push: SVector<f64, 6>) -> (ArmOutput, SVector<f64, 3>, SMatrix<f64, 6, 10>) {
    let model = whole_body();
    let mut data = Data::new(&model);
    let base_pose = [0.4, -0.3, 0.7];
    let mut wb_q = base_pose.to_vec();
    wb_q.extend_from_slice(&q);
    moca_model::algorithms::forward_kinematics(&model, &mut data, &wb_q);
    let tcp = model.frame_id("panda_hand_tcp").unwrap();
    moca_model::algorithms::frame_jacobian(
        &model,
        &mut data,
        tcp,
        moca_model::algorithms::ReferenceFrame::WorldAligned,
    );
    let j = SMatrix::<f64, 6, 10>::from_fn(|r, c| data.jacobian[(r, c)]);
    let tau_ext = j.fixed_view::<6, 7>(0, 3).transpose() * push;
    let want = j.fixed_view::<6, 3>(0, 0).transpose() * push;
    let mut ctl = controller(ArmControlConfig::default());
    let mut input = ArmInput {
        q,
        dq: [0.0; 7],
        tau_ext: [0.0; 7],
        base_pose,
        base_velocity: [0.0; 3],
        target: ArmTarget {
            position: [0.0; 3],
            orientation: [0.0, 0.0, 0.0, 1.0],
            twist: [0.0; 6],
            frame: TargetFrame::World,
        },
        mode: ControlMode::Decoupled,
        gains: GainTargets {
            stiffness: [200.0, 200.0, 200.0, 10.0, 10.0, 10.0],
            eta_base: 1.0,
            eta_arm: 1.0,
            nullspace_scale: 1.0,
        },
        base_reference: None,
    };
    input.tau_ext.copy_from_slice(tau_ext.as_slice());
    let mut out = ctl.step(&input);
    for _ in 0..200 {
        out = ctl.step(&input);
    }
    for i in 0..6 {
        assert!(
            (out.ee_wrench[i] - push[i]).abs() < 0.05f64.max(0.04 * push.norm()),
            "wrench {:?}",
            out.ee_wrench
        );
    }
    (out, want, j)
}

#[test]
fn a_push_on_the_hand_becomes_the_base_torque_in_haptic_guidance() {
    // A worker pushes the hand with 10 N forward and 4 N sideways (world axes).
    let push = SVector::<f64, 6>::new(10.0, 4.0, 0.0, 0.0, 0.0, 0.0);
    let (out, want, _) = pushed_in_haptic_guidance(READY, push);
    for i in 0..3 {
        assert!(
            (out.base_torque[i] - want[i]).abs() < 0.01 * push.norm(),
            "{:?} vs {}",
            out.base_torque,
            want
        );
    }
    assert_eq!(out.blocked_force, [0.0; 6], "no joint is near a limit");
    // The yaw moment is the push's moment about the base's vertical axis.
    assert!(want[2].abs() > 0.1, "the test needs a lever arm");
}

#[test]
fn the_base_takes_the_push_that_a_joint_at_its_limit_cannot_give() {
    let limits = SafetyConfig::default();
    let margin = limits.limit_margin;
    // The elbow (joint 4) nearly stretched, `depth` of the way into its upper limit's margin.
    let at = |depth: f64| {
        let mut q = READY;
        q[3] = limits.q_max[3] - margin * (1.0 - depth);
        q
    };
    // The worker pulls the hand back toward the base: the outstretched elbow is pushed
    // further open.
    let back = SVector::<f64, 6>::new(-12.0, 0.0, 0.0, 0.0, 0.0, 0.0);
    let (out, want, j) = pushed_in_haptic_guidance(at(0.6), back);
    // The share of the force the controller estimates, along the way the elbow moves the
    // hand: 0.6 of the pull's component there.
    let estimated = SVector::<f64, 6>::from_column_slice(&out.ee_wrench);
    let pull = estimated.fixed_rows::<3>(0).into_owned();
    let way = j.fixed_view::<3, 1>(0, 6).into_owned().normalize();
    assert!(pull.dot(&way) > 0.0, "the pull opens the elbow");
    let expected = way * (0.6 * pull.dot(&way));
    let f = SVector::<f64, 6>::from_column_slice(&out.blocked_force);
    assert!(
        (f.fixed_rows::<3>(0) - expected).norm() < 1e-9 && f.fixed_rows::<3>(3).norm() == 0.0,
        "{f} vs {expected}"
    );
    assert!(f.norm() <= pull.norm(), "never more than the pull");
    // The base gets it beside the pull, the way the pull goes.
    let j_v = j.fixed_view::<6, 3>(0, 0);
    let extra = SVector::<f64, 3>::from_column_slice(&out.base_torque) - j_v.transpose() * estimated;
    assert!((extra - j_v.transpose() * f).norm() < 1e-9, "{extra}");
    assert!(extra[0] < -0.5, "the base is pulled back harder: {extra}");
    assert!((want - j_v.transpose() * estimated).norm() < 0.05 * back.norm());
    // Deeper into the margin, more; outside it, or pushed away from the limit, none.
    let (deeper, ..) = pushed_in_haptic_guidance(at(0.9), back);
    let ratio = deeper.blocked_force[0] / out.blocked_force[0];
    assert!((ratio - 1.5).abs() < 0.05, "0.9 against 0.6 of the way in: {ratio:.3}");
    let (outside, ..) = pushed_in_haptic_guidance(at(-0.5), back);
    assert_eq!(outside.blocked_force, [0.0; 6]);
    let (away, ..) = pushed_in_haptic_guidance(at(0.6), -back);
    assert_eq!(away.blocked_force, [0.0; 6]);
}

#[test]
fn a_target_in_the_base_frame_rides_with_the_base() {
    for frame in [TargetFrame::World, TargetFrame::Base] {
        let mut ctl = controller(ArmControlConfig {
            parameter_filter: 1.0,
            ..ArmControlConfig::default()
        });
        let mut input = ArmInput {
            q: READY,
            dq: [0.0; 7],
            tau_ext: [0.0; 7],
            base_pose: [0.0; 3],
            base_velocity: [0.3, 0.0, 0.1],
            target: ArmTarget {
                position: [0.0; 3],
                orientation: [0.0, 0.0, 0.0, 1.0],
                twist: [0.0; 6],
                frame,
            },
            mode: ControlMode::Decoupled,
            gains: GainTargets {
                stiffness: [200.0, 200.0, 200.0, 10.0, 10.0, 10.0],
                eta_base: 1.0,
                eta_arm: 1.0,
                nullspace_scale: 0.0,
            },
            base_reference: None,
        };
        // The first cycle: where the end effector is, in the target's frame.
        let first = ctl.step(&input);
        let (p, o) = (first.ee_position, first.ee_orientation);
        // At base pose 0 the frames coincide.
        input.target.position = p;
        input.target.orientation = o;
        // The base moves 0.3 m and turns 0.1 rad over a second; the arm's joints do not.
        let mut out = first;
        for k in 1..=1000 {
            input.base_pose = [0.3 * k as f64 / 1000.0, 0.0, 0.1 * k as f64 / 1000.0];
            out = ctl.step(&input);
        }
        let err: f64 = out.pose_error[..3].iter().map(|e| e * e).sum::<f64>().sqrt();
        match frame {
            TargetFrame::Base => assert!(err < 1e-9, "base frame: error {err} m"),
            TargetFrame::World => assert!(err > 0.25, "world frame: error {err} m"),
        }
    }
}

#[test]
fn the_project_config_holds_table_one_for_the_follow_me_machine() {
    let text = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../config/moca.toml")).unwrap();
    let table: toml::Table = toml::from_str(&text).unwrap();
    let c: moca_tasks::followme::FollowMeConfig = table["followme"].clone().try_into().unwrap();
    assert_eq!(
        (c.delta_human, c.delta_safety, c.delta_goal, c.f_th),
        (0.5, 0.7, 1.5, 7.0)
    );
    assert!((c.eta_base_manipulation - 8f64.sqrt()).abs() < 1e-12);
    assert_eq!((c.eta_base_locomotion, c.eta_arm), (1.0, 1.0));
}

/// Whole-body control with the end effector held where it is and the base's reference 10 cm
/// ahead (or no reference): the base through its admittance, integrated; the arm on its
/// plant in the base frame (the base moves slowly: its inertial coupling into the arm is left
/// out). Returns the base's final x and the end effector's largest drift (m).
fn hold_with_base_reference(reference: Option<[f64; 3]>) -> (f64, f64) {
    use moca_tasks::control::arm::BaseReference;
    let mut plant = ArmPlant::at_ready();
    let wb = AdmittanceGains {
        mass: ADMITTANCE_WB,
        damping: [65.0, 65.0, 13.0],
    };
    let mut ctl = controller(ArmControlConfig {
        base_nullspace_stiffness: [150.0, 150.0, 30.0],
        base_nullspace_damping: [40.0, 40.0, 10.0],
        parameter_filter: 1.0,
        ..ArmControlConfig::default()
    });
    let mut admittance = BaseAdmittance::new(1e-3, BaseLimits::default()).unwrap();
    let (mut base, mut velocity) = ([0.0f64; 3], [0.0f64; 3]);
    let mut target = ArmTarget {
        position: [0.0; 3],
        orientation: [0.0, 0.0, 0.0, 1.0],
        twist: [0.0; 6],
        frame: TargetFrame::World,
    };
    let (mut first, mut drift) = (None, 0.0f64);
    for k in 0..6000 {
        let mut input = input_at(&plant, target, [1000.0, 1000.0, 1000.0, 50.0, 50.0, 50.0], 1.0);
        input.mode = ControlMode::WholeBody;
        input.base_pose = base;
        input.base_velocity = velocity;
        input.base_reference = reference.map(|pose| BaseReference {
            pose,
            velocity: [0.0; 3],
        });
        let out = ctl.step(&input);
        assert!(!out.law_failed && !out.safety.fault);
        if k == 0 {
            target.position = out.ee_position;
            target.orientation = out.ee_orientation;
            first = Some(out.ee_position);
        }
        let p0 = first.unwrap();
        drift = drift.max((0..3).map(|i| (out.ee_position[i] - p0[i]).powi(2)).sum::<f64>().sqrt());
        velocity = admittance.step(Some(&out.base_torque), &wb).velocity;
        for i in 0..3 {
            base[i] += velocity[i] * 1e-3;
        }
        plant.step(&out.tau, 1e-3);
    }
    (base[0], drift)
}

#[test]
fn the_base_follows_its_reference_in_the_null_space_of_the_end_effector() {
    // With the reference 10 cm ahead the base goes there and the arm takes up the difference,
    // the end effector held; without one the base stays.
    let (with, drift) = hold_with_base_reference(Some([0.1, 0.0, 0.0]));
    let (without, _) = hold_with_base_reference(None);
    eprintln!("base x with the reference {with:.4} m, without {without:.4} m; end effector drift {drift:.2e} m");
    assert!((with - 0.1).abs() < 0.02, "the base reached {with:.3} m of 0.1");
    assert!(
        without.abs() < 0.01,
        "without a reference the base moved to {without:.3} m"
    );
    assert!(drift < 5e-3, "the end effector moved {drift:.4} m");
}

#[test]
fn a_target_beyond_the_largest_error_pulls_as_hard_as_one_at_it() {
    // No rate or torque limit in the way: the law's own torque comes out.
    let mut cfg = ArmControlConfig {
        parameter_filter: 1.0,
        ..ArmControlConfig::default()
    };
    cfg.safety.dtau_max = 1e12;
    cfg.safety.tau_max = [1e9; 7];
    let torque_toward = |distance: f64| {
        let mut ctl = controller(cfg.clone());
        let mut input = ArmInput {
            q: READY,
            dq: [0.0; 7],
            tau_ext: [0.0; 7],
            base_pose: [0.0; 3],
            base_velocity: [0.0; 3],
            target: ArmTarget::at(&[0.0; 6], &[0.0; 6], TargetFrame::World),
            mode: ControlMode::Decoupled,
            gains: GainTargets {
                stiffness: [200.0, 200.0, 200.0, 10.0, 10.0, 10.0],
                eta_base: 1.0,
                eta_arm: 1.0,
                nullspace_scale: 0.0,
            },
            base_reference: None,
        };
        let mut ee = ctl.step(&input).ee_pose();
        ee[0] += distance * 0.6;
        ee[1] += distance * 0.8;
        input.target = ArmTarget::at(&ee, &[0.0; 6], TargetFrame::World);
        ctl.step(&input).tau
    };
    let max = cfg.max_error[0];
    let (beyond, at, within) = (torque_toward(10.0), torque_toward(max), torque_toward(0.5 * max));
    for i in 0..7 {
        assert!(
            (beyond[i] - at[i]).abs() < 1e-6 * (1.0 + at[i].abs()),
            "joint {i}: {beyond:?} vs {at:?}"
        );
    }
    let norm = |t: &[f64; 7]| t.iter().map(|v| v * v).sum::<f64>().sqrt();
    assert!(
        norm(&within) < 0.75 * norm(&at),
        "half the error pulls less: {within:?} vs {at:?}"
    );
}
