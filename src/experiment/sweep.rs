//! Factorial experiments from files (SPEC 12b): `uwhunt sweep`. An experiment file
//! ([`file`]) is expanded into cells (every condition, a combination of the factors' levels,
//! with every treatment) and planned as the units of a `paper` grid: a training unit per DQN
//! cell and seed, a reference unit (pursuit, random turns, the measured conditions) per
//! condition and seed. The units, manifests, digests and directory are the paper grid's, so
//! `paper run|status|report`, `tools/slurm/submit.sh` and the Kubernetes Job run a sweep
//! unchanged; the plan holds the experiment file, and the report ([`report`]) judges its
//! hypotheses after the manipulation checks ([`analysis`]).
//!
//! Units are named by what they compute and shared: two cells with the same config (and
//! seed) are one unit, computed once; a plan made later in the same directory (more seeds,
//! another treatment) finds the units it shares complete.
//!
//! Pre-registration: the plan holds the digest of the hypotheses, their tests' rules and
//! alpha. Replacing a plan by one with other hypotheses once any unit of the directory is
//! complete is refused, unless asked for as a new plan (`--new-plan`), whose report then says
//! at its top that its hypotheses were written after results existed and that its verdicts are
//! exploratory.

use std::path::Path;

use crate::config::Config;
use crate::experiment::paper::{Cell, Grid, PaperError};
use crate::record::grid::{self, Plan, PlanUnit, SweepPlan, UnitKind};

pub mod analysis;
pub mod file;
mod plots;
mod report;

pub use file::{Experiment, FileOverrides, Response, TreatmentKind};
pub use report::report;

/// A sweep's cells beside the grid's: which grid cell each (condition, treatment) trains in,
/// and each condition's reference cell.
#[derive(Debug, Clone)]
pub struct Sweep {
    pub exp: Experiment,
    /// Every condition as level indices (the first factor outermost).
    pub conditions: Vec<Vec<usize>>,
    /// `[condition][treatment]`: the grid cell of a dqn treatment (None for the others).
    pub run_cell: Vec<Vec<Option<usize>>>,
    /// `[condition]`: the grid cell of the condition's reference teams.
    pub ref_cell: Vec<usize>,
    pub exploratory: bool,
    pub replaces: Option<String>,
}

fn cell_of(name: String, cfg: Config, variant: &str) -> Cell {
    Cell {
        name,
        delay: match cfg.delay.model {
            crate::config::DelayModel::None => "none",
            crate::config::DelayModel::Acoustic => "acoustic",
            crate::config::DelayModel::Fixed => "fixed",
        }
        .into(),
        tau_max_n: cfg.disturbance.tau_max_n,
        variant: variant.into(),
        cfg,
    }
}

impl Sweep {
    /// The cells of an experiment: per condition, every dqn treatment's training cell, then
    /// the condition's reference cell.
    fn of(exp: Experiment) -> Result<(Sweep, Vec<Cell>), PaperError> {
        let conditions = file::conditions(&exp.factors);
        let mut cells = Vec::new();
        let mut run_cell = Vec::new();
        let mut ref_cell = Vec::new();
        for c in &conditions {
            let cname = exp.condition_name(c);
            let mut row = Vec::new();
            for (t, tr) in exp.treatments.iter().enumerate() {
                if tr.kind == TreatmentKind::Dqn {
                    let cfg = exp.cell_config(c, Some(t))?;
                    row.push(Some(cells.len()));
                    cells.push(cell_of(format!("{cname}-{}", tr.name), cfg, &tr.name));
                } else {
                    row.push(None);
                }
            }
            run_cell.push(row);
            ref_cell.push(cells.len());
            let cfg = exp.cell_config(c, None)?;
            cells.push(cell_of(format!("ref-{cname}"), cfg, "reference"));
        }
        let mut names: Vec<&str> = cells.iter().map(|c| c.name.as_str()).collect();
        names.sort_unstable();
        if let Some(w) = names.windows(2).find(|w| w[0] == w[1]) {
            return Err(PaperError::Invalid(format!(
                "experiment: two cells are named {:?} (a level label and a treatment name run \
                 together): rename one",
                w[0]
            )));
        }
        // The tuned preset's values were chosen on its tuning seeds: a training under it may
        // not report on them, whichever level or treatment chose the preset.
        let tuning = crate::config::TUNING_SEEDS;
        let tuned = run_cell
            .iter()
            .flatten()
            .flatten()
            .any(|&c: &usize| cells[c].cfg.dqn.preset == crate::config::DqnPreset::Tuned);
        if let Some(s) = exp.seeds.iter().find(|s| tuned && tuning.contains(*s)) {
            return Err(PaperError::Invalid(format!(
                "experiment key `experiment.seeds`: seed {s} is one of the tuned preset's tuning \
                 seeds ({}-{}): report seeds must be other seeds",
                tuning.start(),
                tuning.end()
            )));
        }
        let sweep = Sweep {
            exp,
            conditions,
            run_cell,
            ref_cell,
            exploratory: false,
            replaces: None,
        };
        Ok((sweep, cells))
    }

