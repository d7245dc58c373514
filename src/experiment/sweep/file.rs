//! Experiment files (SPEC 12b): TOML with a base config, factors, treatments, hypotheses and
//! seeds. [`Experiment::parse`] refuses a bad file with the key that is wrong (exit 2 in the
//! CLI) and checks every cell's config before anything runs.
//!
//! ```toml
//! [experiment]
//! name = "delay-dose"
//! episodes = 5000            # training episodes of every DQN treatment (dqn.episodes)
//! eval_episodes = 200        # greedy evaluation episodes per team, seed and condition
//! seeds = "1..=10"           # report seeds: a count, a list or a range
//! tuning_seeds = "1000..=1009"   # named apart, and refused as report seeds
//! alpha = 0.05               # family-wise level of the hypotheses (Holm)
//! reference = "pursuit"      # the team of the manipulation checks
//!
//! [base.delay]               # a config, laid over the defaults
//! model = "fixed"
//!
//! [[factor]]                 # one key, its levels
//! name = "delay"
//! key = "delay.fixed_slots"
//! levels = [0, 2, 5, 10, 20]
//!
//! [[factor]]                 # keys that move together: one table per level
//! name = "modem"
//! levels = [{ label = "b500", value = 500, set = { "acoustics.bitrate_bps" = 500 } }]
//!
//! [[treatment]]
//! name = "modified"
//! kind = "dqn"               # dqn | untrained | never_learns | pursuit | random
//! set = { "dqn.observation" = "delay_aware" }
//!
//! [[hypothesis]]
//! name = "collisions-rise"
//! test = "trend"             # trend (over a numeric factor) | contrast (treatment - versus)
//! treatment = "pursuit"
//! response = "collision_rate"
//! factor = "delay"
//! expect = "increase"        # increase | decrease
//! ```

use serde::{Deserialize, Serialize};

use crate::config::Config;
use crate::experiment::paper::{PaperError, parse_seeds};

/// What a team's result is measured by (per seed and condition).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Response {
    /// Share of the evaluation episodes ending in a capture.
    CaptureRate,
    /// Mean slots to capture over the captures (none without one).
    CaptureTime,
    CollisionRate,
    EscapeRate,
    /// Mean belief age at the decisions (s).
    BeliefAge,
    /// Share of the receptions lost (a packet is received, or lost, by each other node;
    /// measured on the pursuit team's episodes).
    PacketsLost,
    /// The windowed Kendall kappa at the training's end.
    FinalKappa,
    /// The smoothed episode reward at the training's end.
    FinalReward,
    /// The convergence episode (the training's length when it does not converge).
    ConvergenceEpisode,
    /// Capture time over pursuit's on the same seed and condition.
    CaptureTimeVsPursuit,
}

impl Response {
    pub const ALL: [Response; 10] = [
        Response::CaptureRate,
        Response::CaptureTime,
        Response::CollisionRate,
        Response::EscapeRate,
        Response::BeliefAge,
        Response::PacketsLost,
        Response::FinalKappa,
        Response::FinalReward,
        Response::ConvergenceEpisode,
        Response::CaptureTimeVsPursuit,
    ];

    pub fn name(self) -> &'static str {
        match self {
            Response::CaptureRate => "capture_rate",
            Response::CaptureTime => "capture_time",
            Response::CollisionRate => "collision_rate",
            Response::EscapeRate => "escape_rate",
            Response::BeliefAge => "belief_age",
            Response::PacketsLost => "packets_lost",
            Response::FinalKappa => "final_kappa",
            Response::FinalReward => "final_reward",
            Response::ConvergenceEpisode => "convergence_episode",
            Response::CaptureTimeVsPursuit => "capture_time_vs_pursuit",
        }
    }

    /// A rate in [0, 1] (its figures' axes are).
    pub fn is_rate(self) -> bool {
        matches!(
            self,
            Response::CaptureRate
                | Response::CollisionRate
                | Response::EscapeRate
                | Response::PacketsLost
        )
    }

    /// Responses of a greedy evaluation, a training curve, the measured conditions.
    fn of_evaluation(self) -> bool {
        matches!(
            self,
            Response::CaptureRate
                | Response::CaptureTime
                | Response::CollisionRate
                | Response::EscapeRate
                | Response::BeliefAge
                | Response::CaptureTimeVsPursuit
        )
    }
    fn of_training_curve(self) -> bool {
        matches!(
            self,
            Response::FinalKappa | Response::FinalReward | Response::ConvergenceEpisode
        )
    }

    /// Whether a treatment of `kind` has this response.
    pub fn measured_for(self, kind: TreatmentKind) -> bool {
        match kind {
            TreatmentKind::Dqn => self.of_evaluation() || self.of_training_curve(),
            TreatmentKind::Untrained | TreatmentKind::Random => self.of_evaluation(),
            TreatmentKind::NeverLearns => self.of_training_curve(),
            TreatmentKind::Pursuit => self.of_evaluation() || self == Response::PacketsLost,
        }
    }
}

