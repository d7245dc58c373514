//! Export of a recording to a Rerun `.rrd` file (feature `rerun`). An adapter: it streams the
//! recording (memory bounded by one chunk and one episode's paths) and logs what it reads.
//!
//! # What the `.rrd` holds
//! Timelines: `sim_time` (duration, the recording's log time), `slot` (sequence: the decision
//! slot counted over the whole run, one slot left between episodes so that an episode's last
//! slot shows before the next one's start clears its paths) and `episode` (sequence).
//! `log_time` and `log_tick` are off, and the recording id is `uwhunt-` plus the FNV-1a-64 of
//! the source file's bytes, so exporting the same file twice gives the same content.
//!
//! | entity | what |
//! |---|---|
//! | `map/uuv/{i}`, `map/target` | positions every slot (points); each marker's size, colour and label static, logged once |
//! | `map/paths/{node}/{k}` | the episode's path so far, in segments of [`run::PATH_SEGMENT_SLOTS`] slots (`{node}` is `uuv{i}` or `target`), cleared at each episode's start |
//! | `map/target/r1`, `map/target/r2` | the sensing and attack circles around the target |
//! | `map/packets/{sender}` | the sender's latest emission: a line to each receiver at its decode (green) or loss (red, labelled), cleared at each episode's end |
//! | `plots/delay/{sender}` | propagation delay of every decoded packet from the sender (s), points |
//! | `plots/belief_age` | each UUV's belief age of the target at each decision (s), a series per UUV |
//! | `plots/delta_paper` | the paper's average delay, Eq. 7 (s) |
//! | `plots/disturbance/{node}` | body-frame disturbance: series u, v (N) and r (N m) |
//! | `plots/command/{node}` | the slot's command: series accel and turn |
//! | `plots/payoff/uuv`, `plots/payoff/target`, `plots/payoff/system` | running payoff terms L_i and L_T^i (a series per UUV) and P_E,k |
//! | `plots/reward` | the learner's reward of the slot (config `reward`) |
//! | `episode/outcome` | each episode's outcome (text log) |
//! | `episode/payoff` (series P_i and P_E), `episode/reward`, `episode/slots` | per-episode totals and length |
//! | `run/config`, `run/summary` | the config (TOML) and the run summary (text documents) |
//! | `train/...` | a training recording's curves, episode by episode (see [`train`]) |
//!
//! Every series is named and coloured once (static), and the entity count grows linearly in the
//! number of UUVs. Nothing is shown before it happens: see [`run`]. The blueprints
//! ([`layout`]) lay the map out beside the plots (a training recording's: beside its curves, on
//! the `episode` timeline). The recording is named after its source file.

use std::io::{BufReader, Read};
use std::ops::Range;
use std::path::Path;

use rerun::TextDocument;
use rerun::blueprint::BlueprintActivation;

use super::ExportError;
use super::run::RunView;
use super::{
    layout::{blueprint, training_blueprint},
    train,
};
use crate::msg::{Channel, Message};
use crate::record::{AtomicFile, Recording};

/// What an export wrote.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Exported {
    pub messages: u64,
    pub episodes: u32,
    pub slots: u64,
    /// Trained episodes whose curves were exported (a training recording's).
    pub trained: u32,
    pub recording_id: String,
}

pub(crate) fn rr<T>(r: Result<T, impl std::fmt::Display>) -> Result<T, ExportError> {
    r.map_err(|e| ExportError::Rerun(e.to_string()))
}

/// Streams the file once to hash it.
pub(crate) fn content_hash(src: &Path) -> Result<u64, ExportError> {
    let io = |source| {
        ExportError::Io(crate::record::IoError {
            what: "cannot read",
            path: src.to_path_buf(),
            error: source,
        })
    };
    let mut f = BufReader::new(std::fs::File::open(src).map_err(io)?);
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    let mut buf = vec![0u8; 1 << 16];
    loop {
        let n = f.read(&mut buf).map_err(io)?;
        if n == 0 {
            return Ok(h);
        }
        // The same FNV-1a as config digests, continued across reads.
        for &b in &buf[..n] {
            h ^= u64::from(b);
            h = h.wrapping_mul(0x0000_0100_0000_01b3);
        }
    }
}

