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

use anyhow::{Context, Result};
use clap::{Args, Subcommand};

use super::{ScenarioArgs, episode_bar};
use crate::config::Config;
use crate::core::world::NullSink;
use crate::experiment::paper::{
    Grid, GridSpec, Progress, Ran, Report, parse_seeds, pending, report, run_one, run_units,
    write_plan,
};
use crate::learn::train::Trainer;
use crate::record::grid::{self, PlanUnit, UnitState};

mod commands;
mod sweep;

use commands::*;
pub use sweep::{SweepArgs, run as run_sweep};

/// The progress bar shows episodes and prints notes above itself.
impl Progress for indicatif::ProgressBar {
    fn inc(&self, episodes: u64) {
        indicatif::ProgressBar::inc(self, episodes);
    }
    fn note(&self, line: &str) {
        self.suspend(|| eprintln!("{line}"));
    }
}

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

fn measure_speed(cfg: &Config, trains: bool) -> SpeedProbe {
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
    let mut twin = cfg.clone();
    twin.dqn.steps_per_slot = 0;
    let (act_slots_per_s, act_per_episode) = timed(&twin, 0, 10);
    // A plan without training units (a sweep of scripted teams) needs no training probe.
    let (train_slots_per_s, slots_per_episode) = if trains {
        timed(cfg, fill, 10)
    } else {
        (f64::INFINITY, act_per_episode)
    };
    SpeedProbe {
        train_slots_per_s,
        act_slots_per_s,
        slots_per_episode,
    }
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
        scenario.load()
    }

    /// The plan of this grid.
    fn plan(&self) -> Result<Grid> {
        let base = self.load()?;
        let seeds = parse_seeds(&self.seeds, base.run.seed)?;
        Ok(Grid::plan(&GridSpec {
            base,
            seeds,
            levels: self.levels.clone(),
            eval_episodes: self.eval_episodes,
            baseline: !self.no_baseline,
        })?)
    }
}

/// Prints the units, the trainings and the cost estimate (stderr), from a speed probe of this
/// machine. With `threads`, also the wall time on that many threads.
fn describe(g: &Grid, threads: Option<usize>) {
    let episodes = g.base.dqn.episodes;
    let runs = g.runs();
    let refs = g.plan.units.len() - runs;
    let probe = measure_speed(&g.cells[0].cfg, runs > 0);
    // Per run: the training, its never-learning twin (acting only) and two greedy
    // evaluations; the reference sets are acting-only episodes too (pursuit twice, random
    // once).
    let eval = f64::from(g.plan.eval_episodes);
    let train_s = f64::from(episodes) * probe.slots_per_episode * LEARNED_EPISODE_FACTOR
        / probe.train_slots_per_s;
    let act_episodes = runs as f64 * (f64::from(episodes) + 2.0 * eval) + refs as f64 * 3.0 * eval;
    let core_h = (runs as f64 * train_s
        + act_episodes * probe.slots_per_episode / probe.act_slots_per_s)
        / 3600.0;
    if runs == 0 {
        eprintln!(
            "sweep: {refs} units, reference sets only (no training); estimated {core_h:.3} \
             core-hours (probe here: {:.0} slots/s acting, {:.0} slots per episode){}",
            probe.act_slots_per_s,
            probe.slots_per_episode,
            threads.map_or(String::new(), |t| format!(
                ", about {:.2} h wall on {t} threads",
                core_h / t as f64
            )),
        );
        return;
    }
    let (what, cells, shared) = match g.sweep.as_deref() {
        Some(s) => (
            "sweep",
            g.cells.len() - s.conditions.len(),
            "; two cells of one config share a unit",
        ),
        None => ("paper", g.cells.len(), ""),
    };
    eprintln!(
        "{what}: {} units: {runs} trainings ({cells} cells x {} seeds{shared}) of {episodes} episodes, each \
         with a never-learning twin and greedy evaluations, plus {refs} reference sets; \
         estimated {core_h:.2} core-hours (about {:.1} min for one training unit){} (probe here: {:.0} slots/s training with a full replay \
         memory, {:.0} slots/s acting only, {:.0} slots per episode, and training episodes \
         taken {LEARNED_EPISODE_FACTOR}x longer as on the paper scenario; learned policies \
         change episode lengths, so read it as a rough figure)",
        g.plan.units.len(),
        g.plan.seeds.len(),
        (train_s
            + (f64::from(episodes) + 2.0 * eval) * probe.slots_per_episode / probe.act_slots_per_s)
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
            let g = Grid::read_for_report(&out.dir)?;
            expect.check(&out.dir, &g)?;
            let r = report(&out.dir, &g)?;
            print_report(&r, json, None)
        }
        Some(PaperCommand::Status { out, pending, json }) => cmd_status(&out.dir, pending, json),
    }
}