/// What a treatment is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TreatmentKind {
    /// The DQN trained with the treatment's `set` (a training unit per condition and seed).
    Dqn,
    /// The untrained network of the `dqn` treatment named by `of` (greedy).
    Untrained,
    /// The never-learning twin of `of`'s training (its curve: exploration alone).
    NeverLearns,
    /// Scripted pursuit hunters (the reference unit of each condition and seed).
    Pursuit,
    /// Uniformly random commands (the reference unit).
    Random,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TestKind {
    /// Per seed, the treatment's response minus `versus`'s (mean over the selected cells), or
    /// at one level of `factor` minus another (`between`), or both (a difference of differences).
    Contrast,
    /// Per seed, the least-squares slope of the response (or of the contrast) on the factor.
    Trend,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Expect {
    /// The contrast is positive, or the response rises with the level.
    Increase,
    Decrease,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawHeader {
    name: String,
    #[serde(default)]
    description: String,
    episodes: Option<u32>,
    #[serde(default = "default_eval")]
    eval_episodes: u32,
    seeds: toml::Value,
    tuning_seeds: Option<toml::Value>,
    #[serde(default = "default_alpha")]
    alpha: f64,
    #[serde(default = "default_reference")]
    reference: TreatmentKind,
    checks: Option<Vec<Response>>,
}

fn default_eval() -> u32 {
    200
}
fn default_alpha() -> f64 {
    0.05
}
fn default_reference() -> TreatmentKind {
    TreatmentKind::Pursuit
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawFactor {
    name: String,
    key: Option<String>,
    levels: Vec<toml::Value>,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawTreatment {
    name: String,
    kind: TreatmentKind,
    #[serde(default)]
    set: toml::Table,
    of: Option<String>,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawHypothesis {
    name: String,
    #[serde(default)]
    text: String,
    test: TestKind,
    response: Response,
    treatment: String,
    versus: Option<String>,
    factor: Option<String>,
    /// A contrast between two levels of `factor` (the first minus the second).
    between: Option<Vec<toml::Value>>,
    #[serde(default)]
    at: toml::Table,
    expect: Expect,
    rests_on: Option<Vec<String>>,
    /// For the power estimate: the expected per-seed effect and seed-to-seed SD.
    effect: Option<f64>,
    seed_sd: Option<f64>,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawFile {
    experiment: RawHeader,
    #[serde(default)]
    base: toml::Table,
    #[serde(default)]
    factor: Vec<RawFactor>,
    #[serde(default)]
    treatment: Vec<RawTreatment>,
    #[serde(default)]
    hypothesis: Vec<RawHypothesis>,
}

/// One level of a factor: its label, its value on a numeric axis, the `--set`s it makes.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Level {
    pub label: String,
    pub value: Option<f64>,
    pub set: Vec<String>,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Factor {
    pub name: String,
    pub levels: Vec<Level>,
}

impl Factor {
    /// Numeric when every level has a value: a trend can be tested over it.
    pub fn values(&self) -> Option<Vec<f64>> {
        self.levels.iter().map(|l| l.value).collect()
    }
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Treatment {
    pub name: String,
    pub kind: TreatmentKind,
    pub set: Vec<String>,
    /// For untrained and never_learns: the index of their dqn treatment.
    pub of: Option<usize>,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Hypothesis {
    pub name: String,
    pub text: String,
    pub test: TestKind,
    pub response: Response,
    pub treatment: usize,
    pub versus: Option<usize>,
    pub factor: Option<usize>,
    /// A contrast between two levels of `factor`: (first, second).
    pub between: Option<(usize, usize)>,
    /// Per factor, the levels the hypothesis reads (None: every level).
    pub at: Vec<Option<Vec<usize>>>,
    pub expect: Expect,
    /// The factors it rests on: if one did not act, it is not testable here.
    pub rests_on: Vec<usize>,
    pub effect: Option<f64>,
    pub seed_sd: Option<f64>,
}

/// What flags change in a file for a quick run (`--seeds`, `--episodes`, `--eval-episodes`).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct FileOverrides {
    pub seeds: Option<String>,
    pub episodes: Option<u32>,
    pub eval_episodes: Option<u32>,
}

/// A validated experiment.
#[derive(Debug, Clone)]
pub struct Experiment {
    pub name: String,
    pub description: String,
    pub episodes: u32,
    pub eval_episodes: u32,
    pub seeds: Vec<u64>,
    pub tuning_seeds: Vec<u64>,
    pub alpha: f64,
    pub reference: TreatmentKind,
    pub checks: Vec<Response>,
    pub factors: Vec<Factor>,
    pub treatments: Vec<Treatment>,
    pub hypotheses: Vec<Hypothesis>,
    /// The base config's TOML (the file's `[base]`) and the base config it gives.
    pub base_toml: String,
    pub base: Config,
    /// The digest of the pre-registration under [`REGISTRATION_SCHEME`]: the design (the
    /// reference team, the checks, the tuning seeds, the base config, the factors, the
    /// treatments) and the hypotheses as written, the tests' rules and alpha; not the seeds,
    /// the episodes, the name or the description, which may change under one registration.
    pub hypotheses_digest: String,
    /// The digest under scheme 1 (the hypotheses, the rules and alpha only), to compare with a
    /// plan registered under it.
    pub hypotheses_digest_v1: String,
}

/// The registration scheme of new plans (see [`crate::record::grid::SweepPlan`]).
pub const REGISTRATION_SCHEME: u32 = 2;

impl Experiment {
    /// The registration digest under `scheme` (None for a scheme this program does not know).
    pub fn registration(&self, scheme: u32) -> Option<&str> {
        match scheme {
            1 => Some(&self.hypotheses_digest_v1),
            2 => Some(&self.hypotheses_digest),
            _ => None,
        }
    }
}

/// The rules the hypotheses are judged by; part of the pre-registration digest, so a change of
/// a rule is a change of the registration.
pub const RULES: &str = "uwhunt-sweep-rules/1: per-seed values; contrast = mean over the \
    selected cells of treatment minus versus; trend = per-seed least-squares slope on the \
    level's value (mean over the other factors' selected levels); exact two-sided sign-flip \
    test; Holm over the file's hypotheses at alpha; manipulation checks on the reference team \
    per factor (numeric: the trend test; otherwise every level against the first), Holm within \
    the factor at alpha; 95 % percentile bootstrap intervals, 10000 resamples";

pub(super) fn bad(key: impl std::fmt::Display, why: impl std::fmt::Display) -> PaperError {
    PaperError::Invalid(format!("experiment key `{key}`: {why}"))
}

/// Level labels and names: letters, digits, `.`, `_`, `+`, `-` (they name unit directories).
fn check_label(key: &str, s: &str) -> Result<(), PaperError> {
    let ok = !s.is_empty()
        && s.len() <= 40
        && s.chars()
            .all(|c| c.is_ascii_alphanumeric() || matches!(c, '.' | '_' | '+' | '-'));
    if ok {
        Ok(())
    } else {
        Err(bad(
            key,
            format!("{s:?} must be 1 to 40 letters, digits, '.', '_', '+' or '-'"),
        ))
    }
}

/// `{ "a.b" = 1 }` as `--set` strings, in key order.
fn sets(key: &str, t: &toml::Table) -> Result<Vec<String>, PaperError> {
    t.iter()
        .map(|(k, v)| {
            if k.is_empty() || k.split('.').any(str::is_empty) {
                return Err(bad(key, format!("{k:?} is not a dotted config key")));
            }
            Ok(format!("{k}={v}"))
        })
        .collect()
}

fn seeds_of(key: &str, v: &toml::Value) -> Result<Vec<u64>, PaperError> {
    match v {
        toml::Value::String(s) => parse_seeds(s, 1).map_err(|e| bad(key, e)),
        toml::Value::Integer(n) if *n > 0 => {
            parse_seeds(&n.to_string(), 1).map_err(|e| bad(key, e))
        }
        toml::Value::Array(a) => {
            let mut seeds = a
                .iter()
                .map(|x| match x {
                    toml::Value::Integer(n) if *n >= 0 => Ok(*n as u64),
                    _ => Err(bad(key, "a list of seeds holds integers >= 0")),
                })
                .collect::<Result<Vec<u64>, _>>()?;
            let n = seeds.len();
            seeds.sort_unstable();
            seeds.dedup();
            if n == 0 || seeds.len() != n {
                return Err(bad(key, "a list of distinct seeds, at least one"));
            }
            Ok(seeds)
        }
        _ => Err(bad(key, "a count, a list [1, 2] or a range \"1..=10\"")),
    }
}

mod expand;
mod hypothesis;

pub use expand::*;
