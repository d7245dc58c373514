//! `uwhunt sweep`: a factorial experiment from a file (`experiment::sweep`), on the units of a
//! paper grid. `sweep run|status|report` are `paper run|status|report` (either reads the plan
//! in DIR, so `tools/slurm/submit.sh DIR` runs a planned sweep unchanged).

use super::*;
use crate::experiment::sweep::{self, Experiment, FileOverrides};

#[derive(Debug, Args)]
pub struct SweepArgs {
    #[command(subcommand)]
    pub command: Option<SweepCommand>,
    /// The experiment file (TOML; see experiments/ and the README's "Your own experiment").
    #[arg(value_name = "FILE")]
    pub file: Option<PathBuf>,
    #[command(flatten)]
    pub flags: SweepFlags,
    #[command(flatten)]
    pub out: SweepOut,
    /// Worker threads (default: every core). The numbers do not depend on it.
    #[arg(long)]
    pub jobs: Option<usize>,
    /// Print the results as JSON.
    #[arg(long)]
    pub json: bool,
}

/// The sweep's directory.
#[derive(Debug, Clone, Args)]
pub struct SweepOut {
    /// Output directory: plan.json, units/, report.md, report.json, the dose-response figures.
    #[arg(long = "out", value_name = "DIR")]
    pub dir: Option<PathBuf>,
}

impl SweepOut {
    fn dir(&self) -> Result<&Path> {
        self.dir
            .as_deref()
            .ok_or_else(|| anyhow::anyhow!("which directory? give --out DIR"))
    }
}

/// What the flags change in the file, for quick runs.
#[derive(Debug, Clone, Args)]
pub struct SweepFlags {
    /// Report seeds instead of the file's: a count N (1..=N), a list or a range.
    #[arg(long, value_name = "N|LIST|RANGE")]
    pub seeds: Option<String>,
    /// Training episodes of every DQN treatment instead of the file's.
    #[arg(long)]
    pub episodes: Option<u32>,
    /// Greedy evaluation episodes per team, condition and seed instead of the file's.
    #[arg(long)]
    pub eval_episodes: Option<u32>,
    /// Replace a plan whose results exist by one with other hypotheses: the new plan is
    /// exploratory, and its report says so at the top.
    #[arg(long)]
    pub new_plan: bool,
}

#[derive(Debug, Subcommand)]
pub enum SweepCommand {
    /// Write DIR/plan.json of an experiment file and print its number of units, the cost and,
    /// where the file gives an expected effect and SD or DIR holds a pilot's report, the seeds
    /// each hypothesis needs for 80 % power.
    #[command(
        after_help = "Examples:\n  uwhunt sweep plan experiments/delay-dose.toml --out dd\n  uwhunt sweep plan experiments/delay-dose.toml --out pilot --seeds 1000..=1002 --episodes 500"
    )]
    Plan {
        #[arg(value_name = "FILE")]
        file: PathBuf,
        #[command(flatten)]
        flags: SweepFlags,
        #[command(flatten)]
        out: SweepOut,
        #[arg(long)]
        json: bool,
    },
    /// Run one unit of DIR/plan.json (as `paper run`).
    #[command(
        after_help = "Examples:\n  uwhunt sweep run --out dd --index 3\n  SLURM_ARRAY_TASK_ID=3 uwhunt sweep run --out dd"
    )]
    Run {
        #[command(flatten)]
        out: SweepOut,
        #[arg(long)]
        index: Option<u32>,
        #[command(flatten)]
        expect: ExpectPlan,
        #[arg(long)]
        json: bool,
    },
    /// Check every unit and write report.md, report.json and the figures (as `paper report`).
    #[command(
        after_help = "Exit codes: 0 written, 2 a unit is missing or bad (or bad input).\n\nExamples:\n  uwhunt sweep report --out dd"
    )]
    Report {
        #[command(flatten)]
        out: SweepOut,
        #[command(flatten)]
        expect: ExpectPlan,
        #[arg(long)]
        json: bool,
    },
    /// Show each unit: complete, missing or bad (as `paper status`).
    #[command(after_help = "Examples:\n  uwhunt sweep status --out dd --pending")]
    Status {
        #[command(flatten)]
        out: SweepOut,
        #[arg(long)]
        pending: bool,
        #[arg(long)]
        json: bool,
    },
}

fn load(file: &Path, flags: &SweepFlags) -> Result<(Experiment, String)> {
    let text = std::fs::read_to_string(file)
        .with_context(|| format!("cannot read the experiment file {}", file.display()))?;
    let over = FileOverrides {
        seeds: flags.seeds.clone(),
        episodes: flags.episodes,
        eval_episodes: flags.eval_episodes,
    };
    let exp = Experiment::parse(&text, &over).with_context(|| format!("{}", file.display()))?;
    Ok((exp, text))
}

