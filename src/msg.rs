//! The recorded messages: one struct per MCAP channel, serialised as msgpack maps with field
//! names (the bytes rmp-serde's `to_vec_named` writes; [`wire`] writes them). Each has a JSON
//! Schema in `schemas/` (embedded in every file); a test validates every written message
//! against it. Changing a field here means
//! changing the schema and [`FORMAT_VERSION`].

use serde::{Deserialize, Serialize};

use crate::config::ObservationKind;

#[macro_use]
mod macros;
pub mod wire;

message! {
    /// A decision for one slot: acceleration of the reference speed and heading change.
    #[derive(Debug, Clone, Copy, PartialEq, Default)]
    pub struct Command {
        pub accel_mps2: f64,
        pub dpsi_rad: f64,
    }
}

message! {
    /// The current's state: speed and direction (earth frame, direction the water flows to).
    /// `core::disturbance` gives it its methods.
    #[derive(Debug, Clone, Copy, PartialEq, Default)]
    pub struct Current {
        pub speed_mps: f64,
        pub direction_rad: f64,
    }
}

/// One dense layer's parameters, stored input-major (the row of input k holds its weights to
/// every output), the layout the batch-major kernels read. `learn::nn` gives it its methods.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Dense<T> {
    pub inputs: usize,
    pub outputs: usize,
    pub w: Vec<T>,
    pub b: Vec<T>,
}

/// A network's parameters: dense layers with ReLU after every layer but the last
/// (`learn::nn` gives it its methods).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Mlp<T> {
    pub layers: Vec<Dense<T>>,
}

message! {
    /// A trained model: the network, the observation it expects and the config it was trained
    /// under, as a plain value (embedded in `/run/start`; `learn::dqn` gives it its methods and
    /// the model file). Its content hash is the FNV-1a 64 of its msgpack encoding.
    #[derive(Debug, Clone, PartialEq)]
    pub struct Model {
        pub format_version: u32,
        pub program_version: String,
        pub observation: ObservationKind,
        pub num_uuvs: u32,
        pub age_scale_s: f64,
        /// `dqn.uuv_position_scale_m` of the training (0: R1); absent from the file when 0.
        pub uuv_position_scale_m: f64 => omitted_when_empty,
        /// `dqn.agent_id` of the training: the hunters' observation ends with a one-hot of the
        /// UUV's index; absent from the file when false.
        pub agent_id: bool => omitted_when_empty,
        /// `dqn.shield_m` and `dqn.shield_horizon_s` of the training: the hunters' safety
        /// shield, applied in every run of the model; absent from the file when off.
        pub shield: Option<Shield> => omitted_when_empty,
        pub episodes_trained: u32,
        /// The full config of the training run (canonical TOML).
        pub config_toml: String,
        pub net: Mlp<f32>,
        /// The learning target's network (`policy.target = "dqn"`), trained in the same run; the
        /// same observation kind and actions as the hunters'. Absent from a hunters-only model's
        /// file, so such a model's bytes and hash are what they were before targets learned.
        pub target_net: Option<Mlp<f32>> => omitted_when_empty,
    }
}

message! {
    /// A model's safety shield (`dqn.shield_m`, inside the model; its behaviour is in
    /// `crate::learn::dqn::shield`).
    #[derive(Debug, Clone, Copy, PartialEq)]
    pub struct Shield {
        pub distance_m: f64,
        pub horizon_s: f64,
        /// Other UUVs' beliefs dead-reckoned over their age (the delay-aware observation).
        pub dead_reckon: bool,
    }
}

/// Version of the message layout; recorded in `/run/start`.
pub const FORMAT_VERSION: u32 = 3;

/// The program that writes recordings.
pub const PROGRAM: &str = "uwhunt";

/// The program version recorded in every file.
pub const PROGRAM_VERSION: &str = env!("CARGO_PKG_VERSION");
/// FNV-1a of the source files this program was built from (`build.rs`): it tells builds of the
/// same version apart where that matters (a paper unit's digest). Never written to a recording.
pub const SOURCE_DIGEST: &str = env!("UWHUNT_SOURCE_DIGEST");

