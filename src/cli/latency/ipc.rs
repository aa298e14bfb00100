//! `moca latency ipc`: the round trip of the arm-state message between two processes over our
//! topics (the latest-value pattern the arm's state uses, and the queued pattern), beside the
//! floor of the hardware, two threads passing one cache line through an atomic on the same two
//! CPUs, two threads passing the message through a seqlock (the least a one-buffer latest-value
//! exchange of the arm state's 496 bytes can do), the same seqlock with its lines demoted to the shared cache
//! after each write (x86 CLDEMOTE, where the CPU has it: the reader then reads them from the
//! shared cache instead of from the writer's core), and through a ring of four seqlocked slots
//! (which spares the reader the lines the writer is writing), and UDP over loopback with the
//! same payload (busy-polled like ours, and blocking).
//!
//! Every side polls without sleeping at SCHED_OTHER, pinned one to each CPU: a poller never
//! runs at a real-time priority, so it can always be preempted. Transports take turns over
//! several rounds, so a slow moment of the machine falls on all of them.

use super::plot::Buckets;
use super::{start_load, write_json, write_plot, Common, MachineInfo};
use anyhow::{bail, Context as _, Result};
use clap::{Args, ValueEnum};
use moca_msgs::ArmState;
use moca_runtime::clock::monotonic_now_ns;
use moca_runtime::port::{Bus, LatestRead, LatestTopic, LatestWrite, QueueReceive, QueueSend, QueueTopic};
use moca_runtime::rt::{self, RtSettings};
use moca_runtime::stats::Recorder;
use moca_runtime::topic::{self, Context};
use serde::Serialize;
use std::io::{BufRead as _, BufReader};
use std::net::UdpSocket;
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;

/// A round trip not answered within this time is an error (the peer died or hangs).
const ANSWER_TIMEOUT_NS: u64 = 2_000_000_000;
/// Width of the plot's buckets (ns).
const PLOT_BUCKET_NS: u64 = 50;

/// How the two sides exchange the message.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Transport {
    /// Two threads, one atomic cache line (the floor).
    Atomic,
    /// Two threads, a seqlock holding one arm-state message (the floor for this payload).
    Seqlock,
    /// The seqlock, its cache lines demoted to the shared cache after each write (x86
    /// CLDEMOTE; refused where the CPU lacks it).
    SeqlockDemote,
    /// Two threads, a ring of four seqlocked slots of the message and the newest slot's number.
    Ring,
    /// Our latest-value topics (iceoryx2 blackboard), one per direction.
    Latest,
    /// Our queued topics (iceoryx2 publish-subscribe, history 16), one per direction.
    Queue,
    /// UDP over loopback, polled without blocking.
    Udp,
    /// UDP over loopback, blocking receive.
    UdpBlocking,
}

impl Transport {
    fn label(self) -> &'static str {
        match self {
            Transport::Atomic => "atomic cache line (floor)",
            Transport::Seqlock => "seqlock, same payload",
            Transport::SeqlockDemote => "seqlock + CLDEMOTE",
            Transport::Ring => "4-slot ring, same payload",
            Transport::Latest => "moca latest-value topic",
            Transport::Queue => "moca queued topic",
            Transport::Udp => "UDP loopback (polled)",
            Transport::UdpBlocking => "UDP loopback (blocking)",
        }
    }
}

/// `moca latency ipc`.
#[derive(Debug, Clone, Args)]
pub struct IpcArgs {
    /// Round trips per transport and round.
    #[arg(short = 'l', long, default_value_t = 50_000)]
    pub loops: u64,
    /// Rounds; the transports take turns in each.
    #[arg(long, default_value_t = 3)]
    pub rounds: u32,
    /// Untimed round trips before each measurement.
    #[arg(long, default_value_t = 2_000)]
    pub warmup: u64,
    /// CPU of the measuring side.
    #[arg(long, default_value_t = 0)]
    pub cpu_a: usize,
    /// CPU of the echoing side.
    #[arg(long, default_value_t = 1)]
    pub cpu_b: usize,
    /// The transports to measure (default: all).
    #[arg(long, value_enum, value_delimiter = ',')]
    pub transports: Vec<Transport>,
    #[command(flatten)]
    pub common: Common,
}

