//! The base process's 1 kHz cycle: the arm's virtual torque on the base in, the admittance of
//! eq. (7) within the base's limits, the velocity command out. A stale or missing torque
//! brings the base to rest within its limits and says so in the command's status.

use moca_runtime::msg::{base_status, BaseCommand, BaseVirtualTorque};
use moca_runtime::topic::Input;
use moca_tasks::control::admittance::{world_to_body, AdmittanceGains, BaseAdmittance};

use crate::config::MocaConfig;

/// The base admittance with the conversions between messages and its input and output.
#[derive(Debug, Clone)]
pub struct BaseCycle {
    admittance: BaseAdmittance,
    haptic: AdmittanceGains,
    whole_body: AdmittanceGains,
}

impl BaseCycle {
    /// The cycle with `config`'s gains and limits, at sampling time `ts` (s).
    pub fn new(config: &MocaConfig, ts: f64) -> anyhow::Result<Self> {
        config.base.haptic.validate()?;
        config.base.whole_body.validate()?;
        Ok(Self {
            admittance: BaseAdmittance::new(ts, config.base.limits)?,
            haptic: config.base.haptic,
            whole_body: config.base.whole_body,
        })
    }

    /// One cycle: the command in the base frame for a base at heading `yaw`. The gains are the
    /// whole-body ones when the torque says it comes from the whole-body law, else the haptic
    /// ones. Allocates nothing.
    pub fn step(&mut self, torque: &Input<BaseVirtualTorque>, yaw: f64) -> BaseCommand {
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
        let out = self.admittance.step(tau, gains);
        if out.limited {
            status |= base_status::LIMITED;
        }
        if out.safe_stop {
            status |= base_status::STALE_INPUT;
        }
        BaseCommand {
            twist: world_to_body(&out.velocity, yaw),
            status,
            ..BaseCommand::default()
        }
    }
}
