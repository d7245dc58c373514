//! The commands that run, inspect, replay, export and diff recordings, and check configs.

use super::*;

pub(super) fn cmd_record(args: RecordArgs) -> Result<()> {
    let sim = args.scenario.load_sim()?;
    let cfg = sim.cfg.clone();
    let path = args
        .output
        .clone()
        .unwrap_or_else(|| PathBuf::from(DEFAULT_RECORDING));
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir)
            .with_context(|| format!("cannot create output directory {}", dir.display()))?;
    }
    let bar = episode_bar(u64::from(cfg.run.episodes));
    // The progress line counts with the run's own summary, as `/run/end` will.
    let mut so_far = crate::core::world::RunAccumulator::default();
    let end = record::record_sim_to_path(&sim, &path, args.substeps, |e| {
        so_far.add(e);
        bar.inc(1);
        bar.set_message(format!("capture rate {:.2}", so_far.capture_rate()));
    })
    .with_context(|| format!("cannot record to {}", path.display()))?;
    bar.finish_and_clear();
    if args.json {
        let mut v = serde_json::to_value(&end).context("cannot encode the summary")?;
        v["file"] = serde_json::Value::String(path.display().to_string());
        v["config_digest"] = serde_json::Value::String(cfg.digest());
        outln!(
            "{}",
            serde_json::to_string_pretty(&v).context("cannot encode the summary")?
        )?;
    } else {
        print_run_summary(&end, &cfg)?;
        outln!("wrote {}", path.display())?;
    }
    if let Some(rrd) = &args.rrd {
        export_to(&path, rrd, None, true)?;
    }
    Ok(())
}

pub(super) fn print_run_summary(e: &RunEnd, cfg: &Config) -> Result<()> {
    outln!(
        "{} episodes, seed {}, config {}: capture {}, escape {}, collision {}, timeout {}",
        e.episodes,
        cfg.run.seed,
        cfg.digest(),
        e.captures,
        e.escapes,
        e.collisions,
        e.timeouts
    )?;
    let mean = e
        .mean_capture_slots
        .map_or("-".to_string(), |m| format!("{m:.1}"));
    outln!(
        "capture rate {:.3}, mean capture time {} slots, {} slots, {:.1} s simulated, mean P_E {:.6}",
        e.capture_rate,
        mean,
        e.total_slots,
        e.sim_duration_ns as f64 / 1e9,
        e.mean_payoff_system
    )?;
    outln!(
        "packets: {} emitted, {} decoded, {} lost ({} in collisions)",
        e.packets_emitted,
        e.packets_decoded,
        e.packets_lost,
        e.packets_collided
    )?;
    Ok(())
}

/// Prints `report` as pretty JSON, or as its text.
pub(super) fn print_report(
    json: bool,
    report: &impl serde::Serialize,
    text: impl FnOnce() -> String,
) -> Result<()> {
    if json {
        outln!(
            "{}",
            serde_json::to_string_pretty(report).context("cannot encode the report")?
        )?;
    } else {
        out!("{}", text())?;
    }
    Ok(())
}

pub(super) fn cmd_info(file: &Path, json: bool) -> Result<()> {
    let bytes = std::fs::read(file).with_context(|| format!("cannot read {}", file.display()))?;
    let report = record::info::describe(&bytes).with_context(|| format!("{}", file.display()))?;
    print_report(json, &report, || report.to_text())?;
    Ok(())
}

/// Parses `A..B`, `A..=B` or `A` into a half-open range.
pub fn parse_episode_range(s: &str) -> Result<std::ops::Range<u32>> {
    let num = |x: &str| {
        x.trim().parse::<u32>().with_context(|| {
            format!("--episodes {s}: `{x}` is not an episode number (expected A..B, A..=B or A)")
        })
    };
    if let Some((a, b)) = s.split_once("..=") {
        Ok(num(a)?..num(b)?.saturating_add(1))
    } else if let Some((a, b)) = s.split_once("..") {
        Ok(num(a)?..num(b)?)
    } else {
        let a = num(s)?;
        Ok(a..a.saturating_add(1))
    }
}

pub(super) fn cmd_replay(
    file: &Path,
    episodes: Option<&str>,
    checkpoints: Option<&Path>,
    json: bool,
) -> Result<()> {
    use crate::record::replay::ReplayError;
    let range = episodes.map(parse_episode_range).transpose()?;
    let f = std::fs::File::open(file).with_context(|| format!("cannot open {}", file.display()))?;
    let recording = crate::record::Recording::open_file(f)
        .with_context(|| format!("cannot replay {}", file.display()))?;
    let training = recording.run_start.training;
    let result = if training {
        replay_training_file(recording, range, checkpoints)?
    } else {
        if checkpoints.is_some() {
            anyhow::bail!(
                "--checkpoints is for a training recording (uwhunt train); {} is a run's",
                file.display()
            );
        }
        replay_run_file(file, recording, range)?
    };
    let done = match result {
        Ok(r) => r,
        Err(ReplayError::Mismatch(m)) => {
            if json {
                let v = serde_json::json!({
                    "identical": false, "topic": m.at.topic, "message": m.at.index,
                    "episode": m.at.episode, "slot": m.at.slot, "field": m.field,
                    "recorded": m.recorded, "replayed": m.replayed,
                });
                outln!("{v}")?;
            }
            return Err(CheckFailed(format!("{}: replay differs at {m}", file.display())).into());
        }
        Err(e) => return Err(anyhow::Error::new(e).context(format!("{}", file.display()))),
    };
    print_replayed(&done, json, training)
}

