//! The paper's Fig. 3 grid as a library: the plan of independent units (a cell trained with
//! one seed, or one condition's reference teams with one seed), running one unit into its
//! directory, and the report merged from the units' files alone, so the report is the same
//! bytes however the units ran (one process on threads, a Slurm array, a Kubernetes Indexed
//! Job). The directory's layout: [`crate::record::grid`]. `cli::paper` parses and prints
//! around it.

use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};

use serde::{Deserialize, Serialize};

use crate::config::{Config, DelayModel, HunterPolicyKind, ObservationKind, TargetPolicyKind};
use crate::core::world::NullSink;
use crate::learn::dqn::{Model, initial_network};
use crate::learn::paper::plots::{Series, panel_svg};
use crate::learn::paper::{
    self, ConditionsSink, Curve, PLOT_POINTS, ReferenceResult, SeedMetrics, UnitResult,
};
use crate::learn::train::{Trainer, training_config};
use crate::msg::EpisodeEnd;
use crate::record::grid::{self, Plan, PlanUnit, Staging, UnitKind, UnitState};
use crate::record::train::{Start, TrainPaths, train_to_files};

mod report;
mod unit;

pub use report::*;
pub use unit::*;

/// Why a grid cannot be planned, run or reported.
#[derive(Debug, thiserror::Error)]
pub enum PaperError {
    /// Bad flags or a plan this program does not make.
    #[error("{0}")]
    Invalid(String),
    /// A step failed; the source says why.
    #[error("{what}")]
    Step {
        what: String,
        #[source]
        source: Box<dyn std::error::Error + Send + Sync>,
    },
    #[error(transparent)]
    Grid(#[from] crate::record::grid::GridError),
    #[error(transparent)]
    Model(#[from] crate::learn::dqn::ModelError),
    /// Units missing or bad, each named with its index and file: no report.
    #[error(
        "{} of {total} units in {} are missing or bad, so no report; run them (again): `uwhunt \
         paper run --out {} --index K`, or tools/slurm/submit.sh {} resubmits exactly those:\n{}",
        problems.len(),
        dir.display(),
        dir.display(),
        dir.display(),
        problems.join("\n")
    )]
    Units {
        problems: Vec<String>,
        total: usize,
        dir: PathBuf,
    },
}

/// `result.with_step(|| "what was being done")`: a failed step with its cause.
trait WithStep<T> {
    fn with_step(self, what: impl FnOnce() -> String) -> Result<T, PaperError>;
}

impl<T, E: std::error::Error + Send + Sync + 'static> WithStep<T> for Result<T, E> {
    fn with_step(self, what: impl FnOnce() -> String) -> Result<T, PaperError> {
        self.map_err(|e| PaperError::Step {
            what: what(),
            source: Box::new(e),
        })
    }
}

/// Where a running grid reports progress: episodes done, and notes for the user.
pub trait Progress: Sync {
    fn inc(&self, episodes: u64);
    fn note(&self, line: &str);
}

/// No progress wanted.
pub struct Quiet;

impl Progress for Quiet {
    fn inc(&self, _: u64) {}
    fn note(&self, _: &str) {}
}

/// What a grid is: the base config (`dqn.episodes` the training length), the seeds, the
/// disturbance levels, the evaluation episodes and whether the baseline DQN runs too.
#[derive(Debug, Clone)]
pub struct GridSpec {
    pub base: Config,
    pub seeds: Vec<u64>,
    pub levels: Vec<f64>,
    pub eval_episodes: u32,
    pub baseline: bool,
}

/// One cell (its config is the training config with the base seed).
#[derive(Debug, Clone)]
pub struct Cell {
    pub name: String,
    pub delay: String,
    pub tau_max_n: f64,
    pub variant: String,
    pub cfg: Config,
}

/// The evaluation seed is the training seed plus this, so evaluation spawns are unseen ones.
pub const EVAL_SEED_OFFSET: u64 = 1_000_003;

