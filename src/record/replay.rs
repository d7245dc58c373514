//! Replay: re-simulate a recording from what it holds (config, seed, versions) and compare
//! every message the simulation produces with the recorded one, byte for byte, as it streams
//! by. The first mismatch stops the run and is named down to the field.
//!
//! Partial replay (`episodes = Some(a..b)`) is always possible for a uwhunt recording: an
//! episode's state derives from (seed, episode index) alone (see [`crate::core::rng`]), and its
//! start time is read from its recorded `/episode/start`. Replay skips the recording up to
//! episode `a`'s start and checks episodes `a..b`.

use std::fmt;
use std::io::Read;
use std::ops::Range;

use super::compare::{Location, decode, first_field_difference, locate};
use super::pipe::{Closed, FrameReceiver, FrameSender, pipe};
use super::{RawMessage, ReadError, Recording};
use crate::config::{Config, ConfigError};
use crate::core::rng::STREAM_DERIVATION_VERSION;
use crate::core::world::Sink;
use crate::msg::Message;
use crate::msg::{Channel, EpisodeEnd, EpisodeStart, FORMAT_VERSION, PROGRAM_VERSION};

/// The first message that did not replay identically.
#[derive(Debug, Clone, PartialEq)]
pub struct Mismatch {
    pub at: Location,
    /// Field path inside the message (`vehicles[2].x_m`), or `channel`, `log_time`, `message`.
    pub field: String,
    pub recorded: String,
    pub replayed: String,
}

impl fmt::Display for Mismatch {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "{}: field {}: recorded {}, replayed {}",
            self.at, self.field, self.recorded, self.replayed
        )
    }
}

/// Why a replay failed.
#[derive(Debug, thiserror::Error)]
pub enum ReplayError {
    /// The file is not a readable uwhunt recording (exit 2).
    #[error(transparent)]
    Read(#[from] ReadError),
    /// Written by another program, format or stream-derivation version (exit 2).
    #[error("cannot replay: {0}")]
    Incompatible(String),
    /// The recorded config does not load in this version (exit 2).
    #[error("cannot replay: the recorded config is refused: {0}")]
    Config(#[from] ConfigError),
    /// The asked episode range is not in the recording (exit 2).
    #[error("cannot replay episodes {range:?}: {why}")]
    Range { range: Range<u32>, why: String },
    /// The file holds no message of a channel the run writes (a filtered copy; exit 2).
    #[error(
        "cannot replay: the file holds no {topic} messages, and the run writes them (replay compares what the run writes, so a filtered copy cannot be replayed; uwhunt info lists what the file holds)"
    )]
    MissingChannel { topic: &'static str },
    /// A `--set` override of a what-if is refused (exit 2).
    #[error("--set: {0}")]
    Overrides(ConfigError),
    /// A file could not be read (exit 2).
    #[error(transparent)]
    Io(#[from] super::IoError),
    /// The re-simulated run could not be recorded (exit 2).
    #[error("cannot record the re-simulated run: {0}")]
    Record(super::RecordError),
    /// A message differs (exit 1).
    #[error("replay differs at {0}")]
    Mismatch(Box<Mismatch>),
    /// Internal: the comparing thread stopped; its own error is the one reported.
    #[doc(hidden)]
    #[error("the comparison stopped early")]
    Stopped,
}

/// What a successful replay checked.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Replayed {
    /// Messages compared, all identical.
    pub messages: u64,
    pub episodes: Range<u32>,
    /// Whether only part of the run was replayed.
    pub partial: bool,
    pub slots: u64,
}

/// The simulation's side: encodes every record into the pipe to the comparing thread.
struct ReplaySink {
    pipe: FrameSender,
    substeps: bool,
}

impl Sink for ReplaySink {
    type Error = ReplayError;

    fn substeps(&self) -> bool {
        self.substeps
    }

