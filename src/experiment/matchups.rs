//! The matchup table (`uwhunt eval --table OUT.md`, issue 25): every hunter policy against
//! every target policy, per scenario and delay model, as one markdown document.
//!
//! Choices, where the issue is silent:
//! - Scenarios: the built-in paper scenario and the scenario presets shipped in `recordings/`
//!   (compiled in, so the table needs no files), or the caller's own instead.
//! - Delay models: `none`, `fixed` (the config's `delay.fixed_slots`, 1 slot by default) and
//!   `acoustic`, in every scenario. Under `none` and `fixed` no packet is simulated, so the
//!   modem scenarios' rows there differ from the paper's only where the scenario changes
//!   something else (the crowded channel's four UUVs, the tidal current).
//! - Hunters: pursuit, game (the paper's; `game (cbf)`, with the separation filter of
//!   `game.safety = "cbf"`; `game (cbf, 10 s)`, the filter with `game.horizon_s = 10`), random,
//!   the DQN with its untrained network (the `net-init`
//!   weights of the seed: the reference a trained model stands beside) and, when given, a
//!   trained model. Targets: flee, random, game.
//! - Every cell runs the same seed and episode indices: within a scenario and delay model the
//!   spawns are the same in every cell, so cells compare paired.
//! - The capture rate carries its 95 % Wilson score interval (inside [0, 1]); collisions and
//!   escapes are shares of the episodes; the capture time is the mean over captures.
//! - The document names the program version, not the build, the machine or the date, so it is
//!   the same bytes wherever it is generated.

use std::sync::Arc;

use crate::config::{Config, ConfigError, DelayModel};
use crate::learn::dqn::Model;
use crate::learn::stats::{OutcomeStats, wilson_interval};
use crate::policies::World;

use super::eval::run_episodes;

/// The scenario presets shipped in `recordings/`, compiled in: (name, TOML).
pub const SCENARIO_PRESETS: [(&str, &str); 3] = [
    (
        "slow-modem",
        include_str!("../../recordings/slow-modem.toml"),
    ),
    (
        "crowded-aloha",
        include_str!("../../recordings/crowded-aloha.toml"),
    ),
    (
        "tidal-current",
        include_str!("../../recordings/tidal-current.toml"),
    ),
];

/// The delay models of the table, in order.
pub const DELAYS: [&str; 3] = ["none", "fixed", "acoustic"];
/// The scripted hunter teams, in order (the untrained DQN and a model follow): (label, policy,
/// the settings the team adds). The game plays three times: the paper's; with the hunters'
/// separation filter (`game.safety = "cbf"`, issue 29, a departure from the paper); and with
/// the filter and a 10 s horizon, short enough to close on a fleeing target (receding-horizon
/// hunters trail a target at about horizon x its speed: 30 s x 1.03 m/s is 31 m, beyond the
/// 15 m attack radius).
pub const HUNTERS: [(&str, &str, &[&str]); 5] = [
    ("pursuit", "pursuit", &[]),
    ("game", "game", &[]),
    ("game (cbf)", "game", &["game.safety=cbf"]),
    (
        "game (cbf, 10 s)",
        "game",
        &["game.safety=cbf", "game.horizon_s=10"],
    ),
    ("random", "random", &[]),
];
/// The target policies, in order.
pub const TARGETS: [&str; 3] = ["flee", "random", "game"];

/// What the table is made of.
#[derive(Debug, Clone)]
pub struct TableSpec {
    /// (name, the scenario's config): its seed and episodes are replaced by the table's.
    pub scenarios: Vec<(String, Config)>,
    pub seed: u64,
    pub episodes: u32,
    /// A trained model, with the name its rows carry.
    pub model: Option<(String, Arc<Model>)>,
}

impl TableSpec {
    /// The built-in scenarios: the paper's and the shipped presets, each with `sets` applied.
    pub fn built_in(sets: &[String]) -> Result<Vec<(String, Config)>, (String, ConfigError)> {
        let mut out = vec![(
            "paper".to_string(),
            Config::from_toml_with_overrides("", sets).map_err(|e| ("paper".to_string(), e))?,
        )];
        for (name, text) in SCENARIO_PRESETS {
            let cfg =
                Config::from_toml_with_overrides(text, sets).map_err(|e| (name.to_string(), e))?;
            out.push((name.to_string(), cfg));
        }
        Ok(out)
    }
}

/// One cell of the table.
#[derive(Debug, Clone, PartialEq)]
pub struct Cell {
    pub scenario: String,
    pub delay: String,
    pub hunters: String,
    pub target: String,
    /// The outcomes, or why the cell could not run.
    pub result: Result<CellStats, NotRun>,
}

