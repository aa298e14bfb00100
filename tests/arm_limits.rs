//! The arm controller on the Panda's plant under random and adversarial targets: a reference
//! that jumps, a trajectory frozen in mid-motion, a target far outside the workspace, a
//! feed-forward twist no arm can follow. Whatever it is asked, the plant's joints stay within
//! the Panda's position and velocity limits (REFERENCE.md), and the safety stage reports no
//! violation.

use moca::config::MocaConfig;
use moca::nodes::arm::whole_body_model;
use moca_hal::sim::arm::{ArmPlant, ArmPlantConfig};
use moca_model::config::PANDA_URDF;
use moca_model::Model;
use moca_tasks::control::arm::{ArmController, ArmInput, ArmTarget, ControlMode, GainTargets, TargetFrame};
use moca_tasks::control::safety::SafetyConfig;

const DT: f64 = 1e-3;
/// Cycles per case (3 s).
const CYCLES: usize = 3000;

/// xorshift64*: the test's own randomness, from its seed.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> f64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        (self.0.wrapping_mul(0x2545_f491_4f6c_dd1d) >> 11) as f64 / (1u64 << 53) as f64
    }

    fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.next()
    }
}

#[derive(Debug, Clone, Copy)]
enum Case {
    /// The reference jumps up to 1.5 m and a half turn every 0.5 s.
    Jumps,
    /// A trajectory at up to 2 m/s, frozen at a random time (its velocity to zero at once).
    FrozenMidMotion,
    /// A target 10 m away.
    FarOutside,
    /// A still target with a feed-forward twist of up to 5 m/s and 10 rad/s.
    WildTwist,
}

/// The target of `case` at cycle `k`, from the end effector's start pose `ee`.
fn target(case: Case, k: usize, ee: &[f64; 6], rng: &mut Rng, state: &mut ([f64; 6], [f64; 6], usize)) -> ArmTarget {
    let (pose, twist, freeze_at) = state;
    match case {
        Case::Jumps => {
            if k.is_multiple_of(500) {
                for i in 0..3 {
                    pose[i] = ee[i] + rng.uniform(-1.5, 1.5);
                    pose[i + 3] = ee[i + 3] + rng.uniform(-3.1, 3.1);
                }
            }
            ArmTarget::at(pose, &[0.0; 6], TargetFrame::World)
        }
        Case::FrozenMidMotion => {
            if k == 0 {
                *pose = *ee;
                for v in twist.iter_mut().take(3) {
                    *v = rng.uniform(-1.2, 1.2);
                }
                for v in twist.iter_mut().skip(3) {
                    *v = rng.uniform(-2.0, 2.0);
                }
                *freeze_at = (rng.uniform(0.2, 1.5) / DT) as usize;
            }
            if k >= *freeze_at {
                return ArmTarget::at(pose, &[0.0; 6], TargetFrame::World);
            }
            for i in 0..6 {
                pose[i] += twist[i] * DT;
            }
            ArmTarget::at(pose, twist, TargetFrame::World)
        }
        Case::FarOutside => {
            if k == 0 {
                let a = rng.uniform(-3.1, 3.1);
                *pose = [
                    ee[0] + 10.0 * a.cos(),
                    ee[1] + 10.0 * a.sin(),
                    ee[2] + rng.uniform(-5.0, 5.0),
                    ee[3],
                    ee[4],
                    ee[5],
                ];
            }
            ArmTarget::at(pose, &[0.0; 6], TargetFrame::World)
        }
        Case::WildTwist => {
            if k.is_multiple_of(250) {
                *pose = *ee;
                for (i, v) in twist.iter_mut().enumerate() {
                    *v = if i < 3 {
                        rng.uniform(-5.0, 5.0)
                    } else {
                        rng.uniform(-10.0, 10.0)
                    };
                }
            }
            ArmTarget::at(pose, twist, TargetFrame::World)
        }
    }
}

#[test]
fn no_target_drives_a_joint_past_its_limits() {
    let cfg = MocaConfig::builtin().unwrap();
    let limits = SafetyConfig::default();
    let mut fastest = [0.0f64; 7];
    for seed in 1..=6u64 {
        for case in [Case::Jumps, Case::FrozenMidMotion, Case::FarOutside, Case::WildTwist] {
            let mut rng = Rng(0x9e37_79b9_7f4a_7c15 ^ seed.wrapping_mul(0x1234_5678_9abc_def1));
            let mut controller =
                ArmController::new(whole_body_model().unwrap(), cfg.arm.clone(), &cfg.base.whole_body, DT).unwrap();
            let mut plant = ArmPlant::new(
                Model::from_urdf_str(PANDA_URDF).unwrap(),
                &cfg.arm.frame,
                0.0,
                ArmPlantConfig::default(),
                seed,
            )
            .unwrap();
            let mode = if seed % 2 == 0 {
                ControlMode::WholeBody
            } else {
                ControlMode::Decoupled
            };
            let input = |s: &moca_msgs::ArmState, target| ArmInput {
                q: s.q,
                dq: s.dq,
                tau_ext: s.tau_ext_hat_filtered,
                base_pose: [0.0; 3],
                base_velocity: [0.0; 3],
                target,
                mode,
                gains: GainTargets {
                    stiffness: cfg.arm.stiffness,
                    eta_base: 1.0,
                    eta_arm: 1.0,
                    nullspace_scale: 1.0,
                },
                base_reference: None,
            };
            let s = plant.state();
            let ee = controller
                .step(&input(&s, ArmTarget::at(&[0.0; 6], &[0.0; 6], TargetFrame::World)))
                .ee_pose();
            let mut st = ([0.0; 6], [0.0; 6], 0);
            for k in 0..CYCLES {
                let s = plant.state();
                let t = target(case, k, &ee, &mut rng, &mut st);
                let c = controller.step(&input(&s, t));
                assert!(
                    !c.safety.limit_violated,
                    "{case:?}, seed {seed}, {:.3} s: the safety stage saw a joint past its limits",
                    k as f64 * DT
                );
                plant.command(&c.tau).unwrap();
                plant.step(DT);
                let (q, dq) = plant.joints();
                for j in 0..7 {
                    fastest[j] = fastest[j].max(dq[j].abs() / limits.dq_max[j]);
                    assert!(
                        dq[j].abs() <= limits.dq_max[j],
                        "{case:?}, seed {seed}, {:.3} s: joint {} at {:.3} rad/s (limit {})",
                        k as f64 * DT,
                        j + 1,
                        dq[j],
                        limits.dq_max[j]
                    );
                    assert!(
                        (limits.q_min[j]..=limits.q_max[j]).contains(&q[j]),
                        "{case:?}, seed {seed}, {:.3} s: joint {} at {:.3} rad (limits {} .. {})",
                        k as f64 * DT,
                        j + 1,
                        q[j],
                        limits.q_min[j],
                        limits.q_max[j]
                    );
                }
            }
        }
    }
    // The targets did push the joints toward their limits (the test is not a still arm).
    let pushed = fastest.iter().cloned().fold(0.0, f64::max);
    eprintln!("fastest joint speed over its limit: {fastest:.2?}");
    assert!(
        pushed > 0.5,
        "no joint went beyond half its velocity limit ({pushed:.2})"
    );
}