    fn record(&mut self, t: u64, rec: &Message) -> Result<(), ReplayError> {
        self.pipe
            .push(t, rec)
            .map_err(|Closed| ReplayError::Stopped)
    }
}

pub(super) fn mismatch(
    index: u64,
    m: &RawMessage,
    field: &str,
    recorded: String,
    replayed: String,
) -> ReplayError {
    ReplayError::Mismatch(Box::new(Mismatch {
        at: locate(index, m),
        field: field.to_string(),
        recorded,
        replayed,
    }))
}

/// The comparing thread: each replayed frame against the next recorded message. `index` is
/// the file index of the first one; with `check_end`, recorded messages left over are a
/// mismatch too. A replayed message of a channel that `present` (the file's summary) says
/// the file lacks is [`ReplayError::MissingChannel`]. Returns the number of messages compared.
fn compare_frames(
    frames: FrameReceiver,
    mut recorded: impl Iterator<Item = Result<RawMessage, ReadError>>,
    mut index: u64,
    check_end: bool,
    present: Option<&std::collections::BTreeSet<Channel>>,
) -> Result<u64, ReplayError> {
    let first = index;
    frames.for_each(|ch, t, data| {
        compare_one(index, recorded.next(), ch, t, data, present)?;
        index += 1;
        Ok::<(), ReplayError>(())
    })?;
    if check_end && let Some(extra) = recorded.next() {
        let m = extra?;
        return Err(mismatch(
            index,
            &m,
            "message",
            "a message".into(),
            "<end of replay>".into(),
        ));
    }
    Ok(index - first)
}

/// Compares the replayed message `(ch, t, data)`, message `index`, with the next recorded one
/// (`None` at the recording's end). A channel that `present` (the file's summary) says the
/// file lacks is [`ReplayError::MissingChannel`].
pub(super) fn compare_one(
    index: u64,
    recorded: Option<Result<RawMessage, ReadError>>,
    ch: Channel,
    t: u64,
    data: &[u8],
    present: Option<&std::collections::BTreeSet<Channel>>,
) -> Result<(), ReplayError> {
    if present.is_some_and(|p| !p.contains(&ch)) {
        return Err(ReplayError::MissingChannel {
            topic: ch.spec().topic,
        });
    }
    let m = match recorded {
        Some(m) => m?,
        None => {
            let replayed = RawMessage {
                channel: ch,
                log_time_ns: t,
                data: data.to_vec(),
            };
            return Err(mismatch(
                index,
                &replayed,
                "message",
                "<end of recording>".into(),
                "a message".into(),
            ));
        }
    };
    if m.channel != ch {
        return Err(mismatch(
            index,
            &m,
            "channel",
            m.channel.spec().topic.into(),
            ch.spec().topic.into(),
        ));
    }
    if m.log_time_ns != t {
        return Err(mismatch(
            index,
            &m,
            "log_time",
            m.log_time_ns.to_string(),
            t.to_string(),
        ));
    }
    if m.data != data {
        let (field, a, b) = first_field_difference(&decode(&m.data), &decode(data))
            .unwrap_or_else(|| ("message".into(), "other bytes".into(), "other bytes".into()));
        return Err(mismatch(index, &m, &field, a, b));
    }
    Ok(())
}

/// Checks that this program can replay the recording bit for bit.
pub(super) fn check_compatible(rs: &crate::msg::RunStart) -> Result<(), ReplayError> {
    if rs.format_version != FORMAT_VERSION {
        return Err(ReplayError::Incompatible(format!(
            "the file has format version {}, this uwhunt writes {FORMAT_VERSION}",
            rs.format_version
        )));
    }
    if rs.stream_derivation_version != STREAM_DERIVATION_VERSION {
        return Err(ReplayError::Incompatible(format!(
            "the file's random streams are derivation version {}, this uwhunt uses {STREAM_DERIVATION_VERSION}",
            rs.stream_derivation_version
        )));
    }
    if rs.program_version != PROGRAM_VERSION {
        return Err(ReplayError::Incompatible(format!(
            "the file was written by uwhunt {}, this is uwhunt {PROGRAM_VERSION}: only the same version \
             reproduces a run bit for bit",
            rs.program_version
        )));
    }
    if let Some(m) = &rs.model
        && m.format_version != crate::learn::dqn::MODEL_FORMAT_VERSION
    {
        return Err(ReplayError::Incompatible(format!(
            "the embedded model is format version {}, computed with another network arithmetic \
             than this uwhunt's (model format {})",
            m.format_version,
            crate::learn::dqn::MODEL_FORMAT_VERSION
        )));
    }
    Ok(())
}

/// The commands of a recording driven from outside (hunters, target or both), read back from
/// its `/sim/step` messages (a second reader of the same file, on the simulating thread) from
/// episode `first_episode` on.
pub struct RecordedCommands<R: Read> {
    inner: std::sync::Mutex<(Recording<R>, Vec<crate::msg::Command>)>,
    first_episode: u32,
}

impl<R: Read> RecordedCommands<R> {
    pub fn new(recording: Recording<R>, first_episode: u32) -> RecordedCommands<R> {
        RecordedCommands {
            inner: std::sync::Mutex::new((recording, Vec::new())),
            first_episode,
        }
    }
}

impl<R: Read + Send> crate::policies::CommandTape for RecordedCommands<R> {
    /// A damaged or undecodable message ends the tape: the comparison names it.
    fn advance(&self) {
        let Ok(mut guard) = self.inner.lock() else {
            return;
        };
        let (rec, slot) = &mut *guard;
        slot.clear();
        // A damaged file ends the tape here; the comparison's own reader names the damage.
        for m in rec.by_ref() {
            let Ok(m) = m else { return };
            if m.channel != Channel::SimStep {
                continue;
            }
            let Ok(step) = rmp_serde::from_slice::<crate::msg::SimStep>(&m.data) else {
                return;
            };
            if step.episode >= self.first_episode {
                *slot = step.commands;
                return;
            }
        }
    }

