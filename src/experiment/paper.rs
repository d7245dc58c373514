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
    pub delay: &'static str,
    pub tau_max_n: f64,
    pub variant: &'static str,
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
                    delay,
                    tau_max_n: tau,
                    variant,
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

/// Runs every episode of `cfg` with the given hunters (and model) and returns the ends.
fn run_team(cfg: &Config, model: Option<Model>) -> Result<Vec<EpisodeEnd>, PaperError> {
    let sim = crate::policies::World::new(cfg, model.map(std::sync::Arc::new))?;
    Ok(crate::experiment::eval::run_episodes(&sim, 1))
}

/// `cfg`'s evaluation config: the evaluation seed, `episodes` episodes, these hunters.
fn eval_config(cfg: &Config, episodes: u32, hunters: HunterPolicyKind) -> Config {
    let mut c = cfg.clone();
    c.run.seed = cfg.run.seed.wrapping_add(EVAL_SEED_OFFSET);
    c.run.episodes = episodes;
    c.policy.hunters = hunters;
    c
}

/// Trains one cell with one seed into `dir` (its model file and training recording), runs its
/// never-learning twin and evaluates both networks.
fn run_unit(
    cell: &Cell,
    unit: &PlanUnit,
    dir: &Path,
    eval_n: u32,
    bar: &dyn Progress,
) -> Result<(UnitResult, Curve), PaperError> {
    let seed = unit.seed;
    let mut cfg = cell.cfg.clone();
    cfg.run.seed = seed;
    let paths = TrainPaths::beside(&dir.join(format!("{}.uwm", unit.name)));
    let mut episodes = Vec::new();
    let (_, model) = train_to_files(
        Start::Fresh {
            cfg: cfg.clone(),
            record_all_slots: false,
        },
        &paths,
        |m| {
            episodes.push(m.clone());
            bar.inc(1);
        },
    )
    .with_step(|| format!("cannot train {} with seed {seed}", cell.name))?;
    // The twin that never learns: the same run, no gradient step.
    let mut nl_cfg = cfg.clone();
    nl_cfg.dqn.steps_per_slot = 0;
    let mut t = Trainer::new(&nl_cfg);
    let mut nl = Vec::with_capacity(cfg.dqn.episodes as usize);
    while !t.finished() {
        nl.push(
            t.train_episode(&mut NullSink, false)
                .expect("NullSink never fails"),
        );
        bar.inc(1);
    }
    let window = cfg.dqn.kappa_window as usize;
    let c = paper::curve(&episodes, window);
    let hash = model.hash();
    // With a learning target, the untrained hunters and the pursuit team face the run's
    // trained target, as the trained hunters do.
    let untrained = Model::from_training_with_target(
        &cfg,
        &initial_network(&cfg),
        model.target_net.as_ref(),
        0,
    );
    let pursuit_vs_target = if cfg.policy.target == TargetPolicyKind::Dqn {
        Some(paper::OutcomeStats::of(&run_team(
            &eval_config(&cfg, eval_n, HunterPolicyKind::Pursuit),
            Some(model.clone()),
        )?))
    } else {
        None
    };
    let eval = paper::OutcomeStats::of(&run_team(
        &eval_config(&cfg, eval_n, HunterPolicyKind::Dqn),
        Some(model),
    )?);
    let u = paper::OutcomeStats::of(&run_team(
        &eval_config(&cfg, eval_n, HunterPolicyKind::Dqn),
        Some(untrained),
    )?);
    Ok((
        UnitResult {
            cell: cell.name.clone(),
            delay: cell.delay.into(),
            tau_max_n: cell.tau_max_n,
            variant: cell.variant.into(),
            seed,
            model_hash: hash,
            training: c.summary.clone(),
            no_learning: paper::summarize_curve(&nl, window),
            eval,
            untrained: u,
            pursuit_vs_target,
        },
        c,
    ))
}