/// Plans the file into DIR under the pre-registration rule; the grid as read back.
fn plan_into(file: &Path, flags: &SweepFlags, dir: &Path) -> Result<Grid> {
    let (exp, text) = load(file, flags)?;
    let mut g = sweep::plan(exp, &text)?;
    for note in sweep::register(dir, &mut g, flags.new_plan)? {
        eprintln!("{note}");
    }
    describe(&g, None);
    power(&g, dir);
    for note in write_plan(dir, &g)? {
        eprintln!("{}", note.replacen("paper:", "sweep:", 1));
    }
    Ok(Grid::read(dir)?)
}

/// The seeds each hypothesis needs for 80 % power: from the file's expected effect and SD, or
/// from a pilot's report in DIR (its per-seed values' mean over their SD).
fn power(g: &Grid, dir: &Path) {
    let Some(s) = g.sweep.as_deref() else { return };
    let pilot: Option<serde_json::Value> = std::fs::read_to_string(dir.join("report.json"))
        .ok()
        .and_then(|t| serde_json::from_str(&t).ok());
    for h in &s.exp.hypotheses {
        let from_file = match (h.effect, h.seed_sd) {
            (Some(e), Some(sd)) => crate::learn::paper::seeds_for_power(e / sd, s.exp.alpha)
                .map(|n| format!("{n} seeds for 80 % power at the file's effect {e} and SD {sd}")),
            _ => None,
        };
        let from_pilot = pilot.as_ref().and_then(|p| {
            let v: Vec<f64> = p["hypotheses"]
                .as_array()?
                .iter()
                .find(|j| j["name"] == h.name.as_str())?["values"]
                .as_array()?
                .iter()
                .filter_map(|x| x.as_f64())
                .collect();
            let (m, sd) = (crate::learn::stats::mean(&v)?, crate::learn::stats::sd(&v)?);
            let n = crate::learn::paper::seeds_for_power(m / sd, s.exp.alpha)?;
            Some(format!(
                "{n} seeds for 80 % power at the pilot's effect {m:.4} and SD {sd:.4} ({} seeds)",
                v.len()
            ))
        });
        if let Some(line) = from_file.or(from_pilot) {
            eprintln!("sweep: hypothesis {}: {line}", h.name);
        }
    }
}

pub fn run(args: SweepArgs) -> Result<()> {
    match args.command {
        None => {
            let file = args
                .file
                .as_deref()
                .ok_or_else(|| anyhow::anyhow!("which experiment? give FILE (see experiments/)"))?;
            let dir = args.out.dir()?;
            let g = plan_into(file, &args.flags, dir)?;
            run_all(&g, dir, args.jobs, args.json)
        }
        Some(SweepCommand::Plan {
            file,
            flags,
            out,
            json,
        }) => {
            let dir = out.dir()?;
            let g = plan_into(&file, &flags, dir)?;
            let n = g.plan.units.len();
            let left: Vec<u32> = pending(dir, &g).iter().map(|(u, _)| u.index).collect();
            if json {
                let v = serde_json::json!({
                    "plan": dir.join(grid::PLAN_FILE),
                    "plan_digest": g.plan.plan_digest,
                    "hypotheses_digest": g.plan.experiment.as_ref().map(|e| e.hypotheses_digest.clone()),
                    "units": n,
                    "runs": g.runs(),
                    "references": n - g.runs(),
                    "pending": grid::array_spec(&left),
                });
                outln!(
                    "{}",
                    serde_json::to_string_pretty(&v).context("cannot encode")?
                )?;
            } else {
                outln!("{n}")?;
            }
            Ok(())
        }
        Some(SweepCommand::Run {
            out,
            index,
            expect,
            json,
        }) => cmd_run(out.dir()?, index, &expect, json),
        Some(SweepCommand::Report { out, expect, json }) => {
            let dir = out.dir()?;
            let g = Grid::read_for_report(dir)?;
            expect.check(dir, &g)?;
            print_report(&report(dir, &g)?, json, None)
        }
        Some(SweepCommand::Status { out, pending, json }) => cmd_status(out.dir()?, pending, json),
    }
}

/// Every unit not complete on `jobs` threads (at most one per pending unit), then the report.
fn run_all(g: &Grid, dir: &Path, jobs: Option<usize>, json: bool) -> Result<()> {
    run_pending(g, dir, |todo| threads(jobs, todo), json, "sweep")
}