channels! {
    RunStart(RunStart) = 0, "/run/start", "uwhunt.RunStart", "run_start.json";
    EpisodeStart(EpisodeStart) = 1, "/episode/start", "uwhunt.EpisodeStart", "episode_start.json";
    SimStep(SimStep) = 2, "/sim/step", "uwhunt.SimStep", "sim_step.json";
    SubStep(SubStep) = 3, "/sim/substep", "uwhunt.SubStep", "sim_substep.json";
    Packet(Packet) = 4, "/acoustic/packet", "uwhunt.Packet", "acoustic_packet.json";
    EpisodeEnd(EpisodeEnd) = 5, "/episode/end", "uwhunt.EpisodeEnd", "episode_end.json";
    RunEnd(RunEnd) = 6, "/run/end", "uwhunt.RunEnd", "run_end.json";
    GameDecision(GameDecision) = 7, "/game/decision", "uwhunt.GameDecision", "game_decision.json";
    /// Written by the trainer, never by the world.
    TrainEpisode(TrainEpisode) = 8, "/train/episode", "uwhunt.TrainEpisode", "train_episode.json";
}

/// One channel: topic, schema name and the schema's file in `schemas/`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ChannelSpec {
    pub topic: &'static str,
    pub schema: &'static str,
    pub file: &'static str,
}

impl Channel {
    pub fn spec(self) -> &'static ChannelSpec {
        &CHANNELS[self as usize]
    }

    pub fn from_topic(topic: &str) -> Option<Channel> {
        ALL_CHANNELS.into_iter().find(|c| c.spec().topic == topic)
    }
}

message! {
    /// `/run/start`: everything needed to re-simulate the run.
    #[derive(Debug, Clone, PartialEq)]
    pub struct RunStart {
        pub program: String,
        pub program_version: String,
        pub format_version: u32,
        pub stream_derivation_version: u32,
        pub seed: u64,
        pub episodes: u32,
        pub num_uuvs: u32,
        /// FNV-1a-64 of `config_toml`.
        pub config_digest: String,
        /// The full config in canonical TOML (every key).
        pub config_toml: String,
        /// Whether `/sim/substep` messages were recorded.
        pub substeps: bool,
        /// The trained model `dqn` hunters used (absent otherwise), so a replay needs no file.
        pub model: Option<Model> => omitted_when_empty,
        /// A training recording (`uwhunt train`): its episodes were driven by a learner, so it
        /// cannot be replayed by re-simulation. Absent (false) for runs.
        pub training: bool => omitted_when_empty,
    }
}

message! {
    /// A vehicle's true state in a record.
    #[derive(Debug, Clone, Copy, PartialEq, Default)]
    pub struct VehicleMsg {
        pub x_m: f64,
        pub y_m: f64,
        pub psi_rad: f64,
        /// Body velocity through the water.
        pub u_mps: f64,
        pub v_mps: f64,
        pub r_radps: f64,
        /// Earth-frame ground velocity.
        pub vx_mps: f64,
        pub vy_mps: f64,
    }
}

message! {
    /// `/episode/start`: the spawn and the episode's fixed quantities.
    #[derive(Debug, Clone, PartialEq)]
    pub struct EpisodeStart {
        pub episode: u32,
        /// Global time of the episode's start; the episode's own clock starts at 0 here.
        pub t0_ns: u64,
        /// Nodes 0..M are the UUVs, node M is the target.
        pub vehicles: Vec<VehicleMsg>,
        pub current: Current,
        pub sound_speed_mps: f64,
        pub tx_time_ns: u64,
        pub mac_slot_ns: u64,
        pub mac_frame_ns: u64,
    }
}

message! {
    /// What one node believed of another at a decision.
    #[derive(Debug, Clone, Copy, PartialEq)]
    pub struct BeliefMsg {
        pub observer: u32,
        pub subject: u32,
        pub x_m: f64,
        pub y_m: f64,
        pub psi_rad: f64,
        pub vx_mps: f64,
        pub vy_mps: f64,
        pub age_ns: u64,
    }
}