    fn command(&self, node: usize) -> crate::msg::Command {
        self.inner
            .lock()
            .ok()
            .and_then(|g| g.1.get(node).copied())
            .unwrap_or_default()
    }
}

/// Replays `recording` (all of it, or the episodes in `episodes`); `on_episode` is called after
/// each replayed episode. A recording whose hunters were driven from outside
/// (`policy.hunters = "external"`) needs [`replay_with_tape`].
pub fn replay<R: Read + Send>(
    recording: Recording<R>,
    episodes: Option<Range<u32>>,
    on_episode: impl FnMut(&EpisodeEnd),
) -> Result<Replayed, ReplayError> {
    replay_with_tape::<R, std::io::Empty>(recording, None, episodes, on_episode)
}

/// [`replay`], with `tape`, a second reader of the same file, for a recording whose hunters
/// were driven from outside: their commands are read back from it.
///
/// The simulation runs on this thread and encodes what it produces into a pipe; a second thread
/// reads and decompresses the recording and compares, message by message, in file order. The
/// first difference stops both.
pub fn replay_with_tape<R: Read + Send, T: Read + Send + 'static>(
    mut recording: Recording<R>,
    tape: Option<T>,
    episodes: Option<Range<u32>>,
    mut on_episode: impl FnMut(&EpisodeEnd),
) -> Result<Replayed, ReplayError> {
    let rs = recording.run_start.clone();
    check_compatible(&rs)?;
    if rs.training {
        return Err(ReplayError::Incompatible(
            "this is a training recording (uwhunt train): its hunters learned while it ran, so \
             it is replayed by training again (record::train_replay::replay_training)"
                .into(),
        ));
    }
    let sim = recorded_world(&rs, tape, episodes.as_ref().map_or(0, |r| r.start))?;
    // A partial replay first reads, on this thread, up to the asked episode's recorded start.
    let (start, first_index, t0_ns) = match &episodes {
        None => (None, 0, 0),
        Some(range) => {
            if range.start >= range.end || range.end > rs.episodes {
                return Err(ReplayError::Range {
                    why: format!("the run has episodes 0..{}", rs.episodes),
                    range: range.clone(),
                });
            }
            let (index, m, t0) = skip_to_episode(&mut recording, range)?;
            (Some(m), index, t0)
        }
    };
    let present = recording.summary_channels().cloned();
    let recorded = start.map(Ok).into_iter().chain(recording);
    let (pipe, frames) = pipe();
    let full = episodes.is_none();
    std::thread::scope(|scope| {
        let checker = scope
            .spawn(move || compare_frames(frames, recorded, first_index, full, present.as_ref()));
        let mut sink = ReplaySink {
            pipe,
            substeps: rs.substeps,
        };
        let simulated: Result<(Range<u32>, u64), ReplayError> = match &episodes {
            None => sim
                .run(&mut sink, &mut on_episode)
                .map(|end| (0..rs.episodes, end.total_slots)),
            Some(range) => (|| {
                let (mut t0, mut slots) = (t0_ns, 0u64);
                for e in range.clone() {
                    let summary = sim.run_episode(e, t0, &mut sink)?;
                    t0 += summary.end.t_ns;
                    slots += u64::from(summary.end.slots);
                    on_episode(&summary.end);
                }
                Ok((range.clone(), slots))
            })(),
        };
        let _ = sink.pipe.finish();
        let compared = match checker.join() {
            Ok(r) => r?,
            Err(panic) => std::panic::resume_unwind(panic),
        };
        let (range, slots) = simulated?;
        Ok(Replayed {
            messages: compared,
            episodes: range,
            partial: !full,
            slots,
        })
    })
}