/// The hidden `latency ipc-echo`: the other process.
#[derive(Debug, Clone, Args)]
pub struct EchoArgs {
    /// Latest, Queue or Udp / UdpBlocking.
    #[arg(long, value_enum)]
    pub transport: Transport,
    /// Instance of the topics.
    #[arg(long, default_value = "latency")]
    pub instance: String,
    /// CPU to pin to.
    #[arg(long)]
    pub cpu: Option<usize>,
    /// Messages to answer before exiting.
    #[arg(long)]
    pub count: u64,
}

/// One transport's round trips.
#[derive(Debug, Clone, Serialize)]
pub struct TransportResult {
    /// Which.
    pub transport: Transport,
    /// Round trips timed.
    pub count: u64,
    /// Round trip (us): min, mean, p50, p99, p99.9, max.
    pub min_us: f64,
    /// Mean.
    pub mean_us: f64,
    /// Median.
    pub p50_us: f64,
    /// 99th percentile.
    pub p99_us: f64,
    /// 99.9th percentile.
    pub p999_us: f64,
    /// Largest.
    pub max_us: f64,
    #[serde(skip)]
    recorder: Recorder,
}

/// The whole run, as JSON.
#[derive(Debug, Clone, Serialize)]
pub struct IpcReport {
    /// Machine.
    pub machine: MachineInfo,
    /// Bytes of one message.
    pub payload_bytes: usize,
    /// CPUs of the two sides.
    pub cpus: [usize; 2],
    /// Per transport.
    pub transports: Vec<TransportResult>,
    /// p50 of our latest-value topic over the atomic floor's.
    pub latest_over_floor_p50: Option<f64>,
    /// p50 of our latest-value topic over the same-payload seqlock's.
    pub latest_over_seqlock_p50: Option<f64>,
    /// p50 of the same-payload slot ring over the atomic floor's.
    pub ring_over_floor_p50: Option<f64>,
    /// p50 of the seqlock with CLDEMOTE over the atomic floor.
    pub seqlock_demote_over_floor_p50: Option<f64>,
    /// p50 of polled UDP over our latest-value topic's.
    pub udp_over_latest_p50: Option<f64>,
    /// p50 of blocking UDP over our latest-value topic's.
    pub udp_blocking_over_latest_p50: Option<f64>,
}

fn pin(cpu: Option<usize>) {
    if cpu.is_some() {
        let report = rt::apply(&RtSettings {
            cpu,
            ..RtSettings::default()
        });
        if report.effective_cpu.is_none() {
            eprintln!("warning: {}", report.affinity);
        }
    }
}

/// Spins until `done()` says the answer is there; an error after [`ANSWER_TIMEOUT_NS`].
#[inline]
fn spin_until(mut done: impl FnMut() -> bool, what: &str, i: u64) -> Result<()> {
    let start = monotonic_now_ns();
    let mut spins = 0u32;
    while !done() {
        spins = spins.wrapping_add(1);
        if spins.is_multiple_of(4096) && monotonic_now_ns() - start > ANSWER_TIMEOUT_NS {
            bail!("{what}: no answer to round trip {i} within 2 s (did the other side die?)");
        }
        std::hint::spin_loop();
    }
    Ok(())
}

fn atomic_round_trips(total: u64, warmup: u64, cpus: [usize; 2], rec: &mut Recorder) -> Result<()> {
    #[repr(align(128))]
    struct Line(AtomicU64);
    let line = Arc::new(Line(AtomicU64::new(0)));
    let echo = {
        let line = line.clone();
        std::thread::spawn(move || {
            pin(Some(cpus[1]));
            for i in 1..=total {
                let start = monotonic_now_ns();
                while line.0.load(Ordering::Acquire) != 2 * i - 1 {
                    if monotonic_now_ns() - start > ANSWER_TIMEOUT_NS {
                        return;
                    }
                    std::hint::spin_loop();
                }
                line.0.store(2 * i, Ordering::Release);
            }
        })
    };
    pin(Some(cpus[0]));
    for i in 1..=total {
        let t0 = monotonic_now_ns();
        line.0.store(2 * i - 1, Ordering::Release);
        spin_until(|| line.0.load(Ordering::Acquire) == 2 * i, "atomic echo thread", i)?;
        let t1 = monotonic_now_ns();
        if i > warmup {
            rec.record(t1 - t0);
        }
    }
    echo.join()
        .map_err(|_| anyhow::anyhow!("the atomic echo thread panicked"))?;
    Ok(())
}

