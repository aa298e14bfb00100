//! The base process's 1 kHz cycle: the arm's virtual torque on the base in, the admittance of
//! eq. (7) within the base's limits, optionally the collision monitor, the velocity command
//! out. A stale or missing torque, or a brake request, brings the base to rest within its
//! limits and says so in the command's status.

use moca_runtime::msg::{
    base_status, BaseCommand, BaseState, BaseVirtualTorque, FollowMeMsg, ObstacleWindowMsg, OBSTACLE_WINDOW_CELLS,
};
use moca_runtime::periodic::Tick;
use moca_runtime::topic::{Context, Input, LatestReader, LatestWriter};
use moca_tasks::control::admittance::{world_to_body, AdmittanceError, AdmittanceGains, BaseAdmittance};
use moca_tasks::planning::costmap::ObstacleField;
use moca_tasks::planning::costmap::ObstacleWindow;
use moca_tasks::planning::monitor::CollisionMonitor;
use moca_tasks::planning::monitor::MonitorConfig;

use crate::config::MocaConfig;
use crate::node::{run_steps, NodeOptions};
use crate::topics::*;

/// The collision monitor's margin in haptic guidance (m): the worker guides the base with their
/// hand beside it, and must be able to bring it nearer a table or a stand than the 6 cm the
/// monitor keeps in whole-body locomotion, where the robot drives itself.
pub const HAPTIC_MARGIN: f64 = 0.03;

/// The collision monitors of the two laws.
#[derive(Debug, Clone)]
pub struct BaseMonitors {
    whole_body: CollisionMonitor,
    haptic: CollisionMonitor,
}

impl Default for BaseMonitors {
    fn default() -> Self {
        Self {
            whole_body: CollisionMonitor::new(MonitorConfig::default()),
            haptic: CollisionMonitor::new(MonitorConfig {
                margin: HAPTIC_MARGIN,
                ..MonitorConfig::default()
            }),
        }
    }
}

impl BaseMonitors {
    /// The monitor for the law `torque` comes from (the haptic one when there is none).
    fn for_torque(&self, torque: &Input<BaseVirtualTorque>) -> &CollisionMonitor {
        match torque {
            Input::Fresh(s) if s.msg.active != 0 => &self.whole_body,
            _ => &self.haptic,
        }
    }
}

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

    /// One cycle with the collision monitor of the torque's law on `map` for the base at `pose`
    /// (x, y, yaw in the map's frame): the admittance's velocity, limited so the footprint keeps
    /// its margin, in the base frame; the admittance goes on from what was sent. Returns the command and the
    /// share of the velocity the monitor kept. Allocates nothing.
    pub fn step_monitored(
        &mut self,
        torque: &Input<BaseVirtualTorque>,
        pose: &[f64; 3],
        monitors: &BaseMonitors,
        map: &impl ObstacleField,
    ) -> (BaseCommand, f64) {
        let (velocity, mut status) = self.law(torque);
        let limited = monitors.for_torque(torque).limit(map, *pose, velocity);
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

/// The base process's cycle on its topics: the arm's torque, the odometry, the obstacle
/// window and the brake requests in, the velocity command out.
pub struct BaseProcess {
    cycle: BaseCycle,
    monitors: BaseMonitors,
    window: ObstacleWindow,
    torque: LatestReader<BaseVirtualTorque>,
    odometry: LatestReader<BaseState>,
    obstacles: LatestReader<ObstacleWindowMsg>,
    followme: LatestReader<FollowMeMsg>,
    command: LatestWriter<BaseCommand>,
    brakes_seen: Option<u32>,
    slowed: u32,
}

impl BaseProcess {
    /// The cycle with `config`'s parameters, on the topics of `ctx`'s instance.
    pub fn open(ctx: &Context, config: &MocaConfig) -> anyhow::Result<Self> {
        Ok(Self {
            cycle: BaseCycle::new(config, 1e-3)?,
            monitors: BaseMonitors::default(),
            window: ObstacleWindow::new(OBSTACLE_WINDOW_CELLS),
            torque: ctx.latest_reader(BASE_TORQUE.0, BASE_TORQUE.1, BASE_TORQUE_STALE_NS)?,
            odometry: ctx.latest_reader(ODOMETRY.0, ODOMETRY.1, ODOMETRY_STALE_NS)?,
            obstacles: ctx.latest_reader(OBSTACLES.0, OBSTACLES.1, NEVER_STALE)?,
            followme: ctx.latest_reader(FOLLOWME.0, FOLLOWME.1, NEVER_STALE)?,
            command: ctx.latest_writer(BASE_COMMAND.0, BASE_COMMAND.1)?,
            brakes_seen: None,
            slowed: 0,
        })
    }

    /// One cycle at `tick`. Allocates nothing.
    pub fn step(&mut self, tick: &Tick) {
        let now_ns = tick.deadline_ns;
        let torque = self.torque.read(now_ns);
        if let Some(m) = self.obstacles.read_new() {
            // A window that does not fit keeps the last one.
            let _ = crate::wire::window_from_msg(m, &mut self.window);
        }
        if let Some(fm) = self.followme.latest(now_ns) {
            let brakes = fm.msg.brakes;
            if self.brakes_seen.is_some_and(|b| brakes != b) {
                self.cycle.brake();
            }
            self.brakes_seen = Some(brakes);
        }
        let mut command = match self.odometry.read(now_ns) {
            Input::Fresh(s) => {
                let (c, kept) = self
                    .cycle
                    .step_monitored(&torque, &s.msg.pose, &self.monitors, &self.window);
                self.slowed += u32::from(kept < 1.0);
                c
            }
            // Without odometry the monitor cannot tell where the base is: stop.
            _ => BaseCommand {
                status: base_status::STALE_INPUT,
                ..self.cycle.step(&Input::NeverWritten, 0.0)
            },
        };
        command.slowed_cycles = self.slowed;
        self.command.publish(now_ns, &mut command);
    }
}

/// The base process: the admittance and the collision monitor at 1 kHz, three quarters of a
/// period after the sim publishes (a quarter after the arm's torque).
pub fn run_process(opts: &NodeOptions) -> anyhow::Result<()> {
    let config = opts.config.clone();
    run_steps(
        opts,
        1000.0,
        Some(crate::node::phase::BASE),
        move |ctx| BaseProcess::open(ctx, &config),
        BaseProcess::step,
    )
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
