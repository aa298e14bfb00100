//! The `--load` of `moca latency`: every core kept busy with arithmetic, memory copies and
//! page faults while a measurement runs, by stress-ng when it is installed, else by moca's own
//! generator in a child process. Stopped (killed) when the guard drops.

use anyhow::{Context as _, Result};
use clap::Args;
use std::process::{Child, Command, Stdio};

/// The hidden `latency load-worker`.
#[derive(Debug, Clone, Args)]
pub struct LoadArgs {
    /// Worker threads (default: one per online CPU).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Bytes each worker copies back and forth per round.
    #[arg(long, default_value_t = 32 << 20)]
    pub bytes: usize,
}

/// A running load; killed on drop.
#[derive(Debug)]
pub struct Load {
    child: Child,
    name: &'static str,
}

impl Load {
    /// "stress-ng" or "moca".
    pub fn name(&self) -> &'static str {
        self.name
    }
}

impl Drop for Load {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// Starts the load when `on`.
pub fn start_if(on: bool) -> Result<Option<Load>> {
    if !on {
        return Ok(None);
    }
    let cpus = moca_runtime::rt::online_cpus().to_string();
    let stress = Command::new("stress-ng")
        .args([
            "--cpu",
            &cpus,
            "--vm",
            &cpus,
            "--vm-bytes",
            "128M",
            "--timeout",
            "0",
            "--quiet",
        ])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn();
    let load = match stress {
        Ok(child) => Load {
            child,
            name: "stress-ng",
        },
        Err(_) => Load {
            child: Command::new(std::env::current_exe().context("cannot find the moca executable")?)
                .args(["latency", "load-worker"])
                .stdout(Stdio::null())
                .spawn()
                .context("cannot start moca's load generator")?,
            name: "moca",
        },
    };
    // Let the workers reach their steady state before anything is measured.
    std::thread::sleep(std::time::Duration::from_millis(500));
    eprintln!("load: {} keeping {cpus} CPU(s) busy", load.name);
    Ok(Some(load))
}

/// One worker: forever, copy a buffer back and forth, run a dependent floating-point chain,
/// and every few rounds give a buffer back to the system and fault a new one in.
fn work(bytes: usize) -> ! {
    let mut a = vec![1u8; bytes];
    let mut b = vec![2u8; bytes];
    let mut x = 1.0f64;
    let mut round = 0u64;
    loop {
        b.copy_from_slice(&a);
        a.copy_from_slice(&b);
        for _ in 0..200_000 {
            x = (x * 1.000_000_1 + 0.5).sqrt();
        }
        round += 1;
        if round.is_multiple_of(8) {
            a = vec![(round & 0xff) as u8; bytes];
        }
        std::hint::black_box(x);
    }
}

/// Runs the hidden load worker until killed.
pub fn worker(a: LoadArgs) -> Result<()> {
    let n = a.threads.unwrap_or_else(moca_runtime::rt::online_cpus).max(1);
    let bytes = a.bytes.max(4096);
    let handles: Vec<_> = (0..n).map(|_| std::thread::spawn(move || work(bytes))).collect();
    for h in handles {
        let _ = h.join();
    }
    Ok(())
}
