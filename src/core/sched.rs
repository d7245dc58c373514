//! The event-time scheduler (SPEC 6): a priority queue ordered by
//! (time in ns, kind rank, insertion sequence number). No float ever orders events.

use std::cmp::{Ordering, Reverse};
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

/// A typed event the queue can order: its kind gives its rank at equal times. The event's
/// own data (a node, a reception) never takes part in the order.
pub trait Ranked {
    fn kind(&self) -> Kind;
}

/// A popped event: when, its sequence number, and the event itself.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Scheduled<E> {
    pub t_ns: u64,
    pub seq: u64,
    pub event: E,
}

/// A queued event with its order key packed into one integer: the time in the high 64 bits,
/// then the kind's rank (8 bits), then the sequence number (56 bits), so comparing keys is
/// comparing (time, kind rank, sequence number) lexicographically, in one `u128` compare.
/// [`Scheduler::push`] refuses a sequence number of 2^56 or more.
#[derive(Debug, Clone, Copy)]
struct Entry<E> {
    key: u128,
    event: E,
}

const SEQ_BITS: u32 = 56;

impl<E> Entry<E> {
    fn new(t_ns: u64, kind: Kind, seq: u64, event: E) -> Entry<E> {
        assert!(seq < 1 << SEQ_BITS, "scheduler sequence numbers exhausted");
        let key = (u128::from(t_ns) << 64) | (u128::from(kind as u8) << SEQ_BITS) | u128::from(seq);
        Entry { key, event }
    }

    fn key(&self) -> u128 {
        self.key
    }

    fn t_ns(&self) -> u64 {
        (self.key >> 64) as u64
    }

    fn seq(&self) -> u64 {
        (self.key as u64) & ((1 << SEQ_BITS) - 1)
    }
}

impl<E> PartialEq for Entry<E> {
    fn eq(&self, other: &Self) -> bool {
        self.key() == other.key()
    }
}

impl<E> Eq for Entry<E> {}

impl<E> PartialOrd for Entry<E> {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}

impl<E> Ord for Entry<E> {
    fn cmp(&self, other: &Self) -> Ordering {
        self.key().cmp(&other.key())
    }
}

/// The queue. Sequence numbers increase with every push (they are unique), so equal
/// (time, kind) pairs run in insertion order.
#[derive(Debug)]
pub struct Scheduler<E> {
    heap: BinaryHeap<Reverse<Entry<E>>>,
    next_seq: u64,
}

impl<E> Default for Scheduler<E> {
    fn default() -> Self {
        Scheduler {
            heap: BinaryHeap::new(),
            next_seq: 0,
        }
    }
}

impl<E: Ranked> Scheduler<E> {
    pub fn new() -> Self {
        Scheduler::default()
    }

    /// Enqueues an event and returns its sequence number.
    pub fn push(&mut self, t_ns: u64, event: E) -> u64 {
        let seq = self.next_seq;
        self.next_seq += 1;
        self.heap
            .push(Reverse(Entry::new(t_ns, event.kind(), seq, event)));
        seq
    }

    /// Removes and returns the earliest event.
    pub fn pop(&mut self) -> Option<Scheduled<E>> {
        self.heap.pop().map(|Reverse(e)| Scheduled {
            t_ns: e.t_ns(),
            seq: e.seq(),
            event: e.event,
        })
    }

    pub fn len(&self) -> usize {
        self.heap.len()
    }

    /// Asks for the queue's entries ([`crate::core::prefetch`]).
    pub fn prefetch(&self) {
        crate::core::prefetch::slice(self.heap.as_slice());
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

    /// A test event: a kind and a tag that must not affect the order.
    #[derive(Debug, Clone, Copy, PartialEq)]
    struct Tagged(Kind, u64);

    impl Ranked for Tagged {
        fn kind(&self) -> Kind {
            self.0
        }
    }

    #[test]
    fn orders_by_time_then_rank_then_sequence() {
        let mut s = Scheduler::new();
        s.push(10, Tagged(Kind::Substep, 0));
        s.push(10, Tagged(Kind::Decision, 1));
        s.push(5, Tagged(Kind::Substep, 2));
        s.push(10, Tagged(Kind::Decode, 3));
        s.push(10, Tagged(Kind::Decision, 4));
        s.push(10, Tagged(Kind::Emission, 5));
        s.push(10, Tagged(Kind::Decode, 6));
        let order: Vec<u64> = std::iter::from_fn(|| s.pop()).map(|e| e.event.1).collect();
        assert_eq!(order, vec![2, 3, 6, 1, 4, 5, 0]);
    }

    #[test]
    fn the_payload_never_orders_events() {
        // A larger tag pushed first still runs first at equal (time, kind).
        let mut s = Scheduler::new();
        s.push(7, Tagged(Kind::Decode, 99));
        s.push(7, Tagged(Kind::Decode, 1));
        let order: Vec<u64> = std::iter::from_fn(|| s.pop()).map(|e| e.event.1).collect();
        assert_eq!(order, vec![99, 1]);
    }

    #[test]
    fn decode_before_decision_at_a_boundary() {
        assert!(Kind::Decode < Kind::Decision);
        assert!(Kind::Decision < Kind::Disturbance);
        assert!(Kind::Disturbance < Kind::Emission);
        assert!(Kind::Emission < Kind::Substep);
    }
}
