//! `uwhunt paper`: the Fig. 3 grid of SPEC 12 from one command. Every cell (delay model x
//! disturbance level x DQN variant) trains on its own, from the same seed, in a pool of
//! `--jobs` threads; results are gathered by cell index, so the report is the same at any J.
//! Then each trained model and an untrained network are evaluated greedily, and the report,
//! its JSON twin and (with the `rerun` feature) one `.rrd` of all curves are written.

use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};

use anyhow::{Context, Result};
use clap::Args;
use serde::Serialize;

use super::{ScenarioArgs, episode_bar};
use crate::config::{Config, DelayModel, ObservationKind};
use crate::core::world::Sim;
use crate::learn::dqn::{Model, initial_network};
use crate::learn::paper::{self, CellResult};
use crate::learn::train::training_config;
use crate::msg::{Outcome, TrainEpisode};
use crate::record::train::{Start, TrainPaths, train_to_files};

#[derive(Debug, Args)]
pub struct PaperArgs {
    #[command(flatten)]
    pub scenario: ScenarioArgs,
    /// Output directory: cells/<name>.uwm and .train.mcap, report.md, report.json, paper.rrd.
    #[arg(long, value_name = "DIR", default_value = "out/paper")]
    pub out: PathBuf,
    /// Worker threads (default: every core). The numbers do not depend on it.
    #[arg(long)]
    pub jobs: Option<usize>,
    /// Disturbance levels tau_max in N (Fig. 3 uses 0, 5, 10, 20).
    #[arg(long, value_delimiter = ',', default_value = "0,5,10,20")]
    pub levels: Vec<f64>,
    /// Greedy evaluation episodes per trained model (and for the untrained network).
    #[arg(long, default_value_t = 200)]
    pub eval_episodes: u32,
    /// Leave out the baseline DQN ("without considering delay").
    #[arg(long)]
    pub no_baseline: bool,
    /// Reuse the cells already trained in --out (same config digest and program version:
    /// their curves are read back from their recordings) and train only the missing ones.
    #[arg(long)]
    pub reuse: bool,
    /// Print the results as JSON.
    #[arg(long)]
    pub json: bool,
}

/// One cell to run.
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

/// Greedy evaluation of `model` on `cfg`'s scenario with the evaluation seed.
fn evaluate(cfg: &Config, model: Model, episodes: u32) -> Result<crate::cli::eval::EvalStats> {
    let mut c = cfg.clone();
    c.run.seed = cfg.run.seed.wrapping_add(EVAL_SEED_OFFSET);
    c.run.episodes = episodes;
    c.policy.hunters = crate::config::HunterPolicyKind::Dqn;
    let sim = Sim::with_model(&c, Some(std::sync::Arc::new(model)))?;
    let ends = super::eval::run_episodes(&sim, 1);
    Ok(super::eval::stats(&sim, &ends))
}

fn analyse(
    cell: &Cell,
    curve: &[TrainEpisode],
    hash: String,
    trained: Model,
    eval_n: u32,
) -> Result<CellResult> {
    let n = curve.len();
    let kappa: Vec<f64> = curve.iter().map(|e| e.kappa_a.unwrap_or(0.0)).collect();
    let skappa = paper::smooth(&kappa, paper::SMOOTH_WINDOW);
    let reward: Vec<f64> = curve.iter().map(|e| e.reward_total).collect();
    let sreward = paper::smooth(&reward, paper::SMOOTH_WINDOW);
    let tail = (n as u32).min(500);
    let last = &curve[n - tail as usize..];
    let caps: Vec<f64> = last
        .iter()
        .filter(|e| e.outcome == Outcome::Capture)
        .map(|e| f64::from(e.slots))
        .collect();
    let e = evaluate(&cell.cfg, trained, eval_n)?;
    let untrained = Model::from_training(&cell.cfg, &initial_network(&cell.cfg), 0);
    let u = evaluate(&cell.cfg, untrained, eval_n)?;
    let fin = curve.last().expect("a cell trains at least one episode");
    Ok(CellResult {
        name: cell.name.clone(),
        delay: cell.delay.into(),
        tau_max_n: cell.tau_max_n,
        variant: cell.variant.into(),
        episodes: n as u32,
        model_hash: hash,
        convergence_episode: paper::convergence_episode(&skappa).map(|e| e as u32),
        final_kappa_a: fin.kappa_a,
        final_kappa_b: fin.kappa_b,
        final_kappa_window_a: fin.kappa_window_a,
        tail,
        train_capture_rate: caps.len() as f64 / f64::from(tail),
        train_mean_capture_slots: (!caps.is_empty())
            .then(|| caps.iter().sum::<f64>() / caps.len() as f64),
        final_reward_smoothed: *sreward.last().expect("non-empty"),
        reward_convergence_episode: paper::convergence_episode(&sreward).map(|e| e as u32),
        eval_episodes: eval_n,
        eval_capture_rate: e.capture_rate,
        eval_mean_capture_slots: e.mean_capture_slots,
        eval_collisions: e.collisions,
        eval_escapes: e.escapes,
        untrained_capture_rate: u.capture_rate,
    })
}

