//! `uwhunt eval`: N seeded episodes of a hunters-vs-target matchup and their statistics. The
//! episodes run in parallel (each derives from (seed, episode) alone); results are collected by
//! episode index, so they are identical at any thread count.

use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::Args;
use serde::Serialize;

use super::ScenarioArgs;
use crate::core::world::NullSink;
use crate::msg::{EpisodeEnd, Outcome};
use crate::policies::World;

#[derive(Debug, Args)]
pub struct EvalArgs {
    /// Hunters' policy (same as --set policy.hunters=P): pursuit, game, dqn (with --model) or
    /// random.
    #[arg(long)]
    pub hunters: Option<String>,
    /// Target's policy (same as --set policy.target=Q): flee, random, game or dqn (the learning
    /// target of the --model file, trained with policy.target = "dqn").
    #[arg(long)]
    pub target: Option<String>,
    #[command(flatten)]
    pub scenario: ScenarioArgs,
    /// Worker threads (default: every core). Results do not depend on it.
    #[arg(long)]
    pub threads: Option<usize>,
    /// Also record the run to this MCAP file.
    #[arg(short = 'o', long = "output", value_name = "FILE")]
    pub output: Option<PathBuf>,
    /// DQN hunters with an untrained network (the `net-init` weights of the config's seed
    /// and `[dqn]` settings): the baseline a trained model is compared with. With --model and
    /// --target dqn, they face the model's trained target (the model's hunters are not used).
    #[arg(long)]
    pub untrained: bool,
    /// Also run these hunters (pursuit, game or random) against the same target on the same
    /// seed and episodes, and print them beside the first: the reference a model is read
    /// against. With --json the reference's statistics are under `vs`, with the ratio of the
    /// mean capture times.
    #[arg(long, value_name = "HUNTERS")]
    pub vs: Option<String>,
    /// Print the statistics as JSON.
    #[arg(long)]
    pub json: bool,
}

/// `eval --vs`: the reference run and how the evaluated team compares.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct VsStats {
    #[serde(flatten)]
    pub stats: EvalStats,
    /// Mean capture time of the evaluated hunters over the reference's (absent when either
    /// captured nothing).
    pub capture_time_ratio: Option<f64>,
    /// Capture rate of the evaluated hunters minus the reference's.
    pub capture_rate_difference: f64,
}

/// What `eval --json` prints: the statistics and, with `--vs`, the reference's.
#[derive(Debug, Clone, PartialEq, Serialize)]
struct EvalOutput {
    #[serde(flatten)]
    stats: EvalStats,
    #[serde(skip_serializing_if = "Option::is_none")]
    vs: Option<VsStats>,
}

/// The statistics `eval` reports.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct EvalStats {
    pub hunters: String,
    pub target: String,
    pub delay_model: String,
    pub episodes: u32,
    pub captures: u32,
    pub capture_rate: f64,
    pub mean_capture_slots: Option<f64>,
    pub median_capture_slots: Option<f64>,
    pub escapes: u32,
    pub collisions: u32,
    pub timeouts: u32,
    pub mean_payoff_system: f64,
    pub mean_belief_age_s: f64,
}

/// Runs every episode of `sim` on `threads` threads; the ends come back in episode order.
pub fn run_episodes(sim: &World, threads: usize) -> Vec<EpisodeEnd> {
    let n = sim.cfg.run.episodes as usize;
    let threads = threads.clamp(1, n.max(1));
    let mut ends: Vec<Option<EpisodeEnd>> = vec![None; n];
    std::thread::scope(|s| {
        let chunks: Vec<_> = ends.chunks_mut(n.div_ceil(threads)).enumerate().collect();
        let size = n.div_ceil(threads);
        for (k, chunk) in chunks {
            s.spawn(move || {
                for (j, slot) in chunk.iter_mut().enumerate() {
                    let e = (k * size + j) as u32;
                    let summary = sim
                        .run_episode(e, 0, &mut NullSink)
                        .expect("NullSink never fails");
                    *slot = Some(summary.end);
                }
            });
        }
    });
    ends.into_iter()
        .map(|e| e.expect("every episode ran"))
        .collect()
}

