//! The environment's recording, which keeps what was run: every complete episode is kept
//! (its messages encoded once, compressed as it ends) and the file is written when the run's
//! last episode ends or when the environment is closed, whichever comes first. A run closed
//! after k of its `run.episodes` episodes is recorded as the run of k episodes it was: its
//! config says `run.episodes = k`, so `uwhunt replay` re-simulates exactly those. An episode cut
//! off in the middle is not written (the world recorded nothing of it that a replay could
//! re-simulate to its end).

use std::path::{Path, PathBuf};

use super::EnvError;
use crate::config::Config;
use crate::core::world::{RunAccumulator, Sim, Sink};
use crate::msg::{EpisodeEnd, Message};
use crate::record::{AtomicFile, AtomicRecording, RecordError};

/// A run being recorded.
pub(super) struct Recorder {
    path: PathBuf,
    /// The seed was given (the first reset): the run has begun.
    pub(super) started: bool,
    totals: RunAccumulator,
    /// Complete episodes.
    pub(super) episodes: u32,
    /// The episode being stepped: its messages' frames.
    current: Vec<u8>,
    /// The complete episodes' frames, zstd-compressed, one blob per episode.
    blobs: Vec<Vec<u8>>,
}

/// What closing a recording wrote.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Closed {
    pub path: PathBuf,
    /// The complete episodes the file holds (0: no file was written).
    pub episodes: u32,
    /// The run's `run.episodes`.
    pub planned: u32,
    /// The episode cut off in the middle, and the slots it had run, if one was.
    pub cut_off: Option<(u32, u32)>,
}

impl Recorder {
    /// A recording to `path`, which is checked now: a file is made under a temporary name
    /// beside it and removed, so a path that cannot be written is refused at once.
    pub(super) fn create(path: &Path) -> Result<Recorder, EnvError> {
        AtomicFile::create(path)
            .map_err(crate::record::IoError::at("cannot create", path))
            .map_err(RecordError::from)?;
        Ok(Recorder {
            path: path.to_path_buf(),
            started: false,
            totals: RunAccumulator::default(),
            episodes: 0,
            current: Vec::new(),
            blobs: Vec::new(),
        })
    }

    /// The sink of the episode being stepped.
    pub(super) fn frames(&mut self) -> &mut Vec<u8> {
        &mut self.current
    }

    /// An episode ended: its messages join the complete ones.
    pub(super) fn episode_ended(&mut self, end: &EpisodeEnd) -> Result<(), EnvError> {
        self.totals.add(end);
        self.episodes += 1;
        let frames = std::mem::take(&mut self.current);
        let blob = zstd::bulk::compress(&frames, 1).map_err(RecordError::Write)?;
        self.blobs.push(blob);
        Ok(())
    }

    /// Writes the complete episodes as the run of `cfg` (its seed the run's) that they are:
    /// `run.episodes` set to their number, `t_end_ns` the end of the last. `cut_off` is the
    /// episode being stepped, if any. No complete episode: no file.
    pub(super) fn finish(
        self,
        cfg: &Config,
        t_end_ns: u64,
        cut_off: Option<(u32, u32)>,
    ) -> Result<Closed, EnvError> {
        let closed = Closed {
            path: self.path.clone(),
            episodes: self.episodes,
            planned: cfg.run.episodes,
            cut_off,
        };
        if self.episodes == 0 {
            return Ok(closed);
        }
        let mut cfg = cfg.clone();
        cfg.run.episodes = self.episodes;
        let mut file = AtomicRecording::create(&self.path, &cfg, false)?;
        let start = Sim::new(&cfg).run_start(false, None);
        file.sink.record(0, &Message::RunStart(start))?;
        for blob in &self.blobs {
            let msgs = crate::record::frame::blob_messages(blob)
                .map_err(|e| RecordError::Write(std::io::Error::other(e)))?;
            for m in &msgs {
                let written = file.sink.write_raw(m);
                written.map_err(|e| file.at_path(e))?;
            }
        }
        let run_end = self.totals.finish(t_end_ns);
        file.sink.record(t_end_ns, &Message::RunEnd(run_end))?;
        file.commit()?;
        Ok(closed)
    }
}

/// The sink of a step: the recording's frames when recording, else one that wants nothing
/// (and so the world builds no records, as with [`crate::core::world::NullSink`]).
pub(super) struct EnvSink<'a>(pub(super) Option<&'a mut Vec<u8>>);

impl Sink for EnvSink<'_> {
    type Error = RecordError;

    fn enabled(&self) -> bool {
        self.0.is_some()
    }

    fn record(&mut self, log_time_ns: u64, rec: &Message) -> Result<(), RecordError> {
        if let Some(frames) = &mut self.0 {
            let mut data = Vec::new();
            let channel = rec.encode(&mut data);
            crate::record::frame::push(frames, channel, log_time_ns, &data);
        }
        Ok(())
    }
}
