//! A learner's per-episode statistics.

use serde::{Deserialize, Serialize};

/// Per-episode learning statistics.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct EpisodeLearning {
    pub gradient_steps: u32,
    pub loss_sum: f64,
    pub abs_q_sum: f64,
    pub q_count: u64,
}

impl EpisodeLearning {
    pub fn mean_loss(&self) -> Option<f64> {
        (self.gradient_steps > 0).then(|| self.loss_sum / f64::from(self.gradient_steps))
    }
    pub fn mean_abs_q(&self) -> Option<f64> {
        (self.q_count > 0).then(|| self.abs_q_sum / self.q_count as f64)
    }
}
