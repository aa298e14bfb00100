//! `moca latency fci`: the arm's round trip over the Panda's protocol on loopback, a state sent
//! to its command received, as the robot measures it: a virtual Panda in this process (the sim
//! plant on its 1 kHz clock) driven first by moca's `franka` arm backend, then by the real
//! libfranka 0.9.2 (PyPI `panda-python`), each for the same time on a server of its own, in one
//! run.

use super::{start_load, write_json, Common};
use anyhow::{Context as _, Result};
use clap::Args;
use moca::config::MocaConfig;
use moca::nodes::world::world_robot;
use moca_hal::devices::Arm;
use moca_hal::franka::client::{FrankaArm, FrankaConfig};
use moca_hal::franka::server::{ClockedPlant, ServeConfig, ServeCounters, VirtualPanda};
use moca_hal::franka::JointLimits;
use moca_hal::sim::arm::{ArmPlant, ArmPlantConfig};
use moca_runtime::rt::{self, RtSettings};
use serde::Serialize;
use std::net::Ipv4Addr;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

/// Arguments of `moca latency fci`.
#[derive(Debug, Args)]
pub struct FciArgs {
    /// Seconds each client drives the robot.
    #[arg(long, default_value_t = 10.0)]
    pub seconds: f64,
    /// The loopback address of the first server (the second takes the next one).
    #[arg(long, default_value = "127.0.0.90")]
    pub address: Ipv4Addr,
    /// The Python that has panda-python 1.1.1 (libfranka 0.9.2), for the second client.
    #[arg(long, default_value = "target/venv-panda/bin/python")]
    pub python: PathBuf,
    /// SCHED_FIFO priority of the server's loop and of moca's client (omit for SCHED_OTHER);
    /// libfranka's thread asks for its own highest priority, as it does on the robot.
    #[arg(long)]
    pub priority: Option<u8>,
    #[command(flatten)]
    pub common: Common,
}

/// One client's round trips.
#[derive(Debug, Clone, Serialize)]
pub struct ClientResult {
    /// Who drove the robot.
    pub client: String,
    /// States sent in the torque motion.
    pub states: u64,
    /// Of those, answered in time.
    pub answered: u64,
    /// Round trip (us): min, p50, p99, p99.9, max.
    pub round_trip_us: [f64; 5],
    /// The robot's success rate: lowest, mean.
    pub success_rate: [f64; 2],
}

/// The measurement.
#[derive(Debug, Clone, Serialize)]
pub struct FciReport {
    /// The machine.
    pub machine: super::MachineInfo,
    /// Seconds per client.
    pub seconds: f64,
    /// Each client's result; libfranka's is missing when its Python is not there.
    pub clients: Vec<ClientResult>,
}

fn quantiles_us(mut v: Vec<u64>) -> [f64; 5] {
    if v.is_empty() {
        return [f64::NAN; 5];
    }
    v.sort_unstable();
    let at = |q: f64| v[((v.len() - 1) as f64 * q).round() as usize] as f64 / 1e3;
    [at(0.0), at(0.5), at(0.99), at(0.999), at(1.0)]
}

/// What a server counted, and its round trips (ns).
type Served = (ServeCounters, Vec<u64>);

/// A virtual Panda on `address` in a thread of its own until `stop`; its counts and round trips.
fn server(
    address: Ipv4Addr,
    limits: JointLimits,
    capacity: usize,
    priority: Option<u8>,
    stop: Arc<AtomicBool>,
) -> Result<std::thread::JoinHandle<Result<Served>>> {
    let config = MocaConfig::builtin()?;
    let robot = world_robot(&config)?;
    let (ready_tx, ready_rx) = std::sync::mpsc::channel();
    let handle = std::thread::spawn(move || -> Result<Served> {
        rt::apply(&RtSettings::for_loop(priority, None)).log("fci server");
        let plant = ArmPlant::new(robot.arm, &robot.tcp, 0.0, ArmPlantConfig::default(), 1)?;
        let mut panda = VirtualPanda::bind(ServeConfig::new(address, limits), Box::new(ClockedPlant::new(plant)));
        let _ = ready_tx.send(panda.as_ref().map(|_| ()).map_err(|e| e.to_string()));
        let panda = panda.as_mut().map_err(|e| anyhow::anyhow!("{e}"))?;
        panda.record_round_trips(capacity);
        while !stop.load(Ordering::Relaxed) {
            panda.cycle()?;
        }
        Ok((panda.finish(), panda.take_round_trips()))
    });
    ready_rx
        .recv()
        .context("the server thread ended")?
        .map_err(|e| anyhow::anyhow!(e))?;
    Ok(handle)
}

