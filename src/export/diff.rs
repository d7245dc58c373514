//! `uwhunt diff A B --rrd OUT.rrd` (issue 16): both runs in one `.rrd`, aligned by episode and
//! slot, and the gaps between them.
//!
//! | entity | what |
//! |---|---|
//! | `a/...`, `b/...` | each run's entities as `export` writes them (see [`super::run`]); B's colours paler |
//! | `divergence/position_gap_m` | per slot, each vehicle's position gap (m), a series per vehicle |
//! | `divergence/heading_gap_rad` | per slot, each vehicle's heading gap (rad, in [0, pi]) |
//! | `divergence/belief_age_gap_s` | per slot, B's belief age minus A's (s), a series per (observer, subject) |
//! | `divergence/payoff_gap`, `divergence/reward_gap` | B's running system payoff and reward minus A's |
//! | `divergence/first` | each episode's first divergent slot and the field that differed first (text log at that slot) |
//! | `divergence/outcomes` | each episode's outcomes side by side (text log at its end) |
//!
//! Both runs share the `slot` timeline: episode e starts at the sum over earlier episodes of
//! the longer run's length plus one, so the two runs' slots of an episode line up. The files
//! are streamed (each once for its episode lengths, once for its view, and both side by side
//! for the gaps), so reading them holds one message of each and a summary per episode; the
//! Rerun SDK's file sink itself grows with the export (a 1000-episode pair: about 380 MB).
//! The recording id is `uwhunt-diff-` and the FNV-1a of both files' hashes; it is named after
//! the two files.

use std::path::Path;

use rerun::blueprint::{
    Blueprint, BlueprintActivation, Grid, Horizontal, Spatial2DView, TextLogView, TimeSeriesView,
    Vertical,
};
use rerun::{Color, RecordingStream, Scalars, SeriesLines, TextLog};

use super::rrd::{State, log_messages};
use super::run::RunView;
use super::{ExportError, content_hash, flat_name, node_rgb, rr};
use crate::msg::{Channel, EpisodeEnd};
use crate::record::divergence::{EpisodeDivergence, SlotGap, divergence};
use crate::record::{AtomicFile, Recording};

/// What a diff's export wrote.
#[derive(Debug, Clone, PartialEq)]
pub struct DiffExported {
    pub episodes: Vec<EpisodeDivergence>,
    pub recording_id: String,
}

/// The layout: both runs on one map beside the gap plots, the outcomes below them.
fn blueprint() -> Blueprint {
    let plot = |name: &str, origin: &str| TimeSeriesView::new(name).with_origin(origin).into();
    Blueprint::new(Horizontal::new([
        Spatial2DView::new("A (solid) and B (pale)")
            .with_origin("/")
            .with_contents(["+ /a/map/**", "+ /b/map/**"])
            .into(),
        Vertical::new([
            Grid::new([
                plot("position gap (m)", "/divergence/position_gap_m"),
                plot("heading gap (rad)", "/divergence/heading_gap_rad"),
                plot("belief age gap, B - A (s)", "/divergence/belief_age_gap_s"),
                plot("running payoff gap, B - A", "/divergence/payoff_gap"),
                plot("reward gap, B - A", "/divergence/reward_gap"),
            ])
            .with_grid_columns(2)
            .into(),
            TextLogView::new("first divergences and outcomes")
                .with_origin("/divergence")
                .into(),
        ])
        .with_row_shares([3.0, 1.0])
        .into(),
    ]))
    .with_time_panel(super::layout::time_panel("slot"))
}

/// Each episode's length in the recording at `path` (by `/episode/end`), streamed.
fn lengths(path: &Path) -> Result<Vec<u32>, ExportError> {
    let mut out = Vec::new();
    for (index, m) in super::open_recording(path)?.enumerate() {
        let m = m?;
        if m.channel == Channel::EpisodeEnd {
            let e: EpisodeEnd = super::decode(index as u64, m.channel, &m.data)?;
            let k = e.episode as usize;
            if out.len() <= k {
                out.resize(k + 1, 0);
            }
            out[k] = e.slots;
        }
    }
    Ok(out)
}

