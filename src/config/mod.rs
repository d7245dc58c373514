//! Scenario configuration: every parameter of `SPEC.md` as a typed value with its default.
//!
//! A config is built from TOML (a file, the built-in defaults, or both) plus `--set key=value`
//! overrides, then validated. Validation names the key's dotted path and the allowed range, so a
//! researcher sees exactly which line to fix. Units are SI and carried in the key names; knots
//! appear only at this edge (`*_kn`) and are converted by [`KNOT_MPS`].
//!
//! This module is pure: it parses strings and returns values; reading files is the caller's job.

mod agents;
mod dqn;
mod mixer;
mod modem;
mod preset;
mod validate;
mod world;

pub use agents::*;
pub use dqn::*;
pub use mixer::Mixer;
pub use modem::{DEFAULT_RICIAN_K, Fading, Modem, Modulation};
pub use preset::{DqnPreset, TUNING_SEEDS};
pub use world::*;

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
            // `--set acoustics.modem=M` names the link outright: the keys the preset sets are
            // dropped from what the text (and earlier overrides) gave, so the preset's values
            // hold unless a later override sets one again. (A recorded config names every key;
            // without this, a what-if's `--set acoustics.modem` would change nothing but the
            // name.)
            if spec
                .split_once('=')
                .is_some_and(|(k, _)| k.trim() == "acoustics.modem")
                && let Some(toml::Value::Table(a)) = user.get_mut("acoustics")
            {
                for key in Modem::KEYS {
                    a.remove(key);
                }
            }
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
        let modem = modem_of(&user)?;
        let mut table: toml::Table = toml::from_str(&Config::default().to_canonical_toml())
            .expect("the canonical default config is valid TOML");
        preset.apply(&mut table);
        if let Some((modem, packet_bits)) = modem {
            modem.apply(&mut table, packet_bits);
        }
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
    ///
    /// A key a preset sets that the recorded config lacks ran at the paper's value: the
    /// canonical form leaves some out at 0 (`dqn.select_every`, `dqn.shield_m`, which the tuned
    /// preset sets since issue 26), and a config written before a key existed ran without it.
    /// So such a key is read at the paper preset's value, not at the named preset's.
    pub fn from_recorded_toml(text: &str) -> Result<Config, ConfigError> {
        let mut table: toml::Table =
            toml::from_str(text).map_err(|e| ConfigError::Syntax(e.to_string()))?;
        let has_preset = table
            .get("dqn")
            .and_then(|d| d.as_table())
            .is_some_and(|d| d.contains_key("preset"));
        for ((section, key), paper) in DqnPreset::KEYS.iter().zip(DqnPreset::Paper.values()) {
            if let (Some(toml::Value::Table(t)), Some(v)) = (table.get_mut(*section), paper) {
                t.entry(*key).or_insert(v);
            }
        }
        let text = toml::to_string(&table).map_err(|e| ConfigError::Syntax(e.to_string()))?;
        if has_preset {
            Self::from_toml(&text)
        } else {
            Self::from_toml_with_overrides(&text, &["dqn.preset=\"paper\"".to_string()])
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

/// The modem preset a user's table names (`acoustics.modem`), with the payload size its ALOHA
/// period is computed for; None when it names none.
fn modem_of(user: &toml::Table) -> Result<Option<(Modem, u32)>, ConfigError> {
    let Some(a) = user.get("acoustics") else {
        return Ok(None);
    };
    let Some(v) = a.get("modem") else {
        return Ok(None);
    };
    let names: Vec<String> = Modem::ALL
        .iter()
        .map(|m| format!("\"{}\"", m.name()))
        .collect();
    let modem = Modem::deserialize(v.clone()).map_err(|e| ConfigError::Key {
        path: "acoustics.modem".into(),
        message: format!("{} (allowed: {})", e.message(), names.join(", ")),
    })?;
    let bits = a
        .get("packet_bits")
        .and_then(toml::Value::as_integer)
        .and_then(|b| u32::try_from(b).ok())
        .unwrap_or(AcousticsCfg::default().packet_bits);
    Ok(Some((modem, bits)))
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
            agent_id: false,
            select_every: 0,
            shield_m: 0.0,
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
        // Issue 26's tuned preset selects and shields; a tuned config recorded without the
        // keys (at 0, or from before them) reads back at 0, as it ran.
        assert_eq!(
            (
                Config::default().dqn.select_every,
                Config::default().dqn.shield_m
            ),
            (250, 10.0)
        );
        assert!(tuned.contains("select_every = 250") && tuned.contains("shield_m = 10.0"));
        let before = tuned
            .replace("select_every = 250\n", "")
            .replace("shield_m = 10.0\n", "");
        let read = Config::from_recorded_toml(&before).unwrap();
        assert_eq!((read.dqn.select_every, read.dqn.shield_m), (0, 0.0));
        assert_eq!(read.dqn.preset, DqnPreset::Tuned);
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
                let preset = DqnPreset::KEYS.contains(&(section.as_str(), key.as_str()))
                    || (section == "acoustics" && Modem::KEYS.contains(&key.as_str()));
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
        // The keys left out of the canonical form at their defaults are in the template too.
        for key in [
            "modem",
            "fading",
            "rician_k",
            "# overhead_s",
            "# modulation",
            "safety",
            "fixed_hunters",
            "cbf_separation_m",
            "cbf_rate_per_s",
        ] {
            assert!(DEFAULT_TOML.contains(&format!("\n{key} =")), "{key}");
        }
        // The template with its modem switched is that preset, whole.
        for m in Modem::ALL {
            let t = DEFAULT_TOML.replace("modem = \"paper\"", &format!("modem = \"{}\"", m.name()));
            let set = [format!("acoustics.modem={}", m.name())];
            assert_eq!(
                Config::from_toml(&t).unwrap(),
                Config::from_toml_with_overrides("", &set).unwrap()
            );
        }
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
