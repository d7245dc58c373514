//! Scenario configuration: every parameter of `SPEC.md` as a typed value with its default.
//!
//! A config is built from TOML (a file, the built-in defaults, or both) plus `--set key=value`
//! overrides, then validated. Validation names the key's dotted path and the allowed range, so a
//! researcher sees exactly which line to fix. Units are SI and carried in the key names; knots
//! appear only at this edge (`*_kn`) and are converted by [`KNOT_MPS`].
//!
//! This module is pure: it parses strings and returns values; reading files is the caller's job.

mod validate;

use serde::{Deserialize, Serialize};
use thiserror::Error;

pub use validate::validate;

/// One knot in metres per second (1852 m per hour, SPEC 1).
pub const KNOT_MPS: f64 = 1852.0 / 3600.0;

/// The commented, complete default configuration printed by `uwhunt config --print-default`.
/// A unit test proves that it parses to exactly [`Config::default`] and names every key.
pub const DEFAULT_TOML: &str = include_str!("default.toml");

/// What went wrong with a configuration.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum ConfigError {
    /// The TOML text does not parse.
    #[error("config is not valid TOML: {0}")]
    Syntax(String),
    /// A key is unknown or a value has the wrong type.
    #[error("config key `{path}`: {message}")]
    Key { path: String, message: String },
    /// A value is out of its allowed range.
    #[error("config key `{path}`: {value} is out of range (allowed: {allowed})")]
    Range {
        path: String,
        value: String,
        allowed: String,
    },
    /// A `--set` argument is not of the form `key.path=value`.
    #[error("--set `{0}`: expected key.path=value")]
    SetSyntax(String),
}

impl ConfigError {
    /// The dotted key path the error is about, when there is one.
    pub fn path(&self) -> Option<&str> {
        match self {
            ConfigError::Key { path, .. } | ConfigError::Range { path, .. } => Some(path),
            _ => None,
        }
    }
}

/// The whole run configuration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Config {
    pub run: RunCfg,
    pub scenario: ScenarioCfg,
    pub time: TimeCfg,
    pub uuv: VehicleCfg,
    pub target: VehicleCfg,
    pub disturbance: DisturbanceCfg,
    pub acoustics: AcousticsCfg,
    pub delay: DelayCfg,
    pub payoff: PayoffCfg,
    pub reward: RewardCfg,
    pub game: GameCfg,
    pub policy: PolicyCfg,
    pub dqn: DqnCfg,
}

impl Default for Config {
    fn default() -> Self {
        Config {
            run: RunCfg::default(),
            scenario: ScenarioCfg::default(),
            time: TimeCfg::default(),
            uuv: VehicleCfg::uuv_default(),
            target: VehicleCfg::target_default(),
            disturbance: DisturbanceCfg::default(),
            acoustics: AcousticsCfg::default(),
            delay: DelayCfg::default(),
            payoff: PayoffCfg::default(),
            reward: RewardCfg::default(),
            game: GameCfg::default(),
            policy: PolicyCfg::default(),
            dqn: DqnCfg::default(),
        }
    }
}

/// Seed and length of a run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunCfg {
    /// Master seed; every random stream derives from it (SPEC 1).
    pub seed: u64,
    /// Number of episodes in the run.
    pub episodes: u32,
}

impl Default for RunCfg {
    fn default() -> Self {
        RunCfg {
            seed: 1,
            episodes: 10,
        }
    }
}

/// Paper Table I geometry and episode rules (SPEC 2).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ScenarioCfg {
    pub num_uuvs: u32,
    pub center_x_m: f64,
    pub center_y_m: f64,
    pub depth_m: f64,
    pub uuv_ring_radius_m: f64,
    pub target_distance_m: f64,
    pub safe_radius_m: f64,
    pub sensing_radius_m: f64,
    pub attack_radius_m: f64,
    pub max_slots: u32,
    pub end_on_collision: bool,
}

impl Default for ScenarioCfg {
    fn default() -> Self {
        ScenarioCfg {
            num_uuvs: 3,
            center_x_m: 400.0,
            center_y_m: 400.0,
            depth_m: 200.0,
            uuv_ring_radius_m: 10.0,
            target_distance_m: 40.0,
            safe_radius_m: 5.0,
            sensing_radius_m: 80.0,
            attack_radius_m: 15.0,
            max_slots: 1000,
            end_on_collision: true,
        }
    }
}

/// Decision slot and physics sub-step lengths (SPEC 1).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TimeCfg {
    pub slot_s: f64,
    pub substep_s: f64,
}

impl Default for TimeCfg {
    fn default() -> Self {
        TimeCfg {
            slot_s: 1.0,
            substep_s: 0.05,
        }
    }
}