/// The `slot` timeline's value at each episode's start: the longer run's earlier episodes
/// plus one slot between episodes.
fn bases(a: &[u32], b: &[u32]) -> Vec<u64> {
    let n = a.len().max(b.len());
    let mut out = Vec::with_capacity(n + 1);
    let mut t = 0u64;
    for k in 0..n {
        out.push(t);
        let len = a
            .get(k)
            .copied()
            .unwrap_or(0)
            .max(b.get(k).copied().unwrap_or(0));
        t += u64::from(len) + 1;
    }
    out.push(t);
    out
}

/// Exports both runs and their gaps to `out` (written under a temporary name, renamed when
/// complete).
pub fn export_diff(a: &Path, b: &Path, out: &Path) -> Result<DiffExported, ExportError> {
    let bases = bases(&lengths(a)?, &lengths(b)?);
    let mut h = content_hash(a)?.to_le_bytes().to_vec();
    h.extend_from_slice(&content_hash(b)?.to_le_bytes());
    let recording_id = format!("uwhunt-diff-{:016x}", crate::hash::fnv1a64(&h));
    let name = |p: &Path| {
        p.file_name()
            .map_or_else(String::new, |n| n.to_string_lossy().into_owned())
    };
    let mut atomic = AtomicFile::create(out).map_err(super::io_err("cannot create", out))?;
    let rec = rr(rerun::RecordingStreamBuilder::new("uwhunt")
        .recording_id(recording_id.clone())
        .batcher_config(rerun::log::ChunkBatcherConfig::NEVER)
        .send_properties(true)
        .recording_started(rerun::components::Timestamp::from(0i64))
        .recording_name(format!("diff {} vs {}", name(a), name(b)))
        .save(atomic.release()))?;
    rec.set_log_time_enabled(false);
    rec.set_log_tick_enabled(false);
    rr(blueprint().send(&rec, BlueprintActivation::default()))?;
    let result = (|| {
        let m = view(&rec, a, "a/", &bases, false)?;
        view(&rec, b, "b/", &bases, true)?;
        gaps(&rec, a, b, m, &bases)
    })();
    let flushed = rec.flush_blocking();
    drop(rec);
    let episodes = result?;
    rr(flushed)?;
    atomic
        .commit_path()
        .map_err(super::io_err("cannot finish", out))?;
    Ok(DiffExported {
        episodes,
        recording_id,
    })
}

/// One run's view under `prefix`; returns its number of UUVs.
fn view(
    rec: &RecordingStream,
    path: &Path,
    prefix: &'static str,
    bases: &[u64],
    pale: bool,
) -> Result<usize, ExportError> {
    let recording = super::open_recording(path)?;
    let cfg = crate::config::Config::from_recorded_toml(&recording.run_start.config_toml)
        .map_err(|e| ExportError::Config(e.to_string()))?;
    let m = cfg.scenario.num_uuvs as usize;
    let radii = (cfg.scenario.sensing_radius_m, cfg.scenario.attack_radius_m);
    let view = RunView::for_diff(rec.clone(), m, radii, prefix, bases.to_vec(), pale)?;
    rr(rec.flush_blocking())?;
    let mut st = State {
        view,
        curves: None,
        captures: super::CaptureWindow::default(),
        trained: 0,
    };
    log_messages(recording, &mut st, |_| true, &mut |_| {})?;
    rr(rec.flush_blocking())?;
    Ok(m)
}

/// The gap series' names and colours (static), in chunks of their own.
fn declare(rec: &RecordingStream, m: usize) -> Result<(), ExportError> {
    let nodes: Vec<String> = (0..=m).map(|i| flat_name(i, m)).collect();
    let colors: Vec<Color> = (0..=m)
        .map(|i| {
            let [r, g, bl] = node_rgb(i, m);
            Color::from_rgb(r, g, bl)
        })
        .collect();
    for entity in ["divergence/position_gap_m", "divergence/heading_gap_rad"] {
        let lines = SeriesLines::new()
            .with_names(nodes.clone())
            .with_colors(colors.clone());
        rr(rec.log_static(entity, &lines))?;
    }
    let named = |n: &str| SeriesLines::new().with_names([n.to_string()]);
    rr(rec.log_static("divergence/payoff_gap", &named("P_E,k: B - A")))?;
    rr(rec.log_static("divergence/reward_gap", &named("reward: B - A")))?;
    rr(rec.flush_blocking())
}

