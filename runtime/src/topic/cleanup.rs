//! What processes leave behind: the resources of dead nodes, and which nodes are alive.

use super::{files, quiet_iceoryx2, Ipc};
use iceoryx2::node::NodeView;
use iceoryx2::prelude::*;

/// Removes the iceoryx2 resources of every dead node (a process that died without cleaning up).
/// Returns how many nodes were cleaned and how many could not be.
pub fn cleanup_dead_nodes() -> (usize, usize) {
    quiet_iceoryx2();
    let mut cleaned = 0;
    let mut failed = 0;
    let config = match files::checked_config() {
        Ok(c) => c,
        Err(e) => {
            tracing::warn!("cannot list the bus's nodes: {e}");
            return (0, 0);
        }
    };
    let _ = Node::<Ipc>::list(config, |state| {
        if let NodeState::Dead(view) = state {
            match view.try_remove_stale_resources() {
                Ok(()) => cleaned += 1,
                Err(e) => {
                    tracing::warn!("could not clean a dead iceoryx2 node: {e}");
                    failed += 1;
                }
            }
        }
        CallbackProgression::Continue
    });
    (cleaned, failed)
}

/// A node on the bus, as `moca ps` lists it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct NodeInfo {
    /// Its instance.
    pub instance: String,
    /// Its process (the node's name after the instance).
    pub process: String,
    /// The process that made it, if known.
    pub pid: Option<u32>,
    /// Alive, or dead with its resources still on the bus.
    pub alive: bool,
}

/// Every moca node on the bus (`<instance>/<process>`), alive or dead.
pub fn nodes() -> Vec<NodeInfo> {
    quiet_iceoryx2();
    let mut out = Vec::new();
    let Ok(config) = files::checked_config() else {
        return out;
    };
    let _ = Node::<Ipc>::list(config, |state| {
        let (view, alive): (&dyn NodeView, bool) = match &state {
            NodeState::Alive(v) => (v, true),
            NodeState::Dead(v) => (v, false),
            _ => return CallbackProgression::Continue,
        };
        if let Some(details) = view.details().as_ref() {
            if let Some((instance, process)) = details.name().to_string().split_once('/') {
                out.push(NodeInfo {
                    instance: instance.to_string(),
                    process: process.to_string(),
                    pid: view.id().pid::<Ipc>().ok().map(|p| p.value() as u32),
                    alive,
                });
            }
        }
        CallbackProgression::Continue
    });
    out.sort_by(|a, b| (&a.instance, &a.process).cmp(&(&b.instance, &b.process)));
    out
}

/// Names of the live nodes of `instance` (for diagnostics and tests).
pub fn live_nodes(instance: &str) -> Vec<String> {
    let prefix = format!("{instance}/");
    let mut out = Vec::new();
    let Ok(config) = files::checked_config() else {
        return out;
    };
    let _ = Node::<Ipc>::list(config, |state| {
        if let NodeState::Alive(view) = state {
            if let Some(details) = view.details().as_ref() {
                let name = details.name().to_string();
                if name.starts_with(&prefix) {
                    out.push(name);
                }
            }
        }
        CallbackProgression::Continue
    });
    out
}