/// Statistics over episode ends (in episode order).
pub fn stats(sim: &World, ends: &[EpisodeEnd]) -> EvalStats {
    let mut capture_slots: Vec<f64> = ends
        .iter()
        .filter(|e| e.outcome == Outcome::Capture)
        .map(|e| f64::from(e.slots))
        .collect();
    let count = |o: Outcome| ends.iter().filter(|e| e.outcome == o).count() as u32;
    let n = ends.len().max(1) as f64;
    let captures = capture_slots.len() as u32;
    let mean = (!capture_slots.is_empty())
        .then(|| capture_slots.iter().sum::<f64>() / capture_slots.len() as f64);
    capture_slots.sort_by(f64::total_cmp);
    let median = (!capture_slots.is_empty()).then(|| {
        let k = capture_slots.len();
        if k % 2 == 1 {
            capture_slots[k / 2]
        } else {
            0.5 * (capture_slots[k / 2 - 1] + capture_slots[k / 2])
        }
    });
    let cfg = &sim.cfg;
    EvalStats {
        hunters: format!("{:?}", cfg.policy.hunters).to_lowercase(),
        target: format!("{:?}", cfg.policy.target).to_lowercase(),
        delay_model: format!("{:?}", cfg.delay.model).to_lowercase(),
        episodes: ends.len() as u32,
        captures,
        capture_rate: f64::from(captures) / n,
        mean_capture_slots: mean,
        median_capture_slots: median,
        escapes: count(Outcome::Escape),
        collisions: count(Outcome::Collision),
        timeouts: count(Outcome::Timeout),
        mean_payoff_system: ends.iter().map(|e| e.payoff_system).sum::<f64>() / n,
        mean_belief_age_s: ends.iter().map(|e| e.mean_belief_age_s).sum::<f64>() / n,
    }
}

fn line(s: &EvalStats) -> String {
    let f = |x: Option<f64>| x.map_or("-".into(), |v| format!("{v:.1}"));
    format!(
        "{} vs {} ({} delay), {} episodes: capture rate {:.3}, capture time mean {} median {} slots; \
         escape {}, collision {}, timeout {}; mean P_E {:.4}, mean belief age {:.3} s",
        s.hunters,
        s.target,
        s.delay_model,
        s.episodes,
        s.capture_rate,
        f(s.mean_capture_slots),
        f(s.median_capture_slots),
        s.escapes,
        s.collisions,
        s.timeouts,
        s.mean_payoff_system,
        s.mean_belief_age_s
    )
}

pub fn run(args: EvalArgs) -> Result<()> {
    let mut scenario = args.scenario;
    if let Some(t) = &args.target {
        scenario.set.push(format!("policy.target={t}"));
    }
    // The reference: the same config, seed and episodes with other hunters (parsed before the
    // evaluated hunters are set, so `--vs` overrides nothing but the hunters).
    let reference = match &args.vs {
        Some(h) => {
            let mut r = scenario.clone();
            r.set.push(format!("policy.hunters={h}"));
            let cfg = r.load()?;
            if cfg.policy.hunters == crate::config::HunterPolicyKind::Dqn {
                anyhow::bail!(
                    "--vs {h}: the reference must be a scripted team (pursuit, game or random)"
                );
            }
            // A learning target (policy.target = "dqn") is the model's in both runs, so the
            // reference keeps the model for its target network; otherwise it needs none.
            if cfg.policy.target != crate::config::TargetPolicyKind::Dqn {
                r.model = None;
            }
            Some(r.load_sim()?)
        }
        None => None,
    };
    if let Some(h) = &args.hunters {
        scenario.set.push(format!("policy.hunters={h}"));
    }
    let sim = if args.untrained {
        scenario.set.insert(0, "policy.hunters=dqn".into());
        let cfg = scenario.load()?;
        let net = crate::learn::dqn::initial_network(&cfg);
        // Against a learning target (policy.target = "dqn"), the untrained hunters face the
        // --model file's trained target, as its trained hunters do.
        let target_net = match &scenario.model {
            Some(p) => super::load_model(p)?.target_net,
            None => None,
        };
        let model =
            crate::learn::dqn::Model::from_training_with_target(&cfg, &net, target_net.as_ref(), 0);
        crate::policies::World::new(&cfg, Some(std::sync::Arc::new(model)))?
    } else {
        scenario.load_sim()?
    };
    let threads = args
        .threads
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    let ends = match &args.output {
        // A recording is one ordered stream: the episodes run in turn.
        Some(path) => {
            let mut ends = Vec::new();
            crate::record::record_sim_to_path(&sim, path, false, |e| ends.push(e.clone()))
                .with_context(|| format!("cannot record to {}", path.display()))?;
            ends
        }
        None => run_episodes(&sim, threads),
    };
    let s = stats(&sim, &ends);
    let vs = reference.map(|r| {
        let v = stats(&r, &run_episodes(&r, threads));
        VsStats {
            capture_time_ratio: match (s.mean_capture_slots, v.mean_capture_slots) {
                (Some(a), Some(b)) if b > 0.0 => Some(a / b),
                _ => None,
            },
            capture_rate_difference: s.capture_rate - v.capture_rate,
            stats: v,
        }
    });
    if args.json {
        let out = EvalOutput { stats: s, vs };
        outln!(
            "{}",
            serde_json::to_string_pretty(&out).context("cannot encode")?
        )?;
    } else {
        outln!("{}", line(&s))?;
        if let Some(v) = &vs {
            outln!("{}", line(&v.stats))?;
            outln!(
                "{} against {} on the same seed and episodes: capture rate {:+.3}, capture time {}",
                s.hunters,
                v.stats.hunters,
                v.capture_rate_difference,
                v.capture_time_ratio
                    .map_or("- (no captures on one side)".into(), |r| format!("{r:.2}x"))
            )?;
        }
    }
    Ok(())
}
