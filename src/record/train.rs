//! The IO side of a training run: the training recording (MCAP), the model file and the
//! checkpoints, around the pure [`Trainer`].
//!
//! # Checkpoints and `--resume`
//!
//! A checkpoint, written between episodes, holds the config, the whole [`TrainState`] and every
//! message the recording has received so far (zstd-compressed frames, one blob per checkpoint
//! interval). Resuming writes those messages into a fresh recording, in order, then trains on
//! from the state. The MCAP writer's output is a function of its message sequence only, so the
//! resumed recording and model are byte-identical to an uninterrupted run's. A checkpoint is
//! self-contained: it needs neither the interrupted recording nor any path.

use std::path::{Path, PathBuf};

use serde::Serialize;

use super::RawMessage;
use super::atomic::AtomicFile;
use super::frame::blob_messages;
use super::writer::{AtomicRecording, RecordError};
use crate::config::Config;
use crate::core::world::Sink;
use crate::learn::dqn::Model;
use crate::learn::train::{TrainState, Trainer};
use crate::msg::Message;
use crate::msg::{PROGRAM_VERSION, RunEnd, TrainEpisode};
use checkpoint::CheckpointBodyRef;

mod checkpoint;

pub use checkpoint::CheckpointBody;

/// The magic string of a checkpoint file.
pub const CHECKPOINT_MAGIC: &str = "uwhunt-checkpoint";
/// The checkpoint layout's version (2: the network and Adam moments input-major, the fma
/// arithmetic of `learn::nn`).
pub const CHECKPOINT_VERSION: u32 = 2;

/// What went wrong in a training run's files.
#[derive(Debug, thiserror::Error)]
pub enum TrainError {
    #[error(transparent)]
    Record(#[from] RecordError),
    #[error(transparent)]
    Io(#[from] crate::record::IoError),
    #[error("checkpoint {}: {why}", path.display())]
    Checkpoint {
        path: std::path::PathBuf,
        why: String,
    },
    /// A checkpoint's content is refused (the caller knows the file).
    #[error("checkpoint: {why}")]
    CheckpointContent { why: String },
    /// A signal stopped the run between episodes, after it wrote `checkpoint`; `--resume` from
    /// it gives the bytes an uninterrupted run would have.
    #[error(
        "stopped by {} after {done} of {episodes} episodes; the checkpoint {} holds them, and going on from it (`uwhunt train --resume`; a grid's unit run again) gives the bytes of an uninterrupted run",
        super::stop::signal_name(*.signal),
        checkpoint.display()
    )]
    Stopped {
        signal: i32,
        done: u32,
        episodes: u32,
        checkpoint: std::path::PathBuf,
    },
}

fn io_err(what: &'static str, p: &Path) -> impl FnOnce(std::io::Error) -> TrainError {
    let f = crate::record::IoError::at(what, p);
    move |source| TrainError::Io(f(source))
}

/// Where a training run writes.
#[derive(Debug, Clone)]
pub struct TrainPaths {
    pub model: PathBuf,
    pub recording: PathBuf,
    /// Checkpoints go here as `ep<NNNNNNN>.ckpt` (the episode to go on from).
    pub checkpoints: PathBuf,
}

impl TrainPaths {
    /// The defaults beside `model`: `<stem>.train.mcap` and `<stem>.ckpt/`.
    pub fn beside(model: &Path) -> TrainPaths {
        let stem = model
            .file_stem()
            .map_or_else(|| "model".into(), |s| s.to_string_lossy().into_owned());
        TrainPaths {
            model: model.to_path_buf(),
            recording: model.with_file_name(format!("{stem}.train.mcap")),
            checkpoints: model.with_file_name(format!("{stem}.ckpt")),
        }
    }

    pub fn checkpoint(&self, next_episode: u32) -> PathBuf {
        self.checkpoints.join(format!("ep{next_episode:07}.ckpt"))
    }
}

/// A sink that encodes every record once, keeps the frames for checkpoints and hands them to
/// the MCAP writer.
struct TeeSink {
    out: AtomicRecording,
    frames: Vec<u8>,
}

