//! `uwhunt diff A B --rrd OUT.rrd` (issue 16): both runs in one `.rrd`, aligned by episode and
//! slot, and the gaps between them.
//!
//! | entity | what |
//! |---|---|
//! | `a/...`, `b/...` | each run's entities as `export` writes them (see [`super::run`]); B's colours paler |
//! | `divergence/position_gap_m` | per slot, each vehicle's position gap (m), a series per vehicle; at the episode's start, the spawns' gap |
//! | `divergence/heading_gap_rad` | per slot, each vehicle's heading gap (rad, in [0, pi]); at the episode's start, the spawns' gap |
//! | `divergence/belief_age_gap_s` | per slot, B's belief age minus A's (s), a series per (observer, subject) |
//! | `divergence/packet_delay_gap_s/{receiver}_from_{sender}` | per slot, B's last decoded packet delay minus A's on the link (s), from the first slot both runs have decoded a packet on it (see [`crate::record::divergence`]) |
//! | `divergence/payoff_gap`, `divergence/reward_gap` | B's running system payoff and reward minus A's |
//! | `divergence/first` | each episode's first divergent slot and the field that differed first (text log at that slot) |
//! | `divergence/outcomes` | each episode's outcomes side by side (text log at its end) |
//!
//! Both runs share the `slot` timeline: episode e starts at the sum over earlier episodes of
//! the longer run's length plus one, so the two runs' slots of an episode line up. The files
//! are streamed (each once for its episode lengths, once for its view, and both side by side
//! for the gaps), so reading them holds one message of each and a summary per episode; the
//! `.rrd` writer's memory is bounded as [`super::rrd::file_sink`] says (flat without the
//! footer).
//! The recording id is `uwhunt-diff-` and the FNV-1a of both files' hashes; it is named after
//! the two files.

use std::collections::BTreeMap;
use std::path::Path;

use rerun::blueprint::{
    Blueprint, BlueprintActivation, Grid, Horizontal, Spatial2DView, TextLogView, TimeSeriesView,
    Vertical,
};
use rerun::{Color, RecordingStream, Scalars, SeriesLines, TextLog};

use super::rrd::{State, log_messages};
use super::run::{FLUSH_SLOTS, RunView};
use super::{ExportError, content_hash, flat_name, node_rgb, rr};
use crate::msg::{Channel, EpisodeEnd, EpisodeStart, RunStart};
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
                plot(
                    "packet delay gap, B - A (s)",
                    "/divergence/packet_delay_gap_s",
                ),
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

/// A step's place, decoded without the rest of it (the fields are named on the wire).
#[derive(serde::Deserialize)]
struct StepKey {
    episode: u32,
    slot: u32,
}

/// The recording at `path`'s `/run/start` and each episode's length, streamed: its
/// `/episode/end`'s slots, or (an episode without an end: abandoned, or a filtered copy) one
/// more than its last step's slot, 0 for an episode only started.
fn lengths(path: &Path) -> Result<(RunStart, BTreeMap<u32, u32>), ExportError> {
    let mut out: BTreeMap<u32, u32> = BTreeMap::new();
    let recording = super::open_recording(path)?;
    let run_start = recording.run_start.clone();
    for (index, m) in recording.enumerate() {
        let m = m?;
        let (episode, len) = match m.channel {
            Channel::EpisodeEnd => {
                let e: EpisodeEnd = super::decode(index as u64, m.channel, &m.data)?;
                (e.episode, e.slots)
            }
            Channel::SimStep => {
                let s: StepKey = super::decode(index as u64, m.channel, &m.data)?;
                (s.episode, s.slot.saturating_add(1))
            }
            Channel::EpisodeStart => {
                let s: EpisodeStart = super::decode(index as u64, m.channel, &m.data)?;
                (s.episode, 0)
            }
            _ => continue,
        };
        let l = out.entry(episode).or_insert(0);
        *l = (*l).max(len);
    }
    Ok((run_start, out))
}

/// Where each episode lies on the `slot` timeline: its start (the longer run's earlier
/// episodes plus one slot between episodes) and the longer run's length. An episode either
/// run has; the numbers are the files' (a map, so a sparse or huge number costs nothing).
struct Bases(BTreeMap<u32, (u64, u32)>);

