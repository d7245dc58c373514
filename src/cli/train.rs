//! `uwhunt train`: the modified DQN (SPEC 10) trained on a scenario, to a model file, a
//! training recording and checkpoints.

use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::Args;

use super::{ScenarioArgs, episode_bar};
use crate::learn::train::training_config;
use crate::msg::{Outcome, TrainEpisode};
use crate::record::train::{CheckpointBody, Start, TrainPaths, train_to_files};

#[derive(Debug, Args)]
pub struct TrainArgs {
    #[command(flatten)]
    pub scenario: ScenarioArgs,
    /// The model file to write; the recording and checkpoints go beside it
    /// (`<stem>.train.mcap`, `<stem>.ckpt/`).
    #[arg(short = 'o', long = "output", value_name = "MODEL")]
    pub output: PathBuf,
    /// The training recording (default: `<stem>.train.mcap` beside the model).
    #[arg(long, value_name = "FILE")]
    pub recording: Option<PathBuf>,
    /// Record every slot of every episode (default: of every `dqn.record_every`-th).
    #[arg(long)]
    pub record_slots: bool,
    /// A checkpoint every N episodes (same as --set dqn.checkpoint_every=N; 0: none).
    #[arg(long, value_name = "N")]
    pub checkpoint_every: Option<u32>,
    /// Go on from a checkpoint (its config is used; scenario options are refused).
    #[arg(long, value_name = "CKPT")]
    pub resume: Option<PathBuf>,
    /// Print the summary as JSON.
    #[arg(long)]
    pub json: bool,
}

/// A progress line: capture rate over the last 100 episodes and the cumulative kappa.
pub struct Progress {
    recent: std::collections::VecDeque<bool>,
}

impl Progress {
    pub fn new() -> Progress {
        Progress {
            recent: std::collections::VecDeque::new(),
        }
    }

    pub fn message(&mut self, m: &TrainEpisode) -> String {
        self.recent.push_back(m.outcome == Outcome::Capture);
        if self.recent.len() > 100 {
            self.recent.pop_front();
        }
        let rate = self.recent.iter().filter(|&&c| c).count() as f64 / self.recent.len() as f64;
        let kappa = m.kappa_a.map_or("-".into(), |k| format!("{k:.3}"));
        format!(
            "episode {} capture rate (last 100) {rate:.2} kappa {kappa}",
            m.episode
        )
    }
}

impl Default for Progress {
    fn default() -> Self {
        Progress::new()
    }
}

pub fn run(mut args: TrainArgs) -> Result<()> {
    let mut paths = TrainPaths::beside(&args.output);
    if let Some(r) = &args.recording {
        paths.recording = r.clone();
    }
    let start = start(&mut args)?;
    let total = match &start {
        Start::Fresh { cfg, .. } => cfg.dqn.episodes,
        Start::Resume(b) => b.config()?.dqn.episodes,
    };
    let bar = episode_bar(u64::from(total));
    if let Start::Resume(b) = &start {
        bar.set_position(u64::from(b.state.next_episode));
    }
    let mut progress = Progress::new();
    let wall = std::time::Instant::now();
    let (summary, _model) = train_to_files(start, &paths, |m| {
        bar.inc(1);
        bar.set_message(progress.message(m));
    })
    .with_context(|| format!("cannot train to {}", paths.model.display()))?;
    bar.finish_and_clear();
    let wall_s = wall.elapsed().as_secs_f64();
    print_summary(&summary, &paths, wall_s, args.json)
}

/// Where the training starts: the checkpoint of `--resume` (whose config it keeps: the
/// flags that would change it are refused), or a fresh run of the config and flags.
fn start(args: &mut TrainArgs) -> Result<Start> {
    Ok(match &args.resume {
        Some(ckpt) => {
            let s = &args.scenario;
            if s.config.is_some() || !s.set.is_empty() || s.seed.is_some() || s.episodes.is_some() {
                anyhow::bail!(
                    "--resume goes on with the checkpoint's own config: leave out --config, --set, --seed and --episodes"
                );
            }
            if args.record_slots || args.checkpoint_every.is_some() {
                anyhow::bail!(
                    "--resume keeps the checkpointed run's --record-slots and checkpoint interval"
                );
            }
            let bytes = std::fs::read(ckpt)
                .with_context(|| format!("cannot read checkpoint {}", ckpt.display()))?;
            Start::Resume(Box::new(CheckpointBody::from_bytes(&bytes, ckpt)?))
        }
        None => {
            // In `train`, --episodes counts training episodes.
            if let Some(e) = args.scenario.episodes.take() {
                args.scenario.set.push(format!("dqn.episodes={e}"));
            }
            if let Some(k) = args.checkpoint_every {
                args.scenario.set.push(format!("dqn.checkpoint_every={k}"));
            }
            let cfg = training_config(&args.scenario.load()?);
            Start::Fresh {
                cfg,
                record_all_slots: args.record_slots,
            }
        }
    })
}

/// Prints the training summary: `--json`, or three lines of text.
fn print_summary(
    summary: &crate::record::train::TrainSummary,
    paths: &TrainPaths,
    wall_s: f64,
    json: bool,
) -> Result<()> {
    if json {
        let mut v = serde_json::to_value(summary).context("cannot encode the summary")?;
        v["model"] = paths.model.display().to_string().into();
        v["recording"] = paths.recording.display().to_string().into();
        v["wall_s"] = wall_s.into();
        outln!(
            "{}",
            serde_json::to_string_pretty(&v).context("cannot encode the summary")?
        )?;
    } else {
        let r = &summary.run;
        outln!(
            "trained {} episodes{}: capture {}, escape {}, collision {}, timeout {} ({} slots, {:.1} s wall, {:.0} slots/s)",
            summary.episodes,
            summary
                .resumed_from
                .map_or(String::new(), |e| format!(" (resumed at episode {e})")),
            r.captures,
            r.escapes,
            r.collisions,
            r.timeouts,
            r.total_slots,
            wall_s,
            r.total_slots as f64 / wall_s.max(1e-9)
        )?;
        let f = |x: Option<f64>| x.map_or("-".into(), |v| format!("{v:.4}"));
        outln!(
            "last episode {}: kappa (tau-a) {} cumulative, {} windowed; learning steps {}",
            summary.last.episode,
            f(summary.last.kappa_a),
            f(summary.last.kappa_window_a),
            summary.last.learn_steps
        )?;
        if let Some(v) = &summary.last.validation {
            outln!(
                "model selection: the network after episode {} (score {:.3} on {} validation episodes; the last network's {:.3})",
                v.best_episode,
                v.best_score,
                v.episodes,
                v.score
            )?;
        }
        outln!(
            "wrote {} (hash {}), {}{}",
            paths.model.display(),
            summary.model_hash,
            paths.recording.display(),
            if summary.checkpoints_written > 0 {
                format!(
                    ", {} checkpoints in {}",
                    summary.checkpoints_written,
                    paths.checkpoints.display()
                )
            } else {
                String::new()
            }
        )?;
    }
    Ok(())
}