impl Sink for TeeSink {
    type Error = RecordError;
    fn record(&mut self, log_time_ns: u64, rec: &Message) -> Result<(), RecordError> {
        let mut data = Vec::new();
        let channel = rec.encode(&mut data);
        super::frame::push(&mut self.frames, channel, log_time_ns, &data);
        let written = self.out.sink.write_raw(&RawMessage {
            channel,
            log_time_ns,
            data,
        });
        written.map_err(|e| self.out.at_path(e))
    }
}

/// What a finished training run reports.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TrainSummary {
    pub run: RunEnd,
    pub last: TrainEpisode,
    pub model_hash: String,
    pub episodes: u32,
    pub resumed_from: Option<u32>,
    pub checkpoints_written: u32,
}

/// How a training run starts (made once per run, so the size of `Fresh` costs nothing).
#[allow(clippy::large_enum_variant)]
pub enum Start {
    /// From scratch with this (already training) config.
    Fresh { cfg: Config, record_all_slots: bool },
    /// From a checkpoint.
    Resume(Box<CheckpointBody>),
}

/// Trains to `paths`: the recording and the model appear under their names only when complete;
/// checkpoints every `dqn.checkpoint_every` episodes. `on_episode` sees every episode's record.
pub fn train_to_files(
    start: Start,
    paths: &TrainPaths,
    mut on_episode: impl FnMut(&TrainEpisode),
) -> Result<(TrainSummary, Model), TrainError> {
    let (cfg, record_all, state, log, resumed_from) = begin(start)?;
    let every = cfg.dqn.checkpoint_every;
    create_dirs(paths, every > 0)?;
    let mut trainer = match state {
        Some(s) => Trainer::resume(&cfg, s),
        None => Trainer::new(&cfg),
    };
    // Kept whether or not the run checkpoints: a signal's checkpoint needs them.
    let mut sink = TeeSink {
        out: AtomicRecording::create(&paths.recording, &cfg, false)?,
        frames: Vec::new(),
    };
    let mut blobs = log;
    if resumed_from.is_none() {
        sink.record(0, &Message::RunStart(trainer.run_start()))?;
    } else {
        replay_log(&blobs, &mut sink)?;
    }
    let mut last = None;
    let mut checkpoints_written = 0;
    while !trainer.finished() {
        let e = trainer.next_episode();
        let slots = trainer.records_slots(e, record_all);
        let msg = trainer.train_episode(&mut sink, slots)?;
        on_episode(&msg);
        last = Some(msg);
        let next = trainer.next_episode();
        // Read once: the checkpoint written and the stop reported see the same request.
        let stop = super::stop::requested().filter(|_| !trainer.finished());
        let state = (&mut sink, &mut blobs);
        if between_episodes(&cfg, &trainer, (record_all, stop.is_some()), state, paths)? {
            checkpoints_written += 1;
        }
        if let Some(signal) = stop {
            // The temporary recording goes with `sink`; the checkpoint holds it.
            return Err(TrainError::Stopped {
                signal,
                done: next,
                episodes: cfg.dqn.episodes,
                checkpoint: paths.checkpoint(next),
            });
        }
    }
    let run = trainer.run_end();
    // Both files written and synced before either is renamed, the model last: a failure
    // before the last rename leaves neither under its name.
    let model = trainer.model();
    let model_file = AtomicFile::written(&paths.model, &model.to_bytes())?;
    sink.record(run.sim_duration_ns, &Message::RunEnd(run.clone()))?;
    sink.out.commit()?;
    model_file
        .rename()
        .map_err(io_err("cannot finish", &paths.model))?;
    let last = last.expect("a fresh run trains at least one episode, a resumed one was checked");
    Ok((
        TrainSummary {
            run,
            last,
            model_hash: model.hash(),
            episodes: trainer.next_episode(),
            resumed_from,
            checkpoints_written,
        },
        model,
    ))
}

/// What a run starts from: its config, whether it records every slot, the trainer's state
/// and recording log of a checkpoint, and the episode it goes on from.
type Begun = (Config, bool, Option<TrainState>, Vec<Vec<u8>>, Option<u32>);

fn begin(start: Start) -> Result<Begun, TrainError> {
    Ok(match start {
        Start::Fresh {
            cfg,
            record_all_slots,
        } => (cfg, record_all_slots, None, Vec::new(), None),
        Start::Resume(body) => {
            let cfg = body.config()?;
            let from = body.state.next_episode;
            if from >= cfg.dqn.episodes {
                return Err(TrainError::CheckpointContent {
                    why: "the checkpoint is of a finished run: nothing left to train".into(),
                });
            }
            (
                cfg,
                body.record_all_slots,
                Some(body.state),
                body.log,
                Some(from),
            )
        }
    })
}

