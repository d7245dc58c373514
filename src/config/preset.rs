//! The learner's presets (`dqn.preset`, issue 11).

use serde::{Deserialize, Serialize};

/// The seeds the tuned preset's settings were chosen on (issue 11's tuning discipline): a
/// report on the tuned preset should use other seeds, and `uwhunt paper` says so when it does
/// not. 1000-1009 chose (issues 11 and 26); 1010-1019 and 1020-1029 held out issue 26's two
/// winner's-curse checks (docs/tuning-26.md), so they are tuning seeds too.
pub const TUNING_SEEDS: std::ops::RangeInclusive<u64> = 1000..=1029;

/// A named set of the learner's settings (`dqn.preset`, issue 11). A preset gives the keys of
/// [`DqnPreset::KEYS`] their values; keys the config sets itself win over the preset's.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum DqnPreset {
    /// SPEC 10's Algorithm 1 exactly: every issue-11 option off, memory 10 000, greedy 0.9
    /// from the first episode, an escape worth payoff.a.
    Paper,
    /// The default: chosen on the tuning seeds 1000-1003 and checked on 1004-1009 (see the
    /// README and the issue-11 note); issue 26's second study (docs/tuning-26.md) added model
    /// selection and the safety shield on 1000-1009 and checked them on 1020-1029, never on the
    /// report seeds 1-10. Departures from Algorithm 1: a replay memory of 100 000 transitions,
    /// learning from 1 000, Double DQN targets, gradient-norm clipping at 10, a greedy
    /// probability ramped from 0.1 to 0.95 over the first 1 000 episodes, model selection every
    /// 250 episodes (`dqn.select_every`) and a 10 m safety shield (`dqn.shield_m`); and in the
    /// reward an escape penalised like a collision (-30), each UUV paid its own progress
    /// (`reward.individual_progress`) and a separation term (`reward.w_sep = 50` inside
    /// `reward.separation_m = 15`).
    Tuned,
}

impl DqnPreset {
    /// The keys a preset sets (section, key).
    pub const KEYS: [(&'static str, &'static str); 13] = [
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
        ("dqn", "select_every"),
        ("dqn", "shield_m"),
    ];

    /// The preset's value of each of [`DqnPreset::KEYS`], in order (None: the key is absent).
    pub fn values(self) -> [Option<toml::Value>; 13] {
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
                Some(toml::Value::String(
                    super::agents::escape_penalty_toml::PAYOFF_A.into(),
                )),
                Some(B(false)),
                Some(F(0.0)),
                Some(F(12.0)),
                Some(I(0)),
                Some(F(0.0)),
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
                Some(I(250)),
                Some(F(10.0)),
            ],
        }
    }

    /// Lays the preset's values onto a config table.
    pub(super) fn apply(self, table: &mut toml::Table) {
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