type ReplayResult =
    std::result::Result<crate::record::replay::Replayed, crate::record::replay::ReplayError>;

/// A run's replay: re-simulated, with a second reader of the file for hunters driven from
/// outside (their commands are read back from it).
fn replay_run_file(
    file: &Path,
    recording: crate::record::Recording<std::io::BufReader<std::fs::File>>,
    range: Option<std::ops::Range<u32>>,
) -> Result<ReplayResult> {
    let planned = match &range {
        Some(r) => u64::from(r.end.saturating_sub(r.start)),
        None => u64::from(recording.run_start.episodes),
    };
    let tape = std::fs::File::open(file)
        .map(std::io::BufReader::new)
        .with_context(|| format!("cannot open {}", file.display()))?;
    let bar = episode_bar(planned);
    let result =
        crate::record::replay::replay_with_tape(recording, Some(tape), range, |_| bar.inc(1));
    bar.finish_and_clear();
    Ok(result)
}

/// A training recording's replay: trained again, from the latest checkpoint at or before the
/// range's start when `checkpoints` is given.
fn replay_training_file(
    recording: crate::record::Recording<std::io::BufReader<std::fs::File>>,
    range: Option<std::ops::Range<u32>>,
    checkpoints: Option<&Path>,
) -> Result<ReplayResult> {
    use crate::record::train::CheckpointBody;
    use crate::record::train_replay::checkpoint_at_or_before;
    let checkpoint = match (&range, checkpoints) {
        (None, Some(_)) => anyhow::bail!(
            "--checkpoints needs --episodes A..B: a whole replay trains from episode 0"
        ),
        (Some(r), Some(dir)) => match checkpoint_at_or_before(dir, r.start)
            .with_context(|| format!("cannot read the checkpoints in {}", dir.display()))?
        {
            Some(p) => {
                let bytes =
                    std::fs::read(&p).with_context(|| format!("cannot read {}", p.display()))?;
                Some(CheckpointBody::from_bytes(&bytes, &p)?)
            }
            None => {
                eprintln!(
                    "no checkpoint in {} goes on from episode {} or earlier: training again from episode 0",
                    dir.display(),
                    r.start
                );
                None
            }
        },
        _ => None,
    };
    let from = checkpoint.as_ref().map_or(0, |c| c.state.next_episode);
    let end = range
        .as_ref()
        .map_or(recording.run_start.episodes, |r| r.end);
    let bar = episode_bar(u64::from(end.saturating_sub(from)));
    let result = crate::record::train_replay::replay_training(recording, range, checkpoint, |e| {
        bar.set_message(format!("episode {}", e.episode));
        bar.inc(1)
    });
    bar.finish_and_clear();
    Ok(result)
}

fn print_replayed(
    done: &crate::record::replay::Replayed,
    json: bool,
    training: bool,
) -> Result<()> {
    if json {
        let v = serde_json::json!({
            "identical": true, "messages": done.messages, "slots": done.slots,
            "episodes": [done.episodes.start, done.episodes.end], "partial": done.partial,
        });
        outln!("{v}")?;
    } else {
        outln!("{} messages identical", done.messages)?;
        if done.partial && training {
            outln!(
                "compared episodes {}..{} of the training only (trained again from episode {})",
                done.episodes.start,
                done.episodes.end,
                done.episodes.start
            )?;
        } else if done.partial {
            outln!(
                "replayed episodes {}..{} only: each episode's state derives from (seed, episode) \
                 and it starts at its recorded /episode/start time",
                done.episodes.start,
                done.episodes.end
            )?;
        }
    }
    Ok(())
}

pub(super) fn cmd_export(
    file: &Path,
    output: Option<PathBuf>,
    episodes: Option<&str>,
    format: super::ExportFormat,
    footer: bool,
) -> Result<()> {
    match format {
        super::ExportFormat::Rrd => cmd_export_rrd(file, output, episodes, footer),
        super::ExportFormat::Foxglove if !footer => {
            anyhow::bail!("--no-footer is for an .rrd; a Foxglove export has no such footer")
        }
        super::ExportFormat::Foxglove => cmd_export_foxglove(file, output, episodes),
    }
}

