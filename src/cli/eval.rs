//! `uwhunt eval`: N seeded episodes of a hunters-vs-target matchup and their statistics. The
//! episodes run in parallel (each derives from (seed, episode) alone); results are collected by
//! episode index, so they are identical at any thread count.

use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::Args;
use serde::Serialize;

use super::ScenarioArgs;
use crate::experiment::eval::{EvalStats, VsStats, run_episodes, stats};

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
    /// Write the matchup table instead: every hunter policy (pursuit, game, the game with
    /// game.safety = "cbf" at the default and at a 10 s horizon, random, the untrained DQN and
    /// --model's) against every target (flee, random, game), per scenario
    /// (the paper's and the presets in recordings/, or --config's alone) and delay model, as
    /// markdown (`docs/matchups.md` is this with the defaults). --episodes defaults to 200 and
    /// --seed to 1 in every scenario (a --config file's own run.seed is not used); --set
    /// applies to every scenario, and refuses the keys the table sets itself (run.seed,
    /// run.episodes, delay.model, policy.hunters, policy.target, game.safety).
    #[arg(long, value_name = "OUT.md", conflicts_with_all = ["hunters", "target", "output", "untrained", "vs"])]
    pub table: Option<PathBuf>,
}

/// What `eval --json` prints: the statistics and, with `--vs`, the reference's.
#[derive(Debug, Clone, PartialEq, Serialize)]
struct EvalOutput {
    #[serde(flatten)]
    stats: EvalStats,
    #[serde(skip_serializing_if = "Option::is_none")]
    vs: Option<VsStats>,
}

fn line(e: &EvalStats) -> String {
    let f = |x: Option<f64>| x.map_or("-".into(), |v| format!("{v:.1}"));
    let s = &e.outcomes;
    format!(
        "{} vs {} ({} delay), {} episodes: capture rate {:.3}, capture time mean {} median {} slots; \
         escape {}, collision {}, timeout {}; mean P_E {:.4}, mean belief age {:.3} s",
        e.hunters,
        e.target,
        e.delay_model,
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
    if let Some(out) = &args.table {
        return super::matchups::run(&args.scenario, out, args.threads, args.json);
    }
    let mut scenario = args.scenario;
    if let Some(t) = &args.target {
        scenario.set.push(format!("policy.target={t}"));
    }
    let reference = reference_world(&scenario, args.vs.as_deref())?;
    if let Some(h) = &args.hunters {
        scenario.set.push(format!("policy.hunters={h}"));
    }
    let sim = evaluated_world(&mut scenario, args.untrained)?;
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
    let vs = reference.map(|r| VsStats::of(&s, stats(&r, &run_episodes(&r, threads))));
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

/// The `--vs` reference: the same config, seed and episodes with other (scripted) hunters,
/// parsed before the evaluated hunters are set, so `--vs` overrides nothing but the hunters.
fn reference_world(
    scenario: &super::ScenarioArgs,
    vs: Option<&str>,
) -> Result<Option<crate::policies::World>> {
    Ok(match vs {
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
    })
}

/// The evaluated team: the configured one, or with `--untrained` the DQN hunters with the
/// initial network.
fn evaluated_world(
    scenario: &mut super::ScenarioArgs,
    untrained: bool,
) -> Result<crate::policies::World> {
    Ok(if untrained {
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
    })
}