/// The arm-state message in 8-byte words.
/// The round trip's latest-value topics, there and back.
const PING: LatestTopic<ArmState> = LatestTopic::stale_after_ms("latency", "ping", 10);
/// See [`PING`].
const PONG: LatestTopic<ArmState> = LatestTopic::stale_after_ms("latency", "pong", 10);
/// The round trip's queued topics, there and back.
const PING_QUEUE: QueueTopic<ArmState> = QueueTopic::new("latency", "ping_queue");
/// See [`PING_QUEUE`].
const PONG_QUEUE: QueueTopic<ArmState> = QueueTopic::new("latency", "pong_queue");

const WORDS: usize = std::mem::size_of::<ArmState>() / 8;
const _: () = assert!(std::mem::size_of::<ArmState>().is_multiple_of(8) && std::mem::align_of::<ArmState>() == 8);

/// A seqlock holding one message, word by word in relaxed atomics (so that a copy the writer
/// overlaps is a detected race, not undefined behaviour): odd sequence while the writer writes.
#[repr(C, align(128))]
struct Seqlock {
    seq: AtomicU64,
    data: [AtomicU64; WORDS],
}

/// A latest-value exchange between two threads, one writer and one reader.
trait Exchange: Send + Sync + 'static {
    fn new() -> Self;
    /// One writer only.
    fn write(&self, msg: &ArmState);
    /// The newest message if its sequence number differs from `last`, with that number.
    fn read(&self, last: u64) -> Option<(u64, ArmState)>;
}

impl Exchange for Seqlock {
    fn new() -> Self {
        Self {
            seq: AtomicU64::new(0),
            data: std::array::from_fn(|_| AtomicU64::new(0)),
        }
    }

    fn write(&self, msg: &ArmState) {
        // SAFETY: ArmState is a Message (plain data, no padding), 8-aligned and WORDS words long.
        let words = unsafe { &*(msg as *const ArmState as *const [u64; WORDS]) };
        let s = self.seq.load(Ordering::Relaxed);
        self.seq.store(s + 1, Ordering::Relaxed);
        std::sync::atomic::fence(Ordering::Release);
        for (d, w) in self.data.iter().zip(words) {
            d.store(*w, Ordering::Relaxed);
        }
        self.seq.store(s + 2, Ordering::Release);
    }

    /// The message if its sequence differs from `last` and no write overlapped the copy.
    fn read(&self, last: u64) -> Option<(u64, ArmState)> {
        let s1 = self.seq.load(Ordering::Acquire);
        if s1 == last || s1 & 1 == 1 {
            return None;
        }
        let words: [u64; WORDS] = std::array::from_fn(|i| self.data[i].load(Ordering::Relaxed));
        std::sync::atomic::fence(Ordering::Acquire);
        if self.seq.load(Ordering::Relaxed) != s1 {
            return None;
        }
        // SAFETY: every bit pattern is an ArmState (a Message: integers and floats only).
        Some((s1, unsafe { std::mem::transmute::<[u64; WORDS], ArmState>(words) }))
    }
}

/// Whether this CPU has CLDEMOTE (CPUID leaf 7, ECX bit 25).
fn has_cldemote() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        // `__cpuid_count` is a safe function in newer toolchains, an unsafe one in older ones.
        #[allow(unused_unsafe)]
        // SAFETY: CPUID exists on every x86_64 CPU.
        let leaf = unsafe { std::arch::x86_64::__cpuid_count(7, 0) };
        (leaf.ecx >> 25) & 1 == 1
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// A [`Seqlock`] whose writer demotes its cache lines to the shared cache after each write.
#[repr(transparent)]
struct DemotedSeqlock(Seqlock);

impl Exchange for DemotedSeqlock {
    fn new() -> Self {
        Self(Seqlock::new())
    }