/// Vehicle dynamics model (SPEC 3).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum VehicleModel {
    /// 3-DOF Fossen model with the autopilot.
    Fossen3dof,
    /// Unicycle with the same limits, no M/C/D.
    Kinematic,
}

/// One vehicle class: the UUVs share one, the target has its own (SPEC 2, 3).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VehicleCfg {
    pub model: VehicleModel,
    pub initial_speed_kn: f64,
    pub max_speed_kn: f64,
    pub max_accel_kn_per_s: f64,
    /// Half-width of the per-slot heading-change command range.
    pub turn_range_rad: f64,
    pub mass_surge_kg: f64,
    pub mass_sway_kg: f64,
    pub inertia_yaw_kgm2: f64,
    pub damping_surge_lin_ns_per_m: f64,
    pub damping_surge_quad_ns2_per_m2: f64,
    pub damping_sway_lin_ns_per_m: f64,
    pub damping_sway_quad_ns2_per_m2: f64,
    pub damping_yaw_lin_nms: f64,
    pub damping_yaw_quad_nms2: f64,
    pub max_surge_force_n: f64,
    pub max_yaw_torque_nm: f64,
    /// Surge autopilot: commanded u_dot = gain * (u_ref - u).
    pub speed_gain_per_s: f64,
    /// Heading autopilot proportional gain.
    pub heading_kp_nm_per_rad: f64,
    /// Heading autopilot derivative gain.
    pub heading_kd_nms_per_rad: f64,
}

impl VehicleCfg {
    /// The default UUV of SPEC 2-3.
    pub fn uuv_default() -> Self {
        VehicleCfg {
            model: VehicleModel::Fossen3dof,
            initial_speed_kn: 1.0,
            max_speed_kn: 5.0,
            max_accel_kn_per_s: 0.008,
            turn_range_rad: std::f64::consts::FRAC_PI_2,
            mass_surge_kg: 215.0,
            mass_sway_kg: 265.0,
            inertia_yaw_kgm2: 80.0,
            damping_surge_lin_ns_per_m: 70.0,
            damping_surge_quad_ns2_per_m2: 100.0,
            damping_sway_lin_ns_per_m: 100.0,
            damping_sway_quad_ns2_per_m2: 200.0,
            damping_yaw_lin_nms: 50.0,
            damping_yaw_quad_nms2: 100.0,
            max_surge_force_n: 1000.0,
            max_yaw_torque_nm: 200.0,
            speed_gain_per_s: 1.0,
            heading_kp_nm_per_rad: 80.0,
            heading_kd_nms_per_rad: 110.0,
        }
    }

    /// The default target: the same hull, Table I's speed and acceleration, the wider turn range.
    pub fn target_default() -> Self {
        VehicleCfg {
            max_speed_kn: 2.0,
            max_accel_kn_per_s: 0.0016,
            turn_range_rad: std::f64::consts::PI,
            ..Self::uuv_default()
        }
    }

    pub fn max_speed_mps(&self) -> f64 {
        self.max_speed_kn * KNOT_MPS
    }

    pub fn max_accel_mps2(&self) -> f64 {
        self.max_accel_kn_per_s * KNOT_MPS
    }

    pub fn initial_speed_mps(&self) -> f64 {
        self.initial_speed_kn * KNOT_MPS
    }
}

/// Disturbances (SPEC 4).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DisturbanceCfg {
    /// The paper's "range of disturbances" tau_max: each body force component is uniform in
    /// [-tau_max, tau_max], held for one slot.
    pub tau_max_n: f64,
    /// The yaw-torque component is tau_max * torque_ratio_m.
    pub torque_ratio_m: f64,
    /// Enable the earth-frame Gauss-Markov current (beyond the paper).
    pub current: bool,
    pub current_initial_mps: f64,
    pub current_max_mps: f64,
    pub current_mu_per_s: f64,
    pub current_sigma_mps2: f64,
    pub current_dir_mu_per_s: f64,
    pub current_dir_sigma_rad_per_s: f64,
}

impl Default for DisturbanceCfg {
    fn default() -> Self {
        DisturbanceCfg {
            tau_max_n: 0.0,
            torque_ratio_m: 0.1,
            current: false,
            current_initial_mps: 0.1,
            current_max_mps: 0.5,
            current_mu_per_s: 0.01,
            current_sigma_mps2: 0.005,
            current_dir_mu_per_s: 0.01,
            current_dir_sigma_rad_per_s: 0.01,
        }
    }
}

