//! `moca ros2 base-sim`: a simulated Robotnik driver, the Summit's plant behind the driver's
//! ROS 2 topics (`cmd_vel` in with its 0.2 s watchdog, odometry out at 100 Hz), for the `ros2`
//! base backend (or any ROS 2 node) to drive over DDS. On its own the plant is the scenario's
//! base on this process's 1 kHz clock; with `--world` it is the base of a running `moca sim`'s
//! world, and it measures the round trip over DDS (command delivery, odometry delivery,
//! command to odometry) for the run's report.

use super::latency::hist::UsHistogram;
use super::sim::RunArgs;
use anyhow::Result;
use moca::graph;
use moca_hal::devices::HalError;
use moca_hal::sim::base::BasePlant;
use moca_hal::summit::driver_sim::{ClockedBase, DriverCounters, DriverPlant, RoundTrips, SimDriver, WorldBase};
use moca_msgs::{Odometry, Ros2Stats};
use moca_runtime::clock::monotonic_now_ns;
use moca_runtime::port::{Bus as _, LatestRead, LatestWrite};
use moca_runtime::rt::{self, RtSettings};
use moca_runtime::signals;
use moca_runtime::topic::{Context, LatestReader, LatestWriter};

/// The ROS 2 tools.
#[derive(Debug, clap::Subcommand)]
pub enum Ros2Command {
    /// Serve a simulated Summit driver on ROS 2 (the config's `[devices.ros2]` topics).
    BaseSim(BaseSimArgs),
}

/// Arguments of `moca ros2 base-sim`.
#[derive(Debug, clap::Args)]
pub struct BaseSimArgs {
    /// The scenario's `[base]` is the plant's, the config's `[devices.ros2]` the graph (domain,
    /// topics, interface); `--duration` serves that many seconds (default: until Ctrl-C).
    #[command(flatten)]
    pub run: RunArgs,
    /// Drive the base of the running world of `--instance` instead of a plant of its own.
    #[arg(long)]
    pub world: bool,
    /// The instance of the world (with `--world`).
    #[arg(long, default_value = "default")]
    pub instance: String,
    /// This process's name (its iceoryx2 node, with `--world`).
    #[arg(long, default_value = "ros2")]
    pub process_name: String,
    /// SCHED_FIFO priority 1..=99 of the driver's loop (omit for SCHED_OTHER).
    #[arg(long)]
    pub priority: Option<u8>,
    /// CPU to pin the loop to.
    #[arg(long)]
    pub cpu: Option<usize>,
}

/// Runs `moca ros2`.
pub fn run(cmd: Ros2Command) -> Result<()> {
    match cmd {
        Ros2Command::BaseSim(a) => base_sim(a),
    }
}

/// Latencies past this are counted as beyond the measured range (us).
const LATENCY_LIMIT_US: usize = 200_000;

/// One latency's distribution over the session.
struct Latency {
    histogram: UsHistogram,
    max_ns: u64,
}

impl Latency {
    fn new() -> Self {
        Self {
            histogram: UsHistogram::new(LATENCY_LIMIT_US),
            max_ns: 0,
        }
    }

    fn add(&mut self, samples: &[u64]) {
        for &ns in samples {
            self.histogram.record_ns(ns);
            self.max_ns = self.max_ns.max(ns);
        }
    }

    /// p50, p99 (whole us; infinite past the range), max (us); zero with no samples.
    fn summary_us(&self) -> [f64; 3] {
        if self.histogram.total() == 0 {
            return [0.0; 3];
        }
        let q = |q| self.histogram.quantile_us(q).map_or(f64::INFINITY, |v| v as f64);
        [q(0.5), q(0.99), self.max_ns as f64 * 1e-3]
    }
}

/// The round trip measured with the world's base: the base's odometry as it took it, and
/// where the measurements go.
struct Instrument {
    _ctx: Context,
    odometry: LatestReader<Odometry>,
    stats: LatestWriter<Ros2Stats>,
    command: Latency,
    delivery: Latency,
    round_trip: Latency,
    round_trips: u64,
}

