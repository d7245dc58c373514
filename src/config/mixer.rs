//! The learner's value decomposition (`dqn.mixer`, issue 26).

use serde::{Deserialize, Serialize};

/// How the UUVs' Q-values make the team's (`dqn.mixer`, issue 26).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum Mixer {
    /// Independent learners on the shared network (the paper's): each UUV's transition is a
    /// regression of its own Q.
    #[default]
    None,
    /// VDN (Sunehag et al. 2018): the team's Q is the sum of the UUVs' Q, regressed on the
    /// team's reward; every UUV's transition of a slot is stored together (see
    /// `learn::dqn::mixer`).
    Vdn,
    /// QMIX (Rashid et al. 2018): the team's Q is a monotonic mix of the UUVs' Q by a network
    /// whose non-negative weights hypernetworks make from the UUVs' concatenated observations
    /// (their beliefs, never the true state; see `learn::dqn::qmix`), regressed on the team's
    /// reward, with the slots stored as under VDN.
    Qmix,
}

impl Mixer {
    pub(super) fn is_none(&self) -> bool {
        *self == Mixer::None
    }

    /// The config's name of the mixer.
    pub fn name(self) -> &'static str {
        match self {
            Mixer::None => "none",
            Mixer::Vdn => "vdn",
            Mixer::Qmix => "qmix",
        }
    }
}
