//! Each node's path so far, in segments of a few slots: one entity per segment, so that a
//! viewer redraws a short line each slot rather than the whole path. Shared by the Rerun
//! ([`PATH_SEGMENT_SLOTS`]) and the Foxglove exports (`Segments::with_slots`).

/// Slots per path segment entity of the Rerun export.
pub const PATH_SEGMENT_SLOTS: usize = 32;

/// Every node's current segment and its index in the episode.
#[derive(Debug, Clone)]
pub struct Segments<P> {
    per_node: Vec<(usize, Vec<P>)>,
    slots: usize,
}

impl<P: Copy> Segments<P> {
    /// Segments of [`PATH_SEGMENT_SLOTS`] slots.
    pub fn new(nodes: usize) -> Self {
        Self::with_slots(nodes, PATH_SEGMENT_SLOTS)
    }

    /// Segments of `slots` slots (at least 1).
    pub fn with_slots(nodes: usize, slots: usize) -> Self {
        Segments {
            per_node: (0..nodes).map(|_| (0, Vec::new())).collect(),
            slots: slots.max(1),
        }
    }

    /// An episode starts: every path is empty again, its first segment numbered 0.
    pub fn clear(&mut self) {
        for s in &mut self.per_node {
            *s = (0, Vec::new());
        }
    }

    /// Adds `p` to `node`'s path; returns the current segment's index and points. A full
    /// segment (`slots` steps) starts the next from its last point, so the segments join.
    pub fn push(&mut self, node: usize, p: P) -> (usize, &[P]) {
        let (k, seg) = &mut self.per_node[node];
        if seg.len() > self.slots
            && let Some(&last) = seg.last()
        {
            *k += 1;
            seg.clear();
            seg.push(last);
        }
        seg.push(p);
        (*k, seg)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_full_segment_starts_the_next_from_its_last_point() {
        let mut s = Segments::new(2);
        for i in 0..=PATH_SEGMENT_SLOTS {
            let (k, seg) = s.push(1, i);
            assert_eq!((k, seg.len()), (0, i + 1));
        }
        let (k, seg) = s.push(1, 99);
        assert_eq!((k, seg), (1, &[PATH_SEGMENT_SLOTS, 99][..]));
        assert_eq!(s.push(0, 7), (0, &[7][..]), "each node its own");
        s.clear();
        assert_eq!(s.push(1, 5), (0, &[5][..]));
        let mut short = Segments::with_slots(1, 2);
        let got: Vec<(usize, Vec<i32>)> = (0..5)
            .map(|i| {
                let (k, seg) = short.push(0, i);
                (k, seg.to_vec())
            })
            .collect();
        assert_eq!(got[2], (0, vec![0, 1, 2]), "two steps: three points");
        assert_eq!(
            (got[3].clone(), got[4].clone()),
            ((1, vec![2, 3]), (1, vec![2, 3, 4]))
        );
    }
}
