//! What one slot boundary gives back: the slot closed there and what every node observes.

use super::score::Closed;
use crate::core::policy::{NodeView, Observation};
use crate::core::vehicle::VehicleState;
use crate::msg::EpisodeEnd;

/// What one slot boundary gives back.
#[derive(Debug, Clone, PartialEq)]
pub struct SlotResult {
    /// The slot that starts here (or would have: the number of slots when the episode ends).
    pub slot: u32,
    /// The boundary's episode time.
    pub t_ns: u64,
    /// The slot that ends here, with its reward (none at slot 0).
    pub closed: Option<Closed>,
    /// The episode ended at this boundary.
    pub end: Option<EpisodeEnd>,
    pub(super) num_uuvs: usize,
    /// Every node's own true state.
    pub(super) own: Vec<VehicleState>,
    /// views[node * n + j]: what `node` knows of node j (its own entry the truth).
    pub(super) views: Vec<NodeView>,
}

impl SlotResult {
    /// Asks for the states and views ([`crate::core::prefetch`]).
    pub fn prefetch(&self) {
        crate::core::prefetch::slice(&self.own);
        crate::core::prefetch::slice(&self.views);
    }

    /// Nodes that observe at this boundary (and decide, unless the episode ended here).
    pub fn num_nodes(&self) -> usize {
        self.own.len()
    }

    /// Every node's true state at this boundary (the UUVs, then the target): what no node
    /// observes, for a centralised critic outside the world.
    pub fn true_states(&self) -> &[VehicleState] {
        &self.own
    }

    /// What `node` (UUVs 0..M, the target M) decides from.
    pub fn observation(&self, node: usize) -> Observation<'_> {
        let n = self.own.len();
        Observation {
            node,
            num_uuvs: self.num_uuvs,
            own: &self.own[node],
            views: &self.views[node * n..(node + 1) * n],
        }
    }
}