/// The reference teams of one condition and seed: pursuit (whose episodes also measure the
/// conditions, against the same episodes without disturbance) and random turns. With a
/// learning target these face the scripted `flee` target (a condition's references are shared
/// by its runs, each of which trained its own target); each run's row has the pursuit team
/// against its trained target.
fn run_reference(cell: &Cell, seed: u64, eval_n: u32) -> Result<ReferenceResult, PaperError> {
    let mut cfg = cell.cfg.clone();
    cfg.run.seed = seed;
    if cfg.policy.target == TargetPolicyKind::Dqn {
        cfg.policy.target = TargetPolicyKind::Flee;
    }
    let pursuit = eval_config(&cfg, eval_n, HunterPolicyKind::Pursuit);
    let measure = |c: &Config| -> Result<ConditionsSink, PaperError> {
        let sim = crate::policies::World::new(c, None)?;
        let mut sink = ConditionsSink::new(c.scenario.num_uuvs as usize, c.time.slot_s);
        match sim.run(&mut sink, |_| {}) {
            Ok(_) => Ok(sink),
            Err(never) => match never {},
        }
    };
    let with = measure(&pursuit)?;
    let calm = if cell.tau_max_n > 0.0 {
        let mut c = pursuit.clone();
        c.disturbance.tau_max_n = 0.0;
        Some(measure(&c)?)
    } else {
        None
    };
    let random = run_team(&eval_config(&cfg, eval_n, HunterPolicyKind::Random), None)?;
    Ok(ReferenceResult {
        delay: cell.delay.into(),
        tau_max_n: cell.tau_max_n,
        seed,
        pursuit: paper::OutcomeStats::of(&with.ends),
        random: paper::OutcomeStats::of(&random),
        conditions: with.finish(calm.as_ref()),
    })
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

/// The grid: its plan and the cells the plan's units run.
pub struct Grid {
    pub plan: Plan,
    pub base: Config,
    pub cells: Vec<Cell>,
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
            plan_digest: String::new(),
        }
        .seal();
        Ok(Grid { plan, base, cells })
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
        Ok(Grid { plan, base, cells })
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

/// What one unit computed: `result.msgpack` (msgpack, named fields; floats as their bits).
#[derive(Debug, Serialize, Deserialize)]
enum UnitOutput {
    Run {
        result: Box<UnitResult>,
        curve: Box<Curve>,
    },
    Reference(Box<ReferenceResult>),
}

/// What running a unit did.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Ran {
    Ran,
    AlreadyComplete,
}

/// Runs one unit into its directory, unless it is complete.
pub fn run_one(
    dir: &Path,
    g: &Grid,
    unit: &PlanUnit,
    bar: &dyn Progress,
) -> Result<Ran, PaperError> {
    let what = format!("unit {} ({})", unit.index, unit.name);
    match grid::unit_state(dir, unit) {
        UnitState::Complete(_) => {
            bar.inc(g.unit_episodes(unit));
            return Ok(Ran::AlreadyComplete);
        }
        UnitState::Missing => {}
        UnitState::Bad { file, why } => {
            bar.note(&format!("{what}: {file}: {why}; running it again"));
        }
    }
    let (staging, left) = Staging::begin(dir, unit).with_step(|| what.clone())?;
    if left.removed > 0 {
        bar.note(&format!(
            "{what}: removed what {} interrupted attempt(s) left behind",
            left.removed
        ));
    }
    if left.others > 0 {
        bar.note(&format!(
            "{what}: {} other attempt(s) may be running it (partial directories of another \
             host or a live process); whichever finishes first is kept",
            left.others
        ));
    }
    let cell = g.cell(unit);
    let out = match unit.kind {
        UnitKind::Run => {
            let (result, curve) = run_unit(cell, unit, staging.path(), g.plan.eval_episodes, bar)?;
            UnitOutput::Run {
                result: Box::new(result),
                curve: Box::new(curve),
            }
        }
        UnitKind::Reference => UnitOutput::Reference(Box::new(
            run_reference(cell, unit.seed, g.plan.eval_episodes)
                .with_step(|| format!("the reference teams of {what}"))?,
        )),
    };
    let bytes =
        rmp_serde::to_vec_named(&out).with_step(|| "cannot encode a unit's result".to_string())?;
    match staging
        .commit(dir, unit, &bytes)
        .with_step(|| format!("cannot commit {what}"))?
    {
        grid::Committed::Written(_) => Ok(Ran::Ran),
        grid::Committed::AlreadyComplete(_) => Ok(Ran::AlreadyComplete),
    }
}

