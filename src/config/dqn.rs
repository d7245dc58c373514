//! The DQN's section of the config (SPEC 10 and the learner's options).

use serde::{Deserialize, Serialize};

use super::{DqnPreset, Mixer};

/// What a DQN hunter observes (SPEC 10).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ObservationKind {
    /// The modified DQN of Algorithm 1: every belief's age and its dead-reckoned position.
    DelayAware,
    /// "DQN without considering delay": beliefs as if they were current.
    Baseline,
}

/// The DQN's loss.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum LossKind {
    Mse,
    Huber,
}

/// The modified DQN of SPEC 10 and its training run (`uwhunt train`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DqnCfg {
    /// The preset the learner's settings start from ([`DqnPreset`]): "tuned" (the default) or
    /// "paper" (SPEC 10's Algorithm 1 exactly). Keys set explicitly win over the preset.
    #[serde(default = "default_preset")]
    pub preset: DqnPreset,
    pub observation: ObservationKind,
    /// Hidden layer widths (ReLU between layers).
    pub hidden: Vec<u32>,
    pub learning_rate: f64,
    pub batch: u32,
    /// Replay memory capacity in transitions (a ring buffer).
    pub memory: u32,
    /// Probability of the greedy action while training (the paper's epsilon-greedy 0.9).
    pub greedy_probability: f64,
    /// Exploration schedule (a departure from Algorithm 1 when on): the greedy probability is
    /// `greedy_start` at episode 0 and rises linearly to `greedy_probability` at episode
    /// `greedy_ramp_episodes`, then stays there. 0 episodes (the paper's): `greedy_probability`
    /// throughout.
    #[serde(default = "default_greedy_start")]
    pub greedy_start: f64,
    #[serde(default)]
    pub greedy_ramp_episodes: u32,
    /// Double DQN targets (van Hasselt et al., 2016; a departure from Algorithm 1 when on): the
    /// online network picks the next action and the target network values it. false (the
    /// paper's): the target network's max.
    #[serde(default)]
    pub double_dqn: bool,
    /// Value decomposition ([`Mixer`], issue 26; a departure from Algorithm 1 when on). Left
    /// out of the canonical form when `none`, so models and recordings of the plain DQN keep
    /// their bytes.
    #[serde(default, skip_serializing_if = "Mixer::is_none")]
    pub mixer: Mixer,
    /// QMIX's embedding: the mixing layer's units (PyMARL's `mixing_embed_dim`). Used only
    /// under `mixer = "qmix"`; left out of the canonical form at its default, 16. A departure
    /// from PyMARL's 32, which is sized for StarCraft teams of up to 27 agents: for 3 UUVs
    /// the hypernetworks at 32 cost more multiply-adds than the agents' network, and training
    /// ran at 0.57 times the plain DQN's slots per second against 0.75 at 16 (`uwhunt bench
    /// --nn`, issue 26's bound being 1 / 1.5).
    #[serde(
        default = "default_mixing_embed",
        skip_serializing_if = "is_default_mixing_embed"
    )]
    pub mixing_embed: u32,
    /// n-step returns (a departure from Algorithm 1 when above 1): a transition's target is
    /// sum_{k<n} gamma^k r_k + gamma^n Q(s_n), shorter and without bootstrap at an episode's
    /// end. 1 (the paper's): one-step.
    #[serde(default = "default_n_step")]
    pub n_step: u32,
    /// The gradient is scaled down so its global L2 norm (over every weight and bias) is at most
    /// this (a departure from Algorithm 1 when on). 0 (the paper's): no clipping.
    #[serde(default)]
    pub grad_clip_norm: f64,
    /// Gradient steps start once the memory holds this many transitions (never fewer than one
    /// batch, never more than `memory`: a larger value is capped at it). 0 (the paper's): as
    /// soon as it holds one batch.
    #[serde(default)]
    pub learning_starts: u32,
    /// The target network is copied from the online one every this many learning steps.
    pub target_update_steps: u32,
    /// Polyak target updates (issue 26; a departure from Algorithm 1 when on): after every
    /// learning step the target network moves this fraction of the way to the online one,
    /// theta' <- theta' + tau (theta - theta'), and `target_update_steps` is not used. 0 (the
    /// paper's): hard copies. Left out of the canonical form at 0.
    #[serde(default, skip_serializing_if = "is_zero_f64")]
    pub target_tau: f64,
    pub loss: LossKind,
    /// Gradient steps per decision slot once the memory holds one batch.
    pub steps_per_slot: u32,
    /// Belief ages are divided by this in the delay-aware observation.
    pub age_scale_s: f64,
    /// Observation scaling (a departure from SPEC 10 when on): a UUV's observation divides the
    /// other UUVs' relative (and dead-reckoned) positions by this length instead of R1, so the
    /// few metres that separate a safe distance from a collision span a larger part of the
    /// input. 0 (the paper's): R1, like the target's. A target's observation always uses R1.
    #[serde(default)]
    pub uuv_position_scale_m: f64,
    /// The agent's index in its observation (issue 26; a departure from SPEC 10 when on, as
    /// PyMARL's `obs_agent_id`): a UUV's observation ends with a one-hot of its index (M
    /// values), so the shared network can give the UUVs different roles. A learning target's
    /// observation never has it. false (the paper's): left out of the canonical form.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub agent_id: bool,
    /// Train the target alone against fixed hunters (issue 29's exploitability): with
    /// `policy.target = "dqn"`, `uwhunt train` keeps the configured scripted hunters
    /// (`policy.hunters`: pursuit, game or random) instead of the learner, so the target
    /// learns a best response to them. false (the default, left out of the canonical form):
    /// the hunters are the learner.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub fixed_hunters: bool,
    /// Model selection (issue 26; a departure from Algorithm 1 when on, as Stable-Baselines3's
    /// `EvalCallback` keeps its best model): every this many training episodes, and at the
    /// run's end, the greedy network plays `select_episodes` validation episodes against the
    /// training's target, and the run's model is the network that scored best (see
    /// [`crate::learn::select`]). 0 (the paper's): the model is the last network; tuned: 250.
    /// Left out of the canonical form at 0.
    #[serde(default, skip_serializing_if = "is_zero_u32")]
    pub select_every: u32,
    /// Validation episodes per selection (used only when `select_every` > 0); left out of the
    /// canonical form at its default, 100.
    #[serde(
        default = "default_select_episodes",
        skip_serializing_if = "is_default_select_episodes"
    )]
    pub select_episodes: u32,
    /// The safety shield (issue 26; a departure from Algorithm 1 when on; see
    /// [`crate::learn::dqn::Shield`]): a UUV never takes an action its belief predicts to bring
    /// it within this distance of another UUV within `shield_horizon_s`, when a safe action
    /// exists, in training and in every run of the model. 0 (the paper's): no shield; tuned:
    /// 10. Left out of the canonical form at 0.
    #[serde(default, skip_serializing_if = "is_zero_f64")]
    pub shield_m: f64,
    /// The shield's horizon (used only when `shield_m` > 0); left out of the canonical form at
    /// its default, 2 s (two decision slots).
    #[serde(
        default = "default_shield_horizon_s",
        skip_serializing_if = "is_default_shield_horizon_s"
    )]
    pub shield_horizon_s: f64,
    /// Training episodes.
    pub episodes: u32,
    /// Every slot of every this-many-th training episode is recorded (0: none).
    pub record_every: u32,
    /// A checkpoint every this many episodes (0: none).
    pub checkpoint_every: u32,
    /// Sliding window of the windowed consistency curve (SPEC 11).
    pub kappa_window: u32,
}

