//! `uwhunt paper`: the Fig. 3 grid of SPEC 12 over seeds. Every cell (delay model x
//! disturbance level x DQN variant) trains once per seed; seeds are shared across cells, so
//! comparisons pair. Each run also gets a team that never learns (the same training with no
//! gradient step), a greedy evaluation of its network and of the untrained one; each condition
//! and seed gets the pursuit and random-turn teams and the measured conditions.
//!
//! The grid is a plan of independent units (`paper plan`), each run by `paper run --index K`
//! anywhere (a thread here, a Slurm array task, a Kubernetes Indexed Job pod) into its own
//! directory, and merged by `paper report`, which reads only the units' files. The plain
//! `paper` is the same three steps in one process (the units on `--jobs` threads), so the
//! report is the same bytes whichever way the units ran. The directory's layout:
//! [`crate::record::grid`].

use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};

use anyhow::{Context, Result};
use clap::{Args, Subcommand};
use serde::{Deserialize, Serialize};

use super::{ScenarioArgs, episode_bar};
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

#[derive(Debug, Args)]
pub struct PaperArgs {
    #[command(subcommand)]
    pub command: Option<PaperCommand>,
    #[command(flatten)]
    pub grid: GridArgs,
    #[command(flatten)]
    pub out: OutArg,
    /// Worker threads (default: every core). The numbers do not depend on it.
    #[arg(long)]
    pub jobs: Option<usize>,
    /// Print the results as JSON.
    #[arg(long)]
    pub json: bool,
}

/// The paper directory.
#[derive(Debug, Clone, Args)]
pub struct OutArg {
    /// Output directory: plan.json, units/<unit>/ (a training unit's model file .uwm and
    /// training recording .train.mcap, every unit's result and manifest), report.md,
    /// report.json, the figures (fig3-*.svg) and paper.rrd.
    #[arg(long = "out", value_name = "DIR", default_value = "out/paper")]
    pub dir: PathBuf,
}

/// The plan a job was submitted for.
#[derive(Debug, Clone, Args)]
pub struct ExpectPlan {
    /// Refuse to run unless DIR/plan.json has this digest (also $UWHUNT_PLAN_DIGEST; submit.sh
    /// sets it), so a task queued before the plan was replaced does not run another unit.
    #[arg(long = "plan-digest", value_name = "DIGEST")]
    pub digest: Option<String>,
}

/// The environment variable of [`ExpectPlan`].
pub const PLAN_DIGEST_ENV: &str = "UWHUNT_PLAN_DIGEST";

impl ExpectPlan {
    fn check(&self, dir: &Path, g: &Grid) -> Result<()> {
        let want = match &self.digest {
            Some(d) => Some(d.clone()),
            None => std::env::var(PLAN_DIGEST_ENV)
                .ok()
                .filter(|d| !d.is_empty()),
        };
        match want {
            Some(d) if d != g.plan.plan_digest => anyhow::bail!(
                "{} has plan digest {}, this job was submitted for plan {d}: the plan was replaced \
                 after the job was submitted",
                dir.join(grid::PLAN_FILE).display(),
                g.plan.plan_digest
            ),
            _ => Ok(()),
        }
    }
}

/// What the grid is: the flags of `paper` and `paper plan`.
#[derive(Debug, Clone, Args)]
pub struct GridArgs {
    #[command(flatten)]
    pub scenario: ScenarioArgs,
    /// Seeds: a count N (the config's seed and the N - 1 after it), a list (1,2,5) or a range
    /// (1..=10 or 1..11). Every cell trains with each; the claims are tested across them.
    #[arg(long, value_name = "N|LIST|RANGE", default_value = "1")]
    pub seeds: String,
    /// Disturbance levels tau_max in N (Fig. 3 uses 0, 5, 10, 20).
    #[arg(long, value_delimiter = ',', default_value = "0,5,10,20")]
    pub levels: Vec<f64>,
    /// Greedy evaluation episodes per trained model and per reference team.
    #[arg(long, default_value_t = 200)]
    pub eval_episodes: u32,
    /// Leave out the baseline DQN ("without considering delay").
    #[arg(long)]
    pub no_baseline: bool,
    /// The target's policy (same as --set policy.target=NAME): `dqn` trains a learning target
    /// beside the hunters in every run (its network in the run's model file), and the report
    /// gains both sides' curves and the pursuit team against each trained target.
    #[arg(long, value_name = "flee|random|game|dqn")]
    pub target: Option<String>,
}

