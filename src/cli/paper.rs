//! `uwhunt paper`: the Fig. 3 grid of SPEC 12 over seeds, from one command. Every cell (delay
//! model x disturbance level x DQN variant) trains once per seed; seeds are shared across
//! cells, so comparisons pair. Each run also gets a team that never learns (the same training
//! with no gradient step), a greedy evaluation of its network and of the untrained one; each
//! condition and seed gets the pursuit and random-turn teams and the measured conditions. The
//! units run on a pool of `--jobs` threads and are gathered by index, so the report and its
//! figures are the same bytes at any J.

use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};

use anyhow::{Context, Result};
use clap::Args;
use serde::Serialize;

use super::{ScenarioArgs, episode_bar};
use crate::config::{Config, DelayModel, HunterPolicyKind, ObservationKind, TargetPolicyKind};
use crate::core::world::{NullSink, Sim};
use crate::learn::dqn::{Model, initial_network};
use crate::learn::paper::plots::{Series, panel_svg};
use crate::learn::paper::{
    self, ConditionsSink, CurveSummary, ReferenceResult, SeedMetrics, UnitResult,
};
use crate::learn::train::{Trainer, training_config};
use crate::msg::{EpisodeEnd, TrainEpisode};
use crate::record::train::{Start, TrainPaths, train_to_files};

#[derive(Debug, Args)]
pub struct PaperArgs {
    #[command(flatten)]
    pub scenario: ScenarioArgs,
    /// Output directory: cells/<cell>-s<seed>.uwm and .train.mcap, report.md, report.json, the
    /// figures (fig3-*.svg) and paper.rrd.
    #[arg(long, value_name = "DIR", default_value = "out/paper")]
    pub out: PathBuf,
    /// Worker threads (default: every core). The numbers do not depend on it.
    #[arg(long)]
    pub jobs: Option<usize>,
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
    /// Reuse the runs already trained in --out (same config digest and program version:
    /// their curves are read back from their recordings) and train only the missing ones.
    #[arg(long)]
    pub reuse: bool,
    /// Print the results as JSON.
    #[arg(long)]
    pub json: bool,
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

/// Plot every k-th episode, k chosen so a curve has at most this many points.
const PLOT_POINTS: usize = 500;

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
    let sim = Sim::with_model(cfg, model.map(std::sync::Arc::new))?;
    Ok(super::eval::run_episodes(&sim, 1))
}

/// `cfg`'s evaluation config: the evaluation seed, `episodes` episodes, these hunters.
fn eval_config(cfg: &Config, episodes: u32, hunters: HunterPolicyKind) -> Config {
    let mut c = cfg.clone();
    c.run.seed = cfg.run.seed.wrapping_add(EVAL_SEED_OFFSET);
    c.run.episodes = episodes;
    c.policy.hunters = hunters;
    c
}

/// A run's curve: its summary and the plotted series (smoothed reward, cumulative kappa,
/// capture rate and, with a learning target, the target's reward).
struct Curve {
    summary: CurveSummary,
    reward: Vec<f64>,
    kappa: Vec<f64>,
    capture: Vec<f64>,
    target_reward: Option<Vec<f64>>,
}

fn curve(episodes: &[TrainEpisode], window: usize) -> Curve {
    let step = episodes.len().div_ceil(PLOT_POINTS).max(1);
    let pick = |v: Vec<f64>| -> Vec<f64> { v.into_iter().step_by(step).collect() };
    let reward = paper::smooth(
        &episodes.iter().map(|e| e.reward_total).collect::<Vec<_>>(),
        paper::SMOOTH_WINDOW,
    );
    let kappa = paper::smooth(
        &episodes
            .iter()
            .map(|e| e.kappa_a.unwrap_or(0.0))
            .collect::<Vec<_>>(),
        paper::SMOOTH_WINDOW,
    );
    let capture = paper::smooth(
        &episodes
            .iter()
            .map(|e| f64::from(u8::from(e.outcome == crate::msg::Outcome::Capture)))
            .collect::<Vec<_>>(),
        paper::SMOOTH_WINDOW,
    );
    let target_reward = episodes
        .iter()
        .map(|e| e.target.as_ref().map(|t| t.reward_total))
        .collect::<Option<Vec<f64>>>()
        .map(|v| pick(paper::smooth(&v, paper::SMOOTH_WINDOW)));
    Curve {
        summary: paper::summarize_curve(episodes, window),
        reward: pick(reward),
        kappa: pick(kappa),
        capture: pick(capture),
        target_reward,
    }
}