fn cells(base: &Config, levels: &[f64], baseline: bool) -> Result<Vec<Cell>, PaperError> {
    let mut out = Vec::new();
    for (delay, model) in [
        ("none", DelayModel::None),
        ("acoustic", DelayModel::Acoustic),
    ] {
        for &tau in levels {
            let variants: &[(&str, ObservationKind)] = if baseline {
                &[
                    ("modified", ObservationKind::DelayAware),
                    ("baseline", ObservationKind::Baseline),
                ]
            } else {
                &[("modified", ObservationKind::DelayAware)]
            };
            for &(variant, obs) in variants {
                let mut cfg = base.clone();
                cfg.delay.model = model;
                cfg.disturbance.tau_max_n = tau;
                cfg.dqn.observation = obs;
                cfg.dqn.checkpoint_every = 0;
                crate::config::validate(&cfg)
                    .with_step(|| format!("--levels {tau}: the cell's config is refused"))?;
                out.push(Cell {
                    name: format!("{delay}-tau{tau}-{variant}"),
                    delay: delay.into(),
                    tau_max_n: tau,
                    variant: variant.into(),
                    cfg: training_config(&cfg),
                });
            }
        }
    }
    Ok(out)
}

/// `--seeds`: a count from `base`, a comma list, or a range `A..B` / `A..=B`.
pub fn parse_seeds(spec: &str, base: u64) -> Result<Vec<u64>, PaperError> {
    let bad = || {
        PaperError::Invalid(format!(
            "--seeds {spec:?}: give a count (3), a list (1,2,5) or a range (1..=10, 1..11)"
        ))
    };
    let num = |s: &str| s.trim().parse::<u64>().map_err(|_| bad());
    let seeds: Vec<u64> = if spec.contains(',') {
        spec.split(',')
            .map(num)
            .collect::<Result<_, PaperError>>()?
    } else if let Some((a, b)) = spec.split_once("..=") {
        (num(a)?..=num(b)?).collect()
    } else if let Some((a, b)) = spec.split_once("..") {
        (num(a)?..num(b)?).collect()
    } else {
        let n = num(spec)?;
        (0..n).map(|k| base.wrapping_add(k)).collect()
    };
    let mut sorted = seeds.clone();
    sorted.sort_unstable();
    sorted.dedup();
    if seeds.is_empty() || sorted.len() != seeds.len() || seeds.len() > 10_000 {
        return Err(PaperError::Invalid(format!(
            "--seeds {spec:?}: between 1 and 10000 distinct seeds"
        )));
    }
    Ok(sorted)
}

/// What `paper --json` prints and `report.json` holds.
#[derive(Debug, Serialize)]
struct PaperOutput {
    episodes: u32,
    seeds: Vec<u64>,
    eval_episodes: u32,
    config_digest: String,
    rows: Vec<paper::Row>,
    conditions: Vec<paper::ConditionRow>,
    claims: Vec<paper::Claim>,
    runs: Vec<UnitResult>,
    references: Vec<ReferenceResult>,
}

/// The grid: its plan and the cells the plan's units run (for a sweep, its experiment too).
pub struct Grid {
    pub plan: Plan,
    pub base: Config,
    pub cells: Vec<Cell>,
    pub sweep: Option<Box<crate::experiment::sweep::Sweep>>,
}

impl Grid {
    /// The plan of a grid.
    pub fn plan(spec: &GridSpec) -> Result<Grid, PaperError> {
        let base = spec.base.clone();
        if spec.levels.is_empty() || spec.levels.iter().any(|l| !(l.is_finite() && *l >= 0.0)) {
            return Err(PaperError::Invalid(
                "--levels: every level must be a finite number >= 0 (N)".into(),
            ));
        }
        for (k, l) in spec.levels.iter().enumerate() {
            if spec.levels[..k].contains(l) {
                return Err(PaperError::Invalid(format!(
                    "--levels: {l} is given twice (every level once)"
                )));
            }
        }
        if spec.eval_episodes == 0 {
            return Err(PaperError::Invalid("--eval-episodes: must be >= 1".into()));
        }
        // -0 is 0 (one name, one config).
        let levels: Vec<f64> = spec.levels.iter().map(|l| *l + 0.0).collect();
        let cells = cells(&base, &levels, spec.baseline)?;
        let plan = Plan {
            format: grid::PLAN_FORMAT.into(),
            program_version: crate::msg::PROGRAM_VERSION.into(),
            source_digest: crate::msg::SOURCE_DIGEST.into(),
            config_digest: base.digest(),
            config_toml: base.to_canonical_toml(),
            seeds: spec.seeds.clone(),
            levels,
            baseline: spec.baseline,
            eval_episodes: spec.eval_episodes,
            units: units(&cells, &spec.seeds, spec.eval_episodes),
            experiment: None,
            plan_digest: String::new(),
        }
        .seal();
        Ok(Grid {
            plan,
            base,
            cells,
            sweep: None,
        })
    }
}