/// Sound speed formula (SPEC 5).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum SoundSpeedModel {
    /// The paper's Eq. 6.
    Paper,
    /// Mackenzie (1981), nine terms, depth in metres.
    Mackenzie1981,
}

/// Medium access control of the acoustic modems (SPEC 5).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Mac {
    Tdma,
    Aloha,
}

/// The acoustic channel (SPEC 5).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AcousticsCfg {
    pub sound_speed_model: SoundSpeedModel,
    pub temperature_c: f64,
    pub salinity_ppt: f64,
    pub water_density_kg_m3: f64,
    pub gravity_mps2: f64,
    pub packet_bits: u32,
    pub bitrate_bps: f64,
    pub mac: Mac,
    /// TDMA guard time; absent means R1 / c rounded up to 10 ms (SPEC 5).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub tdma_guard_s: Option<f64>,
    /// ALOHA: each node sends once per period at a seeded random offset.
    pub aloha_period_s: f64,
    pub source_level_db: f64,
    pub frequency_khz: f64,
    pub bandwidth_khz: f64,
    pub spreading_k: f64,
    pub shipping_activity: f64,
    pub wind_speed_mps: f64,
    pub drop_probability: f64,
}

impl Default for AcousticsCfg {
    fn default() -> Self {
        AcousticsCfg {
            sound_speed_model: SoundSpeedModel::Paper,
            temperature_c: 10.0,
            salinity_ppt: 35.0,
            water_density_kg_m3: 1025.0,
            gravity_mps2: 9.80665,
            packet_bits: 320,
            bitrate_bps: 500.0,
            mac: Mac::Tdma,
            tdma_guard_s: None,
            aloha_period_s: 2.8,
            source_level_db: 170.0,
            frequency_khz: 25.0,
            bandwidth_khz: 5.0,
            spreading_k: 1.5,
            shipping_activity: 0.5,
            wind_speed_mps: 5.0,
            drop_probability: 0.0,
        }
    }
}

/// What the decisions see (SPEC 5).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum DelayModel {
    /// Every decision sees the true current state; no packets are simulated.
    None,
    /// Decisions see the true state of `fixed_slots` slots ago; no packets are simulated.
    Fixed,
    /// Decisions see beliefs built from decoded acoustic packets.
    Acoustic,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DelayCfg {
    pub model: DelayModel,
    pub fixed_slots: u32,
}

impl Default for DelayCfg {
    fn default() -> Self {
        DelayCfg {
            model: DelayModel::Acoustic,
            fixed_slots: 1,
        }
    }
}

/// Payoff constants (SPEC 2, 7).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PayoffCfg {
    /// Terminal constant a (escape).
    pub a: f64,
    /// Terminal constant b (capture).
    pub b: f64,
    /// Collision exponent c of g_i^d.
    pub c: f64,
    /// Weight alpha_i^d of g_i^d.
    pub alpha_d: f64,
    /// Weight beta_i^c of g_i^c.
    pub beta_c: f64,
}

impl Default for PayoffCfg {
    fn default() -> Self {
        PayoffCfg {
            a: -1.0,
            b: 10.0,
            c: 0.5,
            alpha_d: 1.0,
            beta_c: 1e-3,
        }
    }
}

/// Which reward (SPEC 10).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum RewardKind {
    /// Eq. 27 as written: 1 / max(P_E,k, eps) inside the ring, b on capture, a on escape.
    Paper,
    /// -w_c P_E,k + w_d (chi Phi(s_k+1) - Phi(s_k)), Phi = -mean_i ||e_i|| / R1, plus the
    /// terminal rewards (the default).
    Shaped,
}