message! {
    /// `/sim/step`: one decision slot, recorded at its end.
    #[derive(Debug, Clone, PartialEq, Default)]
    pub struct SimStep {
        pub episode: u32,
        pub slot: u32,
        /// Episode time of the slot's end.
        pub t_ns: u64,
        /// True state of every node at the slot's end.
        pub vehicles: Vec<VehicleMsg>,
        /// Each node's command for the slot, after clamping.
        pub commands: Vec<Command>,
        /// Body-frame disturbance [N, N, N m] of each node during the slot.
        pub disturbance: Vec<[f64; 3]>,
        pub current: Current,
        /// Every node's beliefs of every other node at the slot's decision.
        pub beliefs: Vec<BeliefMsg>,
        pub g_d: Vec<f64>,
        pub g_c: Vec<f64>,
        pub running_uuv: Vec<f64>,
        pub running_target: Vec<f64>,
        pub running_system: f64,
        /// The paper's average delay (Eq. 7) at the slot's decision.
        pub delta_paper_s: f64,
        /// ||e_i|| of every UUV at the slot's end.
        pub target_distance_m: Vec<f64>,
        /// Two UUVs closer than the safe radius at the slot's end.
        pub collided: bool,
        /// The learner's reward for the slot (config `reward`, SPEC 10).
        pub reward: f64,
        /// Whether the paper reward's guard 1/max(P_E,k, eps) fired.
        pub reward_guarded: bool,
    }
}

message! {
    /// `/sim/substep`: the true state after one physics sub-step (with `--substeps`).
    #[derive(Debug, Clone, PartialEq)]
    pub struct SubStep {
        pub episode: u32,
        pub slot: u32,
        pub substep: u32,
        pub t_ns: u64,
        pub vehicles: Vec<VehicleMsg>,
    }
}

/// The three packet events.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum PacketEvent {
    Emit,
    Decode,
    Loss,
}

message! {
    /// `/acoustic/packet`: one emission (receiver absent), or one reception's decode or loss.
    #[derive(Debug, Clone, PartialEq)]
    pub struct Packet {
        pub episode: u32,
        pub packet_id: u64,
        pub event: PacketEvent,
        pub sender: u32,
        pub receiver: Option<u32>,
        pub t_emit_ns: u64,
        /// Episode time of this event.
        pub t_ns: u64,
        /// Reception only: the time the last bit arrives.
        pub t_decode_ns: Option<u64>,
        pub distance_m: Option<f64>,
        /// Propagation delay.
        pub delay_s: Option<f64>,
        /// The received SNR: the mean link budget's at this distance, times this reception's
        /// fading gain under `acoustics.fading` (SPEC 5).
        pub snr_db: Option<f64>,
        pub per: Option<f64>,
        /// Loss only: collision, half_duplex, snr or drop.
        pub reason: Option<String>,
    }
}

/// How an episode ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, PartialOrd, Ord)]
#[serde(rename_all = "lowercase")]
pub enum Outcome {
    Capture,
    Escape,
    Collision,
    Timeout,
}

impl Outcome {
    pub fn as_str(self) -> &'static str {
        match self {
            Outcome::Capture => "capture",
            Outcome::Escape => "escape",
            Outcome::Collision => "collision",
            Outcome::Timeout => "timeout",
        }
    }
}

message! {
    /// `/episode/end`: outcome and payoff totals.
    #[derive(Debug, Clone, PartialEq)]
    pub struct EpisodeEnd {
        pub episode: u32,
        pub outcome: Outcome,
        pub slots: u32,
        pub t_ns: u64,
        /// P_i (Eq. 9): running total plus terminal term.
        pub payoff_uuv: Vec<f64>,
        /// P_T^i (Eq. 13).
        pub payoff_target: Vec<f64>,
        /// The terminal terms -phi_i ||e_i,f||^2.
        pub terminal_uuv: Vec<f64>,
        /// P_E (Eq. 14).
        pub payoff_system: f64,
        pub packets_emitted: u64,
        pub packets_decoded: u64,
        pub packets_lost: u64,
        pub packets_collided: u64,
        /// Mean age of the beliefs used at the episode's decisions.
        pub mean_belief_age_s: f64,
        /// Slots that ended with two UUVs inside the safe radius.
        pub collision_slots: u32,
        /// Sum of the slots' rewards.
        pub reward_total: f64,
        /// Slots where the paper reward's guard fired.
        pub reward_guard_count: u32,
    }
}