/// An export never replaces its own input (its final rename would).
pub(super) fn refuse_the_input_as_output(file: &Path, out: &Path) -> Result<()> {
    let same = match (file.canonicalize(), out.canonicalize()) {
        (Ok(a), Ok(b)) => a == b,
        _ => file == out,
    };
    if same {
        anyhow::bail!("the output {} is the input: give another -o", out.display());
    }
    Ok(())
}

/// `export --format foxglove`: json messages with Foxglove's schemas, beside the source as
/// `<stem>.foxglove.mcap` by default.
fn cmd_export_foxglove(file: &Path, output: Option<PathBuf>, episodes: Option<&str>) -> Result<()> {
    if file.is_dir() {
        anyhow::bail!("--format foxglove exports a recording, not a paper directory");
    }
    let range = episodes.map(parse_episode_range).transpose()?;
    let out = output.unwrap_or_else(|| file.with_extension("foxglove.mcap"));
    refuse_the_input_as_output(file, &out)?;
    let bar = indicatif::ProgressBar::new_spinner();
    let done = crate::export::foxglove::export_foxglove(file, &out, range, |e| {
        bar.set_message(format!("episode {e}"))
    })
    .with_context(|| format!("cannot export {} to {}", file.display(), out.display()))?;
    bar.finish_and_clear();
    let total: u64 = done.messages.values().sum();
    outln!(
        "exported {} episodes and {} trained episodes as {total} json messages on {} channels to {} (Foxglove; tools/foxglove-layout.json lays it out)",
        done.episodes,
        done.trained,
        done.messages.len(),
        out.display()
    )?;
    Ok(())
}

#[cfg(feature = "rerun")]
fn cmd_export_rrd(
    file: &Path,
    output: Option<PathBuf>,
    episodes: Option<&str>,
    footer: bool,
) -> Result<()> {
    if file.is_dir() {
        // A `uwhunt paper` directory: all its cells in one .rrd.
        if episodes.is_some() {
            anyhow::bail!("--episodes applies to a recording, not to a paper directory");
        }
        if !footer {
            anyhow::bail!(
                "--no-footer is for a recording's export; a paper directory's paper.rrd keeps its footer"
            );
        }
        let out = output.unwrap_or_else(|| file.join("paper.rrd"));
        let n = crate::export::paper::export_paper(file, &out)
            .with_context(|| format!("cannot export {} to {}", file.display(), out.display()))?;
        outln!("exported {n} training runs to {}", out.display())?;
        return Ok(());
    }
    let range = episodes.map(parse_episode_range).transpose()?;
    let out = output.unwrap_or_else(|| file.with_extension("rrd"));
    refuse_the_input_as_output(file, &out)?;
    export_to(file, &out, range, footer)
}

#[cfg(feature = "rerun")]
pub(super) fn export_to(
    file: &Path,
    out: &Path,
    range: Option<std::ops::Range<u32>>,
    footer: bool,
) -> Result<()> {
    let bar = indicatif::ProgressBar::new_spinner();
    let done = crate::export::export(file, out, range, footer, |e| {
        bar.set_message(format!("episode {e}"))
    })
    .with_context(|| format!("cannot export {} to {}", file.display(), out.display()))?;
    bar.finish_and_clear();
    let curves = if done.trained > 0 {
        format!(" and the curves of {} trained episodes", done.trained)
    } else {
        String::new()
    };
    outln!(
        "exported {} episodes ({} slots, {} messages){curves} to {} (recording id {})",
        done.episodes,
        done.slots,
        done.messages,
        out.display(),
        done.recording_id
    )?;
    Ok(())
}

#[cfg(not(feature = "rerun"))]
fn cmd_export_rrd(_: &Path, _: Option<PathBuf>, _: Option<&str>, _: bool) -> Result<()> {
    anyhow::bail!(
        "this uwhunt was built without the `rerun` feature: rebuild with default features to export an .rrd (--format foxglove needs no feature)"
    )
}

#[cfg(not(feature = "rerun"))]
pub(super) fn export_to(
    _: &Path,
    _: &Path,
    _: Option<std::ops::Range<u32>>,
    _: bool,
) -> Result<()> {
    anyhow::bail!("this uwhunt was built without the `rerun` feature: --rrd needs it")
}

pub(super) fn cmd_config(
    print_default: bool,
    check: Option<PathBuf>,
    set: Vec<String>,
) -> Result<()> {
    if print_default {
        out!("{DEFAULT_TOML}")?;
        return Ok(());
    }
    let args = ScenarioArgs {
        config: check,
        set,
        seed: None,
        episodes: None,
        model: None,
    };
    if args.config.is_none() && args.set.is_empty() {
        anyhow::bail!("nothing to do: give --print-default or --check FILE (see --help)");
    }
    let cfg = args.load()?;
    out!("{}", cfg.to_canonical_toml())?;
    Ok(())
}