/// Why a cell of the table did not run (its row says so; the table goes on).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum NotRun {
    /// The scenario with this cell's delay model or policies is not a valid config (say a
    /// `delay.fixed_slots` beyond `scenario.max_slots`, checked only under `fixed`).
    #[error("{0}")]
    Config(ConfigError),
    /// The hunters cannot play this scenario (a model of another fleet size); the model's
    /// error, as text.
    #[error("{0}")]
    Model(String),
}

/// A cell's numbers.
#[derive(Debug, Clone, PartialEq)]
pub struct CellStats {
    pub outcomes: OutcomeStats,
    /// The capture rate's 95 % Wilson interval.
    pub capture_ci: (f64, f64),
    /// The share of receptions lost (None when no packet is simulated, or none was received).
    pub lost_share: Option<f64>,
}

/// A cell's config: the scenario with the table's seed and episodes, the delay model, the two
/// policies and the hunters' own settings set.
fn cell_config(
    base: &Config,
    spec: &TableSpec,
    delay: &str,
    hunters: &Hunters,
    target: &str,
) -> Result<Config, NotRun> {
    let mut c = base.clone();
    c.run.seed = spec.seed;
    c.run.episodes = spec.episodes;
    let mut sets = vec![
        format!("delay.model={delay}"),
        format!("policy.hunters={}", hunters.policy()),
        format!("policy.target={target}"),
    ];
    if let Hunters::Scripted(_, _, own) = hunters {
        sets.extend(own.iter().map(|s| s.to_string()));
    }
    Config::from_toml_with_overrides(&c.to_canonical_toml(), &sets).map_err(NotRun::Config)
}

/// The world of one cell: a scripted team, the untrained DQN, or the model.
fn world(cfg: &Config, hunters: &Hunters) -> Result<World, NotRun> {
    match hunters {
        Hunters::Scripted(..) => World::new(cfg, None).map_err(|e| NotRun::Model(e.to_string())),
        Hunters::Untrained => {
            let net = crate::learn::dqn::initial_network(cfg);
            let model = Model::from_training_with_target(cfg, &net, None, 0);
            World::new(cfg, Some(Arc::new(model))).map_err(|e| NotRun::Model(e.to_string()))
        }
        Hunters::Model(_, m) => {
            World::new(cfg, Some(m.clone())).map_err(|e| NotRun::Model(e.to_string()))
        }
    }
}

enum Hunters {
    /// (label, policy, settings).
    Scripted(&'static str, &'static str, &'static [&'static str]),
    Untrained,
    Model(String, Arc<Model>),
}

impl Hunters {
    fn label(&self) -> String {
        match self {
            Hunters::Scripted(label, ..) => (*label).to_string(),
            Hunters::Untrained => "dqn (untrained)".into(),
            Hunters::Model(name, _) => format!("dqn ({name})"),
        }
    }

    fn policy(&self) -> &'static str {
        match self {
            Hunters::Scripted(_, policy, _) => policy,
            _ => "dqn",
        }
    }
}

/// Runs every cell on `threads` threads per cell, calling `progress` after each; the cells come
/// back in table order (scenario, delay, hunters, target).
pub fn run_table(
    spec: &TableSpec,
    threads: usize,
    mut progress: impl FnMut(usize, usize),
) -> Vec<Cell> {
    let mut hunters: Vec<Hunters> = HUNTERS
        .iter()
        .map(|&(label, policy, sets)| Hunters::Scripted(label, policy, sets))
        .collect();
    hunters.push(Hunters::Untrained);
    if let Some((name, m)) = &spec.model {
        hunters.push(Hunters::Model(name.clone(), m.clone()));
    }
    let total = spec.scenarios.len() * DELAYS.len() * hunters.len() * TARGETS.len();
    let mut cells = Vec::with_capacity(total);
    for (name, base) in &spec.scenarios {
        for delay in DELAYS {
            for h in &hunters {
                for target in TARGETS {
                    let result = cell_config(base, spec, delay, h, target)
                        .and_then(|cfg| Ok((world(&cfg, h)?, cfg)))
                        .map(|(w, cfg)| cell_stats(&w, &cfg, threads));
                    cells.push(Cell {
                        scenario: name.clone(),
                        delay: delay.to_string(),
                        hunters: h.label(),
                        target: target.to_string(),
                        result,
                    });
                    progress(cells.len(), total);
                }
            }
        }
    }
    cells
}

