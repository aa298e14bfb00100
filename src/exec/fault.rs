//! Faults injected into a run of either executor: a node of the graph killed or frozen at a
//! simulated time (`moca sim --fault NODE@S[+S]`), and how the report gives each.

use crate::graph;
use anyhow::{bail, Context as _, Result};
use moca_report::record::FaultReport;

/// A node that stops at `at_s` of simulated time: for good (killed: it sends nothing more, not
/// even its actuators' safe command) or for `for_s` (frozen). The lockstep stops stepping it;
/// the process executor sends its process SIGKILL, or SIGSTOP then SIGCONT.
#[derive(Debug, Clone, PartialEq)]
pub struct Fault {
    /// The node.
    pub node: &'static str,
    /// When (simulated s).
    pub at_s: f64,
    /// How long (s); `None`: killed.
    pub for_s: Option<f64>,
}

impl Fault {
    /// Whether the node is down at simulated time `t_ns`.
    pub fn down_at(&self, t_ns: u64) -> bool {
        let t = t_ns as f64 * 1e-9;
        t >= self.at_s && self.for_s.is_none_or(|d| t < self.at_s + d)
    }

    /// `killed`, or `frozen` for a freeze.
    pub fn kind(&self) -> &'static str {
        if self.for_s.is_some() {
            "frozen"
        } else {
            "killed"
        }
    }

    /// The fault as the report gives it, injected at `injected_at_s` (simulated s) into
    /// process `pid` (none in the lockstep).
    pub fn report(&self, injected_at_s: f64, pid: Option<u32>) -> FaultReport {
        FaultReport {
            node: self.node.to_string(),
            kind: self.kind().to_string(),
            at_s: self.at_s,
            for_s: self.for_s,
            injected_at_s,
            pid,
        }
    }
}

impl std::str::FromStr for Fault {
    type Err = anyhow::Error;

    /// `NODE@SECONDS` (killed) or `NODE@SECONDS+SECONDS` (frozen), e.g. `vision@60`,
    /// `planner@60+5`.
    fn from_str(s: &str) -> Result<Self> {
        let (node, when) = s
            .split_once('@')
            .with_context(|| format!("fault `{s}`: NODE@SECONDS or NODE@SECONDS+SECONDS"))?;
        let spec = graph::NODES.iter().find(|n| n.name == node).with_context(|| {
            let names: Vec<_> = graph::NODES.iter().map(|n| n.name).collect();
            format!("fault `{s}`: no node `{node}` (the nodes: {})", names.join(", "))
        })?;
        if spec.name == graph::WORLD.name {
            bail!("fault `{s}`: the world is the simulation itself; a fault is injected into a robot's node");
        }
        let (at, duration) = match when.split_once('+') {
            Some((a, d)) => (a, Some(d)),
            None => (when, None),
        };
        let seconds = |v: &str, what: &str| -> Result<f64> {
            let x: f64 = v
                .parse()
                .with_context(|| format!("fault `{s}`: {what} `{v}` is not a number"))?;
            if !(x.is_finite() && x >= 0.0) {
                bail!("fault `{s}`: {what} {v} must be finite and >= 0");
            }
            Ok(x)
        };
        let for_s = duration.map(|d| seconds(d, "the duration")).transpose()?;
        if for_s == Some(0.0) {
            bail!("fault `{s}`: a freeze of 0 s is no fault");
        }
        Ok(Fault {
            node: spec.name,
            at_s: seconds(at, "the time")?,
            for_s,
        })
    }
}