/// One reference set per condition: the first cell of each (delay, level).
fn conditions(cells: &[Cell]) -> Vec<usize> {
    (0..cells.len())
        .filter(|&i| {
            !cells[..i]
                .iter()
                .any(|c| c.delay == cells[i].delay && c.tau_max_n == cells[i].tau_max_n)
        })
        .collect()
}

/// The units in index order: per seed, every cell's run, then every condition's references.
fn units(cells: &[Cell], seeds: &[u64], eval_episodes: u32) -> Vec<PlanUnit> {
    let mut out = Vec::new();
    let conds = conditions(cells);
    for &seed in seeds {
        let jobs = (0..cells.len())
            .map(|c| (UnitKind::Run, c))
            .chain(conds.iter().map(|&c| (UnitKind::Reference, c)));
        for (kind, c) in jobs {
            let cell = &cells[c];
            let mut cfg = cell.cfg.clone();
            cfg.run.seed = seed;
            let digest = cfg.digest();
            let name = match kind {
                UnitKind::Run => format!("{}-s{seed}", cell.name),
                UnitKind::Reference => format!("ref-{}-tau{}-s{seed}", cell.delay, cell.tau_max_n),
            };
            out.push(PlanUnit {
                index: out.len() as u32,
                kind,
                name,
                cell: cell.name.clone(),
                seed,
                unit_digest: grid::unit_digest(kind, &digest, eval_episodes, &grid::build()),
                config_digest: digest,
            });
        }
    }
    out
}

impl Grid {
    /// The grid of a plan read back: its cells rebuilt from the base config, and every unit
    /// checked against them (the same config digests, the same units in the same order).
    pub fn of_plan(plan: Plan, path: &Path) -> Result<Grid, PaperError> {
        if plan.experiment.is_some() {
            return crate::experiment::sweep::grid_of_plan(plan, path);
        }
        let base = Config::from_recorded_toml(&plan.config_toml)
            .with_step(|| format!("{}: the plan's config is refused", path.display()))?;
        if base.digest() != plan.config_digest {
            return Err(PaperError::Invalid(format!(
                "{}: the plan's config has digest {}, it says {}",
                path.display(),
                base.digest(),
                plan.config_digest
            )));
        }
        let cells = cells(&base, &plan.levels, plan.baseline)?;
        if units(&cells, &plan.seeds, plan.eval_episodes) != plan.units {
            return Err(PaperError::Invalid(format!(
                "{}: its units are not the ones this program makes of its config, seeds and \
                 levels: plan again with this version",
                path.display()
            )));
        }
        Ok(Grid {
            plan,
            base,
            cells,
            sweep: None,
        })
    }

    pub fn read(dir: &Path) -> Result<Grid, PaperError> {
        let plan = grid::read_plan(dir).with_step(|| {
            format!(
                "{} is not a planned paper directory (`uwhunt paper plan --out {}`)",
                dir.display(),
                dir.display()
            )
        })?;
        Grid::of_plan(plan, &dir.join(grid::PLAN_FILE))
    }