/// Runs one cell's episodes and gathers its numbers.
fn cell_stats(w: &World, cfg: &Config, threads: usize) -> CellStats {
    let ends = run_episodes(w, threads);
    let outcomes = OutcomeStats::of(&ends);
    let (lost, got) = ends.iter().fold((0, 0), |(l, d), e| {
        (l + e.packets_lost, d + e.packets_decoded)
    });
    CellStats {
        capture_ci: wilson_interval(outcomes.captures, outcomes.episodes),
        lost_share: (cfg.delay.model == DelayModel::Acoustic && lost + got > 0)
            .then(|| lost as f64 / (lost + got) as f64),
        outcomes,
    }
}

/// The table as markdown: a header saying how it was made, then a section per scenario.
pub fn markdown(spec: &TableSpec, cells: &[Cell], command: &str) -> String {
    use std::fmt::Write;
    let mut s = String::new();
    let _ = writeln!(s, "# Matchups\n");
    let _ = writeln!(
        s,
        "Generated by `{command}` (uwhunt {}); do not edit by hand: run that command again.\n",
        crate::msg::PROGRAM_VERSION
    );
    let _ = writeln!(
        s,
        "Every hunter policy against every target policy, per scenario and delay model: {} \
         episodes per cell, seed {}, the same episodes (spawns) in every cell of a scenario and \
         delay model. Capture rate with its 95 % Wilson interval; capture time: the mean over \
         captures, in slots (1 s); collisions and escapes: shares of the episodes (the rest \
         time out); belief age: the mean age of the beliefs the decisions used; lost: the share \
         of receptions lost (acoustic delay only; no packet is simulated under `none` and \
         `fixed`). `dqn (untrained)` is the DQN with the initial network of the seed, behind \
         the config's safety shield (`dqn.shield_m`: the tuned preset's 10 m unless set): the \
         reference a trained model stands beside.\n",
        spec.episodes, spec.seed
    );
    for (name, cfg) in &spec.scenarios {
        let _ = writeln!(s, "## {name}\n");
        let _ = writeln!(s, "{}\n", describe(name, cfg));
        let _ = writeln!(
            s,
            "| delay | hunters | target | capture rate [95 % CI] | capture time (slots) | collisions | escapes | belief age (s) | lost |"
        );
        let _ = writeln!(s, "|---|---|---|---|---|---|---|---|---|");
        for c in cells.iter().filter(|c| &c.scenario == name) {
            let _ = writeln!(s, "{}", row(c));
        }
        s.push('\n');
    }
    s.truncate(s.trim_end().len());
    s.push('\n');
    s
}

/// A scenario's one-line description: its fleet, modem, MAC, fading and current.
fn describe(name: &str, cfg: &Config) -> String {
    let a = &cfg.acoustics;
    let fading = match a.fading {
        crate::config::Fading::None => "no fading".to_string(),
        crate::config::Fading::Rayleigh => "Rayleigh fading".to_string(),
        crate::config::Fading::Rician => format!("Rician fading (K = {})", a.rician_k),
    };
    let current = if cfg.disturbance.current {
        format!("a current from {} m/s", cfg.disturbance.current_initial_mps)
    } else {
        "no current".to_string()
    };
    format!(
        "`{name}`: {} UUVs; modem `{}` ({} bit/s, {} s overhead, {} dB source level), {}, {fading}; \
         {current}; force disturbance {} N.",
        cfg.scenario.num_uuvs,
        a.modem.name(),
        (a.bitrate_bps * 10.0).round() / 10.0,
        a.overhead_s,
        a.source_level_db,
        format!("{:?}", a.mac).to_uppercase(),
        cfg.disturbance.tau_max_n
    )
}

fn row(c: &Cell) -> String {
    let head = format!("| {} | {} | {} |", c.delay, c.hunters, c.target);
    match &c.result {
        Err(why) => format!(
            "{head} not run: {} | | | | | |",
            why.to_string().replace('|', "/")
        ),
        Ok(st) => {
            let o = &st.outcomes;
            let n = f64::from(o.episodes.max(1));
            format!(
                "{head} {:.3} [{:.3}, {:.3}] | {} | {:.3} | {:.3} | {:.2} | {} |",
                o.capture_rate,
                st.capture_ci.0,
                st.capture_ci.1,
                o.mean_capture_slots
                    .map_or("-".into(), |t| format!("{t:.1}")),
                f64::from(o.collisions) / n,
                f64::from(o.escapes) / n,
                o.mean_belief_age_s,
                st.lost_share.map_or("-".into(), |l| format!("{l:.3}")),
            )
        }
    }
}