    /// The units in index order: per seed, every condition's training cells, then every
    /// condition's reference; a cell whose config (with the seed) is an earlier unit's shares
    /// that unit.
    fn units(&self, cells: &[Cell], build: &str) -> Vec<PlanUnit> {
        let mut out: Vec<PlanUnit> = Vec::new();
        let eval = self.exp.eval_episodes;
        for &seed in &self.exp.seeds {
            let runs = self
                .run_cell
                .iter()
                .flatten()
                .flatten()
                .map(|&c| (UnitKind::Run, c));
            let refs = self.ref_cell.iter().map(|&c| (UnitKind::Reference, c));
            for (kind, c) in runs.chain(refs) {
                let cell = &cells[c];
                let mut cfg = cell.cfg.clone();
                cfg.run.seed = seed;
                let digest = cfg.digest();
                if out
                    .iter()
                    .any(|u| u.kind == kind && u.config_digest == digest)
                {
                    continue;
                }
                out.push(PlanUnit {
                    index: out.len() as u32,
                    kind,
                    name: format!("{}-s{seed}", cell.name),
                    cell: cell.name.clone(),
                    seed,
                    unit_digest: grid::unit_digest(kind, &digest, eval, build),
                    config_digest: digest,
                });
            }
        }
        out
    }
}

/// The grid of an experiment: its cells and plan (not yet written).
pub fn plan(exp: Experiment, file_toml: &str) -> Result<Grid, PaperError> {
    plan_of_build(exp, file_toml, &grid::build())
}

/// [`plan`] with the units of the build `build` (a plan read back is its own build's).
fn plan_of_build(exp: Experiment, file_toml: &str, build: &str) -> Result<Grid, PaperError> {
    let base = exp.base.clone();
    let (sweep, cells) = Sweep::of(exp)?;
    let units = sweep.units(&cells, build);
    let plan = Plan {
        format: grid::PLAN_FORMAT.into(),
        program_version: crate::msg::PROGRAM_VERSION.into(),
        source_digest: crate::msg::SOURCE_DIGEST.into(),
        config_digest: base.digest(),
        config_toml: base.to_canonical_toml(),
        seeds: sweep.exp.seeds.clone(),
        levels: Vec::new(),
        baseline: false,
        eval_episodes: sweep.exp.eval_episodes,
        units,
        experiment: Some(SweepPlan {
            name: sweep.exp.name.clone(),
            file_toml: file_toml.to_string(),
            hypotheses_digest: sweep.exp.hypotheses_digest.clone(),
            registration: file::REGISTRATION_SCHEME,
            exploratory: false,
            replaces: None,
        }),
        plan_digest: String::new(),
    }
    .seal();
    Ok(Grid {
        plan,
        base,
        cells,
        sweep: Some(Box::new(sweep)),
    })
}

/// The overrides a plan's own numbers make of its file: its seeds, training and evaluation
/// episodes.
fn plan_overrides(plan: &Plan, base: &Config) -> FileOverrides {
    let seeds = match plan.seeds.as_slice() {
        [one] => format!("{one}..={one}"),
        many => many
            .iter()
            .map(|s| s.to_string())
            .collect::<Vec<_>>()
            .join(","),
    };
    FileOverrides {
        seeds: Some(seeds),
        episodes: Some(base.dqn.episodes),
        eval_episodes: Some(plan.eval_episodes),
    }
}