/// The units not complete.
pub fn pending(dir: &Path, g: &Grid) -> Vec<(PlanUnit, UnitState)> {
    g.plan
        .units
        .iter()
        .map(|u| (u.clone(), grid::unit_state(dir, u)))
        .filter(|(_, s)| !matches!(s, UnitState::Complete(_)))
        .collect()
}

/// Runs `units` on `threads` threads; the first error (in unit order) is returned.
pub fn run_units(
    dir: &Path,
    g: &Grid,
    units: &[PlanUnit],
    threads: usize,
    bar: &dyn Progress,
) -> Result<usize, PaperError> {
    let next = AtomicUsize::new(0);
    let results: Mutex<Vec<Option<Result<Ran, PaperError>>>> =
        Mutex::new((0..units.len()).map(|_| None).collect());
    std::thread::scope(|s| {
        for _ in 0..threads {
            s.spawn(|| {
                loop {
                    let i = next.fetch_add(1, Ordering::SeqCst);
                    let Some(unit) = units.get(i) else { break };
                    let r = run_one(dir, g, unit, bar);
                    results.lock().expect("no thread panics holding the lock")[i] = Some(r);
                }
            });
        }
    });
    let mut ran = 0;
    for r in results.into_inner().expect("the workers are done") {
        if r.expect("every unit ran")? == Ran::Ran {
            ran += 1;
        }
    }
    Ok(ran)
}

