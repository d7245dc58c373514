//! The event-time scheduler (SPEC 6): a priority queue ordered by
//! (time in ns, kind rank, insertion sequence number). No float ever orders events.

use std::cmp::Reverse;
use std::collections::BinaryHeap;

/// Event kinds in rank order: at equal times, a lower rank runs first.
///
/// - `Decode` (the end of a reception, decoded or lost) comes first, so a packet whose last
///   bit arrives exactly at a slot boundary is used by that boundary's decision.
/// - `Decision` closes the previous slot's record, checks the outcome and chooses the slot's
///   commands.
/// - `Disturbance` resamples the held disturbance after the decision at the same instant, so
///   the closed slot's record still holds the disturbance that acted during it.
/// - `Emission` reads the sender's state (the same at any rank of that instant; the order is
///   fixed so the record order is too).
/// - `Substep` integrates physics from its time forward, so it runs last at an instant.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
#[repr(u8)]
pub enum Kind {
    Decode = 0,
    Decision = 1,
    Disturbance = 2,
    Emission = 3,
    Substep = 4,
}

/// An event: when, what kind, and a payload index the owner interprets.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Event {
    pub t_ns: u64,
    pub kind: Kind,
    pub seq: u64,
    /// Owner-defined: a node index, a reception index, ...
    pub payload: u64,
}

/// The queue. Sequence numbers increase with every push, so equal (time, kind) pairs run in
/// insertion order.
#[derive(Debug, Default)]
pub struct Scheduler {
    heap: BinaryHeap<Reverse<(u64, Kind, u64, u64)>>,
    next_seq: u64,
}

impl Scheduler {
    pub fn new() -> Scheduler {
        Scheduler::default()
    }

    /// Enqueues an event and returns its sequence number.
    pub fn push(&mut self, t_ns: u64, kind: Kind, payload: u64) -> u64 {
        let seq = self.next_seq;
        self.next_seq += 1;
        self.heap.push(Reverse((t_ns, kind, seq, payload)));
        seq
    }

    /// Removes and returns the earliest event.
    pub fn pop(&mut self) -> Option<Event> {
        self.heap
            .pop()
            .map(|Reverse((t_ns, kind, seq, payload))| Event {
                t_ns,
                kind,
                seq,
                payload,
            })
    }

    pub fn len(&self) -> usize {
        self.heap.len()
    }

    pub fn is_empty(&self) -> bool {
        self.heap.is_empty()
    }

    /// Drops every pending event (sequence numbers keep increasing).
    pub fn clear(&mut self) {
        self.heap.clear();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn orders_by_time_then_rank_then_sequence() {
        let mut s = Scheduler::new();
        s.push(10, Kind::Substep, 0);
        s.push(10, Kind::Decision, 1);
        s.push(5, Kind::Substep, 2);
        s.push(10, Kind::Decode, 3);
        s.push(10, Kind::Decision, 4);
        s.push(10, Kind::Emission, 5);
        s.push(10, Kind::Decode, 6);
        let order: Vec<u64> = std::iter::from_fn(|| s.pop()).map(|e| e.payload).collect();
        assert_eq!(order, vec![2, 3, 6, 1, 4, 5, 0]);
    }

    #[test]
    fn decode_before_decision_at_a_boundary() {
        assert!(Kind::Decode < Kind::Decision);
        assert!(Kind::Decision < Kind::Disturbance);
        assert!(Kind::Disturbance < Kind::Emission);
        assert!(Kind::Emission < Kind::Substep);
    }
}