/// What `paper --json` prints and `report.json` holds.
#[derive(Debug, Serialize)]
struct PaperOutput {
    episodes: u32,
    seed: u64,
    config_digest: String,
    cells: Vec<CellResult>,
    claims: Vec<paper::Claim>,
}

pub fn run(mut args: PaperArgs) -> Result<()> {
    if let Some(e) = args.scenario.episodes.take() {
        args.scenario.set.push(format!("dqn.episodes={e}"));
    }
    if args.levels.is_empty() || args.levels.iter().any(|l| !(l.is_finite() && *l >= 0.0)) {
        anyhow::bail!("--levels: every level must be a finite number >= 0 (N)");
    }
    if args.eval_episodes == 0 {
        anyhow::bail!("--eval-episodes: must be >= 1");
    }
    let base = args.scenario.load()?;
    let grid = cells(&base, &args.levels, !args.no_baseline)?;
    let jobs = args
        .jobs
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()))
        .clamp(1, grid.len());
    let dir = &args.out;
    let cells_dir = dir.join("cells");
    std::fs::create_dir_all(&cells_dir)
        .with_context(|| format!("cannot create output directory {}", cells_dir.display()))?;
    let total: u64 = grid.iter().map(|c| u64::from(c.cfg.dqn.episodes)).sum();
    let bar = episode_bar(total);
    bar.set_message(format!("{} cells on {jobs} threads", grid.len()));
    let wall = std::time::Instant::now();
    let next = AtomicUsize::new(0);
    let results: Mutex<Vec<Option<Result<CellResult>>>> =
        Mutex::new((0..grid.len()).map(|_| None).collect());
    std::thread::scope(|s| {
        for _ in 0..jobs {
            s.spawn(|| {
                loop {
                    let i = next.fetch_add(1, Ordering::SeqCst);
                    let Some(cell) = grid.get(i) else { break };
                    let r = run_cell(cell, &cells_dir, args.eval_episodes, args.reuse, &bar);
                    results.lock().expect("no thread panics holding the lock")[i] = Some(r);
                }
            });
        }
    });
    bar.finish_and_clear();
    let wall_s = wall.elapsed().as_secs_f64();
    let mut out = Vec::new();
    for (cell, r) in grid
        .iter()
        .zip(results.into_inner().expect("the workers are done"))
    {
        out.push(
            r.expect("every cell ran")
                .with_context(|| format!("cell {}", cell.name))?,
        );
    }
    let claims = paper::judge(&out);
    let header = format!(
        "Each cell trains the DQN for {} episodes on the paper scenario (seed {}, base config {}), \
         then its greedy policy and an untrained network are evaluated on {} episodes with seed \
         + {EVAL_SEED_OFFSET}. Curves are smoothed by a trailing moving average of {} episodes; \
         convergence is the first episode after which the smoothed cumulative kappa stays within \
         {} % of its final value. Capture rates and times in the table are over the last training \
         episodes (epsilon-greedy) and over the greedy evaluation. Each cell is one training run \
         from one seed, so a difference between cells of the size of the seed-to-seed spread is \
         noise; the claims' thresholds are stated with them. `uwhunt paper` writes this file; \
         the numbers are the same at any --jobs.\n",
        base.dqn.episodes,
        base.run.seed,
        base.digest(),
        args.eval_episodes,
        paper::SMOOTH_WINDOW,
        paper::CONVERGENCE_BAND * 100.0
    );
    let md = paper::report_markdown(&out, &claims, &header);
    let po = PaperOutput {
        episodes: base.dqn.episodes,
        seed: base.run.seed,
        config_digest: base.digest(),
        cells: out,
        claims,
    };
    let json = serde_json::to_string_pretty(&po).context("cannot encode the results")?;
    write(&dir.join("report.md"), md.as_bytes())?;
    write(&dir.join("report.json"), json.as_bytes())?;
    let rrd = write_rrd(dir)?;
    if args.json {
        println!("{json}");
    } else {
        print!("{md}");
        println!(
            "\n{} cells, {} episodes each, in {wall_s:.1} s wall on {jobs} threads; wrote {}{}",
            po.cells.len(),
            base.dqn.episodes,
            dir.join("report.md").display(),
            rrd.map_or(String::new(), |p| format!(" and {}", p.display()))
        );
    }
    Ok(())
}

