//! Replay of a training recording (`uwhunt train`'s `.train.mcap`): its hunters learned while it
//! ran, so it is reproduced by training again from the recorded config and seed (the learner's
//! every draw comes from the run's named streams) and comparing each message the new training
//! writes with the recorded one: every `/train/episode` and every recorded slot, byte for byte,
//! the first difference named down to the field as in any replay.
//!
//! Which episodes have recorded slots is read from the file (an episode whose next recorded
//! message is its `/episode/start`): `--record-slots` is not in the config. It cannot hide a
//! difference: the `/train/episode` message says whether its slots were recorded, and it is
//! compared too.
//!
//! A range (`episodes = Some(a..b)`) trains episodes 0..b and compares them all, or, given the
//! checkpoint the training wrote before episode n <= a, goes on from its state and compares
//! episodes n..b only; the recording's messages before episode n are read past, unchecked. A
//! range to the training's end compares its `/run/end` too, and that nothing follows.
//! The comparison runs on the training's thread: training, not reading, is what costs.

use std::collections::BTreeSet;
use std::io::Read;
use std::iter::Peekable;
use std::ops::Range;
use std::path::{Path, PathBuf};

use super::replay::{ReplayError, Replayed, check_compatible, compare_one, mismatch};
use super::train::CheckpointBody;
use super::{RawMessage, ReadError, Recording};
use crate::config::Config;
use crate::core::world::Sink;
use crate::learn::train::Trainer;
use crate::msg::{Channel, Message, TrainEpisode};

/// The training's sink: each message it writes, compared with the next recorded one.
struct CompareSink<I: Iterator<Item = Result<RawMessage, ReadError>>> {
    recorded: Peekable<I>,
    index: u64,
    present: Option<BTreeSet<Channel>>,
    data: Vec<u8>,
}

impl<I: Iterator<Item = Result<RawMessage, ReadError>>> Sink for CompareSink<I> {
    type Error = ReplayError;

    fn record(&mut self, t: u64, rec: &Message) -> Result<(), ReplayError> {
        self.data.clear();
        let ch = rec.encode(&mut self.data);
        let next = self.recorded.next();
        compare_one(self.index, next, ch, t, &self.data, self.present.as_ref())?;
        self.index += 1;
        Ok(())
    }
}

impl<I: Iterator<Item = Result<RawMessage, ReadError>>> CompareSink<I> {
    /// Whether the next recorded message starts an episode's slots.
    fn slots_follow(&mut self) -> bool {
        matches!(self.recorded.peek(), Some(Ok(m)) if m.channel == Channel::EpisodeStart)
    }
}

/// Replays the training recording `recording` (its `/run/start` says `training`): trains again
/// and compares, whole or over `episodes`, from `checkpoint` when given (the one written before
/// an episode at or before the range's start). `on_episode` sees every trained episode.
pub fn replay_training<R: Read>(
    mut recording: Recording<R>,
    episodes: Option<Range<u32>>,
    checkpoint: Option<CheckpointBody>,
    mut on_episode: impl FnMut(&TrainEpisode),
) -> Result<Replayed, ReplayError> {
    let rs = recording.run_start.clone();
    check_compatible(&rs)?;
    let cfg = Config::from_recorded_toml(&rs.config_toml)?;
    let total = cfg.dqn.episodes;
    if let Some(r) = &episodes
        && (r.start >= r.end || r.end > total)
    {
        return Err(ReplayError::Range {
            range: r.clone(),
            why: format!("the training has episodes 0..{total}"),
        });
    }
    let end = episodes.as_ref().map_or(total, |r| r.end);
    let (mut trainer, from) = match checkpoint {
        None => (Trainer::new(&cfg), 0),
        Some(body) => resume_from(body, &rs.config_toml, &cfg, episodes.as_ref())?,
    };
    let present = recording.summary_channels().cloned();
    let mut index = 0;
    if from > 0 {
        index = skip_episodes(&mut recording, from)?;
    }
    let mut sink = CompareSink {
        recorded: recording.peekable(),
        index,
        present,
        data: Vec::new(),
    };
    if from == 0 {
        sink.record(0, &Message::RunStart(trainer.run_start()))?;
    }
    let mut slots = 0u64;
    while trainer.next_episode() < end {
        let record_slots = sink.slots_follow();
        let msg = trainer.train_episode(&mut sink, record_slots)?;
        slots += u64::from(msg.slots);
        on_episode(&msg);
    }
    let whole = from == 0 && end == total;
    // To the training's end (from episode 0 or a checkpoint): its /run/end and nothing after.
    if end == total {
        let run = trainer.run_end();
        sink.record(run.sim_duration_ns, &Message::RunEnd(run))?;
        if let Some(extra) = sink.recorded.next() {
            let m = extra?;
            return Err(mismatch(
                sink.index,
                &m,
                "message",
                "a message".into(),
                "<end of replay>".into(),
            ));
        }
    }
    Ok(Replayed {
        messages: sink.index - index,
        episodes: from..end,
        partial: !whole,
        slots,
    })
}