fn result(client: &str, counters: ServeCounters, trips: Vec<u64>) -> ClientResult {
    ClientResult {
        client: client.into(),
        states: counters.motion_states,
        answered: counters.answered,
        round_trip_us: quantiles_us(trips),
        success_rate: [counters.lowest_success_rate, counters.mean_success_rate()],
    }
}

const LIBFRANKA_LOOP: &str = "import sys, panda_py.libfranka as lf\n\
r = lf.Robot(sys.argv[1])\n\
n = [0]\n\
end = int(float(sys.argv[2]) * 1000)\n\
def cb(s, dt):\n    n[0] += 1\n    t = lf.Torques([0.0] * 7)\n    t.motion_finished = n[0] >= end\n    return t\n\
r.control(cb)\n\
print(n[0])\n";

/// Runs `moca latency fci`.
pub fn run(a: FciArgs) -> Result<()> {
    anyhow::ensure!(
        a.seconds.is_finite() && (0.1..=3600.0).contains(&a.seconds),
        "--seconds {}: must be in 0.1..=3600",
        a.seconds
    );
    anyhow::ensure!(
        a.address.is_loopback(),
        "--address {}: the benchmark serves on loopback only",
        a.address
    );
    anyhow::ensure!(
        a.common.plot.is_none(),
        "--plot: moca latency fci draws no plot (--json writes its figures)"
    );
    let (_load, machine) = start_load(a.common.load)?;
    let limits = JointLimits::of_model(&world_robot(&MocaConfig::builtin()?)?.arm).context("the arm's limits")?;
    let capacity = (a.seconds * 1000.0) as usize + 1000;
    let mut clients = Vec::new();

    // moca's backend, in this thread.
    let stop = Arc::new(AtomicBool::new(false));
    let srv = server(a.address, limits, capacity, a.priority, stop.clone())?;
    {
        rt::apply(&RtSettings::for_loop(a.priority, None)).log("fci client");
        let mut arm = FrankaArm::open(FrankaConfig {
            address: a.address.into(),
            timeout_ms: 100,
            recover: false,
            cutoff_hz: 100.0,
        })?;
        for _ in 0..(a.seconds * 1000.0) as u64 {
            arm.read_state()?;
            arm.write_torque(&[0.0; 7])?;
        }
    }
    stop.store(true, Ordering::Relaxed);
    let (counters, trips) = srv
        .join()
        .map_err(|_| anyhow::anyhow!("the server thread panicked"))??;
    clients.push(result("moca franka backend", counters, trips));

    // libfranka, through panda-python.
    let second = Ipv4Addr::from(u32::from(a.address) + 1);
    if a.python.exists() {
        let stop = Arc::new(AtomicBool::new(false));
        let srv = server(second, limits, capacity, a.priority, stop.clone())?;
        let out = std::process::Command::new(&a.python)
            .args(["-c", LIBFRANKA_LOOP, &second.to_string(), &a.seconds.to_string()])
            .output()
            .with_context(|| format!("cannot run {}", a.python.display()))?;
        stop.store(true, Ordering::Relaxed);
        let (counters, trips) = srv
            .join()
            .map_err(|_| anyhow::anyhow!("the server thread panicked"))??;
        anyhow::ensure!(
            out.status.success(),
            "libfranka's loop failed: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        clients.push(result("libfranka 0.9.2 (panda-python)", counters, trips));
    } else {
        eprintln!(
            "libfranka not measured: no {} (python3 -m venv target/venv-panda && target/venv-panda/bin/pip install \
             panda-python==1.1.1)",
            a.python.display()
        );
    }

    println!(
        "FCI round trip on loopback, a state sent to its command received at the robot, {} s per client\n{}",
        a.seconds,
        machine.line()
    );
    println!(
        "{:<32} {:>7} {:>9} {:>8} {:>8} {:>8} {:>9} {:>8}  success rate lowest / mean",
        "client", "states", "answered", "min us", "p50 us", "p99 us", "p99.9 us", "max us"
    );
    for c in &clients {
        let r = c.round_trip_us;
        println!(
            "{:<32} {:>7} {:>8.3}% {:>8.1} {:>8.1} {:>8.1} {:>9.1} {:>8.1}  {:.2} / {:.4}",
            c.client,
            c.states,
            100.0 * c.answered as f64 / c.states.max(1) as f64,
            r[0],
            r[1],
            r[2],
            r[3],
            r[4],
            c.success_rate[0],
            c.success_rate[1]
        );
    }
    let report = FciReport {
        machine,
        seconds: a.seconds,
        clients,
    };
    if let Some(p) = &a.common.json {
        write_json(p, &report)?;
    }
    Ok(())
}