    fn write(&self, msg: &ArmState) {
        self.0.write(msg);
        #[cfg(target_arch = "x86_64")]
        {
            let base = &self.0 as *const Seqlock as *const u8;
            for line in 0..std::mem::size_of::<Seqlock>().div_ceil(64) {
                // SAFETY: CLDEMOTE only moves a line of our own object between caches (a NOP
                // where unsupported); the address lies within the object.
                unsafe {
                    std::arch::asm!("cldemote [{0}]", in(reg) base.add(line * 64), options(nostack, preserves_flags))
                };
            }
        }
    }

    fn read(&self, last: u64) -> Option<(u64, ArmState)> {
        self.0.read(last)
    }
}

/// Slots of the ring: the writer writes the slot after the newest, so a reader copying the
/// newest is not in its way.
const RING_SLOTS: usize = 4;

/// Four seqlocked slots of one message and the number of the newest: the writer fills slot
/// `n % 4` (its sequence odd while it writes), then publishes `n`.
#[repr(C, align(128))]
struct SlotRing {
    newest: AtomicU64,
    slots: [Seqlock; RING_SLOTS],
}

impl Exchange for SlotRing {
    fn new() -> Self {
        Self {
            newest: AtomicU64::new(0),
            slots: std::array::from_fn(|_| Seqlock::new()),
        }
    }

    fn write(&self, msg: &ArmState) {
        let n = self.newest.load(Ordering::Relaxed) + 1;
        self.slots[n as usize % RING_SLOTS].write(msg);
        self.newest.store(n, Ordering::Release);
    }

    fn read(&self, last: u64) -> Option<(u64, ArmState)> {
        let n = self.newest.load(Ordering::Acquire);
        if n == last {
            return None;
        }
        // A copy the writer overlapped (it came round the ring) is discarded by the slot.
        self.slots[n as usize % RING_SLOTS].read(0).map(|(_, m)| (n, m))
    }
}

fn exchange_round_trips<E: Exchange>(
    name: &str,
    total: u64,
    warmup: u64,
    cpus: [usize; 2],
    rec: &mut Recorder,
) -> Result<()> {
    let ping = Arc::new(E::new());
    let pong = Arc::new(E::new());
    let echo = {
        let (ping, pong) = (ping.clone(), pong.clone());
        std::thread::spawn(move || {
            pin(Some(cpus[1]));
            let mut last = 0;
            for i in 1..=total {
                let start = monotonic_now_ns();
                loop {
                    if let Some((s, m)) = ping.read(last) {
                        last = s;
                        if m.robot_time_ns == i {
                            pong.write(&m);
                            break;
                        }
                    }
                    if monotonic_now_ns() - start > ANSWER_TIMEOUT_NS {
                        return;
                    }
                    std::hint::spin_loop();
                }
            }
        })
    };
    pin(Some(cpus[0]));
    let mut msg = ArmState::default();
    let mut last = 0;
    for i in 1..=total {
        msg.robot_time_ns = i;
        let t0 = monotonic_now_ns();
        ping.write(&msg);
        spin_until(
            || match pong.read(last) {
                Some((s, m)) => {
                    last = s;
                    m.robot_time_ns == i
                }
                None => false,
            },
            name,
            i,
        )?;
        let t1 = monotonic_now_ns();
        if i > warmup {
            rec.record(t1 - t0);
        }
    }
    echo.join().map_err(|_| anyhow::anyhow!("the {name} panicked"))?;
    Ok(())
}

/// The echo process, started and waited for; killed if still running when dropped.
struct Echo {
    child: Child,
    ready_line: String,
}

impl Echo {
    fn start(transport: Transport, instance: &str, cpu: usize, count: u64) -> Result<Self> {
        let mut child = Command::new(std::env::current_exe().context("cannot find the moca executable")?)
            .args(["latency", "ipc-echo", "--instance", instance, "--cpu", &cpu.to_string()])
            .args(["--count", &count.to_string(), "--transport"])
            .arg(
                transport
                    .to_possible_value()
                    .map_or("latest".into(), |v| v.get_name().to_owned()),
            )
            .stdout(Stdio::piped())
            .spawn()
            .context("cannot start the echo process")?;
        let stdout = child.stdout.take().context("no stdout of the echo process")?;
        let mut ready_line = String::new();
        BufReader::new(stdout).read_line(&mut ready_line)?;
        if !ready_line.starts_with("ready") {
            let status = child.wait()?;
            bail!("the echo process did not start ({status}); see its message above");
        }
        Ok(Self { child, ready_line })
    }