/// The per-slot reward the learner sees (SPEC 10), computed and recorded every slot.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RewardCfg {
    pub kind: RewardKind,
    /// Weight w_c of the running payoff in the shaped reward.
    pub w_c: f64,
    /// Weight w_d of the shaping term. Departure from SPEC 10's default of 10, documented: with
    /// Phi normalised by R1 and averaged over the UUVs, closing in at the hunters' speeds moves
    /// Phi by about 0.005 a slot, and at w_d = 10 that signal drowns in the Q-network's error;
    /// 100 is the smallest round value with which the DQN learned to capture (measured).
    pub w_d: f64,
    /// Discount chi (the DQN's discount).
    pub discount: f64,
    /// The discount applied to the potential in the shaping term: w_d (gamma_phi Phi(s_k+1) -
    /// Phi(s_k)).
    ///
    /// Departure from SPEC 10, documented: SPEC writes chi (0.9) here; the default is 1, a plain
    /// progress reward. With gamma_phi = chi and Phi < 0 every slot pays -(1 - chi) Phi(s_k+1),
    /// a positive amount, most when the hunters are farthest, and the per-slot signal of closing in is about
    /// 0.01; trained that way the DQN learned to linger and never captured (measured: 2 captures
    /// in 2000 episodes). `reward.potential_discount = 0.9` restores SPEC's formula.
    pub potential_discount: f64,
    /// The paper reward's guard: 1 / max(P_E,k, eps).
    pub guard_eps: f64,
    /// Reward on a collision that ends the episode (shaped reward). SPEC 10 leaves it open; the
    /// default -30 is about the progress reward of a whole approach (w_d x 25 m / 80 m), so a
    /// collision costs what a capture run earns; at -1 and -10 the learner collided in about
    /// 40 % of its episodes (measured).
    pub collision_penalty: f64,
    /// Reward on an escape (shaped reward). None, written `"payoff.a"` (the paper's): payoff.a
    /// (-1). A departure from SPEC 10 when set (issue 11): with an escape worth -1 against -30
    /// for a collision, a learner that keeps its distance from the other UUVs lets the target
    /// get away (measured on the tuning seeds: half the failures were escapes).
    #[serde(default, with = "escape_penalty_toml")]
    pub escape_penalty: Option<f64>,
    /// Weight of the separation term of the shaped reward ([`crate::core::payoff::
    /// separation_shaping`]). 0 (the paper's): off.
    #[serde(default)]
    pub w_sep: f64,
    /// UUVs closer than this are charged by the separation term.
    #[serde(default = "default_separation_m")]
    pub separation_m: f64,
    /// Each UUV learns from its own progress term instead of the team's
    /// ([`crate::core::payoff::individual_progress`]; shaped reward only). false (the
    /// paper's): every UUV's transitions carry the team's reward. The recorded reward is the
    /// team's either way.
    #[serde(default)]
    pub individual_progress: bool,
}

fn default_separation_m() -> f64 {
    12.0
}

/// `reward.escape_penalty` in TOML: a number, or the string "payoff.a" for None (TOML has no
/// null, and the canonical form must name the value, so that it reads back whatever the
/// preset).
mod escape_penalty_toml {
    use serde::{Deserialize, Deserializer, Serializer, de::Error};

    pub const PAYOFF_A: &str = "payoff.a";

    pub fn serialize<S: Serializer>(v: &Option<f64>, s: S) -> Result<S::Ok, S::Error> {
        match v {
            Some(x) => s.serialize_f64(*x),
            None => s.serialize_str(PAYOFF_A),
        }
    }

    #[derive(Deserialize)]
    #[serde(untagged)]
    enum Raw {
        Number(f64),
        Text(String),
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Option<f64>, D::Error> {
        match Raw::deserialize(d)? {
            Raw::Number(x) => Ok(Some(x)),
            Raw::Text(t) if t == PAYOFF_A => Ok(None),
            Raw::Text(t) => Err(D::Error::custom(format!(
                "{t:?}: expected a number or \"{PAYOFF_A}\""
            ))),
        }
    }
}

impl Default for RewardCfg {
    fn default() -> Self {
        RewardCfg {
            kind: RewardKind::Shaped,
            w_c: 1.0,
            w_d: 100.0,
            discount: 0.9,
            potential_discount: 1.0,
            guard_eps: 1e-3,
            collision_penalty: -30.0,
            escape_penalty: Some(-30.0),
            w_sep: 50.0,
            separation_m: 15.0,
            individual_progress: true,
        }
    }
}

/// How the game policies solve the Riccati equation.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum GameSolver {
    /// P(τ) = (Qf^-1 + τ S)^-1, exact for the frozen weights of SPEC 8.
    Exact,
    /// Classical RK4 in time-to-go with `rk4_step_s`.
    Rk4,
}

/// The differential game and its feedback policies (SPEC 8).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GameCfg {
    /// Receding horizon H.
    pub horizon_s: f64,
    /// Qf = w_f I.
    pub w_f: f64,
    /// R_T = w_T sum_i ||U_i - T||^-2.
    pub w_t: f64,
    pub solver: GameSolver,
    pub rk4_step_s: f64,
    /// P entries beyond this count as a blow-up (RK4 solver).
    pub blowup: f64,
    /// Past a conjugate point tau_c the policies use this fraction of tau_c as the horizon.
    pub fallback_fraction: f64,
}

impl Default for GameCfg {
    fn default() -> Self {
        GameCfg {
            horizon_s: 30.0,
            w_f: 1.0,
            w_t: 1e4,
            solver: GameSolver::Exact,
            rk4_step_s: 0.01,
            blowup: 1e9,
            fallback_fraction: 0.9,
        }
    }
}