/// Between episodes: a checkpoint when one is due or a signal has asked to stop (the run then
/// ends with it); otherwise, without periodic checkpoints, the kept frames compressed once
/// they are many. Returns whether a checkpoint was written.
fn between_episodes(
    cfg: &Config,
    trainer: &Trainer,
    (record_all, stop): (bool, bool),
    (sink, blobs): (&mut TeeSink, &mut Vec<Vec<u8>>),
    paths: &TrainPaths,
) -> Result<bool, TrainError> {
    let every = cfg.dqn.checkpoint_every;
    let next = trainer.next_episode();
    if trainer.finished() {
        return Ok(false);
    }
    if (every > 0 && next.is_multiple_of(every)) || stop {
        if every == 0 {
            create_dirs(paths, true)?;
        }
        write_checkpoint(cfg, trainer, record_all, sink, blobs, paths, next)?;
        return Ok(true);
    }
    if every == 0 && sink.frames.len() >= FRAMES_BLOB_BYTES {
        // No periodic checkpoint: the frames kept for a signal's are compressed as they come,
        // so memory stays a fraction of the recording's size.
        blobs.push(compress_frames(sink, paths)?);
    }
    Ok(false)
}

/// The directories of the model, the recording and (when checkpointing) the checkpoints.
fn create_dirs(paths: &TrainPaths, checkpoints: bool) -> Result<(), TrainError> {
    for p in [&paths.model, &paths.recording] {
        if let Some(dir) = p.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir).map_err(io_err("cannot create directory", dir))?;
        }
    }
    if checkpoints {
        std::fs::create_dir_all(&paths.checkpoints)
            .map_err(io_err("cannot create directory", &paths.checkpoints))?;
    }
    Ok(())
}

/// A resumed run's recording so far (the checkpoint's compressed frames) written again.
fn replay_log(blobs: &[Vec<u8>], sink: &mut TeeSink) -> Result<(), TrainError> {
    for blob in blobs {
        let msgs = blob_messages(blob).map_err(|why| TrainError::CheckpointContent { why })?;
        for m in msgs {
            let written = sink.out.sink.write_raw(&m);
            written.map_err(|e| sink.out.at_path(e))?;
        }
    }
    Ok(())
}

/// The checkpoint before episode `next`: the trainer's state and the recording's messages so
/// far (the frames since the last checkpoint compressed onto `blobs`), written atomically.
fn write_checkpoint(
    cfg: &Config,
    trainer: &Trainer,
    record_all: bool,
    sink: &mut TeeSink,
    blobs: &mut Vec<Vec<u8>>,
    paths: &TrainPaths,
    next: u32,
) -> Result<(), TrainError> {
    blobs.push(compress_frames(sink, paths)?);
    let config_toml = cfg.to_canonical_toml();
    let body = CheckpointBodyRef {
        program_version: PROGRAM_VERSION,
        config_toml: &config_toml,
        record_all_slots: record_all,
        state: trainer.state_view(),
        log: blobs,
    };
    let path = paths.checkpoint(next);
    let mut a = AtomicFile::create(&path).map_err(io_err("cannot create", &path))?;
    let mut f = std::io::BufWriter::new(a.take());
    body.write_to(&mut f)
        .map_err(io_err("cannot write", &path))?;
    let f = f
        .into_inner()
        .map_err(|e| io_err("cannot write", &path)(e.into_error()))?;
    a.commit_file(f).map_err(io_err("cannot finish", &path))?;
    Ok(())
}

/// Uncompressed frames at which a run without periodic checkpoints compresses them.
const FRAMES_BLOB_BYTES: usize = 8 << 20;

/// The frames kept since the last blob, compressed into the next.
fn compress_frames(sink: &mut TeeSink, paths: &TrainPaths) -> Result<Vec<u8>, TrainError> {
    let frames = std::mem::take(&mut sink.frames);
    zstd::bulk::compress(&frames, 3).map_err(io_err("cannot compress", &paths.checkpoints))
}

/// Writes `bytes` to `path` atomically.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), TrainError> {
    Ok(super::write_atomic(path, bytes)?)
}
