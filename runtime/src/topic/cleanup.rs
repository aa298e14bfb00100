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
