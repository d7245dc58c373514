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
use super::{RawMessage, ReadError, Recording, fastenc};
use crate::config::{Config, ConfigError};
use crate::core::rng::STREAM_DERIVATION_VERSION;
use crate::core::world::{Record, Sim, Sink};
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
    /// A message differs (exit 1).
    #[error("replay differs at {0}")]
    Mismatch(Box<Mismatch>),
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

/// Compares what the simulation produces with the next recorded message.
struct Comparer<I> {
    recorded: I,
    index: u64,
    buf: Vec<u8>,
    substeps: bool,
}

impl<I: Iterator<Item = Result<RawMessage, ReadError>>> Comparer<I> {
    fn mismatch(
        &self,
        m: &RawMessage,
        field: &str,
        recorded: String,
        replayed: String,
    ) -> ReplayError {
        ReplayError::Mismatch(Box::new(Mismatch {
            at: locate(self.index, m),
            field: field.to_string(),
            recorded,
            replayed,
        }))
    }
}

impl<I: Iterator<Item = Result<RawMessage, ReadError>>> Sink for Comparer<I> {
    type Error = ReplayError;

    fn substeps(&self) -> bool {
        self.substeps
    }

    fn record(&mut self, t: u64, rec: Record) -> Result<(), ReplayError> {
        self.buf.clear();
        let ch = fastenc::encode(&mut self.buf, &rec).map_err(|e| {
            ReplayError::Incompatible(format!("cannot encode a replayed message: {e}"))
        })?;
        let m = match self.recorded.next() {
            Some(m) => m?,
            None => {
                let replayed = RawMessage {
                    channel: ch,
                    log_time_ns: t,
                    data: self.buf.clone(),
                };
                return Err(self.mismatch(
                    &replayed,
                    "message",
                    "<end of recording>".into(),
                    "a message".into(),
                ));
            }
        };
        if m.channel != ch {
            return Err(self.mismatch(
                &m,
                "channel",
                m.channel.spec().topic.into(),
                ch.spec().topic.into(),
            ));
        }
        if m.log_time_ns != t {
            return Err(self.mismatch(&m, "log_time", m.log_time_ns.to_string(), t.to_string()));
        }
        if m.data != self.buf {
            let (field, a, b) = first_field_difference(&decode(&m.data), &decode(&self.buf))
                .unwrap_or_else(|| ("message".into(), "other bytes".into(), "other bytes".into()));
            return Err(self.mismatch(&m, &field, a, b));
        }
        self.index += 1;
        Ok(())
    }
}

/// Checks that this program can replay the recording bit for bit.
fn check_compatible(rs: &crate::msg::RunStart) -> Result<(), ReplayError> {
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
    Ok(())
}

/// Replays `recording` (all of it, or the episodes in `episodes`); `on_episode` is called after
/// each replayed episode.
pub fn replay<R: Read>(
    recording: Recording<R>,
    episodes: Option<Range<u32>>,
    mut on_episode: impl FnMut(&EpisodeEnd),
) -> Result<Replayed, ReplayError> {
    let rs = recording.run_start.clone();
    check_compatible(&rs)?;
    let cfg = Config::from_toml(&rs.config_toml)?;
    let sim = Sim::new(&cfg);
    let mut cmp = Comparer {
        recorded: recording,
        index: 0,
        buf: Vec::with_capacity(8192),
        substeps: rs.substeps,
    };
    let Some(range) = episodes else {
        let end = sim.run(&mut cmp, &mut on_episode)?;
        if let Some(extra) = cmp.recorded.next() {
            let m = extra?;
            return Err(cmp.mismatch(&m, "message", "a message".into(), "<end of replay>".into()));
        }
        return Ok(Replayed {
            messages: cmp.index,
            episodes: 0..rs.episodes,
            partial: false,
            slots: end.total_slots,
        });
    };
    if range.start >= range.end || range.end > rs.episodes {
        return Err(ReplayError::Range {
            why: format!("the run has episodes 0..{}", rs.episodes),
            range,
        });
    }
    // Skip to the recorded start of the first episode asked for, and put that message back in
    // front: the replayed episode produces it again.
    let (start_msg, t0_ns) = skip_to_episode(&mut cmp, &range)?;
    let mut from_start = Comparer {
        recorded: std::iter::once(Ok(start_msg)).chain(cmp.recorded),
        index: cmp.index,
        buf: cmp.buf,
        substeps: cmp.substeps,
    };
    replay_range(&sim, &mut from_start, range, t0_ns, &mut on_episode)
}

/// Reads the recording up to the `/episode/start` of `range.start`; returns that message and
/// the episode's start time. `cmp.index` is left at that message's index.
fn skip_to_episode<I: Iterator<Item = Result<RawMessage, ReadError>>>(
    cmp: &mut Comparer<I>,
    range: &Range<u32>,
) -> Result<(RawMessage, u64), ReplayError> {
    loop {
        let Some(m) = cmp.recorded.next() else {
            return Err(ReplayError::Range {
                why: format!("the recording ends before episode {} starts", range.start),
                range: range.clone(),
            });
        };
        let m = m?;
        if m.channel == Channel::EpisodeStart {
            let start: EpisodeStart =
                rmp_serde::from_slice(&m.data).map_err(|e| ReadError::Decode {
                    index: cmp.index,
                    topic: "/episode/start".into(),
                    schema: Channel::EpisodeStart.spec().schema.into(),
                    what: e.to_string(),
                })?;
            if start.episode == range.start {
                return Ok((m, start.t0_ns));
            }
        }
        cmp.index += 1;
    }
}

fn replay_range<I: Iterator<Item = Result<RawMessage, ReadError>>>(
    sim: &Sim,
    cmp: &mut Comparer<I>,
    range: Range<u32>,
    mut t0_ns: u64,
    on_episode: &mut impl FnMut(&EpisodeEnd),
) -> Result<Replayed, ReplayError> {
    let first = cmp.index;
    let mut slots = 0;
    for e in range.clone() {
        let summary = sim.run_episode(e, t0_ns, cmp)?;
        t0_ns += summary.end.t_ns;
        slots += u64::from(summary.end.slots);
        on_episode(&summary.end);
    }
    Ok(Replayed {
        messages: cmp.index - first,
        episodes: range,
        partial: true,
        slots,
    })
}