/// One unit of work.
enum Job {
    Run { cell: usize, seed: u64 },
    Reference { cell: usize, seed: u64 },
}

enum Done {
    Run(Box<UnitResult>, Curve),
    Reference(Box<ReferenceResult>),
}

/// A run trained before: its curve and model, if both are there and were made from this
/// config by this program version.
fn trained_before(cfg: &Config, paths: &TrainPaths) -> Result<Option<(Vec<TrainEpisode>, Model)>> {
    if !(paths.model.is_file() && paths.recording.is_file()) {
        return Ok(None);
    }
    let model = super::load_model(&paths.model)?;
    let f = std::fs::File::open(&paths.recording)
        .with_context(|| format!("cannot open {}", paths.recording.display()))?;
    let rec = crate::record::Recording::open(std::io::BufReader::new(f))
        .with_context(|| format!("cannot read {}", paths.recording.display()))?;
    if rec.run_start.config_digest != cfg.digest()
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
    if curve.len() != cfg.dqn.episodes as usize {
        return Ok(None);
    }
    Ok(Some((curve, model)))
}

/// Trains (or reuses) one cell with one seed, runs its never-learning twin and evaluates both
/// networks.
fn run_unit(
    cell: &Cell,
    seed: u64,
    dir: &Path,
    eval_n: u32,
    reuse: bool,
    bar: &indicatif::ProgressBar,
) -> Result<(UnitResult, Curve)> {
    let mut cfg = cell.cfg.clone();
    cfg.run.seed = seed;
    let paths = TrainPaths::beside(&dir.join(format!("{}-s{seed}.uwm", cell.name)));
    let before = if reuse {
        trained_before(&cfg, &paths)?
    } else {
        None
    };
    let (episodes, model) = match before {
        Some((episodes, model)) => {
            bar.inc(episodes.len() as u64);
            (episodes, model)
        }
        None => {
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
            (episodes, model)
        }
    };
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
    let c = curve(&episodes, window);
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
        Some(paper::team_eval(&run_team(
            &eval_config(&cfg, eval_n, HunterPolicyKind::Pursuit),
            Some(model.clone()),
        )?))
    } else {
        None
    };
    let eval = paper::team_eval(&run_team(
        &eval_config(&cfg, eval_n, HunterPolicyKind::Dqn),
        Some(model),
    )?);
    let u = paper::team_eval(&run_team(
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
        let sim = Sim::new(c);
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
        pursuit: paper::team_eval(&with.ends),
        random: paper::team_eval(&random),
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

pub fn run(mut args: PaperArgs) -> Result<()> {
    if let Some(e) = args.scenario.episodes.take() {
        args.scenario.set.push(format!("dqn.episodes={e}"));
    }
    if let Some(t) = &args.target {
        args.scenario.set.push(format!("policy.target={t}"));
    }
    if args.levels.is_empty() || args.levels.iter().any(|l| !(l.is_finite() && *l >= 0.0)) {
        anyhow::bail!("--levels: every level must be a finite number >= 0 (N)");
    }
    if args.eval_episodes == 0 {
        anyhow::bail!("--eval-episodes: must be >= 1");
    }
    let base = args.scenario.load()?;
    let seeds = parse_seeds(&args.seeds, base.run.seed)?;
    let grid = cells(&base, &args.levels, !args.no_baseline)?;
    // One reference set per condition: the first cell of each (delay, level).
    let conditions: Vec<usize> = (0..grid.len())
        .filter(|&i| {
            !grid[..i]
                .iter()
                .any(|c| c.delay == grid[i].delay && c.tau_max_n == grid[i].tau_max_n)
        })
        .collect();
    let mut jobs = Vec::new();
    for &seed in &seeds {
        for cell in 0..grid.len() {
            jobs.push(Job::Run { cell, seed });
        }
        for &cell in &conditions {
            jobs.push(Job::Reference { cell, seed });
        }
    }
    let threads = args
        .jobs
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()))
        .clamp(1, jobs.len());
    let episodes = base.dqn.episodes;
    let runs = grid.len() * seeds.len();
    let probe = measure_speed(&grid[0].cfg);
    // Per run: the training, its never-learning twin (acting only) and two greedy evaluations;
    // the reference sets are acting-only episodes too (pursuit twice, random once).
    let train_s = f64::from(episodes) * probe.slots_per_episode * LEARNED_EPISODE_FACTOR
        / probe.train_slots_per_s;
    let act_episodes = runs as f64 * f64::from(episodes + 2 * args.eval_episodes)
        + (conditions.len() * seeds.len()) as f64 * 3.0 * f64::from(args.eval_episodes);
    let core_h = (runs as f64 * train_s
        + act_episodes * probe.slots_per_episode / probe.act_slots_per_s)
        / 3600.0;
    eprintln!(
        "paper: {runs} trainings ({} cells x {} seeds) of {episodes} episodes, each with a \
         never-learning twin and greedy evaluations, plus {} reference sets; estimated {core_h:.2} \
         core-hours, about {:.2} h wall on {threads} threads (probe here: {:.0} slots/s training \
         with a full replay memory, {:.0} slots/s acting only, {:.0} slots per episode, and training \
         episodes taken {LEARNED_EPISODE_FACTOR}x longer as on the paper scenario; learned \
         policies change episode lengths, so read it as a rough figure)",
        grid.len(),
        seeds.len(),
        conditions.len() * seeds.len(),
        core_h / threads as f64,
        probe.train_slots_per_s,
        probe.act_slots_per_s,
        probe.slots_per_episode,
    );
    let dir = &args.out;
    let cells_dir = dir.join("cells");
    std::fs::create_dir_all(&cells_dir)
        .with_context(|| format!("cannot create output directory {}", cells_dir.display()))?;
    let total = 2 * runs as u64 * u64::from(episodes);
    let bar = episode_bar(total);
    bar.set_message(format!("{} units on {threads} threads", jobs.len()));
    let wall = std::time::Instant::now();
    let next = AtomicUsize::new(0);
    let results: Mutex<Vec<Option<Result<Done>>>> =
        Mutex::new((0..jobs.len()).map(|_| None).collect());
    std::thread::scope(|s| {
        for _ in 0..threads {
            s.spawn(|| {
                loop {
                    let i = next.fetch_add(1, Ordering::SeqCst);
                    let Some(job) = jobs.get(i) else { break };
                    let r = match *job {
                        Job::Run { cell, seed } => run_unit(
                            &grid[cell],
                            seed,
                            &cells_dir,
                            args.eval_episodes,
                            args.reuse,
                            &bar,
                        )
                        .map(|(u, c)| Done::Run(Box::new(u), c)),
                        Job::Reference { cell, seed } => {
                            run_reference(&grid[cell], seed, args.eval_episodes)
                                .map(|r| Done::Reference(Box::new(r)))
                                .with_context(|| {
                                    format!(
                                        "the reference teams of {} with seed {seed}",
                                        grid[cell].name
                                    )
                                })
                        }
                    };
                    results.lock().expect("no thread panics holding the lock")[i] = Some(r);
                }
            });
        }
    });
    bar.finish_and_clear();
    let wall_s = wall.elapsed().as_secs_f64();
    let mut units = Vec::new();
    let mut curves = Vec::new();
    let mut refs = Vec::new();
    for r in results.into_inner().expect("the workers are done") {
        match r.expect("every job ran")? {
            Done::Run(u, c) => {
                units.push(*u);
                curves.push(c);
            }
            Done::Reference(r) => refs.push(*r),
        }
    }
    let modified: Vec<SeedMetrics> = units
        .iter()
        .filter(|u| u.variant == "modified")
        .map(SeedMetrics::of)
        .collect();
    let claims = paper::judge(&modified);
    let rows = paper::rows(&units, &refs);
    let cond_rows = paper::condition_rows(&refs);
    let plots = write_plots(dir, &grid, &units, &curves)?;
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
         same at any --jobs.\n",
        base.digest(),
        seeds.len(),
        seeds
            .iter()
            .map(|s| s.to_string())
            .collect::<Vec<_>>()
            .join(", "),
        args.eval_episodes,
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
            join(&seeds),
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
            join(&seeds)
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
        eval_episodes: args.eval_episodes,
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
    if args.json {
        println!("{json}");
    } else {
        print!("{md}");
        println!(
            "\n{runs} trainings ({} cells x {} seeds), {episodes} episodes each, in {wall_s:.1} s \
             wall on {threads} threads; wrote {}{}",
            grid.len(),
            seeds.len(),
            dir.join("report.md").display(),
            rrd.map_or(String::new(), |p| format!(" and {}", p.display()))
        );
    }
    Ok(())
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