/// Hunter policies (SPEC 9).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum HunterPolicyKind {
    Pursuit,
    Game,
    /// A trained model (SPEC 10), greedy. The model is not a config value: the shell loads the
    /// file given with `--model` and the recording embeds it, so a replay needs no path.
    Dqn,
    /// Random commands (acceleration and turn uniform in their ranges, from the `policy`
    /// stream): the reference team that does not coordinate at all (not in SPEC 9).
    Random,
}

/// Target policies (SPEC 9).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum TargetPolicyKind {
    Flee,
    Random,
    Game,
    /// A learning target (beyond SPEC 9, issue 11): `uwhunt train` trains its own Q-network
    /// beside the hunters' (simultaneously, on the negative of the hunters' reward); `eval`,
    /// `record` and `replay` drive it from the model file's target network.
    Dqn,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PolicyCfg {
    pub hunters: HunterPolicyKind,
    pub target: TargetPolicyKind,
    /// `pursuit` steers away from other UUVs believed closer than this (0: pure pursuit).
    pub pursuit_separation_m: f64,
}

impl Default for PolicyCfg {
    fn default() -> Self {
        PolicyCfg {
            hunters: HunterPolicyKind::Pursuit,
            target: TargetPolicyKind::Flee,
            pursuit_separation_m: 12.0,
        }
    }
}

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

/// The seeds the tuned preset's settings were chosen on (issue 11's tuning discipline): a
/// report on the tuned preset should use other seeds, and `uwhunt paper` says so when it does
/// not.
pub const TUNING_SEEDS: std::ops::RangeInclusive<u64> = 1000..=1009;

/// A named set of the learner's settings (`dqn.preset`, issue 11). A preset gives the keys of
/// [`DqnPreset::KEYS`] their values; keys the config sets itself win over the preset's.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum DqnPreset {
    /// SPEC 10's Algorithm 1 exactly: every issue-11 option off, memory 10 000, greedy 0.9
    /// from the first episode, an escape worth payoff.a.
    Paper,
    /// The default: chosen on the tuning seeds 1000-1003 and checked on 1004-1009 (see the
    /// README and the issue-11 note), never on the report seeds 1-10. Departures from Algorithm 1: a replay memory of
    /// 100 000 transitions, learning from 1 000, Double DQN targets, gradient-norm clipping at
    /// 10, a greedy probability ramped from 0.1 to 0.95 over the first 1 000 episodes; and in
    /// the reward an escape penalised like a collision (-30), each UUV paid its own progress
    /// (`reward.individual_progress`) and a separation term (`reward.w_sep = 50` inside
    /// `reward.separation_m = 15`).
    Tuned,
}

impl DqnPreset {
    /// The keys a preset sets (section, key).
    pub const KEYS: [(&'static str, &'static str); 11] = [
        ("dqn", "memory"),
        ("dqn", "learning_starts"),
        ("dqn", "double_dqn"),
        ("dqn", "grad_clip_norm"),
        ("dqn", "greedy_start"),
        ("dqn", "greedy_ramp_episodes"),
        ("dqn", "greedy_probability"),
        ("reward", "escape_penalty"),
        ("reward", "individual_progress"),
        ("reward", "w_sep"),
        ("reward", "separation_m"),
    ];

    /// The preset's value of each of [`DqnPreset::KEYS`], in order (None: the key is absent).
    pub fn values(self) -> [Option<toml::Value>; 11] {
        use toml::Value::{Boolean as B, Float as F, Integer as I};
        match self {
            DqnPreset::Paper => [
                Some(I(10_000)),
                Some(I(0)),
                Some(B(false)),
                Some(F(0.0)),
                Some(F(0.9)),
                Some(I(0)),
                Some(F(0.9)),
                Some(toml::Value::String(escape_penalty_toml::PAYOFF_A.into())),
                Some(B(false)),
                Some(F(0.0)),
                Some(F(12.0)),
            ],
            DqnPreset::Tuned => [
                Some(I(100_000)),
                Some(I(1000)),
                Some(B(true)),
                Some(F(10.0)),
                Some(F(0.1)),
                Some(I(1000)),
                Some(F(0.95)),
                Some(F(-30.0)),
                Some(B(true)),
                Some(F(50.0)),
                Some(F(15.0)),
            ],
        }
    }

    /// Lays the preset's values onto a config table.
    fn apply(self, table: &mut toml::Table) {
        for ((section, key), value) in Self::KEYS.iter().zip(self.values()) {
            if let Some(toml::Value::Table(t)) = table.get_mut(*section) {
                match value {
                    Some(v) => t.insert((*key).to_string(), v),
                    None => t.remove(*key),
                };
            }
        }
    }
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
    /// Training episodes.
    pub episodes: u32,
    /// Every slot of every this-many-th training episode is recorded (0: none).
    pub record_every: u32,
    /// A checkpoint every this many episodes (0: none).
    pub checkpoint_every: u32,
    /// Sliding window of the windowed consistency curve (SPEC 11).
    pub kappa_window: u32,
}