message! {
    /// `/run/end`: the run's summary.
    #[derive(Debug, Clone, PartialEq)]
    pub struct RunEnd {
        pub episodes: u32,
        pub captures: u32,
        pub escapes: u32,
        pub collisions: u32,
        pub timeouts: u32,
        pub total_slots: u64,
        pub sim_duration_ns: u64,
        pub capture_rate: f64,
        /// Mean slots to capture over the captured episodes (absent when none was captured).
        pub mean_capture_slots: Option<f64>,
        pub mean_payoff_system: f64,
        pub packets_emitted: u64,
        pub packets_decoded: u64,
        pub packets_lost: u64,
        pub packets_collided: u64,
    }
}

message! {
    /// `/game/decision`: what one `game` policy decision used (SPEC 8), at the decision's time.
    #[derive(Debug, Clone, PartialEq)]
    pub struct GameDecision {
        pub episode: u32,
        pub slot: u32,
        pub node: u32,
        /// The horizon the saddle point is for.
        pub horizon_s: f64,
        /// Whether a conjugate point forced a shorter horizon than configured.
        pub fallback: bool,
        pub conjugate_tau_s: Option<f64>,
        /// Frobenius norm of the hunters' gain matrix R^-1 P.
        pub gain_norm: f64,
        /// The game's value 1/2 e' P e.
        pub value: f64,
    }
}

message! {
    /// `/train/episode`: one training episode's outcome and learning statistics (SPEC 10-11).
    #[derive(Debug, Clone, PartialEq)]
    pub struct TrainEpisode {
        pub episode: u32,
        pub outcome: Outcome,
        pub slots: u32,
        pub reward_total: f64,
        /// P_i of every UUV (Eq. 9 with the terminal term), the input of the consistency.
        pub payoff_uuv: Vec<f64>,
        /// Probability of the greedy action (the paper's 0.9) and epsilon = 1 - it.
        pub greedy_probability: f64,
        pub epsilon: f64,
        pub gradient_steps: u32,
        /// Mean loss over the episode's gradient steps (absent before learning starts).
        pub mean_loss: Option<f64>,
        /// Mean |Q(s, a)| over the episode's minibatches.
        pub mean_abs_q: Option<f64>,
        pub learn_steps: u64,
        pub memory_len: u32,
        /// Kendall consistency over every episode so far: tau-a (Eq. 30) and tau-b (absent while
        /// undefined: fewer than two episodes, or a constant payoff for tau-b).
        pub kappa_a: Option<f64>,
        pub kappa_b: Option<f64>,
        /// The same over the last `dqn.kappa_window` episodes.
        pub kappa_window_a: Option<f64>,
        pub kappa_window_b: Option<f64>,
        /// Whether this episode's slots are in the recording.
        pub slots_recorded: bool,
        /// The learning target's side of the episode (`policy.target = "dqn"`; absent otherwise,
        /// and then absent from the message).
        pub target: Option<TrainTarget> => omitted_when_empty,
        /// Model selection's validation after this episode (`dqn.select_every`; absent on
        /// the episodes it does not follow, and when selection is off).
        pub validation: Option<TrainValidation> => omitted_when_empty,
    }
}

message! {
    /// Model selection's validation (inside `/train/episode`): the greedy network after the
    /// episode on the validation episodes, and the network selected so far.
    #[derive(Debug, Clone, PartialEq)]
    pub struct TrainValidation {
        /// Validation episodes played (`dqn.select_episodes`).
        pub episodes: u32,
        pub captures: u32,
        pub collisions: u32,
        pub escapes: u32,
        /// Capture rate minus collision rate: what selection maximises.
        pub score: f64,
        /// Episodes trained by the selected network (this one's when it is the best so far,
        /// the later one on a tie) and its score.
        pub best_episode: u32,
        pub best_score: f64,
    }
}

message! {
    /// A learning target's training episode (inside `/train/episode`).
    #[derive(Debug, Clone, PartialEq)]
    pub struct TrainTarget {
        /// The target's reward summed over the episode: the negative of the hunters'.
        pub reward_total: f64,
        pub greedy_probability: f64,
        pub gradient_steps: u32,
        pub mean_loss: Option<f64>,
        pub mean_abs_q: Option<f64>,
        pub learn_steps: u64,
        pub memory_len: u32,
    }
}