/// The trainer of `body`'s state and the episode it goes on from, checked to be this
/// recording's (the same config) and at or before the range's start.
fn resume_from(
    body: CheckpointBody,
    recorded_toml: &str,
    cfg: &Config,
    range: Option<&Range<u32>>,
) -> Result<(Trainer, u32), ReplayError> {
    if body.config_toml != recorded_toml {
        return Err(ReplayError::Incompatible(
            "the checkpoint is of another training (its config differs from the recording's)"
                .into(),
        ));
    }
    let from = body.state.next_episode;
    if let Some(r) = range
        && from > r.start
    {
        return Err(ReplayError::Range {
            range: r.clone(),
            why: format!("the checkpoint goes on from episode {from}, after the range's start"),
        });
    }
    Ok((Trainer::resume(cfg, body.state), from))
}

/// Reads the recording past episode `from - 1`'s `/train/episode`; returns the index of the
/// next message.
fn skip_episodes<R: Read>(recording: &mut Recording<R>, from: u32) -> Result<u64, ReplayError> {
    let mut index = 0u64;
    for m in recording.by_ref() {
        let m = m?;
        index += 1;
        if m.channel == Channel::TrainEpisode {
            let e: TrainEpisode =
                rmp_serde::from_slice(&m.data).map_err(|e| ReadError::Decode {
                    index: index - 1,
                    topic: "/train/episode".into(),
                    schema: Channel::TrainEpisode.spec().schema.into(),
                    what: e.to_string(),
                })?;
            if e.episode + 1 == from {
                return Ok(index);
            }
        }
    }
    Err(ReplayError::Range {
        range: from..from + 1,
        why: format!("the recording ends before episode {from}"),
    })
}

/// The checkpoint in `dir` that goes on from the latest episode at or before `episode`
/// (`ep<N>.ckpt` with N <= `episode`), if there is one.
pub fn checkpoint_at_or_before(
    dir: &Path,
    episode: u32,
) -> Result<Option<PathBuf>, super::IoError> {
    let entries = std::fs::read_dir(dir).map_err(super::IoError::at("cannot list", dir))?;
    let mut best: Option<(u32, PathBuf)> = None;
    for entry in entries {
        let entry = entry.map_err(super::IoError::at("cannot list", dir))?;
        let name = entry.file_name();
        let n = name.to_str().and_then(|s| {
            s.strip_prefix("ep")?
                .strip_suffix(".ckpt")?
                .parse::<u32>()
                .ok()
        });
        if let Some(n) = n
            && n <= episode
            && best.as_ref().is_none_or(|(b, _)| n > *b)
        {
            best = Some((n, entry.path()));
        }
    }
    Ok(best.map(|(_, p)| p))
}