/// Exports the recording at `src` to `out` (written under a temporary name and renamed when
/// complete). `episodes` narrows the export; `footer`: see [`file_sink`]; `on_episode` is called
/// after each episode.
pub fn export(
    src: &Path,
    out: &Path,
    episodes: Option<Range<u32>>,
    footer: bool,
    mut on_episode: impl FnMut(u32),
) -> Result<Exported, ExportError> {
    let io = super::io_err;
    let recording = super::open_recording(src)?;
    let recording_id = format!("uwhunt-{:016x}", content_hash(src)?);
    let cfg = crate::config::Config::from_recorded_toml(&recording.run_start.config_toml)
        .map_err(|e| ExportError::Config(e.to_string()))?;
    // Declared before the stream, so on every error path the stream (which holds the file)
    // is dropped first and `atomic` then removes a closed temporary file.
    let mut atomic = AtomicFile::create(out).map_err(io("cannot create", out))?;
    let (rec, file) = open_stream(src, &recording, &recording_id, (&mut atomic, footer))?;
    let target_learns = cfg.policy.target == crate::config::TargetPolicyKind::Dqn;
    let curves = (recording.run_start.training)
        .then(|| train::Curves::new(&rec, target_learns))
        .transpose()?;
    let m = cfg.scenario.num_uuvs as usize;
    let (r1, r2) = (cfg.scenario.sensing_radius_m, cfg.scenario.attack_radius_m);
    let mut st = State {
        view: RunView::new(rec, m, r1, r2)?,
        curves,
        captures: super::CaptureWindow::default(),
        trained: 0,
    };
    // The static declarations in a chunk of their own: every flush then holds at most one
    // chunk per entity, so the chunks' order per entity (what `rerun rrd compare` checks) is
    // the same in every export.
    let wanted = |e: u32| episodes.as_ref().is_none_or(|r| r.contains(&e));
    let result = rr(st.view.rec.flush_blocking())
        .and_then(|()| log_messages(recording, &mut st, wanted, &mut on_episode));
    let flushed = st.view.flush();
    let (slots, trained) = (st.view.slots, st.trained);
    // The stream closes its file; on an error the temporary file goes with `atomic`, and the
    // final name is never written.
    drop(st);
    let (messages, exported_episodes) = super::rrd_sink::close(result, flushed, file, atomic)?;
    Ok(Exported {
        messages,
        episodes: exported_episodes,
        slots,
        trained,
        recording_id,
    })
}

/// The export's state: the run's view and a training recording's curves.
pub(super) struct State {
    pub(super) view: RunView,
    pub(super) curves: Option<train::Curves>,
    pub(super) captures: super::CaptureWindow,
    pub(super) trained: u32,
}

/// The sink of every `.rrd` uwhunt writes (uwhunt's, `rrd_sink`, into `atomic`'s file: the
/// SDK's encoder, so the SDK's file sink's bytes), with its footer unless
/// `footer` is false (`--no-footer`). The footer (the RRD manifest) is an index of every chunk
/// and column; `rerun rrd verify` requires it and the viewer reads a large file by it. The SDK
/// builds it in memory until the file closes, a few KB per chunk, so with it an export's memory
/// grows with the run ([`super::run::FLUSH_SLOTS`] keeps the chunks few); without it the
/// memory stays flat, and the file is still read whole by the viewer and by `rerun rrd print`.
/// The SDK documents the trade (`FileSinkOptions::write_footer`); the README says it.
pub(crate) fn file_sink(
    atomic: &mut AtomicFile,
    footer: bool,
) -> Result<(Vec<Box<dyn rerun::sink::LogSink>>, super::rrd_sink::RrdFile), ExportError> {
    let (sink, file) = super::rrd_sink::sink(atomic, footer)?;
    Ok((vec![sink], file))
}

