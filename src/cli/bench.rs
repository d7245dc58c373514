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
    /// Repetitions of each measurement; the best is reported.
    #[arg(long, default_value_t = 3)]
    pub repeat: u32,
    /// Print the figures as JSON.
    #[arg(long)]
    pub json: bool,
}

/// Runs `f` `repeat` times and returns the best wall time in seconds.
fn best_of(repeat: u32, mut f: impl FnMut() -> Result<()>) -> Result<f64> {
    let mut best = f64::INFINITY;
    for _ in 0..repeat.max(1) {
        let t = Instant::now();
        f()?;
        best = best.min(t.elapsed().as_secs_f64());
    }
    Ok(best)
}

pub fn run(args: BenchArgs) -> Result<()> {
    let mut scenario = args.scenario;
    if scenario.episodes.is_none() {
        scenario.episodes = Some(50);
    }
    let cfg = scenario.load()?;
    let sim = Sim::new(&cfg);
    let slots = sim
        .run(&mut NullSink, |_| {})
        .expect("NullSink never fails")
        .total_slots;
    let bare = best_of(args.repeat, || {
        sim.run(&mut NullSink, |_| {})
            .expect("NullSink never fails");
        Ok(())
    })?;
    let mut bytes = 0usize;
    let recorded = best_of(args.repeat, || {
        let mut sink = McapSink::new(Cursor::new(Vec::new()), &cfg, false)?;
        sim.run(&mut sink, |_| {})?;
        bytes = sink.finish()?.into_inner().len();
        Ok(())
    })
    .context("recording into memory failed")?;
    let bare_rate = slots as f64 / bare;
    let rec_rate = slots as f64 / recorded;
    let overhead = recorded / bare - 1.0;
    if args.json {
        let v = serde_json::json!({
            "episodes": cfg.run.episodes,
            "slots": slots,
            "slots_per_s_no_recording": bare_rate,
            "slots_per_s_recording": rec_rate,
            "recording_overhead": overhead,
            "recording_bytes": bytes,
            "delay_model": format!("{:?}", cfg.delay.model).to_lowercase(),
        });
        println!(
            "{}",
            serde_json::to_string_pretty(&v).context("cannot encode")?
        );
    } else {
        println!(
            "{} episodes, {slots} decision slots (best of {})",
            cfg.run.episodes, args.repeat
        );
        println!("without recording: {bare_rate:>12.0} slots/s");
        println!("with recording:    {rec_rate:>12.0} slots/s ({bytes} bytes)");
        println!("recording costs {:.1} %", overhead * 100.0);
    }
    Ok(())
}
