//! `uwhunt bench`: decision slots per second on the paper scenario (acoustic delay, pursuit vs
//! flee, default config), without recording and with recording into memory. The wall clock is
//! read here, in the shell, and never reaches a recording.

use std::io::Cursor;
use std::time::Instant;

use anyhow::{Context, Result};
use clap::Args;

use super::ScenarioArgs;
use crate::core::world::NullSink;
use crate::record::McapSink;

mod export;
mod nn;

use export::{ExportFigures, export_figures};
use nn::nn_figures;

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
    /// Only the network's figures (gradient step on every path, acting, DQN training).
    #[arg(long)]
    pub nn: bool,
    /// Only the simulator's slots per second without recording (`repeat` runs, the median):
    /// seconds instead of the whole bench, for a peer measured beside it (tools/bench_python.py
    /// --vector pairs each vector case with one of these).
    #[arg(long, conflicts_with = "nn")]
    pub bare: bool,
}

/// Wall time of one call of `f`, in seconds.
fn timed(f: impl FnOnce() -> Result<()>) -> Result<f64> {
    let t = Instant::now();
    f()?;
    Ok(t.elapsed().as_secs_f64())
}

/// `v`, pretty-printed on stdout.
fn print_json(v: &serde_json::Value) -> Result<()> {
    outln!(
        "{}",
        serde_json::to_string_pretty(v).context("cannot encode")?
    )?;
    Ok(())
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
    let repeat = args.repeat.max(1);
    if args.bare {
        return bare_only(&cfg, repeat, args.json);
    }
    let sim = if args.nn {
        None
    } else {
        Some(sim_figures(&cfg, repeat)?)
    };
    let nn = nn_figures(&cfg, repeat)?;
    if args.json {
        let mut v = serde_json::json!({});
        if let Some(s) = &sim {
            v = s.json();
        }
        if let (Some(o), serde_json::Value::Object(n)) = (v.as_object_mut(), nn.json()) {
            o.extend(n);
        }
        print_json(&v)?;
    } else {
        if let Some(s) = &sim {
            s.print(&cfg, repeat)?;
        }
        nn.print()?;
    }
    Ok(())
}

/// The config's world with scripted teams only (a dqn team needs a model, which bench does not
/// take), after a warm-up run, which also counts the slots.
fn warmed_world(cfg: &crate::config::Config) -> Result<(crate::policies::World, u64)> {
    let sim =
        crate::policies::World::new(cfg, None).context("uwhunt bench runs scripted policies")?;
    let slots = bare_run(&sim).total_slots;
    Ok((sim, slots))
}

/// One run of every episode without recording.
fn bare_run(sim: &crate::policies::World) -> crate::msg::RunEnd {
    sim.run(&mut NullSink, |_| {})
        .expect("NullSink never fails")
}

/// `--bare`: a warm-up run, then `repeat` timed runs without recording; the median's slots/s.
fn bare_only(cfg: &crate::config::Config, repeat: u32, json: bool) -> Result<()> {
    let (sim, slots) = warmed_world(cfg)?;
    let mut bare_s = Vec::new();
    for _ in 0..repeat {
        bare_s.push(timed(|| {
            bare_run(&sim);
            Ok(())
        })?);
    }
    let rate = slots as f64 / median(bare_s);
    if json {
        let v = serde_json::json!({
            "episodes": cfg.run.episodes,
            "slots": slots,
            "slots_per_s_no_recording": rate,
            "vehicle_lanes": crate::core::lanes::Path::best().name(),
        });
        print_json(&v)?;
    } else {
        outln!(
            "{} episodes, {slots} decision slots (median of {repeat} runs)",
            cfg.run.episodes
        )?;
        outln!("without recording: {rate:>12.0} slots/s")?;
    }
    Ok(())
}

/// The simulation's figures: slots per second bare, recorded, replayed; the game.
struct SimFigures {
    episodes: u32,
    slots: u64,
    bare_rate: f64,
    rec_rate: f64,
    overhead: f64,
    /// The overhead while the run goes (up to its last message), without closing the file.
    running_overhead: f64,
    /// Seconds from the last message to the finished file: the writer catching up on what
    /// it was handed (up to 8 batches of 256 KiB wait in the pipe), its last chunk (up to
    /// 1 MiB to compress) and the summary; a cost per file that a longer run spreads thinner.
    close_s: f64,
    bytes: usize,
    replay_rate: f64,
    exact_s: f64,
    rk4_s: f64,
    game_rate: f64,
    delay_model: String,
    exports: Vec<ExportFigures>,
}

