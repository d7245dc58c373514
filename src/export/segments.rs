//! Each node's path so far, in segments of [`PATH_SEGMENT_SLOTS`] slots: one entity per
//! segment, so that a viewer redraws a short line each slot rather than the whole path. Shared
//! by the Rerun and the Foxglove exports.

/// Slots per path segment entity.
pub const PATH_SEGMENT_SLOTS: usize = 32;

/// Every node's current segment and its index in the episode.
#[derive(Debug, Clone)]
pub struct Segments<P> {
    per_node: Vec<(usize, Vec<P>)>,
}

impl<P: Copy> Segments<P> {
    pub fn new(nodes: usize) -> Self {
        Segments {
            per_node: (0..nodes).map(|_| (0, Vec::new())).collect(),
        }
    }

    /// An episode starts: every path is empty again, its first segment numbered 0.
    pub fn clear(&mut self) {
        for s in &mut self.per_node {
            *s = (0, Vec::new());
        }
    }

    /// Adds `p` to `node`'s path; returns the current segment's index and points. A full
    /// segment (`PATH_SEGMENT_SLOTS` steps) starts the next from its last point, so the
    /// segments join.
    pub fn push(&mut self, node: usize, p: P) -> (usize, &[P]) {
        let (k, seg) = &mut self.per_node[node];
        if seg.len() > PATH_SEGMENT_SLOTS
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
    }
}