/// Writes the plan; returns notes for the user (whether it replaced another plan, and the
/// other plan's report files it removed).
pub fn write_plan(dir: &Path, g: &Grid) -> Result<Vec<String>, PaperError> {
    let mut notes = Vec::new();
    let path = dir.join(grid::PLAN_FILE);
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
                if ["report.md", "report.json", "paper.rrd"].contains(&name.as_str())
                    || (name.starts_with("fig3-") && name.ends_with(".svg"))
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

/// A written report.
pub struct Report {
    pub md: String,
    pub json: String,
    pub dir: PathBuf,
    /// None without the `rerun` feature.
    pub rrd: Option<PathBuf>,
    pub runs: usize,
    pub cells: usize,
    pub seeds: usize,
    pub episodes: u32,
}

/// Reads every unit of the plan (each verified: present, complete, of this plan, intact) and
/// writes report.md, report.json, the figures and paper.rrd. A missing or bad unit is named
/// with its index and file, and nothing is written (exit 2).
pub fn report(dir: &Path, g: &Grid) -> Result<Report, PaperError> {
    let mut problems = Vec::new();
    let mut units = Vec::new();
    let mut curves = Vec::new();
    let mut refs = Vec::new();
    for u in &g.plan.units {
        let what = format!("unit {} ({})", u.index, u.name);
        match grid::unit_state(dir, u) {
            UnitState::Complete(_) => {}
            UnitState::Missing => {
                problems.push(format!(
                    "{what}: missing: {} does not exist",
                    grid::unit_dir(dir, u).display()
                ));
                continue;
            }
            UnitState::Bad { file, why } => {
                problems.push(format!("{what}: bad: {file}: {why}"));
                continue;
            }
        }
        let bytes = grid::read_result(dir, u)?;
        let file = grid::unit_dir(dir, u).join(grid::RESULT_FILE);
        match rmp_serde::from_slice::<UnitOutput>(&bytes) {
            Ok(UnitOutput::Run { result, curve })
                if u.kind == UnitKind::Run && result.cell == u.cell && result.seed == u.seed =>
            {
                units.push(*result);
                curves.push(*curve);
            }
            Ok(UnitOutput::Reference(r)) if u.kind == UnitKind::Reference && r.seed == u.seed => {
                refs.push(*r)
            }
            Ok(_) => problems.push(format!(
                "{what}: bad: {}: the result is not of this unit",
                file.display()
            )),
            Err(e) => problems.push(format!(
                "{what}: bad: {}: the result does not decode: {e}",
                file.display()
            )),
        }
    }
    if !problems.is_empty() {
        return Err(PaperError::Units {
            problems,
            total: g.plan.units.len(),
            dir: dir.to_path_buf(),
        });
    }
    let base = &g.base;
    let episodes = base.dqn.episodes;
    let seeds = &g.plan.seeds;
    let eval_episodes = g.plan.eval_episodes;
    let modified: Vec<SeedMetrics> = units
        .iter()
        .filter(|u| u.variant == "modified")
        .map(SeedMetrics::of)
        .collect();
    let claims = paper::judge(&modified);
    let rows = paper::rows(&units, &refs);
    let cond_rows = paper::condition_rows(&refs);
    let plots = write_plots(dir, &g.cells, &units, &curves)?;
    let header = format!(
        "Each cell trains the DQN for {episodes} episodes on the paper scenario (base config {}) \
         with each of {} seed(s) ({}); seeds are shared across cells, so every comparison is \
         paired by seed. Every trained network, the untrained network of the same seed and \
         config, and the reference teams (pursuit, random turns) are evaluated greedily on \
         {} episodes with seed + {EVAL_SEED_OFFSET}; \"never learns\" is the same training run \
         with no gradient step (dqn.steps_per_slot = 0), so its curve shows what exploration \
         alone gives. Curves are smoothed by a trailing moving average of {} episodes. \
         Convergence: the windowed kappa ({}-episode windows, read at non-overlapping window \
         ends) shows a change that a hinge fit finds significant (sup-F above its 95 % quantile \
         for i.i.d. blocks); runs without one count as not converged, and runs of fewer than \
         {} windows are too short to test. `uwhunt paper` writes this file; the numbers are the \
         same at any --jobs, and from units run anywhere (`paper run`, merged by `paper report`).\n",
        base.digest(),
        seeds.len(),
        seeds
            .iter()
            .map(|s| s.to_string())
            .collect::<Vec<_>>()
            .join(", "),
        eval_episodes,
        paper::SMOOTH_WINDOW,
        base.dqn.kappa_window,
        paper::CONVERGENCE_MIN_BLOCKS,
    );
    let tuning = crate::config::TUNING_SEEDS;
    let overlap: Vec<String> = seeds
        .iter()
        .filter(|s| tuning.contains(*s))
        .map(|s| s.to_string())
        .collect();
    let settings = match base.dqn.preset {
        crate::config::DqnPreset::Tuned => format!(
            "Learner settings: dqn.preset = \"tuned\", whose values were chosen on the tuning \
             seeds {}-{} (selected on 1000-1003, checked on 1004-1009; departures from \
             Algorithm 1: see the README); report seeds: {}.{}",
            tuning.start(),
            tuning.end(),
            join(seeds),
            if overlap.is_empty() {
                " No report seed is a tuning seed.".to_string()
            } else {
                format!(
                    " **Warning: seeds {} are tuning seeds, so these numbers are not an \
                     out-of-sample report.**",
                    overlap.join(", ")
                )
            }
        ),
        crate::config::DqnPreset::Paper => format!(
            "Learner settings: dqn.preset = \"paper\" (SPEC 10's Algorithm 1); report seeds: {}.",
            join(seeds)
        ),
    };
    let target = if base.policy.target == TargetPolicyKind::Dqn {
        " The target learns (policy.target = \"dqn\"): every run trains its own target network \
         beside the hunters; the untrained network and pursuit are evaluated against each run's \
         trained target (section \"The learning target\"), while the per-condition reference \
         rows (pursuit, random turns) and the conditions face the scripted flee target."
    } else {
        ""
    };
    let header = format!("{header}\n{settings}{target}\n");
    let md = paper::report_markdown(
        &header,
        &rows,
        &cond_rows,
        &claims,
        &plots,
        &[
            paper::pursuit_section(&units, &refs),
            paper::target_section(&units),
        ],
    );
    let po = PaperOutput {
        episodes,
        seeds: seeds.clone(),
        eval_episodes,
        config_digest: base.digest(),
        rows,
        conditions: cond_rows,
        claims,
        runs: units,
        references: refs,
    };
    let json =
        serde_json::to_string_pretty(&po).with_step(|| "cannot encode the results".to_string())?;
    write(&dir.join("report.md"), md.as_bytes())?;
    write(&dir.join("report.json"), json.as_bytes())?;
    let rrd = write_rrd(dir)?;
    Ok(Report {
        md,
        json,
        dir: dir.to_path_buf(),
        rrd,
        runs: g.runs(),
        cells: g.cells.len(),
        seeds: seeds.len(),
        episodes,
    })
}

/// The four Fig. 3 curve panels (reward and kappa, per delay model) as SVGs beside the report,
/// with the training capture rate per delay model and, when the target learned, the target's
/// reward; returns (title, file name) of each written.
fn write_plots(
    dir: &Path,
    grid: &[Cell],
    units: &[UnitResult],
    curves: &[Curve],
) -> Result<Vec<(String, String)>, PaperError> {
    let mut out = Vec::new();
    let mut levels: Vec<f64> = grid.iter().map(|c| c.tau_max_n).collect();
    levels.sort_by(f64::total_cmp);
    levels.dedup();
    for (delay, panels) in [
        ("none", ["b", "c", "", ""]),
        ("acoustic", ["e", "f", "", ""]),
    ] {
        for (what, panel) in ["reward", "kappa", "capture", "target-reward"]
            .into_iter()
            .zip(panels)
        {
            let mut series = Vec::new();
            for cell in grid.iter().filter(|c| c.delay == delay) {
                let runs: Vec<&Curve> = units
                    .iter()
                    .zip(curves)
                    .filter(|(u, _)| u.cell == cell.name)
                    .map(|(_, c)| c)
                    .collect();
                let Some(first) = runs.first() else { continue };
                let pick = |c: &Curve| -> Option<Vec<f64>> {
                    match what {
                        "reward" => Some(c.reward.clone()),
                        "kappa" => Some(c.kappa.clone()),
                        "capture" => Some(c.capture.clone()),
                        _ => c.target_reward.clone(),
                    }
                };
                let Some(seeds) = runs.iter().map(|c| pick(c)).collect::<Option<Vec<_>>>() else {
                    continue;
                };
                let n = first.reward.len();
                let step = (units[0].training.episodes as usize)
                    .div_ceil(PLOT_POINTS)
                    .max(1);
                series.push(Series {
                    label: format!("tau {} N, {}", cell.tau_max_n, cell.variant),
                    color_index: levels
                        .iter()
                        .position(|l| *l == cell.tau_max_n)
                        .unwrap_or(0),
                    light: cell.variant == "baseline",
                    episodes: (0..n).map(|k| (k * step) as u32).collect(),
                    seeds,
                });
            }
            let band = "mean over seeds, band: their range";
            let (title, y) = match what {
                "reward" => (
                    format!("Fig. 3 ({panel}): episode reward, delay {delay} ({band})"),
                    "reward (moving average of 100)",
                ),
                "kappa" => (
                    format!("Fig. 3 ({panel}): consistency kappa, delay {delay} ({band})"),
                    "cumulative kappa, tau-a (moving average of 100)",
                ),
                "capture" => (
                    format!("Training capture rate, delay {delay} ({band})"),
                    "capture rate, exploring (moving average of 100)",
                ),
                _ => (
                    format!("The learning target's episode reward, delay {delay} ({band})"),
                    "target reward (moving average of 100)",
                ),
            };
            if let Some(svg) = panel_svg(&title, y, &series) {
                let file = format!("fig3-{what}-{delay}.svg");
                write(&dir.join(&file), svg.as_bytes())?;
                out.push((title, file));
            }
        }
    }
    Ok(out)
}

fn join(seeds: &[u64]) -> String {
    seeds
        .iter()
        .map(|s| s.to_string())
        .collect::<Vec<_>>()
        .join(", ")
}

fn write(path: &Path, bytes: &[u8]) -> Result<(), PaperError> {
    crate::record::write_atomic(path, bytes)
        .with_step(|| format!("cannot write {}", path.display()))
}

/// Writes `paper.rrd` from the cells' training recordings (needs the `rerun` feature).
#[cfg(feature = "rerun")]
pub fn write_rrd(dir: &Path) -> Result<Option<PathBuf>, PaperError> {
    let out = dir.join("paper.rrd");
    crate::export::paper::export_paper(dir, &out)
        .with_step(|| format!("cannot write {}", out.display()))?;
    Ok(Some(out))
}

/// Without the `rerun` feature there is no paper.rrd (`uwhunt export DIR` from a build with it
/// writes one).
#[cfg(not(feature = "rerun"))]
pub fn write_rrd(_dir: &Path) -> Result<Option<PathBuf>, PaperError> {
    Ok(None)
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
