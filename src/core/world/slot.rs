//! What one slot boundary gives back: the slot closed there and what every node observes.

use super::score::{CloseScratch, Closed};
use crate::core::policy::{NodeView, Observation};
use crate::core::vehicle::VehicleState;
use crate::msg::EpisodeEnd;

/// What one slot boundary gives back.
///
/// `Default` is a result with nothing in it, for [`super::Episode::step_into`] to fill.
#[derive(Debug, Clone, PartialEq, Default)]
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
    /// Sets every field but the views (which the episode writes in place).
    pub(super) fn fill(
        &mut self,
        slot: u32,
        t_ns: u64,
        closed: Option<Closed>,
        end: Option<EpisodeEnd>,
        num_uuvs: usize,
        own: &[VehicleState],
    ) {
        (self.slot, self.t_ns, self.closed, self.end) = (slot, t_ns, closed, end);
        self.num_uuvs = num_uuvs;
        self.own.clear();
        self.own.extend_from_slice(own);
    }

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

/// The working arrays of [`super::Episode::step_with`]: what a slot fills and reads and
/// nothing after it (each is written before it is read, at every use), so one `Scratch` serves
/// every episode its owner steps in turn. A caller stepping many worlds on a thread keeps one
/// for all of them: a step then allocates less, and its arrays are the ones the last world's
/// step left in cache.
#[derive(Debug, Default)]
pub struct Scratch {
    /// The true views at an instant ([`super::fleet::Fleet::true_views_into`]).
    pub(super) truth: Vec<NodeView>,
    /// Every vehicle's position at a boundary.
    pub(super) positions: Vec<[f64; 2]>,
    /// The UUVs' positions and velocities for the paper's delta.
    pub(super) uuv_pos: Vec<[f64; 2]>,
    pub(super) uuv_vel: Vec<[f64; 2]>,
    /// Every node's own state at a boundary (copied into the [`SlotResult`] last).
    pub(super) own: Vec<VehicleState>,
    /// [`super::score::Score::close`]'s.
    pub(super) close: CloseScratch,
}
