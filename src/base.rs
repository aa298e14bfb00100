//! The base process's 1 kHz cycle: the arm's virtual torque on the base in, the admittance of
//! eq. (7) within the base's limits, optionally the collision monitor, the velocity command
//! out. A stale or missing torque, or a brake request, brings the base to rest within its
//! limits and says so in the command's status.

use moca_runtime::msg::{base_status, BaseCommand, BaseVirtualTorque};
use moca_runtime::topic::Input;
use moca_tasks::control::admittance::{world_to_body, AdmittanceError, AdmittanceGains, BaseAdmittance};
use moca_tasks::planning::costmap::Costmap;
use moca_tasks::planning::monitor::CollisionMonitor;

use crate::config::MocaConfig;

/// The base admittance with the conversions between messages and its input and output.
#[derive(Debug, Clone)]
pub struct BaseCycle {
    admittance: BaseAdmittance,
    haptic: AdmittanceGains,
    whole_body: AdmittanceGains,
    braking: bool,
}

impl BaseCycle {
    /// The cycle with `config`'s gains and limits, at sampling time `ts` (s).
    pub fn new(config: &MocaConfig, ts: f64) -> Result<Self, AdmittanceError> {
        config.base.haptic.validate()?;
        config.base.whole_body.validate()?;
        Ok(Self {
            admittance: BaseAdmittance::new(ts, config.base.limits)?,
            haptic: config.base.haptic,
            whole_body: config.base.whole_body,
            braking: false,
        })
    }

    /// Brings the base to rest at its deceleration limit before it follows the torque again
    /// (visual guidance ended: the robot stops where it is).
    pub fn brake(&mut self) {
        self.braking = true;
    }

    /// One cycle with the collision monitor on `map` for the base at `pose` (x, y, yaw in the
    /// map's frame): the admittance's velocity, limited so the footprint keeps its margin, in
    /// the base frame; the admittance goes on from what was sent. Returns the command and the
    /// share of the velocity the monitor kept. Allocates nothing.
    pub fn step_monitored(
        &mut self,
        torque: &Input<BaseVirtualTorque>,
        pose: &[f64; 3],
        monitor: &CollisionMonitor,
        map: &Costmap,
    ) -> (BaseCommand, f64) {
        let (velocity, mut status) = self.law(torque);
        let limited = monitor.limit(map, *pose, velocity);
        self.admittance.set_velocity(limited.velocity);
        if limited.scale < 1.0 {
            status |= base_status::SLOWED;
        }
        let command = BaseCommand {
            twist: world_to_body(&limited.velocity, pose[2]),
            status,
            ..BaseCommand::default()
        };
        (command, limited.scale)
    }

    /// One cycle: the command in the base frame for a base at heading `yaw`. The gains are the
    /// whole-body ones when the torque says it comes from the whole-body law, else the haptic
    /// ones. Allocates nothing.
    pub fn step(&mut self, torque: &Input<BaseVirtualTorque>, yaw: f64) -> BaseCommand {
        let (velocity, status) = self.law(torque);
        BaseCommand {
            twist: world_to_body(&velocity, yaw),
            status,
            ..BaseCommand::default()
        }
    }

    /// The admittance's velocity (world frame) and the status bits.
    fn law(&mut self, torque: &Input<BaseVirtualTorque>) -> ([f64; 3], u32) {
        let (tau, gains, mut status) = match torque {
            Input::Fresh(s) => {
                let gains = if s.msg.active != 0 {
                    &self.whole_body
                } else {
                    &self.haptic
                };
                (Some(&s.msg.tau), gains, 0)
            }
            Input::Stale(_) | Input::NeverWritten => (None, &self.haptic, base_status::STALE_INPUT),
        };
        let out = if self.braking {
            let out = self.admittance.step(None, gains);
            let v = out.velocity;
            self.braking = v[0].hypot(v[1]) > 1e-3 || v[2].abs() > 1e-3;
            status |= base_status::BRAKING;
            out
        } else {
            let out = self.admittance.step(tau, gains);
            if out.safe_stop {
                status |= base_status::STALE_INPUT;
            }
            out
        };
        if out.limited {
            status |= base_status::LIMITED;
        }
        (out.velocity, status)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::DEFAULT_MOCA_CONFIG;
    use moca_runtime::topic::Sample;

    fn push(tau: f64) -> Input<BaseVirtualTorque> {
        Input::Fresh(Sample {
            msg: BaseVirtualTorque {
                tau: [tau, 0.0, 0.0],
                ..BaseVirtualTorque::default()
            },
            age_ns: 0,
            is_new: true,
        })
    }

    #[test]
    fn a_brake_stops_the_base_at_its_deceleration_limit_then_it_follows_again() {
        let cfg = MocaConfig::parse(DEFAULT_MOCA_CONFIG).unwrap();
        let mut base = BaseCycle::new(&cfg, 1e-3).unwrap();
        // A 10 N push for 2 s: the haptic admittance (D = 40 N s/m) nears 0.25 m/s.
        let mut v = 0.0;
        for _ in 0..2000 {
            v = base.step(&push(10.0), 0.0).twist[0];
        }
        assert!(v > 0.2, "{v}");
        base.brake();
        let decel = cfg.base.limits.linear_acceleration;
        let mut cycles = 0;
        loop {
            let c = base.step(&push(10.0), 0.0);
            cycles += 1;
            if c.status & base_status::BRAKING == 0 {
                break;
            }
            assert!(cycles < 1000, "never stopped");
            let dv = v - c.twist[0];
            assert!(dv <= decel * 1e-3 + 1e-12, "decelerated {dv} in a cycle");
            v = c.twist[0];
        }
        // Braking took v / decel, to the cycle; then the push moves it again.
        assert!(v.abs() < 1e-3);
        assert!((cycles as f64 * 1e-3 - 0.25 / decel).abs() < 0.05, "{cycles} cycles");
        for _ in 0..500 {
            v = base.step(&push(10.0), 0.0).twist[0];
        }
        assert!(v > 0.1, "following again: {v}");
    }
}