#[derive(Debug, Subcommand)]
pub enum PaperCommand {
    /// Write DIR/plan.json (every unit: cell x seed and the reference teams of each condition
    /// and seed, with its index and digest) and print the number of units.
    #[command(
        after_help = "Examples:\n  uwhunt paper plan --out grid --seeds 1..=10\n  uwhunt paper plan --out grid --seeds 3 --levels 0,20 --json"
    )]
    Plan {
        #[command(flatten)]
        grid: GridArgs,
        #[command(flatten)]
        out: OutArg,
        /// Print the plan's summary as JSON.
        #[arg(long)]
        json: bool,
    },
    /// Run one unit of DIR/plan.json and write its directory atomically; a unit already
    /// complete is left as it is.
    #[command(
        after_help = "The index is --index, else $SLURM_ARRAY_TASK_ID (a Slurm job array), else \
                      $JOB_COMPLETION_INDEX (a Kubernetes Indexed Job).\n\nExamples:\n  uwhunt paper run --out grid --index 3\n  SLURM_ARRAY_TASK_ID=3 uwhunt paper run --out grid"
    )]
    Run {
        #[command(flatten)]
        out: OutArg,
        /// The unit's index in the plan (0 to units - 1).
        #[arg(long)]
        index: Option<u32>,
        #[command(flatten)]
        expect: ExpectPlan,
        /// Print what was done as JSON.
        #[arg(long)]
        json: bool,
    },
    /// Check that every unit of DIR/plan.json is present, complete, of this plan and intact,
    /// then write report.md, report.json, the figures and paper.rrd. A missing or bad unit is
    /// named with its index and file (exit 2).
    #[command(
        after_help = "Exit codes: 0 written, 2 a unit is missing or bad (or bad input).\n\nExamples:\n  uwhunt paper report --out grid\n  uwhunt paper report --out grid --json"
    )]
    Report {
        #[command(flatten)]
        out: OutArg,
        #[command(flatten)]
        expect: ExpectPlan,
        /// Print the results as JSON.
        #[arg(long)]
        json: bool,
    },
    /// Show each unit of DIR/plan.json: complete, missing or bad.
    #[command(
        after_help = "Examples:\n  uwhunt paper status --out grid\n  uwhunt paper status --out grid --pending   # the units to (re)run, as a Slurm --array spec"
    )]
    Status {
        #[command(flatten)]
        out: OutArg,
        /// Print only the indices of the units not complete, as a Slurm array spec (0-3,7).
        #[arg(long)]
        pending: bool,
        #[arg(long)]
        json: bool,
    },
}

/// One cell (its config is the training config with the base seed).
#[derive(Debug, Clone)]
struct Cell {
    name: String,
    delay: &'static str,
    tau_max_n: f64,
    variant: &'static str,
    cfg: Config,
}

/// The evaluation seed is the training seed plus this, so evaluation spawns are unseen ones.
pub const EVAL_SEED_OFFSET: u64 = 1_000_003;