    /// The grid of DIR's plan for a report: a sweep's plan made by an earlier build is read
    /// too (its complete units are that build's, and the report names both builds); a paper
    /// plan, and any plan whose units are to run, must be this build's ([`Grid::read`]).
    pub fn read_for_report(dir: &Path) -> Result<Grid, PaperError> {
        let plan = grid::read_plan_of_any_build(dir).with_step(|| {
            format!(
                "{} is not a planned paper directory (`uwhunt paper plan --out {}`)",
                dir.display(),
                dir.display()
            )
        })?;
        if plan.build() != grid::build() && plan.experiment.is_some() {
            return crate::experiment::sweep::grid_of_plan(plan, &dir.join(grid::PLAN_FILE));
        }
        Grid::read(dir)
    }

    pub fn cell(&self, unit: &PlanUnit) -> &Cell {
        self.cells
            .iter()
            .find(|c| c.name == unit.cell)
            .expect("Grid::of_plan checked every unit's cell")
    }

    pub fn runs(&self) -> usize {
        self.plan
            .units
            .iter()
            .filter(|u| u.kind == UnitKind::Run)
            .count()
    }

    /// Episodes a progress bar counts for a unit: a training and its never-learning twin.
    pub fn unit_episodes(&self, unit: &PlanUnit) -> u64 {
        match unit.kind {
            UnitKind::Run => 2 * u64::from(self.base.dqn.episodes),
            UnitKind::Reference => 0,
        }
    }
}

/// Writes the plan; returns notes for the user (whether it replaced another plan, and the
/// other plan's report files it removed).
pub fn write_plan(dir: &Path, g: &Grid) -> Result<Vec<String>, PaperError> {
    let mut notes = Vec::new();
    let path = dir.join(grid::PLAN_FILE);
    // A sweep's plan holds its registration: the paper's grid does not replace it.
    if g.sweep.is_none() && grid::read_plan_of_any_build(dir).is_ok_and(|p| p.experiment.is_some())
    {
        return Err(PaperError::Invalid(format!(
            "{} holds a sweep's plan (`uwhunt sweep`): plan the paper's grid into another \
             directory",
            dir.display()
        )));
    }
    let old = std::fs::read_to_string(&path)
        .ok()
        .map(|text| Plan::from_json(&text, &path).map(|p| p.plan_digest));
    if old.as_ref().and_then(|o| o.as_ref().ok()) != Some(&g.plan.plan_digest) {
        if let Some(o) = &old {
            notes.push(format!(
                "paper: replaces the plan in {} ({}) with digest {}; units the two share stay \
                 complete",
                dir.display(),
                match o {
                    Ok(d) => format!("digest {d}"),
                    Err(e) => format!("unreadable: {e}"),
                },
                g.plan.plan_digest
            ));
        }
        // A report of another plan (or of a directory from before plans) would look current
        // until this plan's report replaces it: remove it (the units it came from stay).
        let mut stale = Vec::new();
        if let Ok(entries) = std::fs::read_dir(dir) {
            for e in entries.flatten() {
                let name = e.file_name().to_string_lossy().into_owned();
                if ["report.md", "report.json", "paper.rrd", "sweep.rrd"].contains(&name.as_str())
                    || ((name.starts_with("fig3-") || name.starts_with("dose-"))
                        && name.ends_with(".svg"))
                {
                    stale.push(e.path());
                }
            }
        }
        stale.sort();
        for p in &stale {
            std::fs::remove_file(p)
                .with_step(|| format!("cannot remove the stale report file {}", p.display()))?;
        }
        if !stale.is_empty() {
            notes.push(format!(
                "paper: removed {} report file(s) of another plan from {}",
                stale.len(),
                dir.display()
            ));
        }
    }
    grid::write_plan(dir, &g.plan)
        .with_step(|| format!("cannot write the plan in {}", dir.display()))?;
    Ok(notes)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn seeds_parse() {
        assert_eq!(parse_seeds("3", 7).expect("count"), vec![7, 8, 9]);
        assert_eq!(parse_seeds("1,5,2", 7).expect("list"), vec![1, 2, 5]);
        assert_eq!(parse_seeds("1..=3", 7).expect("range"), vec![1, 2, 3]);
        assert_eq!(parse_seeds("1..3", 7).expect("range"), vec![1, 2]);
        for bad in ["0", "x", "1,1", "3..1", "1..=x"] {
            assert!(parse_seeds(bad, 1).is_err(), "{bad}");
        }
    }
}