/// The `.rrd` stream into `atomic`'s file: its id, its name (the source file's), its blueprint
/// and the config.
fn open_stream(
    src: &Path,
    recording: &Recording<BufReader<std::fs::File>>,
    recording_id: &str,
    (atomic, footer): (&mut AtomicFile, bool),
) -> Result<(rerun::RecordingStream, super::rrd_sink::RrdFile), ExportError> {
    // Chunks are cut only where the export says so (at an episode's end, every
    // `run::FLUSH_SLOTS` slots: see `RunView::episode_end`),
    // never by a wall-clock tick or by the batcher's own timing, so the same input gives the
    // same chunks.
    let batcher = rerun::log::ChunkBatcherConfig::NEVER;
    let (sinks, file) = file_sink(atomic, footer)?;
    let rs = &recording.run_start;
    let file_name = src.file_name().map_or_else(
        || src.display().to_string(),
        |n| n.to_string_lossy().into_owned(),
    );
    let rec = rr(rerun::RecordingStreamBuilder::new("uwhunt")
        .recording_id(recording_id.to_string())
        .batcher_config(batcher)
        // The properties (the name the viewer shows) are sent, with a fixed start time (the
        // Unix epoch) in place of the SDK's wall clock: the file holds no clock reading.
        .send_properties(true)
        .recording_started(rerun::components::Timestamp::from(0i64))
        .recording_name(format!("{file_name} (seed {})", rs.seed))
        .set_sinks(sinks))?;
    rec.set_log_time_enabled(false);
    rec.set_log_tick_enabled(false);
    let layout = if rs.training {
        training_blueprint()
    } else {
        blueprint()
    };
    rr(layout.send(&rec, BlueprintActivation::default()))?;
    rr(rec.log_static(
        "run/config",
        &TextDocument::new(rs.config_toml.clone()).with_media_type(rerun::MediaType::plain_text()),
    ))?;
    Ok((rec, file))
}

/// Logs the wanted episodes' messages (and the run's summary) into the stream; returns the
/// number of messages logged and of episodes exported.
pub(super) fn log_messages<R: std::io::Read + Send + 'static>(
    recording: Recording<R>,
    st: &mut State,
    wanted: impl Fn(u32) -> bool,
    on_episode: &mut impl FnMut(u32),
) -> Result<(u64, u32), ExportError> {
    let (mut messages, mut exported_episodes) = (0u64, 0u32);
    let mut in_episode = false;
    // Read and decoded ahead on a thread of their own ([`super::decoded`]), in order.
    const DRAWS: [Channel; 7] = [
        Channel::EpisodeStart,
        Channel::SimStep,
        Channel::SubStep,
        Channel::Packet,
        Channel::EpisodeEnd,
        Channel::TrainEpisode,
        Channel::RunEnd,
    ];
    for item in super::decoded::decoded(recording, &DRAWS)? {
        crate::record::stop::check()?;
        let item = item?;
        let t_ns = item.log_time_ns;
        if !super::decoded::drawn(item.channel, in_episode) {
            continue;
        }
        match item.message? {
            Message::EpisodeStart(s) => {
                in_episode = wanted(s.episode);
                if !in_episode {
                    continue;
                }
                st.view.episode_start(t_ns, s.episode, &s.vehicles)?;
            }
            Message::SimStep(s) => st.view.step(t_ns, &s)?,
            Message::SubStep(s) => st.view.substep(&s.vehicles)?,
            Message::Packet(p) => st.view.packet(t_ns, &p)?,
            Message::EpisodeEnd(e) => {
                st.view.episode_end(t_ns, &e)?;
                exported_episodes += 1;
                on_episode(e.episode);
                in_episode = false;
            }
            Message::TrainEpisode(e) => {
                let rate = st.captures.push(e.outcome == crate::msg::Outcome::Capture);
                let Some(curves) = st.curves.as_mut().filter(|_| wanted(e.episode)) else {
                    continue;
                };
                curves.episode(&st.view.rec, t_ns, &e, rate)?;
                st.trained += 1;
            }
            Message::RunEnd(r) => {
                st.view.run_summary(format!(
                    "{} episodes: capture {}, escape {}, collision {}, timeout {}; capture rate {:.3}; {} slots",
                    r.episodes, r.captures, r.escapes, r.collisions, r.timeouts, r.capture_rate, r.total_slots
                ))?;
            }
            _ => continue,
        }
        messages += 1;
    }
    Ok((messages, exported_episodes))
}