/// The grid of a sweep's plan read back: the experiment parsed again from the file it holds
/// (with the plan's seeds and episodes), and every unit checked against it.
pub fn grid_of_plan(plan: Plan, path: &Path) -> Result<Grid, PaperError> {
    let sp = plan
        .experiment
        .clone()
        .ok_or_else(|| PaperError::Invalid(format!("{}: not a sweep's plan", path.display())))?;
    let recorded = Config::from_recorded_toml(&plan.config_toml).map_err(|e| PaperError::Step {
        what: format!("{}: the plan's config is refused", path.display()),
        source: Box::new(e),
    })?;
    let exp = Experiment::parse(&sp.file_toml, &plan_overrides(&plan, &recorded))?;
    let mut g = plan_of_build(exp, &sp.file_toml, &plan.build())?;
    if g.base.digest() != plan.config_digest || g.plan.units != plan.units {
        return Err(PaperError::Invalid(format!(
            "{}: its units are not the ones this program makes of its experiment file: plan \
             again with this version",
            path.display()
        )));
    }
    if let Some(s) = g.sweep.as_mut() {
        s.exploratory = sp.exploratory;
        s.replaces = sp.replaces.clone();
    }
    g.plan = plan;
    Ok(g)
}

/// Whether DIR holds any unit's result (of any plan, experiment or build): a unit directory
/// with a manifest.
fn results_in(dir: &Path) -> bool {
    std::fs::read_dir(dir.join(grid::UNITS_DIR)).is_ok_and(|entries| {
        entries.flatten().any(|e| {
            !e.file_name().to_string_lossy().starts_with('.')
                && e.path().join(grid::MANIFEST_FILE).is_file()
        })
    })
}

/// How a new plan stands to the directory's: the pre-registration rule (see the module). The
/// plan there is read whatever build made it, and any unit's result in the directory counts,
/// so neither a rebuild, nor a detour through another plan, nor a deleted plan.json lets a
/// changed hypothesis pass as registered.
pub fn register(dir: &Path, g: &mut Grid, new_plan: bool) -> Result<Vec<String>, PaperError> {
    let mut notes = Vec::new();
    let old = grid::read_plan_of_any_build(dir).ok();
    let results_exist = results_in(dir);
    let Some(sweep) = g.sweep.as_deref() else {
        return Ok(notes);
    };
    // The plan there registered these hypotheses (under its own scheme).
    let same = old
        .as_ref()
        .and_then(|p| p.experiment.as_ref().map(|e| (p, e)))
        .filter(|(_, e)| {
            sweep.exp.registration(e.registration) == Some(e.hypotheses_digest.as_str())
        });
    let mine = sweep.exp.hypotheses_digest.clone();
    let Some(sp) = g.plan.experiment.as_mut() else {
        return Ok(notes);
    };
    match (same, results_exist) {
        (Some((p, e)), _) => {
            // The same registration (more seeds, other episodes): it stays as it was.
            sp.registration = e.registration;
            sp.hypotheses_digest = e.hypotheses_digest.clone();
            sp.exploratory = e.exploratory;
            sp.replaces = e.replaces.clone();
            if p.plan_digest != g.plan.plan_digest && e.exploratory {
                notes.push("sweep: the plan stays exploratory, as the one it replaces".into());
            }
        }
        (None, false) => {}
        (None, true) => {
            if !new_plan {
                let there = match old.as_ref().and_then(|p| p.experiment.as_ref()) {
                    Some(e) => format!(
                        "the plan there registered other hypotheses (digest {})",
                        e.hypotheses_digest
                    ),
                    None if old.is_some() => "the plan there is not a sweep's".to_string(),
                    None => "it has no readable plan".to_string(),
                };
                return Err(PaperError::Invalid(format!(
                    "{}: results (units) already exist there and {there}, so this file's design \
                     and hypotheses (digest {mine}) would be registered after results existed. \
                     Plan into a new directory, or give --new-plan to make an exploratory plan \
                     here (its report says so at the top)",
                    dir.display(),
                )));
            }
            sp.exploratory = true;
            sp.replaces = old.as_ref().map(|p| p.plan_digest.clone());
            notes.push(format!(
                "sweep: a new, exploratory plan in {}: its hypotheses were written after \
                 results existed there",
                dir.display()
            ));
        }
    }
    g.plan = g.plan.clone().seal();
    if let Some(s) = g.sweep.as_mut() {
        s.exploratory = sp_exploratory(&g.plan);
        s.replaces = g.plan.experiment.as_ref().and_then(|e| e.replaces.clone());
    }
    Ok(notes)
}

fn sp_exploratory(p: &Plan) -> bool {
    p.experiment.as_ref().is_some_and(|e| e.exploratory)
}