impl Instrument {
    fn open(ctx: Context) -> Result<Self> {
        Ok(Self {
            odometry: ctx.reader(&graph::ODOMETRY)?,
            stats: ctx.writer(&graph::ROS2_STATS)?,
            _ctx: ctx,
            command: Latency::new(),
            delivery: Latency::new(),
            round_trip: Latency::new(),
            round_trips: 0,
        })
    }

    /// Tells the driver of the odometry the base took since the last cycle.
    fn observe(&mut self, driver: &mut SimDriver) {
        if let Some(s) = self.odometry.read(monotonic_now_ns()).fresh() {
            if s.is_new && s.msg.device_stamp_ns > 0 {
                driver.odometry_arrived(s.msg.device_stamp_ns, s.msg.header.stamp_ns);
            }
        }
    }

    fn publish(&mut self, c: &DriverCounters, r: RoundTrips) {
        self.command.add(&r.command_ns);
        self.delivery.add(&r.odometry_ns);
        self.round_trip.add(&r.command_to_odometry_ns);
        self.round_trips += r.command_to_odometry_ns.len() as u64;
        let mut m = Ros2Stats {
            twists: c.twists,
            refused: c.refused,
            malformed: c.malformed,
            wrong_type_peers: c.wrong_type_peers,
            watchdog_stops: c.watchdog_stops,
            odometry: c.odometry,
            odometry_seen: c.odometry_seen,
            round_trips: self.round_trips,
            command_us: self.command.summary_us(),
            odometry_us: self.delivery.summary_us(),
            command_to_odometry_us: self.round_trip.summary_us(),
            ..Ros2Stats::default()
        };
        self.stats.publish(monotonic_now_ns(), &mut m);
    }
}

fn base_sim(args: BaseSimArgs) -> Result<()> {
    let run = args.run.load()?;
    let graph = run.config.devices.ros2.graph();
    let mut instrument = None;
    let plant: Box<dyn DriverPlant> = if args.world {
        let ctx = Context::new(&args.instance, &args.process_name)?;
        let base = WorldBase::open(&ctx)?;
        instrument = Some(Instrument::open(ctx)?);
        Box::new(base)
    } else {
        Box::new(ClockedBase::new(BasePlant::new(run.scenario.base, run.seed)))
    };
    let mut driver = SimDriver::open(&graph, plant)?;
    if instrument.is_some() {
        driver.measure_round_trips();
    }
    signals::install_stop_handler();
    rt::warn_once_if_not_preempt_rt();
    rt::apply(&RtSettings::for_loop(args.priority, args.cpu)).log("ros2 base-sim");
    eprintln!(
        "simulated Summit driver on ROS 2 domain {}: rt/{} in, rt/{} out, {}; Ctrl-C stops",
        graph.domain_id,
        graph.cmd_vel.trim_start_matches('/'),
        graph.odom.trim_start_matches('/'),
        if args.world {
            format!("the base of world `{}`", args.instance)
        } else {
            "its own plant at 1 kHz".to_string()
        }
    );
    let end = (!args.world)
        .then_some(args.run.duration)
        .flatten()
        .map(|d| monotonic_now_ns() + (d * 1e9) as u64);
    let mut cycles = 0u64;
    while !signals::stop_requested() && end.is_none_or(|e| monotonic_now_ns() < e) {
        cycles += 1;
        if let Some(i) = &mut instrument {
            i.observe(&mut driver);
            if cycles.is_multiple_of(1000) {
                i.publish(&driver.counters(), driver.take_round_trips());
            }
        }
        match driver.cycle() {
            Ok(()) => {}
            Err(e @ HalError::Fault { .. }) if instrument.is_some() => {
                tracing::info!("the world's base is gone ({e}): the driver ends");
                break;
            }
            Err(e) => return Err(e.into()),
        }
    }
    let c = driver.counters();
    if let Some(i) = &mut instrument {
        i.publish(&c, driver.take_round_trips());
    }
    println!(
        "cmd_vel taken {}, refused {}, malformed {}; peers of another type {}; watchdog stops {}; \
         odometry sent {}",
        c.twists, c.refused, c.malformed, c.wrong_type_peers, c.watchdog_stops, c.odometry
    );
    Ok(())
}