/// The world a recording was made in: its config, its embedded model, and for hunters driven
/// from outside their commands read back from `tape` (from episode `first_episode` on).
fn recorded_world<T: Read + Send + 'static>(
    rs: &crate::msg::RunStart,
    tape: Option<T>,
    first_episode: u32,
) -> Result<crate::policies::World, ReplayError> {
    let cfg = Config::from_recorded_toml(&rs.config_toml)?;
    world_of(&cfg, rs, tape, first_episode)
}

/// The world of `cfg` with the recording's embedded model, and for hunters driven from outside
/// their commands read back from `tape` (from episode `first_episode` on).
pub(super) fn world_of<T: Read + Send + 'static>(
    cfg: &Config,
    rs: &crate::msg::RunStart,
    tape: Option<T>,
    first_episode: u32,
) -> Result<crate::policies::World, ReplayError> {
    let model = rs.model.clone().map(std::sync::Arc::new);
    let external = cfg.policy.hunters == crate::config::HunterPolicyKind::External
        || cfg.policy.target == crate::config::TargetPolicyKind::External;
    let policies = if external {
        let Some(tape) = tape else {
            return Err(ReplayError::Incompatible(
                "it was driven from outside (policy.hunters or policy.target = \"external\"): \
                 the commands are read back from the file itself (uwhunt replay FILE)"
                    .into(),
            ));
        };
        let tape = RecordedCommands::new(Recording::open(tape)?, first_episode);
        crate::policies::Registry::with_tape(cfg, model, std::sync::Arc::new(tape))
    } else {
        crate::policies::Registry::new(cfg, model)
    }
    .map_err(|e| ReplayError::Incompatible(format!("the embedded model is refused: {e}")))?;
    Ok(crate::policies::World {
        sim: crate::core::world::Sim::new(cfg),
        policies,
    })
}

/// Reads the recording up to the `/episode/start` of `range.start`; returns its file index,
/// the message and the episode's start time.
fn skip_to_episode<R: Read>(
    recording: &mut Recording<R>,
    range: &Range<u32>,
) -> Result<(u64, RawMessage, u64), ReplayError> {
    let mut index = 0u64;
    loop {
        let Some(m) = recording.next() else {
            return Err(ReplayError::Range {
                why: format!("the recording ends before episode {} starts", range.start),
                range: range.clone(),
            });
        };
        let m = m?;
        if m.channel == Channel::EpisodeStart {
            let start: EpisodeStart =
                rmp_serde::from_slice(&m.data).map_err(|e| ReadError::Decode {
                    index,
                    topic: "/episode/start".into(),
                    schema: Channel::EpisodeStart.spec().schema.into(),
                    what: e.to_string(),
                })?;
            if start.episode == range.start {
                return Ok((index, m, start.t0_ns));
            }
        }
        index += 1;
    }
}
