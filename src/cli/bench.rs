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
    // One DQN gradient step (SPEC 10): 30 -> 64 -> 64 -> 15, batch 128, f32, MSE, Adam, on the
    // active instruction set (medians of `repeat` batches of steps), then once on every path
    // the CPU has, to show what each costs (they compute the same bits).
    use crate::learn::nn::isa::{self, Isa};
    use crate::learn::nn::{Loss, StepFixture};
    let active = isa::active();
    let step_time = |n_steps: u32, repeat: u32| -> Result<f64> {
        let mut rng = crate::core::rng::Stream::new(0, crate::core::rng::RUN_SCOPE, "net-init");
        let mut fixture = StepFixture::new(&mut rng);
        fixture.step(Loss::Mse);
        let mut v = Vec::new();
        for _ in 0..repeat.max(1) {
            v.push(
                timed(|| {
                    for _ in 0..n_steps {
                        fixture.step(Loss::Mse);
                    }
                    Ok(())
                })? / f64::from(n_steps),
            );
        }
        Ok(median(v))
    };
    let step_s = step_time(200, args.repeat)?;
    let macs = StepFixture::macs_per_step();
    let mut per_path = Vec::new();
    for p in Isa::available() {
        let n = match p {
            Isa::Scalar => 10,
            Isa::Sse2 => 40,
            _ => 200,
        };
        per_path.push((p, isa::with(p, || step_time(n, 3))??));
    }
    // Acting: one forward pass of a single observation (25-64-64-15).
    let act_s = {
        let mut rng = crate::core::rng::Stream::new(0, crate::core::rng::RUN_SCOPE, "net-init");
        let net = crate::learn::nn::Mlp::<f32>::new(&[25, 64, 64, 15], |f| {
            rng.uniform(-1.0, 1.0) as f32 / (f as f32).sqrt()
        });
        let x: Vec<f32> = (0..25).map(|i| i as f32 / 25.0).collect();
        let mut trace = crate::learn::nn::Trace::default();
        let n = 20_000u32;
        timed(|| {
            for _ in 0..n {
                net.forward_into(std::hint::black_box(&x), 1, &mut trace);
            }
            Ok(())
        })? / f64::from(n)
    };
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
            "nn_isa": active.name(),
            "nn_isa_forced": std::env::var(super::ISA_ENV).ok(),
            "nn_isa_available": Isa::available().iter().map(|p| p.name()).collect::<Vec<_>>(),
            "nn_gradient_step_s": step_s,
            "nn_gradient_steps_per_s": 1.0 / step_s,
            "nn_gradient_step_macs": macs,
            "nn_gradient_step_gmacs_per_s": macs as f64 / step_s / 1e9,
            "nn_gradient_step_s_by_isa": per_path.iter().map(|(p, t)| (p.name().to_string(), serde_json::json!(t))).collect::<serde_json::Map<_, _>>(),
            "nn_act_forward_s": act_s,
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
        let forced = std::env::var(super::ISA_ENV)
            .map(|v| format!("{}={v}", super::ISA_ENV))
            .unwrap_or_else(|_| "auto".into());
        let avail: Vec<&str> = Isa::available().iter().map(|p| p.name()).collect();
        println!(
            "network kernels: {active} ({forced}; this CPU runs {})",
            avail.join(", ")
        );
        println!(
            "DQN gradient step (30-64-64-15, batch 128, f32): {:.3} ms ({:.0} steps/s, {:.2} Mmac, {:.1} Gmac/s)",
            step_s * 1e3,
            1.0 / step_s,
            macs as f64 / 1e6,
            macs as f64 / step_s / 1e9
        );
        let by: Vec<String> = per_path
            .iter()
            .map(|(p, t)| format!("{p} {:.3} ms", t * 1e3))
            .collect();
        println!(
            "  the same step on every path (same bits): {}",
            by.join(", ")
        );
        println!(
            "acting (one 25-64-64-15 forward pass): {:.2} us",
            act_s * 1e6
        );
        println!(
            "DQN training (25-64-64-15, batch 128, one step per slot): {train_rate:>8.0} slots/s ({train_slots} slots, {train_steps} gradient steps, {train_episodes} episodes)"
        );
    }
    Ok(())
}
