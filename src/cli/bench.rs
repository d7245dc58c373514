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
    }
    Ok(())
}