/// One aligned slot's gaps; the first slot also names the belief links.
fn log_gap(rec: &RecordingStream, gap: &SlotGap, m: usize, first: bool) -> Result<(), ExportError> {
    if first {
        let names: Vec<String> = (gap.belief_age_gap_s.iter())
            .map(|(o, s, _)| {
                format!(
                    "{} of {}",
                    flat_name(*o as usize, m),
                    flat_name(*s as usize, m)
                )
            })
            .collect();
        let lines = SeriesLines::new().with_names(names);
        rr(rec.log_static("divergence/belief_age_gap_s", &lines))?;
        // The declaration in a chunk of its own (one chunk per entity and flush).
        rr(rec.flush_blocking())?;
    }
    let ages: Vec<f64> = gap.belief_age_gap_s.iter().map(|(_, _, x)| *x).collect();
    let series = [
        ("divergence/position_gap_m", gap.position_gap_m.clone()),
        ("divergence/heading_gap_rad", gap.heading_gap_rad.clone()),
        ("divergence/belief_age_gap_s", ages),
        ("divergence/payoff_gap", vec![gap.payoff_gap]),
        ("divergence/reward_gap", vec![gap.reward_gap]),
    ];
    for (entity, values) in series {
        rr(rec.log(entity, &Scalars::new(values)))?;
    }
    Ok(())
}

/// The gap series, streamed from both files side by side, and each episode's first divergence
/// and outcomes.
fn gaps(
    rec: &RecordingStream,
    a: &Path,
    b: &Path,
    m: usize,
    bases: &[u64],
) -> Result<Vec<EpisodeDivergence>, ExportError> {
    declare(rec, m)?;
    // Only slot and episode from here on: the views' sim_time is theirs.
    rec.reset_time();
    let (ra, rb) = (
        Recording::open_file(open(a)?)?,
        Recording::open_file(open(b)?)?,
    );
    let mut failed: Option<ExportError> = None;
    let mut last_episode: Option<u32> = None;
    let episodes = divergence(ra, rb, |gap, _, _| {
        if failed.is_some() {
            return;
        }
        let base = bases.get(gap.episode as usize).copied().unwrap_or(0);
        rec.set_time_sequence("slot", (base + u64::from(gap.slot) + 1) as i64);
        rec.set_time_sequence("episode", i64::from(gap.episode));
        // One flush per episode (a deterministic chunk boundary), before its first row.
        let flushed = if last_episode.is_some_and(|e| e != gap.episode) {
            rr(rec.flush_blocking())
        } else {
            Ok(())
        };
        let first = last_episode.is_none();
        last_episode = Some(gap.episode);
        if let Err(e) = flushed.and_then(|()| log_gap(rec, gap, m, first)) {
            failed = Some(e);
        }
    })?;
    if let Some(e) = failed {
        return Err(e);
    }
    rr(rec.flush_blocking())?;
    marks(rec, &episodes, bases)?;
    Ok(episodes)
}

fn open(p: &Path) -> Result<std::fs::File, ExportError> {
    std::fs::File::open(p).map_err(super::io_err("cannot open", p))
}

/// Each episode's first divergence at its slot and its outcomes at its end, as text logs.
fn marks(
    rec: &RecordingStream,
    episodes: &[EpisodeDivergence],
    bases: &[u64],
) -> Result<(), ExportError> {
    rec.reset_time();
    for d in episodes {
        let base = bases.get(d.episode as usize).copied().unwrap_or(0);
        rec.set_time_sequence("episode", i64::from(d.episode));
        if let Some(slot) = d.first_divergent_slot {
            rec.set_time_sequence("slot", (base + u64::from(slot) + 1) as i64);
            rr(rec.log(
                "divergence/first",
                &TextLog::new(d.to_text()).with_level("WARN"),
            ))?;
        }
        let end = bases
            .get(d.episode as usize + 1)
            .copied()
            .unwrap_or(base + 1)
            - 1;
        rec.set_time_sequence("slot", end as i64);
        let outcome = |o: Option<crate::msg::Outcome>| o.map_or("-", |o| o.as_str());
        let text = format!(
            "episode {}: A {} / B {}{}",
            d.episode,
            outcome(d.outcome_a),
            outcome(d.outcome_b),
            if d.outcome_changed { " (changed)" } else { "" }
        );
        let level = if d.outcome_changed { "WARN" } else { "INFO" };
        rr(rec.log("divergence/outcomes", &TextLog::new(text).with_level(level)))?;
    }
    Ok(())
}