fn default_greedy_start() -> f64 {
    0.9
}

fn default_preset() -> DqnPreset {
    DqnPreset::Paper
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
            n_step: default_n_step(),
            grad_clip_norm: 10.0,
            learning_starts: 1000,
            target_update_steps: 100,
            loss: LossKind::Mse,
            steps_per_slot: 1,
            age_scale_s: 10.0,
            uuv_position_scale_m: 0.0,
            episodes: 5000,
            record_every: 100,
            checkpoint_every: 500,
            kappa_window: 200,
        }
    }
}

impl Config {
    /// Parses TOML text (keys absent from it keep their defaults), applies `--set` overrides in
    /// order, and validates the result.
    pub fn from_toml_with_overrides(
        text: &str,
        overrides: &[String],
    ) -> Result<Config, ConfigError> {
        let mut user: toml::Table =
            toml::from_str(text).map_err(|e| ConfigError::Syntax(e.to_string()))?;
        for spec in overrides {
            apply_override(&mut user, spec)?;
        }
        // Keys the text leaves out keep their defaults: the user's table is laid over the
        // default one (with the chosen preset's values), so each vehicle class keeps its own
        // defaults key by key and a key set explicitly wins over the preset.
        let preset = match user.get("dqn").and_then(|d| d.get("preset")) {
            None => DqnCfg::default().preset,
            Some(v) => DqnPreset::deserialize(v.clone()).map_err(|e| ConfigError::Key {
                path: "dqn.preset".into(),
                message: format!("{} (allowed: \"paper\", \"tuned\")", e.message()),
            })?,
        };
        let mut table: toml::Table = toml::from_str(&Config::default().to_canonical_toml())
            .expect("the canonical default config is valid TOML");
        preset.apply(&mut table);
        merge_tables(&mut table, user);
        let config: Config =
            serde_path_to_error::deserialize(toml::Value::Table(table)).map_err(|e| {
                ConfigError::Key {
                    path: e.path().to_string(),
                    message: e.inner().message().to_string(),
                }
            })?;
        validate(&config)?;
        Ok(config)
    }

    /// Parses and validates TOML text with no overrides.
    pub fn from_toml(text: &str) -> Result<Config, ConfigError> {
        Self::from_toml_with_overrides(text, &[])
    }

    /// Parses a config a file recorded (a recording's `/run/start`, a checkpoint, a model).
    /// A recorded config without `dqn.preset` was written before presets existed, when every
    /// setting was the paper's: it is read with `dqn.preset = "paper"`, so keys it lacks
    /// (`reward.escape_penalty`) keep the values it ran with.
    pub fn from_recorded_toml(text: &str) -> Result<Config, ConfigError> {
        let table: toml::Table =
            toml::from_str(text).map_err(|e| ConfigError::Syntax(e.to_string()))?;
        let has_preset = table
            .get("dqn")
            .and_then(|d| d.as_table())
            .is_some_and(|d| d.contains_key("preset"));
        if has_preset {
            Self::from_toml(text)
        } else {
            Self::from_toml_with_overrides(text, &["dqn.preset=\"paper\"".to_string()])
        }
    }

    /// The canonical TOML form of this config: every key, in declaration order. It is what a
    /// recording stores and what replay parses back; floats round-trip exactly.
    pub fn to_canonical_toml(&self) -> String {
        toml::to_string(self).expect("a Config always serialises: it holds only TOML-able values")
    }

    /// A stable 64-bit FNV-1a digest of the canonical TOML, as 16 hex digits. Not cryptographic:
    /// it labels a config so two recordings can be told apart at a glance.
    pub fn digest(&self) -> String {
        format!("{:016x}", fnv1a64(self.to_canonical_toml().as_bytes()))
    }

    /// Number of nodes on the acoustic network: the UUVs plus the target.
    pub fn num_nodes(&self) -> usize {
        self.scenario.num_uuvs as usize + 1
    }
}

/// FNV-1a, 64 bit (defined at the bottom of the crate, in [`crate::hash`]).
pub use crate::hash::fnv1a64;

/// Lays `over` onto `base`: tables merge key by key, any other value replaces.
fn merge_tables(base: &mut toml::Table, over: toml::Table) {
    for (key, value) in over {
        match (base.get_mut(&key), value) {
            (Some(toml::Value::Table(b)), toml::Value::Table(o)) => merge_tables(b, o),
            (_, value) => {
                base.insert(key, value);
            }
        }
    }
}

