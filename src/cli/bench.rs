//! `uwhunt bench`: decision slots per second on the paper scenario (acoustic delay, pursuit vs
//! flee, default config), without recording and with recording into memory. The wall clock is
//! read here, in the shell, and never reaches a recording.

use std::io::Cursor;
use std::time::Instant;

use anyhow::{Context, Result};
use clap::Args;

use super::ScenarioArgs;
use crate::core::world::{NullSink, Sim};
use crate::record::McapSink;

#[derive(Debug, Args)]
pub struct BenchArgs {
    #[command(flatten)]
    pub scenario: ScenarioArgs,
    /// Pairs of (bare, recorded) runs; the medians are reported.
    #[arg(long, default_value_t = 9)]
    pub repeat: u32,
    /// Print the figures as JSON.
    #[arg(long)]
    pub json: bool,
}

/// Wall time of one call of `f`, in seconds.
fn timed(f: impl FnOnce() -> Result<()>) -> Result<f64> {
    let t = Instant::now();
    f()?;
    Ok(t.elapsed().as_secs_f64())
}

/// The median of a non-empty list.
fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

pub fn run(args: BenchArgs) -> Result<()> {
    let mut scenario = args.scenario;
    if scenario.episodes.is_none() {
        scenario.episodes = Some(50);
    }
    let cfg = scenario.load()?;
    let sim = Sim::new(&cfg);
    // A warm-up run, which also counts the slots.
    let slots = sim
        .run(&mut NullSink, |_| {})
        .expect("NullSink never fails")
        .total_slots;
    // Bare and recorded runs alternate, and each pair gives one overhead ratio, so slow spells
    // of a shared machine hit both sides of a pair; the medians are reported.
    let (mut bare_s, mut rec_s, mut ratios) = (Vec::new(), Vec::new(), Vec::new());
    let mut bytes = 0usize;
    for _ in 0..args.repeat.max(1) {
        let bare = timed(|| {
            sim.run(&mut NullSink, |_| {})
                .expect("NullSink never fails");
            Ok(())
        })?;
        let recorded = timed(|| {
            let mut sink = McapSink::new(Cursor::new(Vec::new()), &cfg, false)?;
            sim.run(&mut sink, |_| {})?;
            bytes = sink.finish()?.into_inner().len();
            Ok(())
        })
        .context("recording into memory failed")?;
        bare_s.push(bare);
        rec_s.push(recorded);
        ratios.push(recorded / bare - 1.0);
    }
    let bare = median(bare_s);
    let recorded = median(rec_s);
    let overhead = median(ratios);
    // Replay: re-simulate a recording from memory and compare every message.
    let file = crate::record::record_run_to_vec(&cfg, false, |_| {})
        .context("recording failed")?
        .0;
    let mut replay_s = Vec::new();
    for _ in 0..args.repeat.max(1) {
        replay_s.push(timed(|| {
            let rec = crate::record::Recording::open(&file[..])?;
            crate::record::replay::replay(rec, None, |_| {})?;
            Ok(())
        })?);
    }
    let replay_rate = slots as f64 / median(replay_s);
    // The game: one Riccati solve (M = 3, H = 30 s, the default spawn's weights) and whole
    // slots with game policies on both sides, against the same scenario's pursuit vs flee.
    use crate::game::{GameWeights, solve_exact, solve_rk4};
    let w = GameWeights {
        r: vec![0.7206; 3],
        r_t: cfg.game.w_t * 0.00204,
        w_f: cfg.game.w_f,
    };
    let n_exact = 20_000u32;
    let exact_s = timed(|| {
        for _ in 0..n_exact {
            std::hint::black_box(solve_exact(
                std::hint::black_box(&w),
                cfg.game.horizon_s,
                0.9,
            ));
        }
        Ok(())
    })? / f64::from(n_exact);
    let n_rk4 = 20u32;
    let rk4_s = timed(|| {
        for _ in 0..n_rk4 {
            std::hint::black_box(solve_rk4(
                &w,
                cfg.game.horizon_s,
                cfg.game.rk4_step_s,
                cfg.game.blowup,
            ));
        }
        Ok(())
    })? / f64::from(n_rk4);
    let mut game_cfg = cfg.clone();
    game_cfg.policy.hunters = crate::config::HunterPolicyKind::Game;
    game_cfg.policy.target = crate::config::TargetPolicyKind::Game;
    let game_sim = Sim::new(&game_cfg);
    let game_slots = game_sim
        .run(&mut NullSink, |_| {})
        .expect("NullSink never fails")
        .total_slots;
    let mut game_s = Vec::new();
    for _ in 0..args.repeat.max(1) {
        game_s.push(timed(|| {
            game_sim
                .run(&mut NullSink, |_| {})
                .expect("NullSink never fails");
            Ok(())
        })?);
    }
    let game_rate = game_slots as f64 / median(game_s);
    // One DQN gradient step (SPEC 10): 30 -> 64 -> 64 -> 15, batch 128, f32, MSE, Adam.
    let mut rng = crate::core::rng::Stream::new(0, crate::core::rng::RUN_SCOPE, "net-init");
    let mut fixture = crate::learn::nn::StepFixture::new(&mut rng);
    let n_steps = 200u32;
    let step_s = timed(|| {
        for _ in 0..n_steps {
            fixture.step(crate::learn::nn::Loss::Mse);
        }
        Ok(())
    })? / f64::from(n_steps);
    // DQN training (SPEC 10 defaults, the paper scenario): slots per second with one gradient
    // step per slot, over `train_episodes` episodes from scratch (the first batch-worth of
    // slots has no step; it is a small share).
    let train_episodes = 30u32;
    let mut train_cfg = cfg.clone();
    train_cfg.dqn.episodes = train_episodes;
    let train_cfg = crate::learn::train::training_config(&train_cfg);
    let mut train_slots = 0u64;
    let mut train_steps = 0u64;
    let train_s = timed(|| {
        let mut t = crate::learn::train::Trainer::new(&train_cfg);
        while !t.finished() {
            let e = t
                .train_episode(&mut NullSink, false)
                .expect("NullSink never fails");
            train_slots += u64::from(e.slots);
            train_steps += u64::from(e.gradient_steps);
        }
        Ok(())
    })?;
    let train_rate = train_slots as f64 / train_s;
    let bare_rate = slots as f64 / bare;
    let rec_rate = slots as f64 / recorded;
    if args.json {
        let v = serde_json::json!({
            "episodes": cfg.run.episodes,
            "slots": slots,
            "slots_per_s_no_recording": bare_rate,
            "slots_per_s_recording": rec_rate,
            "recording_overhead": overhead,
            "slots_per_s_replay": replay_rate,
            "riccati_exact_solve_s": exact_s,
            "riccati_rk4_solve_s": rk4_s,
            "slots_per_s_game_vs_game": game_rate,
            "game_cost_vs_pursuit": bare_rate / game_rate,
            "nn_gradient_step_s": step_s,
            "nn_gradient_steps_per_s": 1.0 / step_s,
            "train_slots_per_s": train_rate,
            "train_gradient_steps": train_steps,
            "train_slots": train_slots,
            "recording_bytes": bytes,
            "delay_model": format!("{:?}", cfg.delay.model).to_lowercase(),
        });
        println!(
            "{}",
            serde_json::to_string_pretty(&v).context("cannot encode")?
        );
    } else {
        println!(
            "{} episodes, {slots} decision slots (medians of {} alternating runs)",
            cfg.run.episodes, args.repeat
        );
        println!("without recording: {bare_rate:>12.0} slots/s");
        println!("with recording:    {rec_rate:>12.0} slots/s ({bytes} bytes)");
        println!("recording costs {:.1} %", overhead * 100.0);
        println!("replay verifies: {replay_rate:>12.0} slots/s");
        println!(
            "Riccati solve (M = 3, H = {} s): exact {:.2} us, RK4 step {} s {:.2} ms",
            cfg.game.horizon_s,
            exact_s * 1e6,
            cfg.game.rk4_step_s,
            rk4_s * 1e3
        );
        println!(
            "game vs game:      {game_rate:>12.0} slots/s ({:.2}x the cost of pursuit vs flee per slot)",
            bare_rate / game_rate
        );
        println!(
            "DQN gradient step (30-64-64-15, batch 128, f32): {:.3} ms ({:.0} steps/s)",
            step_s * 1e3,
            1.0 / step_s
        );
        println!(
            "DQN training (25-64-64-15, batch 128, one step per slot): {train_rate:>8.0} slots/s ({train_slots} slots, {train_steps} gradient steps, {train_episodes} episodes)"
        );
    }
    Ok(())
}