fn cells(base: &Config, levels: &[f64], baseline: bool) -> Result<Vec<Cell>> {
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
                    .with_context(|| format!("--levels {tau}: the cell's config is refused"))?;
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
pub fn parse_seeds(spec: &str, base: u64) -> Result<Vec<u64>> {
    let bad = || {
        anyhow::anyhow!(
            "--seeds {spec:?}: give a count (3), a list (1,2,5) or a range (1..=10, 1..11)"
        )
    };
    let num = |s: &str| s.trim().parse::<u64>().map_err(|_| bad());
    let seeds: Vec<u64> = if spec.contains(',') {
        spec.split(',').map(num).collect::<Result<_>>()?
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
        anyhow::bail!("--seeds {spec:?}: between 1 and 10000 distinct seeds");
    }
    Ok(sorted)
}

/// Runs every episode of `cfg` with the given hunters (and model) and returns the ends.
fn run_team(cfg: &Config, model: Option<Model>) -> Result<Vec<EpisodeEnd>> {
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
    bar: &indicatif::ProgressBar,
) -> Result<(UnitResult, Curve)> {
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
    .with_context(|| format!("cannot train {} with seed {seed}", cell.name))?;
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
fn run_reference(cell: &Cell, seed: u64, eval_n: u32) -> Result<ReferenceResult> {
    let mut cfg = cell.cfg.clone();
    cfg.run.seed = seed;
    if cfg.policy.target == TargetPolicyKind::Dqn {
        cfg.policy.target = TargetPolicyKind::Flee;
    }
    let pursuit = eval_config(&cfg, eval_n, HunterPolicyKind::Pursuit);
    let measure = |c: &Config| -> Result<ConditionsSink> {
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

/// How much longer a training's episodes are on average than the first ones the probe sees: as
/// the hunters learn, fewer episodes end early in a collision or an escape. Measured on the
/// paper scenario (the 10-seed pilot of issue 10, 80 trainings of 5000 episodes): 119-157 slots
/// per episode over a whole training (mean 138) against 66 in the probe's first episodes. A
/// rough factor for a rough estimate; other scenarios may differ, which the printed line says.
const LEARNED_EPISODE_FACTOR: f64 = 2.1;

/// A rough speed probe for the cost estimate printed before the grid starts (stderr only, never
/// in a report): a training's slots per second once its replay memory is full (a full memory
/// samples from a buffer larger than the cache, which is what most of a long training does), the
/// never-learning twin's slots per second (acting only), and the slots per episode seen while the
/// memory filled. Learned policies change episode lengths, so the estimate is a rough figure;
/// the CLI says so.
struct SpeedProbe {
    train_slots_per_s: f64,
    act_slots_per_s: f64,
    slots_per_episode: f64,
}

fn measure_speed(cfg: &Config) -> SpeedProbe {
    let timed = |c: &Config, warm_slots: u64, timed_episodes: u32| -> (f64, f64) {
        let mut c = c.clone();
        c.dqn.episodes = 2000;
        let mut t = Trainer::new(&c);
        let episode = |t: &mut Trainer| {
            u64::from(
                t.train_episode(&mut NullSink, false)
                    .expect("NullSink never fails")
                    .slots,
            )
        };
        let (mut warm, mut warm_episodes) = (0u64, 0u32);
        while warm < warm_slots && warm_episodes < 1000 && !t.finished() {
            warm += episode(&mut t);
            warm_episodes += 1;
        }
        let start = std::time::Instant::now();
        let mut slots = 0u64;
        for _ in 0..timed_episodes {
            slots += episode(&mut t);
        }
        let s = start.elapsed().as_secs_f64().max(1e-9);
        let per_episode = (warm + slots) as f64 / f64::from(warm_episodes + timed_episodes);
        (slots as f64 / s, per_episode)
    };
    // The memory holds `memory` transitions, one per UUV per slot.
    let fill = u64::from(cfg.dqn.memory) / u64::from(cfg.scenario.num_uuvs.max(1)) + 1;
    let (train_slots_per_s, slots_per_episode) = timed(cfg, fill, 10);
    let mut twin = cfg.clone();
    twin.dqn.steps_per_slot = 0;
    let (act_slots_per_s, _) = timed(&twin, 0, 10);
    SpeedProbe {
        train_slots_per_s,
        act_slots_per_s,
        slots_per_episode,
    }
}

/// The grid: its plan and the cells the plan's units run.
struct Grid {
    plan: Plan,
    base: Config,
    cells: Vec<Cell>,
}

impl GridArgs {
    /// The base config of the grid: the scenario with `--episodes` as the training length and
    /// `--target` as the target's policy.
    fn load(&self) -> Result<Config> {
        let mut scenario = self.scenario.clone();
        if let Some(e) = scenario.episodes.take() {
            scenario.set.push(format!("dqn.episodes={e}"));
        }
        if let Some(t) = &self.target {
            scenario.set.push(format!("policy.target={t}"));
        }
        if self.levels.is_empty() || self.levels.iter().any(|l| !(l.is_finite() && *l >= 0.0)) {
            anyhow::bail!("--levels: every level must be a finite number >= 0 (N)");
        }
        for (k, l) in self.levels.iter().enumerate() {
            if self.levels[..k].contains(l) {
                anyhow::bail!("--levels: {l} is given twice (every level once)");
            }
        }
        if self.eval_episodes == 0 {
            anyhow::bail!("--eval-episodes: must be >= 1");
        }
        scenario.load()
    }

    /// The plan of this grid.
    fn plan(&self) -> Result<Grid> {
        let base = self.load()?;
        let seeds = parse_seeds(&self.seeds, base.run.seed)?;
        // -0 is 0 (one name, one config).
        let levels: Vec<f64> = self.levels.iter().map(|l| *l + 0.0).collect();
        let cells = cells(&base, &levels, !self.no_baseline)?;
        let plan = Plan {
            format: grid::PLAN_FORMAT.into(),
            program_version: crate::msg::PROGRAM_VERSION.into(),
            source_digest: crate::msg::SOURCE_DIGEST.into(),
            config_digest: base.digest(),
            config_toml: base.to_canonical_toml(),
            seeds: seeds.clone(),
            levels,
            baseline: !self.no_baseline,
            eval_episodes: self.eval_episodes,
            units: units(&cells, &seeds, self.eval_episodes),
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
    fn of_plan(plan: Plan, path: &Path) -> Result<Grid> {
        let base = Config::from_recorded_toml(&plan.config_toml)
            .with_context(|| format!("{}: the plan's config is refused", path.display()))?;
        if base.digest() != plan.config_digest {
            anyhow::bail!(
                "{}: the plan's config has digest {}, it says {}",
                path.display(),
                base.digest(),
                plan.config_digest
            );
        }
        let cells = cells(&base, &plan.levels, plan.baseline)?;
        if units(&cells, &plan.seeds, plan.eval_episodes) != plan.units {
            anyhow::bail!(
                "{}: its units are not the ones this program makes of its config, seeds and \
                 levels: plan again with this version",
                path.display()
            );
        }
        Ok(Grid { plan, base, cells })
    }

    fn read(dir: &Path) -> Result<Grid> {
        let plan = grid::read_plan(dir).with_context(|| {
            format!(
                "{} is not a planned paper directory (`uwhunt paper plan --out {}`)",
                dir.display(),
                dir.display()
            )
        })?;
        Grid::of_plan(plan, &dir.join(grid::PLAN_FILE))
    }

    fn cell(&self, unit: &PlanUnit) -> &Cell {
        self.cells
            .iter()
            .find(|c| c.name == unit.cell)
            .expect("Grid::of_plan checked every unit's cell")
    }

    fn runs(&self) -> usize {
        self.plan
            .units
            .iter()
            .filter(|u| u.kind == UnitKind::Run)
            .count()
    }

    /// Episodes a progress bar counts for a unit: a training and its never-learning twin.
    fn unit_episodes(&self, unit: &PlanUnit) -> u64 {
        match unit.kind {
            UnitKind::Run => 2 * u64::from(self.base.dqn.episodes),
            UnitKind::Reference => 0,
        }
    }

    /// Prints the units, the trainings and the cost estimate (stderr).
    /// With `threads`, also the wall time on that many threads of this machine.
    fn describe(&self, threads: Option<usize>) {
        let episodes = self.base.dqn.episodes;
        let runs = self.runs();
        let refs = self.plan.units.len() - runs;
        let probe = measure_speed(&self.cells[0].cfg);
        // Per run: the training, its never-learning twin (acting only) and two greedy
        // evaluations; the reference sets are acting-only episodes too (pursuit twice, random
        // once).
        let eval = f64::from(self.plan.eval_episodes);
        let train_s = f64::from(episodes) * probe.slots_per_episode * LEARNED_EPISODE_FACTOR
            / probe.train_slots_per_s;
        let act_episodes =
            runs as f64 * (f64::from(episodes) + 2.0 * eval) + refs as f64 * 3.0 * eval;
        let core_h = (runs as f64 * train_s
            + act_episodes * probe.slots_per_episode / probe.act_slots_per_s)
            / 3600.0;
        eprintln!(
            "paper: {} units: {runs} trainings ({} cells x {} seeds) of {episodes} episodes, each \
             with a never-learning twin and greedy evaluations, plus {refs} reference sets; \
             estimated {core_h:.2} core-hours (about {:.1} min for one training unit){} (probe here: {:.0} slots/s training with a full replay \
             memory, {:.0} slots/s acting only, {:.0} slots per episode, and training episodes \
             taken {LEARNED_EPISODE_FACTOR}x longer as on the paper scenario; learned policies \
             change episode lengths, so read it as a rough figure)",
            self.plan.units.len(),
            self.cells.len(),
            self.plan.seeds.len(),
            (train_s
                + (f64::from(episodes) + 2.0 * eval) * probe.slots_per_episode
                    / probe.act_slots_per_s)
                / 60.0,
            threads.map_or(String::new(), |t| format!(
                ", about {:.2} h wall on {t} threads",
                core_h / t as f64
            )),
            probe.train_slots_per_s,
            probe.act_slots_per_s,
            probe.slots_per_episode,
        );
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
enum Ran {
    Ran,
    AlreadyComplete,
}

/// Runs one unit into its directory, unless it is complete.
fn run_one(dir: &Path, g: &Grid, unit: &PlanUnit, bar: &indicatif::ProgressBar) -> Result<Ran> {
    let what = format!("unit {} ({})", unit.index, unit.name);
    match grid::unit_state(dir, unit) {
        UnitState::Complete(_) => {
            bar.inc(g.unit_episodes(unit));
            return Ok(Ran::AlreadyComplete);
        }
        UnitState::Missing => {}
        UnitState::Bad { file, why } => {
            bar.suspend(|| eprintln!("{what}: {file}: {why}; running it again"));
        }
    }
    let (staging, left) = Staging::begin(dir, unit).with_context(|| what.clone())?;
    if left.removed > 0 {
        bar.suspend(|| {
            eprintln!(
                "{what}: removed what {} interrupted attempt(s) left behind",
                left.removed
            )
        });
    }
    if left.others > 0 {
        bar.suspend(|| {
            eprintln!(
                "{what}: {} other attempt(s) may be running it (partial directories of another \
                 host or a live process); whichever finishes first is kept",
                left.others
            )
        });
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
                .with_context(|| format!("the reference teams of {what}"))?,
        )),
    };
    let bytes = rmp_serde::to_vec_named(&out).context("cannot encode a unit's result")?;
    match staging
        .commit(dir, unit, &bytes)
        .with_context(|| format!("cannot commit {what}"))?
    {
        grid::Committed::Written(_) => Ok(Ran::Ran),
        grid::Committed::AlreadyComplete(_) => Ok(Ran::AlreadyComplete),
    }
}

/// The units not complete.
fn pending(dir: &Path, g: &Grid) -> Vec<(PlanUnit, UnitState)> {
    g.plan
        .units
        .iter()
        .map(|u| (u.clone(), grid::unit_state(dir, u)))
        .filter(|(_, s)| !matches!(s, UnitState::Complete(_)))
        .collect()
}

/// Runs `units` on `threads` threads; the first error (in unit order) is returned.
fn run_units(dir: &Path, g: &Grid, units: &[PlanUnit], threads: usize) -> Result<usize> {
    let total: u64 = units.iter().map(|u| g.unit_episodes(u)).sum();
    let bar = episode_bar(total);
    bar.set_message(format!("{} units on {threads} threads", units.len()));
    let next = AtomicUsize::new(0);
    let results: Mutex<Vec<Option<Result<Ran>>>> =
        Mutex::new((0..units.len()).map(|_| None).collect());
    std::thread::scope(|s| {
        for _ in 0..threads {
            s.spawn(|| {
                loop {
                    let i = next.fetch_add(1, Ordering::SeqCst);
                    let Some(unit) = units.get(i) else { break };
                    let r = run_one(dir, g, unit, &bar);
                    results.lock().expect("no thread panics holding the lock")[i] = Some(r);
                }
            });
        }
    });
    bar.finish_and_clear();
    let mut ran = 0;
    for r in results.into_inner().expect("the workers are done") {
        if r.expect("every unit ran")? == Ran::Ran {
            ran += 1;
        }
    }
    Ok(ran)
}

fn threads(jobs: Option<usize>, units: usize) -> usize {
    jobs.unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()))
        .clamp(1, units.max(1))
}

pub fn run(args: PaperArgs) -> Result<()> {
    match args.command {
        None => cmd_all(&args.grid, &args.out.dir, args.jobs, args.json),
        Some(PaperCommand::Plan { grid, out, json }) => cmd_plan(&grid, &out.dir, json),
        Some(PaperCommand::Run {
            out,
            index,
            expect,
            json,
        }) => cmd_run(&out.dir, index, &expect, json),
        Some(PaperCommand::Report { out, expect, json }) => {
            let g = Grid::read(&out.dir)?;
            expect.check(&out.dir, &g)?;
            let r = report(&out.dir, &g)?;
            r.print(json, None)?;
            Ok(())
        }
        Some(PaperCommand::Status { out, pending, json }) => cmd_status(&out.dir, pending, json),
    }
}

/// Writes the plan, saying whether it replaces another and how many units are complete.
fn write_plan(dir: &Path, g: &Grid) -> Result<()> {
    let path = dir.join(grid::PLAN_FILE);
    let old = std::fs::read_to_string(&path)
        .ok()
        .map(|text| Plan::from_json(&text, &path).map(|p| p.plan_digest));
    if old.as_ref().and_then(|o| o.as_ref().ok()) != Some(&g.plan.plan_digest) {
        if let Some(o) = &old {
            eprintln!(
                "paper: replaces the plan in {} ({}) with digest {}; units the two share stay \
                 complete",
                dir.display(),
                match o {
                    Ok(d) => format!("digest {d}"),
                    Err(e) => format!("unreadable: {e}"),
                },
                g.plan.plan_digest
            );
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
                .with_context(|| format!("cannot remove the stale report file {}", p.display()))?;
        }
        if !stale.is_empty() {
            eprintln!(
                "paper: removed {} report file(s) of another plan from {}",
                stale.len(),
                dir.display()
            );
        }
    }
    grid::write_plan(dir, &g.plan)
        .with_context(|| format!("cannot write the plan in {}", dir.display()))?;
    Ok(())
}

fn cmd_plan(args: &GridArgs, dir: &Path, json: bool) -> Result<()> {
    let g = args.plan()?;
    g.describe(None);
    write_plan(dir, &g)?;
    let n = g.plan.units.len();
    let left: Vec<u32> = pending(dir, &g).iter().map(|(u, _)| u.index).collect();
    if json {
        let v = serde_json::json!({
            "plan": dir.join(grid::PLAN_FILE),
            "plan_digest": g.plan.plan_digest,
            "units": n,
            "runs": g.runs(),
            "references": n - g.runs(),
            "array": format!("0-{}", n - 1),
            "pending": grid::array_spec(&left),
        });
        outln!(
            "{}",
            serde_json::to_string_pretty(&v).context("cannot encode")?
        )?;
    } else {
        outln!("{n}")?;
        eprintln!(
            "paper: wrote {} ({n} units, indices 0-{}; {} of them not complete)",
            dir.join(grid::PLAN_FILE).display(),
            n - 1,
            left.len()
        );
    }
    Ok(())
}

/// The environment variables an array task's index is read from, in order.
pub const INDEX_ENV: [&str; 2] = ["SLURM_ARRAY_TASK_ID", "JOB_COMPLETION_INDEX"];

fn cmd_run(dir: &Path, index: Option<u32>, expect: &ExpectPlan, json: bool) -> Result<()> {
    let g = Grid::read(dir)?;
    expect.check(dir, &g)?;
    let index = match index {
        Some(k) => k,
        None => {
            let Some((var, value)) = INDEX_ENV
                .iter()
                .find_map(|v| std::env::var(v).ok().map(|x| (*v, x)))
            else {
                anyhow::bail!(
                    "which unit? give --index K (0 to {}), or run as a Slurm array task \
                     (SLURM_ARRAY_TASK_ID) or a Kubernetes Indexed Job (JOB_COMPLETION_INDEX)",
                    g.plan.units.len() - 1
                );
            };
            value
                .trim()
                .parse()
                .map_err(|_| anyhow::anyhow!("{var}={value:?} is not a unit index"))?
        }
    };
    let Some(unit) = g.plan.units.get(index as usize) else {
        anyhow::bail!(
            "--index {index}: the plan in {} has {} units (indices 0 to {})",
            dir.display(),
            g.plan.units.len(),
            g.plan.units.len() - 1
        );
    };
    let bar = episode_bar(g.unit_episodes(unit));
    let wall = std::time::Instant::now();
    let ran = run_one(dir, &g, unit, &bar)?;
    bar.finish_and_clear();
    let wall_s = wall.elapsed().as_secs_f64();
    if json {
        let v = serde_json::json!({
            "index": index,
            "name": unit.name,
            "status": ran,
            "dir": grid::unit_dir(dir, unit),
        });
        outln!(
            "{}",
            serde_json::to_string_pretty(&v).context("cannot encode")?
        )?;
    } else if ran == Ran::Ran {
        outln!(
            "unit {index} ({}): done in {wall_s:.1} s: {}",
            unit.name,
            grid::unit_dir(dir, unit).display()
        )?;
    } else {
        outln!(
            "unit {index} ({}): already complete in {}, nothing to do",
            unit.name,
            grid::unit_dir(dir, unit).display()
        )?;
    }
    Ok(())
}

fn cmd_status(dir: &Path, pending_only: bool, json: bool) -> Result<()> {
    let g = Grid::read(dir)?;
    let states: Vec<(PlanUnit, UnitState)> = g
        .plan
        .units
        .iter()
        .map(|u| (u.clone(), grid::unit_state(dir, u)))
        .collect();
    let left: Vec<u32> = states
        .iter()
        .filter(|(_, s)| !matches!(s, UnitState::Complete(_)))
        .map(|(u, _)| u.index)
        .collect();
    if pending_only {
        outln!("{}", grid::array_spec(&left))?;
        return Ok(());
    }
    if json {
        let v: Vec<serde_json::Value> = states
            .iter()
            .map(|(u, s)| {
                serde_json::json!({
                    "index": u.index,
                    "name": u.name,
                    "kind": u.kind,
                    "state": match s {
                        UnitState::Complete(_) => "complete",
                        UnitState::Missing => "missing",
                        UnitState::Bad { .. } => "bad",
                    },
                    "problem": match s {
                        UnitState::Bad { file, why } => Some(format!("{file}: {why}")),
                        _ => None,
                    },
                })
            })
            .collect();
        outln!(
            "{}",
            serde_json::to_string_pretty(&v).context("cannot encode")?
        )?;
    } else {
        for (u, s) in &states {
            outln!("{:>5} {:<40} {s}", u.index, u.name)?;
        }
        let partial = std::fs::read_dir(dir.join(grid::UNITS_DIR))
            .map(|r| {
                r.flatten()
                    .filter(|e| e.file_name().to_string_lossy().starts_with(".partial-"))
                    .count()
            })
            .unwrap_or(0);
        if partial > 0 {
            outln!(
                "{partial} partial unit directories in {} (attempts running, or killed: a unit's \
                 next attempt on the same host removes those of dead processes)",
                dir.join(grid::UNITS_DIR).display()
            )?;
        }
        outln!(
            "{} of {} units complete; pending: {}",
            states.len() - left.len(),
            states.len(),
            if left.is_empty() {
                "none".to_string()
            } else {
                grid::array_spec(&left)
            }
        )?;
    }
    Ok(())
}

/// `uwhunt paper`: plan, run every unit not complete on `--jobs` threads, report.
fn cmd_all(args: &GridArgs, dir: &Path, jobs: Option<usize>, json: bool) -> Result<()> {
    let planned = args.plan()?;
    let threads = threads(jobs, planned.plan.units.len());
    planned.describe(Some(threads));
    write_plan(dir, &planned)?;
    // From here on, as `paper run` and `paper report`: the grid of the plan read back.
    let g = Grid::read(dir)?;
    let todo: Vec<PlanUnit> = pending(dir, &g).into_iter().map(|(u, _)| u).collect();
    if todo.len() < g.plan.units.len() {
        eprintln!(
            "paper: {} of {} units already complete in {}; running the other {}",
            g.plan.units.len() - todo.len(),
            g.plan.units.len(),
            dir.display(),
            todo.len()
        );
    }
    let wall = std::time::Instant::now();
    run_units(dir, &g, &todo, threads)?;
    let wall_s = wall.elapsed().as_secs_f64();
    let r = report(dir, &g)?;
    r.print(json, Some((wall_s, threads)))?;
    Ok(())
}

/// A written report.
struct Report {
    md: String,
    json: String,
    dir: PathBuf,
    rrd: Option<PathBuf>,
    runs: usize,
    cells: usize,
    seeds: usize,
    episodes: u32,
}

impl Report {
    fn print(&self, json: bool, wall: Option<(f64, usize)>) -> Result<()> {
        if json {
            outln!("{}", self.json)?;
            return Ok(());
        }
        out!("{}", self.md)?;
        outln!(
            "\n{} trainings ({} cells x {} seeds), {} episodes each{}; wrote {}{}",
            self.runs,
            self.cells,
            self.seeds,
            self.episodes,
            wall.map_or(String::new(), |(s, t)| format!(
                ", in {s:.1} s wall on {t} threads"
            )),
            self.dir.join("report.md").display(),
            self.rrd
                .as_ref()
                .map_or(String::new(), |p| format!(" and {}", p.display()))
        )?;
        Ok(())
    }
}

/// Reads every unit of the plan (each verified: present, complete, of this plan, intact) and
/// writes report.md, report.json, the figures and paper.rrd. A missing or bad unit is named
/// with its index and file, and nothing is written (exit 2).
fn report(dir: &Path, g: &Grid) -> Result<Report> {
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
        for p in &problems {
            eprintln!("{p}");
        }
        anyhow::bail!(
            "{} of {} units in {} are missing or bad (listed above), so no report; run them \
             (again): `uwhunt paper run --out {} --index K`, or tools/slurm/submit.sh {} \
             resubmits exactly those",
            problems.len(),
            g.plan.units.len(),
            dir.display(),
            dir.display(),
            dir.display()
        );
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
    let json = serde_json::to_string_pretty(&po).context("cannot encode the results")?;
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
) -> Result<Vec<(String, String)>> {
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

fn write(path: &Path, bytes: &[u8]) -> Result<()> {
    crate::record::train::write_atomic(path, bytes)
        .with_context(|| format!("cannot write {}", path.display()))
}

/// Writes `paper.rrd` from the cells' training recordings (needs the `rerun` feature).
#[cfg(feature = "rerun")]
pub fn write_rrd(dir: &Path) -> Result<Option<PathBuf>> {
    let out = dir.join("paper.rrd");
    crate::export::paper::export_paper(dir, &out)
        .with_context(|| format!("cannot write {}", out.display()))?;
    Ok(Some(out))
}

#[cfg(not(feature = "rerun"))]
pub fn write_rrd(dir: &Path) -> Result<Option<PathBuf>> {
    eprintln!(
        "note: built without the `rerun` feature, so no paper.rrd; `uwhunt export {}` from a build \
         with it writes one",
        dir.display()
    );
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
