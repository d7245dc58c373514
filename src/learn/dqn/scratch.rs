//! The learner's reusable buffers (moved out of `learner.rs` for its size).

use super::*;

/// The buffers of a gradient step and of acting, reused so a slot allocates nothing. Not part
/// of the learner's state: every value in them is recomputed before it is read.
#[derive(Debug, Clone)]
pub(super) struct Scratch {
    pub(super) s: Vec<f32>,
    pub(super) s2: Vec<f32>,
    pub(super) idx: Vec<usize>,
    pub(super) target: Vec<f32>,
    pub(super) selected: Vec<usize>,
    pub(super) grad: Vec<f32>,
    pub(super) trace: Trace<f32>,
    pub(super) target_trace: Trace<f32>,
    pub(super) act: Trace<f32>,
    pub(super) bp: Backprop<f32>,
    /// The memory slots of this step whose target value is computed now.
    pub(super) missing: Vec<usize>,
    /// Per memory slot: max over actions of the target network's Q of its next state, valid
    /// while `target_gen` holds the target network's generation + 1 (the number of target
    /// copies so far + 1; 0: stale, set when the slot is overwritten). A row's Q-values have
    /// the same bits alone or in any batch (see `nn`), so a cached value is exactly the one a
    /// fresh forward pass would give, and a learner resumed with an empty cache trains on
    /// bit for bit.
    pub(super) target_max: Vec<f32>,
    pub(super) target_gen: Vec<u64>,
    /// Double DQN: the online network's Q of the batch's next states.
    pub(super) online_next: Trace<f32>,
    /// Double DQN: per batch row, its row among the next states (terminal rows: none).
    pub(super) next_row: Vec<Option<usize>>,
    /// VDN's per-group buffers.
    pub(super) vdn: VdnScratch<f32>,
    /// QMIX's buffers (under QMIX).
    pub(super) qmix: Option<QmixScratch>,
}

impl Scratch {
    /// Empty buffers sized for `state`'s memory.
    pub(super) fn new(state: &LearnerState) -> Scratch {
        Scratch {
            s: Vec::new(),
            s2: Vec::new(),
            idx: Vec::new(),
            target: Vec::new(),
            selected: Vec::new(),
            grad: Vec::new(),
            trace: Trace::default(),
            target_trace: Trace::default(),
            act: Trace::default(),
            bp: Backprop::new(&state.net),
            missing: Vec::new(),
            target_max: vec![0.0; state.memory.capacity],
            target_gen: vec![0; state.memory.capacity],
            online_next: Trace::default(),
            next_row: Vec::new(),
            vdn: VdnScratch::default(),
            qmix: state.qmix.as_ref().map(|q| QmixScratch::new(&q.mixer)),
        }
    }
}