/// Applies one `key.path=value` override. The value is read as a TOML value (`3`, `0.5`,
/// `true`, `"text"`); anything that is not valid TOML is taken as a bare string, so
/// `--set delay.model=none` works without quotes.
fn apply_override(table: &mut toml::Table, spec: &str) -> Result<(), ConfigError> {
    let (path, raw) = spec
        .split_once('=')
        .ok_or_else(|| ConfigError::SetSyntax(spec.to_string()))?;
    let path = path.trim();
    if path.is_empty() || path.split('.').any(|p| p.is_empty()) {
        return Err(ConfigError::SetSyntax(spec.to_string()));
    }
    let raw = raw.trim();
    let value = match toml::from_str::<toml::Table>(&format!("v = {raw}")) {
        Ok(mut t) => t.remove("v").expect("the parsed table holds key v"),
        Err(_) => toml::Value::String(raw.to_string()),
    };
    let parts: Vec<&str> = path.split('.').collect();
    let (leaf, parents) = parts.split_last().expect("a path has at least one part");
    let mut cursor = table;
    for (depth, part) in parents.iter().enumerate() {
        let entry = cursor
            .entry((*part).to_string())
            .or_insert_with(|| toml::Value::Table(toml::Table::new()));
        cursor = match entry {
            toml::Value::Table(t) => t,
            _ => {
                return Err(ConfigError::Key {
                    path: parts[..=depth].join("."),
                    message: "is a value, not a table".into(),
                });
            }
        };
    }
    cursor.insert((*leaf).to_string(), value);
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The paper preset is SPEC 10's Algorithm 1 exactly (every issue-11 key at its paper
    /// value, nothing else moved); keys set explicitly win over either preset; an unknown preset
    /// is refused with its path and the allowed names; a recorded config from before presets
    /// reads as the paper's.
    #[test]
    fn presets_paper_and_tuned() {
        let paper = Config::from_toml_with_overrides("", &["dqn.preset=paper".into()]).unwrap();
        let mut want = Config::default();
        want.dqn = DqnCfg {
            preset: DqnPreset::Paper,
            memory: 10_000,
            greedy_probability: 0.9,
            greedy_start: 0.9,
            greedy_ramp_episodes: 0,
            double_dqn: false,
            n_step: 1,
            grad_clip_norm: 0.0,
            learning_starts: 0,
            uuv_position_scale_m: 0.0,
            ..want.dqn
        };
        want.reward.escape_penalty = None;
        want.reward.individual_progress = false;
        want.reward.w_sep = 0.0;
        want.reward.separation_m = 12.0;
        assert_eq!(paper, want);
        assert_eq!(
            (
                paper.dqn.learning_rate,
                paper.dqn.batch,
                paper.dqn.target_update_steps
            ),
            (2e-4, 128, 100)
        );
        assert_eq!(Config::from_toml("").unwrap(), Config::default());
        assert_eq!(Config::default().dqn.preset, DqnPreset::Tuned);
        let mixed = Config::from_toml_with_overrides(
            "[dqn]\npreset = \"paper\"\nmemory = 500\n",
            &["reward.escape_penalty=-5".into()],
        )
        .unwrap();
        assert_eq!((mixed.dqn.memory, mixed.dqn.double_dqn), (500, false));
        assert_eq!(mixed.reward.escape_penalty, Some(-5.0));
        let tuned_but =
            Config::from_toml_with_overrides("", &["dqn.double_dqn=false".into()]).unwrap();
        assert_eq!(
            (tuned_but.dqn.double_dqn, tuned_but.dqn.memory),
            (false, 100_000)
        );
        let err = Config::from_toml_with_overrides("", &["dqn.preset=fast".into()]).unwrap_err();
        assert_eq!(err.path(), Some("dqn.preset"));
        assert!(err.to_string().contains("\"paper\", \"tuned\""), "{err}");
        // The canonical form names the preset; without it, a recorded config is the paper's.
        let text = paper.to_canonical_toml();
        assert!(text.contains("preset = \"paper\""));
        assert_eq!(Config::from_recorded_toml(&text).unwrap(), paper);
        let old = text.replace("preset = \"paper\"\n", "");
        assert_eq!(Config::from_recorded_toml(&old).unwrap(), paper);
        let tuned = Config::default().to_canonical_toml();
        assert_eq!(
            Config::from_recorded_toml(&tuned).unwrap(),
            Config::default()
        );
        // The paper's escape reward under the tuned preset reads back as it was written.
        let mut odd = Config::default();
        odd.reward.escape_penalty = None;
        let text = odd.to_canonical_toml();
        assert!(text.contains("escape_penalty = \"payoff.a\""), "{text}");
        assert_eq!(Config::from_recorded_toml(&text).unwrap(), odd);
        let err =
            Config::from_toml_with_overrides("", &["reward.escape_penalty=a".into()]).unwrap_err();
        assert_eq!(err.path(), Some("reward.escape_penalty"), "{err}");
        // --set under a value (not a table) is refused with the key's path.
        let err = Config::from_toml_with_overrides("", &["run.seed.x=1".into()]).unwrap_err();
        assert_eq!(err.path(), Some("run.seed"), "{err}");
        let err = Config::from_toml_with_overrides("[run]\nseed = 3\n", &["run.seed.x=1".into()])
            .unwrap_err();
        assert_eq!(err.path(), Some("run.seed"), "{err}");
    }

    #[test]
    fn default_toml_parses_to_the_defaults() {
        let parsed = Config::from_toml(DEFAULT_TOML).expect("the default template is valid");
        assert_eq!(parsed, Config::default());
    }

    #[test]
    fn default_toml_names_every_key() {
        // Every key of the canonical form appears in the template (as a key or a commented key).
        let canonical: toml::Table =
            toml::from_str(&Config::default().to_canonical_toml()).unwrap();
        for (section, v) in &canonical {
            let t = v.as_table().expect("top level holds tables");
            assert!(
                DEFAULT_TOML.contains(&format!("[{section}]")),
                "section {section}"
            );
            for key in t.keys() {
                // A key a preset sets is commented out (else it would override the preset of a
                // config written from the template); every other key is set.
                let preset = DqnPreset::KEYS.contains(&(section.as_str(), key.as_str()));
                let line = if preset {
                    format!("\n# {key} =")
                } else {
                    format!("\n{key} =")
                };
                assert!(
                    DEFAULT_TOML.contains(&line),
                    "key {section}.{key} missing from default.toml (as {line:?})"
                );
            }
        }
        assert!(DEFAULT_TOML.contains("# tdma_guard_s ="));
        // The template with its preset switched is the paper preset, whole.
        let paper = DEFAULT_TOML.replace("preset = \"tuned\"", "preset = \"paper\"");
        assert_eq!(
            Config::from_toml(&paper).unwrap(),
            Config::from_toml_with_overrides("", &["dqn.preset=paper".into()]).unwrap()
        );
    }

    #[test]
    fn canonical_toml_round_trips_exactly() {
        let mut c = Config::default();
        c.disturbance.tau_max_n = 0.1 + 0.2;
        c.acoustics.tdma_guard_s = Some(1.0 / 3.0);
        c.time.substep_s = 0.025;
        let back = Config::from_toml(&c.to_canonical_toml()).unwrap();
        assert_eq!(back, c);
        assert_eq!(back.digest(), c.digest());
    }

    #[test]
    fn overrides_apply_and_are_typed() {
        let c = Config::from_toml_with_overrides(
            "",
            &[
                "delay.model=none".into(),
                "scenario.num_uuvs=4".into(),
                "disturbance.tau_max_n=10".into(),
            ],
        )
        .unwrap();
        assert_eq!(c.delay.model, DelayModel::None);
        assert_eq!(c.scenario.num_uuvs, 4);
        assert_eq!(c.disturbance.tau_max_n, 10.0);
    }

    #[test]
    fn unknown_key_names_its_path() {
        let e = Config::from_toml("[acoustics]\nbitrate = 3\n").unwrap_err();
        assert_eq!(e.path(), Some("acoustics.bitrate"), "{e}");
        let e = Config::from_toml_with_overrides("", &["uuv.max_spead_kn=3".into()]).unwrap_err();
        assert_eq!(e.path(), Some("uuv.max_spead_kn"), "{e}");
    }

    #[test]
    fn wrong_type_names_its_path() {
        let e = Config::from_toml("[scenario]\nnum_uuvs = \"three\"\n").unwrap_err();
        assert_eq!(e.path(), Some("scenario.num_uuvs"), "{e}");
    }

    #[test]
    fn bad_set_syntax_is_refused() {
        assert!(matches!(
            Config::from_toml_with_overrides("", &["novalue".into()]),
            Err(ConfigError::SetSyntax(_))
        ));
    }

    #[test]
    fn fnv_matches_reference_vectors() {
        assert_eq!(fnv1a64(b""), 0xcbf29ce484222325);
        assert_eq!(fnv1a64(b"a"), 0xaf63dc4c8601ec8c);
    }
}
