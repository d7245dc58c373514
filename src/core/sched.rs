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
///
/// The earliest event may wait outside the heap, in `front`: an event pushed while it is
/// earlier than every queued one goes there, and the next pop takes it without touching the
/// heap. A world's sub-steps are this case (each pushes the next, which is usually the
/// earliest event), so most of a slot's events never enter the heap. The order is the keys'
/// either way: `front`, when set, is earlier than every entry of the heap.
#[derive(Debug)]
pub struct Scheduler<E> {
    front: Option<Entry<E>>,
    heap: BinaryHeap<Reverse<Entry<E>>>,
    next_seq: u64,
}

impl<E> Default for Scheduler<E> {
    fn default() -> Self {
        Scheduler {
            front: None,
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
        let e = Entry::new(t_ns, event.kind(), seq, event);
        let earliest = match &self.front {
            Some(f) => e.key() < f.key(),
            None => self.heap.peek().is_none_or(|Reverse(h)| e.key() < h.key()),
        };
        if earliest {
            if let Some(f) = self.front.replace(e) {
                self.heap.push(Reverse(f));
            }
        } else {
            self.heap.push(Reverse(e));
        }
        seq
    }

    /// Removes and returns the earliest event.
    pub fn pop(&mut self) -> Option<Scheduled<E>> {
        let e = match self.front.take() {
            Some(f) => f,
            None => self.heap.pop()?.0,
        };
        Some(Scheduled {
            t_ns: e.t_ns(),
            seq: e.seq(),
            event: e.event,
        })
    }

    pub fn len(&self) -> usize {
        self.heap.len() + usize::from(self.front.is_some())
    }

    /// Asks for the queue's entries ([`crate::core::prefetch`]).
    pub fn prefetch(&self) {
        crate::core::prefetch::slice(self.heap.as_slice());
    }

    pub fn is_empty(&self) -> bool {
        self.front.is_none() && self.heap.is_empty()
    }

    /// Drops every pending event (sequence numbers keep increasing).
    pub fn clear(&mut self) {
        self.front = None;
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

    /// Any interleaving of pushes and pops pops the pending events in (time, rank, sequence)
    /// order, whether an event waited in `front` or in the heap: checked against a sorted list
    /// over 20 000 random operations, many at equal times, with sub-step-like pushes of the
    /// next earliest event.
    #[test]
    fn any_interleaving_pops_in_key_order() {
        let mut rng = crate::core::rng::Stream::new(5, 0, "sched-test");
        let kinds = [
            Kind::Decode,
            Kind::Decision,
            Kind::Disturbance,
            Kind::Emission,
            Kind::Substep,
        ];
        let mut s = Scheduler::new();
        let mut model: Vec<(u64, Kind, u64)> = Vec::new();
        let mut now = 0u64;
        let (mut fronts, mut pops) = (0, 0);
        for op in 0..20_000u64 {
            let r = rng.uniform(0.0, 1.0);
            if r < 0.55 || model.is_empty() {
                let t = now + (rng.uniform(0.0, 4.0) as u64) * 10;
                let kind = kinds[(rng.uniform(0.0, 5.0) as usize).min(4)];
                fronts += usize::from(model.iter().all(|&(mt, mk, _)| (t, kind) < (mt, mk)));
                let seq = s.push(t, Tagged(kind, op));
                model.push((t, kind, seq));
                assert_eq!(s.len(), model.len());
            } else {
                model.sort();
                let (t, kind, seq) = model.remove(0);
                let e = s.pop().expect("an event is pending");
                assert_eq!((e.t_ns, e.event.0, e.seq), (t, kind, seq), "op {op}");
                now = t;
                pops += 1;
            }
        }
        assert!(
            fronts > 1000 && pops > 5000,
            "{fronts} earliest pushes, {pops} pops"
        );
        s.clear();
        assert!(s.is_empty() && s.pop().is_none());
    }

    #[test]
    fn decode_before_decision_at_a_boundary() {
        assert!(Kind::Decode < Kind::Decision);
        assert!(Kind::Decision < Kind::Disturbance);
        assert!(Kind::Disturbance < Kind::Emission);
        assert!(Kind::Emission < Kind::Substep);
    }
}