fn sim_figures(cfg: &crate::config::Config, repeat: u32) -> Result<SimFigures> {
    let (sim, slots) = warmed_world(cfg)?;
    // Bare and recorded runs alternate, and each pair gives one overhead ratio, so slow spells
    // of a shared machine hit both sides of a pair; the medians are reported.
    let (mut bare_s, mut rec_s, mut ratios) = (Vec::new(), Vec::new(), Vec::new());
    let (mut running, mut close_s) = (Vec::new(), Vec::new());
    let mut bytes = 0usize;
    for _ in 0..repeat {
        let bare = timed(|| {
            bare_run(&sim);
            Ok(())
        })?;
        let mut close = 0.0;
        let recorded = timed(|| {
            let mut sink = McapSink::new(Cursor::new(Vec::new()), cfg, false)?;
            sim.run(&mut sink, |_| {})?;
            close = timed(|| {
                bytes = sink.finish()?.into_inner().len();
                Ok(())
            })?;
            Ok(())
        })
        .context("recording into memory failed")?;
        bare_s.push(bare);
        rec_s.push(recorded);
        ratios.push(recorded / bare - 1.0);
        running.push((recorded - close) / bare - 1.0);
        close_s.push(close);
    }
    let bare = median(bare_s);
    let recorded = median(rec_s);
    let overhead = median(ratios);
    let running_overhead = median(running);
    let close_s = median(close_s);
    let replay_rate = replay_rate(cfg, slots, repeat)?;
    let (exact_s, rk4_s, game_rate) = game_figures(cfg, repeat)?;
    let exports = export_figures(cfg, slots, repeat)?;
    Ok(SimFigures {
        episodes: cfg.run.episodes,
        slots,
        bare_rate: slots as f64 / bare,
        rec_rate: slots as f64 / recorded,
        overhead,
        running_overhead,
        close_s,
        bytes,
        replay_rate,
        exact_s,
        rk4_s,
        game_rate,
        delay_model: format!("{:?}", cfg.delay.model).to_lowercase(),
        exports,
    })
}

/// Slots per second of a replay: a recording of `cfg` re-simulated from memory, every message
/// compared.
fn replay_rate(cfg: &crate::config::Config, slots: u64, repeat: u32) -> Result<f64> {
    let file = crate::record::record_run_to_vec(cfg, false, |_| {})
        .context("recording failed")?
        .0;
    let mut replay_s = Vec::new();
    for _ in 0..repeat {
        replay_s.push(timed(|| {
            let rec = crate::record::Recording::open(&file[..])?;
            crate::record::replay::replay(rec, None, |_| {})?;
            Ok(())
        })?);
    }
    Ok(slots as f64 / median(replay_s))
}

/// The game: one Riccati solve in closed form and by RK4 (seconds each), and slots per second
/// with game policies on both sides.
fn game_figures(cfg: &crate::config::Config, repeat: u32) -> Result<(f64, f64, f64)> {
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
    let game_sim = crate::policies::World::new(&game_cfg, None)?;
    let game_slots = game_sim
        .run(&mut NullSink, |_| {})
        .expect("NullSink never fails")
        .total_slots;
    let mut game_s = Vec::new();
    for _ in 0..repeat {
        game_s.push(timed(|| {
            game_sim
                .run(&mut NullSink, |_| {})
                .expect("NullSink never fails");
            Ok(())
        })?);
    }
    Ok((exact_s, rk4_s, game_slots as f64 / median(game_s)))
}

impl SimFigures {
    fn json(&self) -> serde_json::Value {
        serde_json::json!({
            "episodes": self.episodes,
            "slots": self.slots,
            "slots_per_s_no_recording": self.bare_rate,
            "slots_per_s_recording": self.rec_rate,
            "recording_overhead": self.overhead,
            "recording_overhead_running": self.running_overhead,
            "recording_close_s": self.close_s,
            "slots_per_s_replay": self.replay_rate,
            "riccati_exact_solve_s": self.exact_s,
            "riccati_rk4_solve_s": self.rk4_s,
            "slots_per_s_game_vs_game": self.game_rate,
            "game_cost_vs_pursuit": self.bare_rate / self.game_rate,
            "recording_bytes": self.bytes,
            "delay_model": self.delay_model,
            "vehicle_lanes": crate::core::lanes::Path::best().name(),
            "export": self.exports.iter().map(|e| (e.format.to_string(), e.json())).collect::<serde_json::Map<_, _>>(),
        })
    }

    fn print(&self, cfg: &crate::config::Config, repeat: u32) -> Result<()> {
        outln!(
            "{} episodes, {} decision slots (medians of {repeat} alternating runs)",
            self.episodes,
            self.slots
        )?;
        outln!("without recording: {:>12.0} slots/s", self.bare_rate)?;
        outln!(
            "  vehicle sub-steps: {}, four at a time where the CPU has AVX (every path the same bits)",
            crate::core::lanes::Path::best().name()
        )?;
        outln!(
            "with recording:    {:>12.0} slots/s ({} bytes)",
            self.rec_rate,
            self.bytes
        )?;
        outln!(
            "recording costs {:.1} % ({:.1} % while running, {:.1} ms to close the file)",
            self.overhead * 100.0,
            self.running_overhead * 100.0,
            self.close_s * 1e3
        )?;
        outln!("replay verifies: {:>12.0} slots/s", self.replay_rate)?;
        outln!(
            "Riccati solve (M = 3, H = {} s): exact {:.2} us, RK4 step {} s {:.2} ms",
            cfg.game.horizon_s,
            self.exact_s * 1e6,
            cfg.game.rk4_step_s,
            self.rk4_s * 1e3
        )?;
        outln!(
            "game vs game:      {:>12.0} slots/s ({:.2}x the cost of pursuit vs flee per slot)",
            self.game_rate,
            self.bare_rate / self.game_rate
        )?;
        for e in &self.exports {
            outln!("{}", e.line())?;
        }
        if !cfg!(feature = "rerun") {
            outln!("export (rrd): not in this build (feature `rerun`)")?;
        }
        Ok(())
    }
}