    fn finish(mut self) -> Result<()> {
        let status = self.child.wait()?;
        if !status.success() {
            bail!("the echo process ended with {status}");
        }
        Ok(())
    }
}

impl Drop for Echo {
    fn drop(&mut self) {
        if matches!(self.child.try_wait(), Ok(None)) {
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
    }
}

fn topic_round_trips(
    transport: Transport,
    total: u64,
    warmup: u64,
    cpus: [usize; 2],
    rec: &mut Recorder,
) -> Result<()> {
    let instance = format!("moca-latency-{}-{}", std::process::id(), monotonic_now_ns() % 1_000_000);
    let ctx = Context::new(&instance, "latency-a")?;
    let echo = Echo::start(transport, &instance, cpus[1], total)?;
    pin(Some(cpus[0]));
    let mut msg = ArmState::default();
    let what = "echo process";
    match transport {
        Transport::Latest => {
            let mut ping = ctx.writer(&PING)?;
            let mut pong = ctx.reader(&PONG)?;
            for i in 1..=total {
                let t0 = monotonic_now_ns();
                msg.robot_time_ns = i;
                ping.publish(t0, &mut msg);
                spin_until(|| pong.read_new().is_some_and(|m| m.robot_time_ns == i), what, i)?;
                let t1 = monotonic_now_ns();
                if i > warmup {
                    rec.record(t1 - t0);
                }
            }
        }
        Transport::Queue => {
            let mut ping = ctx.sender(&PING_QUEUE)?;
            let mut pong = ctx.receiver(&PONG_QUEUE)?;
            for i in 1..=total {
                let t0 = monotonic_now_ns();
                msg.robot_time_ns = i;
                ping.send(t0, &mut msg)?;
                let mut failed = None;
                spin_until(
                    || match pong.receive() {
                        Ok(Some(m)) => m.robot_time_ns == i,
                        Ok(None) => false,
                        Err(e) => {
                            failed = Some(e);
                            true
                        }
                    },
                    what,
                    i,
                )?;
                if let Some(e) = failed {
                    return Err(e.into());
                }
                let t1 = monotonic_now_ns();
                if i > warmup {
                    rec.record(t1 - t0);
                }
            }
        }
        _ => bail!("{} is not a topic transport", transport.label()),
    }
    echo.finish()
}

fn udp_round_trips(blocking: bool, total: u64, warmup: u64, cpus: [usize; 2], rec: &mut Recorder) -> Result<()> {
    let transport = if blocking {
        Transport::UdpBlocking
    } else {
        Transport::Udp
    };
    let echo = Echo::start(transport, "udp", cpus[1], total)?;
    let port: u16 = echo
        .ready_line
        .split_whitespace()
        .nth(1)
        .and_then(|p| p.parse().ok())
        .context("the echo process did not say its UDP port")?;
    pin(Some(cpus[0]));
    let sock = UdpSocket::bind("127.0.0.1:0")?;
    sock.connect(("127.0.0.1", port))?;
    let payload = [0u8; std::mem::size_of::<ArmState>()];
    let mut buf = [0u8; std::mem::size_of::<ArmState>() + 64];
    let mut out = payload;
    if blocking {
        sock.set_read_timeout(Some(std::time::Duration::from_nanos(ANSWER_TIMEOUT_NS)))?;
    } else {
        sock.set_nonblocking(true)?;
    }
    for i in 1..=total {
        out[..8].copy_from_slice(&i.to_le_bytes());
        let t0 = monotonic_now_ns();
        sock.send(&out)?;
        if blocking {
            loop {
                let n = sock
                    .recv(&mut buf)
                    .with_context(|| format!("UDP echo: round trip {i}"))?;
                if n >= 8 && buf[..8] == i.to_le_bytes() {
                    break;
                }
            }
        } else {
            let mut failed = None;
            spin_until(
                || match sock.recv(&mut buf) {
                    Ok(n) => n >= 8 && buf[..8] == i.to_le_bytes(),
                    Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => false,
                    Err(e) => {
                        failed = Some(e);
                        true
                    }
                },
                "UDP echo process",
                i,
            )?;
            if let Some(e) = failed {
                return Err(e.into());
            }
        }
        let t1 = monotonic_now_ns();
        if i > warmup {
            rec.record(t1 - t0);
        }
    }
    echo.finish()
}

/// Runs the hidden echo side.
pub fn echo(a: EchoArgs) -> Result<()> {
    use std::io::Write as _;
    pin(a.cpu);
    let mut stdout = std::io::stdout();
    let what = "measuring process";
    match a.transport {
        Transport::Latest => {
            let ctx = Context::new(&a.instance, "latency-b")?;
            let mut ping = ctx.reader(&PING)?;
            let mut pong = ctx.writer(&PONG)?;
            writeln!(stdout, "ready")?;
            stdout.flush()?;
            for i in 1..=a.count {
                let mut got = ArmState::default();
                spin_until(
                    || match ping.read_new() {
                        Some(m) if m.robot_time_ns == i => {
                            got = *m;
                            true
                        }
                        _ => false,
                    },
                    what,
                    i,
                )?;
                pong.publish(monotonic_now_ns(), &mut got);
            }
        }
        Transport::Queue => {
            let ctx = Context::new(&a.instance, "latency-b")?;
            let mut ping = ctx.receiver(&PING_QUEUE)?;
            let mut pong = ctx.sender(&PONG_QUEUE)?;
            writeln!(stdout, "ready")?;
            stdout.flush()?;
            for i in 1..=a.count {
                let mut got = None;
                spin_until(
                    || {
                        got = ping.receive().ok().flatten();
                        got.is_some()
                    },
                    what,
                    i,
                )?;
                if let Some(mut m) = got {
                    pong.send(monotonic_now_ns(), &mut m)?;
                }
            }
        }
        Transport::Udp | Transport::UdpBlocking => {
            let sock = UdpSocket::bind("127.0.0.1:0")?;
            writeln!(stdout, "ready {}", sock.local_addr()?.port())?;
            stdout.flush()?;
            let mut buf = [0u8; 2048];
            if a.transport == Transport::UdpBlocking {
                sock.set_read_timeout(Some(std::time::Duration::from_nanos(ANSWER_TIMEOUT_NS)))?;
            } else {
                sock.set_nonblocking(true)?;
            }
            for i in 1..=a.count {
                let mut got = None;
                if a.transport == Transport::UdpBlocking {
                    got = Some(
                        sock.recv_from(&mut buf)
                            .with_context(|| format!("UDP echo: message {i}"))?,
                    );
                } else {
                    spin_until(
                        || {
                            got = sock.recv_from(&mut buf).ok();
                            got.is_some()
                        },
                        what,
                        i,
                    )?;
                }
                if let Some((n, from)) = got {
                    sock.send_to(&buf[..n], from)?;
                }
            }
        }
        Transport::Atomic | Transport::Seqlock | Transport::SeqlockDemote | Transport::Ring => {
            bail!("the floors run in threads, not in an echo process")
        }
    }
    Ok(())
}

fn result(transport: Transport, rec: Recorder) -> TransportResult {
    let d = rec.distribution();
    let us = |ns: u64| ns as f64 / 1000.0;
    TransportResult {
        transport,
        count: d.count,
        min_us: us(d.min),
        mean_us: us(d.mean),
        p50_us: us(d.p50),
        p99_us: us(d.p99),
        p999_us: us(d.p999),
        max_us: us(d.max),
        recorder: rec,
    }
}

/// Runs `moca latency ipc`.
pub fn run(a: IpcArgs) -> Result<()> {
    let n = rt::online_cpus();
    for (flag, cpu) in [("--cpu-a", a.cpu_a), ("--cpu-b", a.cpu_b)] {
        if cpu >= n {
            bail!("{flag} {cpu}: this machine has CPUs 0..{}", n - 1);
        }
    }
    if a.loops == 0 || a.rounds == 0 {
        bail!("-l and --rounds must be at least 1");
    }
    let transports = if a.transports.is_empty() {
        vec![
            Transport::Atomic,
            Transport::Seqlock,
            Transport::SeqlockDemote,
            Transport::Ring,
            Transport::Latest,
            Transport::Queue,
            Transport::Udp,
            Transport::UdpBlocking,
        ]
        .into_iter()
        .filter(|t| *t != Transport::SeqlockDemote || has_cldemote())
        .collect()
    } else {
        a.transports.clone()
    };
    if transports.contains(&Transport::SeqlockDemote) && !has_cldemote() {
        bail!("this CPU has no CLDEMOTE (CPUID leaf 7, ECX bit 25): leave out seqlock-demote");
    }
    let (cleaned, _) = topic::cleanup_dead_nodes();
    if cleaned > 0 {
        eprintln!("removed the iceoryx2 resources of {cleaned} dead node(s) from earlier runs");
    }
    let (load, machine) = start_load(a.common.load)?;
    let cpus = [a.cpu_a, a.cpu_b];
    eprintln!(
        "moca latency ipc: {} round trips x {} rounds per transport, {} bytes, CPUs {} and {}; {}",
        a.loops,
        a.rounds,
        std::mem::size_of::<ArmState>(),
        cpus[0],
        cpus[1],
        machine.line()
    );
    let mut recs: Vec<Recorder> = transports.iter().map(|_| Recorder::new()).collect();
    let total = a.loops + a.warmup;
    for round in 1..=a.rounds {
        for (t, rec) in transports.iter().zip(recs.iter_mut()) {
            eprintln!("round {round}: {}", t.label());
            // On a thread of its own: pinning it leaves the main thread's affinity, which the
            // echo processes inherit, untouched.
            let (t, warmup) = (*t, a.warmup);
            std::thread::scope(|s| {
                s.spawn(move || match t {
                    Transport::Atomic => atomic_round_trips(total, warmup, cpus, rec),
                    Transport::Seqlock => {
                        exchange_round_trips::<Seqlock>("seqlock echo thread", total, warmup, cpus, rec)
                    }
                    Transport::SeqlockDemote => {
                        exchange_round_trips::<DemotedSeqlock>("demoted seqlock echo thread", total, warmup, cpus, rec)
                    }
                    Transport::Ring => exchange_round_trips::<SlotRing>("ring echo thread", total, warmup, cpus, rec),
                    Transport::Latest | Transport::Queue => topic_round_trips(t, total, warmup, cpus, rec),
                    Transport::Udp => udp_round_trips(false, total, warmup, cpus, rec),
                    Transport::UdpBlocking => udp_round_trips(true, total, warmup, cpus, rec),
                })
                .join()
                .map_err(|_| anyhow::anyhow!("the {} measurement panicked", t.label()))?
            })?;
        }
    }
    drop(load);
    let results: Vec<TransportResult> = transports.iter().zip(recs).map(|(t, r)| result(*t, r)).collect();
    let p50 = |t: Transport| results.iter().find(|r| r.transport == t).map(|r| r.p50_us);
    let ratio = |a: Option<f64>, b: Option<f64>| Some(a? / b?);
    let report = IpcReport {
        machine,
        payload_bytes: std::mem::size_of::<ArmState>(),
        cpus,
        latest_over_floor_p50: ratio(p50(Transport::Latest), p50(Transport::Atomic)),
        latest_over_seqlock_p50: ratio(p50(Transport::Latest), p50(Transport::Seqlock)),
        ring_over_floor_p50: ratio(p50(Transport::Ring), p50(Transport::Atomic)),
        seqlock_demote_over_floor_p50: ratio(p50(Transport::SeqlockDemote), p50(Transport::Atomic)),
        udp_over_latest_p50: ratio(p50(Transport::Udp), p50(Transport::Latest)),
        udp_blocking_over_latest_p50: ratio(p50(Transport::UdpBlocking), p50(Transport::Latest)),
        transports: results,
    };
    println!(
        "{:<28} {:>9} | {:>8} {:>8} {:>8} {:>8} {:>8} {:>9}",
        "round trip (us)", "count", "min", "mean", "p50", "p99", "p99.9", "max"
    );
    for r in &report.transports {
        println!(
            "{:<28} {:>9} | {:>8.2} {:>8.2} {:>8.2} {:>8.2} {:>8.2} {:>9.1}",
            r.transport.label(),
            r.count,
            r.min_us,
            r.mean_us,
            r.p50_us,
            r.p99_us,
            r.p999_us,
            r.max_us
        );
    }
    if let Some(x) = report.latest_over_floor_p50 {
        println!("p50 latest-value topic / atomic floor = {x:.2}");
    }
    if let Some(x) = report.latest_over_seqlock_p50 {
        println!("p50 latest-value topic / seqlock with the same payload = {x:.2}");
    }
    if let Some(x) = report.ring_over_floor_p50 {
        println!("p50 4-slot ring with the same payload / atomic floor = {x:.2}");
    }
    if let Some(x) = report.seqlock_demote_over_floor_p50 {
        println!("p50 seqlock + CLDEMOTE / atomic floor = {x:.2}");
    }
    if let Some(x) = report.udp_over_latest_p50 {
        println!("p50 UDP polled / latest-value topic = {x:.2}");
    }
    if let Some(x) = report.udp_blocking_over_latest_p50 {
        println!("p50 UDP blocking / latest-value topic = {x:.2}");
    }
    if let Some(path) = &a.common.json {
        write_json(path, &report)?;
    }
    if let Some(path) = &a.common.plot {
        let buckets: Vec<Buckets> = report
            .transports
            .iter()
            .map(|r| Buckets::of(&r.recorder, PLOT_BUCKET_NS))
            .collect();
        let series: Vec<_> = report
            .transports
            .iter()
            .zip(&buckets)
            .map(|(r, b)| b.plot(r.transport.label()))
            .collect();
        let title = format!(
            "round trip of {} bytes, {}",
            report.payload_bytes,
            report.machine.line()
        );
        write_plot(path, &title, "round trip (us)", &series)?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A writer publishes messages whose every word is their number while a reader copies
    /// them: each copy must be whole (one number throughout) and no older than the last.
    fn no_copy_is_torn<E: Exchange>() {
        let x = Arc::new(E::new());
        let writer = {
            let x = x.clone();
            std::thread::spawn(move || {
                for n in 1..=200_000u64 {
                    // SAFETY: every bit pattern is an ArmState (a Message).
                    let msg: ArmState = unsafe { std::mem::transmute([n; WORDS]) };
                    x.write(&msg);
                }
            })
        };
        let (mut last, mut reads, mut newest) = (0, 0, 0);
        while newest < 200_000 {
            if let Some((seq, msg)) = x.read(last) {
                // SAFETY: ArmState is WORDS plain words.
                let words: [u64; WORDS] = unsafe { std::mem::transmute(msg) };
                assert!(words.iter().all(|w| *w == words[0]), "a torn copy: {words:?}");
                assert!(words[0] >= newest, "went back from {newest} to {}", words[0]);
                newest = words[0];
                last = seq;
                reads += 1;
            }
        }
        writer.join().unwrap();
        assert!(reads > 0);
    }

    #[test]
    fn a_copy_while_the_writer_writes_is_refused() {
        // The writer's odd sequence: it is between its two stores.
        let lock = Seqlock::new();
        lock.write(&ArmState::default());
        assert!(lock.read(0).is_some());
        lock.seq.store(3, Ordering::Relaxed);
        assert!(lock.read(0).is_none());
        let ring = SlotRing::new();
        ring.write(&ArmState::default());
        assert!(ring.read(0).is_some());
        ring.slots[1].seq.store(3, Ordering::Relaxed);
        assert!(ring.read(0).is_none(), "the newest slot is being rewritten");
    }

    #[test]
    fn a_seqlock_copy_is_never_torn() {
        no_copy_is_torn::<Seqlock>();
    }

    #[test]
    fn a_slot_ring_copy_is_never_torn() {
        no_copy_is_torn::<SlotRing>();
    }
}