fn is_zero_f64(x: &f64) -> bool {
    *x == 0.0
}

fn is_zero_u32(x: &u32) -> bool {
    *x == 0
}

fn default_shield_horizon_s() -> f64 {
    2.0
}

fn is_default_shield_horizon_s(h: &f64) -> bool {
    *h == default_shield_horizon_s()
}

fn default_select_episodes() -> u32 {
    100
}

fn is_default_select_episodes(n: &u32) -> bool {
    *n == default_select_episodes()
}

fn default_greedy_start() -> f64 {
    0.9
}

fn default_preset() -> DqnPreset {
    DqnPreset::Paper
}

fn default_mixing_embed() -> u32 {
    16
}

fn is_default_mixing_embed(e: &u32) -> bool {
    *e == default_mixing_embed()
}

fn default_n_step() -> u32 {
    1
}

impl Default for DqnCfg {
    fn default() -> Self {
        DqnCfg {
            preset: DqnPreset::Tuned,
            observation: ObservationKind::DelayAware,
            hidden: vec![64, 64],
            learning_rate: 2e-4,
            batch: 128,
            memory: 100_000,
            greedy_probability: 0.95,
            greedy_start: 0.1,
            greedy_ramp_episodes: 1000,
            double_dqn: true,
            mixer: Mixer::None,
            mixing_embed: default_mixing_embed(),
            n_step: default_n_step(),
            grad_clip_norm: 10.0,
            learning_starts: 1000,
            target_update_steps: 100,
            target_tau: 0.0,
            loss: LossKind::Mse,
            steps_per_slot: 1,
            age_scale_s: 10.0,
            uuv_position_scale_m: 0.0,
            agent_id: false,
            fixed_hunters: false,
            select_every: 250,
            select_episodes: default_select_episodes(),
            shield_m: 10.0,
            shield_horizon_s: default_shield_horizon_s(),
            episodes: 5000,
            record_every: 100,
            checkpoint_every: 500,
            kappa_window: 200,
        }
    }
}