fn write(path: &Path, bytes: &[u8]) -> Result<()> {
    crate::record::train::write_atomic(path, bytes)
        .with_context(|| format!("cannot write {}", path.display()))
}

/// A cell trained before: its curve from its recording and its model, if both are there and
/// were made from this cell's config by this program version.
fn trained_before(cell: &Cell, paths: &TrainPaths) -> Result<Option<(Vec<TrainEpisode>, Model)>> {
    if !(paths.model.is_file() && paths.recording.is_file()) {
        return Ok(None);
    }
    let model = super::load_model(&paths.model)?;
    let f = std::fs::File::open(&paths.recording)
        .with_context(|| format!("cannot open {}", paths.recording.display()))?;
    let rec = crate::record::Recording::open(std::io::BufReader::new(f))
        .with_context(|| format!("cannot read {}", paths.recording.display()))?;
    if rec.run_start.config_digest != cell.cfg.digest()
        || rec.run_start.program_version != crate::msg::PROGRAM_VERSION
    {
        return Ok(None);
    }
    let mut curve = Vec::new();
    for m in rec {
        let m = m.with_context(|| format!("cannot read {}", paths.recording.display()))?;
        if m.channel == crate::msg::Channel::TrainEpisode {
            curve.push(rmp_serde::from_slice(&m.data).with_context(|| {
                format!(
                    "{}: a /train/episode does not decode",
                    paths.recording.display()
                )
            })?);
        }
    }
    if curve.len() != cell.cfg.dqn.episodes as usize {
        return Ok(None);
    }
    Ok(Some((curve, model)))
}

fn run_cell(
    cell: &Cell,
    dir: &Path,
    eval_n: u32,
    reuse: bool,
    bar: &indicatif::ProgressBar,
) -> Result<CellResult> {
    let paths = TrainPaths::beside(&dir.join(format!("{}.uwm", cell.name)));
    if reuse {
        if let Some((curve, model)) = trained_before(cell, &paths)? {
            bar.inc(curve.len() as u64);
            let hash = model.hash();
            return analyse(cell, &curve, hash, model, eval_n);
        }
    }
    let mut curve = Vec::new();
    let (summary, model) = train_to_files(
        Start::Fresh {
            cfg: cell.cfg.clone(),
            record_all_slots: false,
        },
        &paths,
        |m| {
            curve.push(m.clone());
            bar.inc(1);
        },
    )
    .with_context(|| format!("cannot train cell {}", cell.name))?;
    analyse(cell, &curve, summary.model_hash, model, eval_n)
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
