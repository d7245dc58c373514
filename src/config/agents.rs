//! The agents' sections of the config: payoffs, the reward, the game and the policies
//! (SPEC 7-9); the DQN's is in `dqn.rs`.

use serde::{Deserialize, Serialize};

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
pub(super) mod escape_penalty_toml {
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

/// Whether the game's hunters are kept apart (`game.safety`, issue 29).
///
/// The paper's game (SPEC 8) enters the hunters' separation g^d and g^c only as weights R_i on
/// control effort, and the feedback law drops their state gradient: nothing in it steers a
/// hunter away from a teammate, and game hunters collide in most episodes. `cbf` is a
/// departure from the paper: each hunter's saddle-point velocity passes through a
/// control-barrier-function filter on its separation from the teammates it believes in
/// ([`crate::game::safety`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum GameSafety {
    /// The paper's game, unfiltered.
    #[default]
    None,
    /// The saddle-point velocity through the barrier filter.
    Cbf,
}

impl GameSafety {
    pub fn is_none(&self) -> bool {
        *self == GameSafety::None
    }
}

fn default_cbf_separation_m() -> f64 {
    10.0
}

fn is_default_cbf_separation_m(x: &f64) -> bool {
    *x == default_cbf_separation_m()
}

fn default_cbf_rate_per_s() -> f64 {
    0.5
}

fn is_default_cbf_rate_per_s(x: &f64) -> bool {
    *x == default_cbf_rate_per_s()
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
    /// The hunters' separation filter (left out of a config at `none`, so recordings made
    /// before it read and write the same).
    #[serde(default, skip_serializing_if = "GameSafety::is_none")]
    pub safety: GameSafety,
    /// The filter's barrier distance d: it keeps h = ||U_i - U_j||^2 - d^2 from falling
    /// faster than the rate allows.
    #[serde(
        default = "default_cbf_separation_m",
        skip_serializing_if = "is_default_cbf_separation_m"
    )]
    pub cbf_separation_m: f64,
    /// The filter's rate gamma: each hunter keeps dh/dt >= -gamma h / 2 of its own motion.
    #[serde(
        default = "default_cbf_rate_per_s",
        skip_serializing_if = "is_default_cbf_rate_per_s"
    )]
    pub cbf_rate_per_s: f64,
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
            safety: GameSafety::None,
            cbf_separation_m: default_cbf_separation_m(),
            cbf_rate_per_s: default_cbf_rate_per_s(),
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
    /// Driven from outside the program (the Python package's environment): a recording of
    /// such a run holds the hunters' commands in `/sim/step`, and replay takes them back from
    /// it. `uwhunt record` cannot simulate it.
    External,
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
    /// Driven from outside the program (an agent of the Python package's environment), with
    /// the hunters: a recording of such a run holds its commands, which replay takes back.
    External,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PolicyCfg {
    pub hunters: HunterPolicyKind,
    pub target: TargetPolicyKind,
    /// `pursuit` steers away from other UUVs believed closer than this (0: pure pursuit).
    pub pursuit_separation_m: f64,
    /// The actions an external agent gives (the Python environment's action space). Only the
    /// environment reads it: a recording holds the commands the actions became, so `record`,
    /// `replay` and the other policies ignore it.
    pub external_actions: ExternalActions,
}

/// The action space of an agent driven from outside (`policy.external_actions`, issue 14).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ExternalActions {
    /// The DQN's 15 actions (3 accelerations by 5 turns).
    Discrete,
    /// (acceleration, turn) in [-1, 1] each, scaled by the vehicle's `max_accel_mps2` and
    /// `turn_range_rad`: the continuous hull of the discrete actions.
    Continuous,
}

impl ExternalActions {
    /// The config's spelling.
    pub fn as_str(self) -> &'static str {
        match self {
            ExternalActions::Discrete => "discrete",
            ExternalActions::Continuous => "continuous",
        }
    }

    /// The other one.
    pub fn other(self) -> ExternalActions {
        match self {
            ExternalActions::Discrete => ExternalActions::Continuous,
            ExternalActions::Continuous => ExternalActions::Discrete,
        }
    }
}

impl Default for PolicyCfg {
    fn default() -> Self {
        PolicyCfg {
            hunters: HunterPolicyKind::Pursuit,
            target: TargetPolicyKind::Flee,
            pursuit_separation_m: 12.0,
            external_actions: ExternalActions::Discrete,
        }
    }
}