impl Bases {
    fn new(a: &BTreeMap<u32, u32>, b: &BTreeMap<u32, u32>) -> Bases {
        let mut episodes: Vec<u32> = a.keys().chain(b.keys()).copied().collect();
        episodes.sort_unstable();
        episodes.dedup();
        let mut t = 0u64;
        let mut out = BTreeMap::new();
        for e in episodes {
            let len = a
                .get(&e)
                .copied()
                .unwrap_or(0)
                .max(b.get(&e).copied().unwrap_or(0));
            out.insert(e, (t, len));
            t += u64::from(len) + 1;
        }
        Bases(out)
    }

    /// The episode's first slot on the timeline (every episode of either run has one).
    fn start(&self, episode: u32) -> u64 {
        self.0.get(&episode).map_or(0, |x| x.0)
    }

    /// The episode's last slot on the timeline (its end's).
    fn end(&self, episode: u32) -> u64 {
        self.0
            .get(&episode)
            .map_or(0, |&(t, len)| t + u64::from(len))
    }

    fn starts(&self) -> BTreeMap<u32, u64> {
        self.0.iter().map(|(&e, &(t, _))| (e, t)).collect()
    }
}

/// Exports both runs and their gaps to `out` (written under a temporary name, renamed when
/// complete); numbers within `tolerance` count as equal in the divergence; `footer`: see
/// [`super::rrd::file_sink`].
pub fn export_diff(
    a: &Path,
    b: &Path,
    out: &Path,
    tolerance: f64,
    footer: bool,
) -> Result<DiffExported, ExportError> {
    let ((start_a, len_a), (start_b, len_b)) = (lengths(a)?, lengths(b)?);
    // Refused before anything is drawn: the gaps pair vehicle by vehicle.
    if let Some(why) = crate::record::divergence::unpaired(&start_a, &start_b) {
        return Err(crate::record::ReadError::Unpaired(why).into());
    }
    let bases = Bases::new(&len_a, &len_b);
    let mut h = content_hash(a)?.to_le_bytes().to_vec();
    h.extend_from_slice(&content_hash(b)?.to_le_bytes());
    let recording_id = format!("uwhunt-diff-{:016x}", crate::hash::fnv1a64(&h));
    let name = |p: &Path| {
        p.file_name()
            .map_or_else(String::new, |n| n.to_string_lossy().into_owned())
    };
    let mut atomic = AtomicFile::create(out).map_err(super::io_err("cannot create", out))?;
    let (sinks, file) = super::rrd::file_sink(&mut atomic, footer)?;
    let rec = rr(rerun::RecordingStreamBuilder::new("uwhunt")
        .recording_id(recording_id.clone())
        .batcher_config(rerun::log::ChunkBatcherConfig::NEVER)
        .send_properties(true)
        .recording_started(rerun::components::Timestamp::from(0i64))
        .recording_name(format!("diff {} vs {}", name(a), name(b)))
        .set_sinks(sinks))?;
    rec.set_log_time_enabled(false);
    rec.set_log_tick_enabled(false);
    rr(blueprint().send(&rec, BlueprintActivation::default()))?;
    let result = (|| {
        let m = view(&rec, a, "a/", &bases, false)?;
        view(&rec, b, "b/", &bases, true)?;
        gaps(&rec, (a, b), m, &bases, tolerance)
    })();
    let flushed = rec.flush_blocking();
    drop(rec);
    let episodes = super::rrd_sink::close(result, flushed, file, atomic)?;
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
    bases: &Bases,
    pale: bool,
) -> Result<usize, ExportError> {
    let recording = super::open_recording(path)?;
    let cfg = crate::config::Config::from_recorded_toml(&recording.run_start.config_toml)
        .map_err(|e| ExportError::Config(e.to_string()))?;
    let m = cfg.scenario.num_uuvs as usize;
    let radii = (cfg.scenario.sensing_radius_m, cfg.scenario.attack_radius_m);
    let view = RunView::for_diff(rec.clone(), m, radii, prefix, bases.starts(), pale)?;
    rr(rec.flush_blocking())?;
    let mut st = State {
        view,
        curves: None,
        captures: super::CaptureWindow::default(),
        trained: 0,
    };
    log_messages(recording, &mut st, |_| true, &mut |_| {})?;
    st.view.flush()?;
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

/// A link's entity under `divergence/packet_delay_gap_s`: `{receiver}_from_{sender}`.
fn link_entity(receiver: u32, sender: u32, m: usize) -> String {
    format!(
        "divergence/packet_delay_gap_s/{}_from_{}",
        flat_name(receiver as usize, m),
        flat_name(sender as usize, m)
    )
}

/// Names the belief series (`{observer} of {subject}`, one batch) and declares one entity per
/// packet link (`{receiver} from {sender}`, in the sender's colour): a link's gap is logged
/// only where both runs have decoded a packet on it, and a NaN in a batch would make two
/// exports of the same input compare unequal (`rerun rrd compare` takes NaN for NaN as a
/// difference).
fn declare_links(rec: &RecordingStream, gap: &SlotGap, m: usize) -> Result<(), ExportError> {
    let name = |i: u32| flat_name(i as usize, m);
    let names: Vec<String> = (gap.belief_age_gap_s.iter())
        .map(|(o, s, _)| format!("{} of {}", name(*o), name(*s)))
        .collect();
    let beliefs = SeriesLines::new().with_names(names);
    rr(rec.log_static("divergence/belief_age_gap_s", &beliefs))?;
    for (r, s, _) in &gap.packet_delay_gap_s {
        let [cr, cg, cb] = node_rgb(*s as usize, m);
        let line = SeriesLines::new()
            .with_names([format!("{} from {}", name(*r), name(*s))])
            .with_colors([Color::from_rgb(cr, cg, cb)]);
        rr(rec.log_static(link_entity(*r, *s, m), &line))?;
    }
    // The declarations in chunks of their own (one chunk per entity and flush).
    rr(rec.flush_blocking())
}

/// One aligned slot's gaps; the first slot also declares the belief and packet links.
fn log_gap(rec: &RecordingStream, gap: &SlotGap, m: usize, first: bool) -> Result<(), ExportError> {
    if first {
        declare_links(rec, gap, m)?;
    }
    let ages: Vec<f64> = gap.belief_age_gap_s.iter().map(|t| t.2).collect();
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
    for (r, s, x) in &gap.packet_delay_gap_s {
        if x.is_finite() {
            rr(rec.log(link_entity(*r, *s, m), &Scalars::new([*x])))?;
        }
    }
    Ok(())
}

/// An episode's spawn gaps (if the slot carries them) at the episode's start on the `slot`
/// timeline, where both views draw the spawn: the series start where the runs start.
fn log_spawn(rec: &RecordingStream, gap: &SlotGap, base: u64) -> Result<(), ExportError> {
    let Some(spawn) = &gap.spawn else {
        return Ok(());
    };
    rec.set_time_sequence("slot", base as i64);
    let series = [
        ("divergence/position_gap_m", &spawn.position_gap_m),
        ("divergence/heading_gap_rad", &spawn.heading_gap_rad),
    ];
    for (entity, values) in series {
        rr(rec.log(entity, &Scalars::new(values.iter().copied())))?;
    }
    Ok(())
}

/// The gap series, streamed from both files side by side, and each episode's first divergence
/// and outcomes.
fn gaps(
    rec: &RecordingStream,
    (a, b): (&Path, &Path),
    m: usize,
    bases: &Bases,
    tolerance: f64,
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
    let mut unflushed = 0u64;
    let episodes = divergence(ra, rb, tolerance, |gap, _, _| {
        if failed.is_some() {
            return;
        }
        if let Err(e) = crate::record::stop::check() {
            failed = Some(e.into());
            return;
        }
        let base = bases.start(gap.episode);
        rec.set_time_sequence("episode", i64::from(gap.episode));
        // A deterministic chunk boundary at an episode's first row, as the views cut theirs.
        let cut = last_episode.is_some_and(|e| e != gap.episode) && unflushed >= FLUSH_SLOTS;
        let flushed = if cut {
            unflushed = 0;
            rr(rec.flush_blocking())
        } else {
            Ok(())
        };
        unflushed += 1;
        let first = last_episode.is_none();
        last_episode = Some(gap.episode);
        let logged = flushed
            .and_then(|()| log_spawn(rec, gap, base))
            .and_then(|()| {
                rec.set_time_sequence("slot", (base + u64::from(gap.slot) + 1) as i64);
                log_gap(rec, gap, m, first)
            });
        if let Err(e) = logged {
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
    bases: &Bases,
) -> Result<(), ExportError> {
    rec.reset_time();
    for d in episodes {
        let base = bases.start(d.episode);
        rec.set_time_sequence("episode", i64::from(d.episode));
        if let Some(slot) = d.first_divergent_slot {
            rec.set_time_sequence("slot", (base + u64::from(slot) + 1) as i64);
            rr(rec.log(
                "divergence/first",
                &TextLog::new(d.to_text()).with_level("WARN"),
            ))?;
        }
        rec.set_time_sequence("slot", bases.end(d.episode) as i64);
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
