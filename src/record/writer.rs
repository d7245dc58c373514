//! The MCAP writer: a [`Sink`] that encodes each record as a named msgpack map.

use std::collections::BTreeMap;
use std::io::{BufWriter, Cursor, Seek, Write};
use std::path::Path;
use std::thread::JoinHandle;

use super::mcapw::McapWriter;
use super::pipe::{Closed, FrameReceiver, FrameSender, pipe};
use super::{AtomicFile, PROFILE};
use crate::config::Config;
use crate::core::rng::STREAM_DERIVATION_VERSION;
use crate::core::world::Sink;
use crate::msg::Message;
use crate::msg::{CHANNELS, EpisodeEnd, FORMAT_VERSION, PROGRAM_VERSION, RunEnd, SCHEMAS};
use crate::policies::World;

/// Why a recording could not be written.
#[derive(Debug, thiserror::Error)]
pub enum RecordError {
    /// The stream could not be written (the OS's error is the source).
    #[error("cannot write the MCAP stream")]
    Write(#[from] std::io::Error),
    #[error(transparent)]
    Io(#[from] crate::record::IoError),
    /// The writer thread (not a file) failed.
    #[error("{what}: {source}")]
    Thread {
        what: &'static str,
        source: std::io::Error,
    },
    /// The config needs a trained model (dqn hunters or a dqn target); record a `Sim` made
    /// with [`Sim::with_model`] instead.
    #[error(transparent)]
    Model(#[from] crate::learn::dqn::ModelError),
    /// A signal stopped the run ([`record_sim_to_path`] polls it at every message).
    #[error(transparent)]
    Interrupted(#[from] super::stop::Interrupted),
}

/// zstd level of the chunks (part of the format: it changes the bytes). zstd is used
/// single-threaded, one call per chunk, so the bytes do not depend on the thread count.
pub const ZSTD_LEVEL: i32 = 1;

/// Uncompressed size at which a chunk is closed.
pub const CHUNK_BYTES: usize = 1024 * 1024;

/// Writes records to an MCAP stream.
///
/// The simulation thread encodes each record to msgpack into a [`pipe`](super::pipe); one
/// writer thread owns the [`McapWriter`] and does the chunking, zstd compression and CRCs. The
/// writer sees exactly the same sequence of messages whatever the timing, so the bytes do not
/// depend on threads; the pipeline only lets compression run beside the simulation.
pub struct McapSink<W: Write + Seek + Send + 'static> {
    pipe: FrameSender,
    worker: Option<JoinHandle<Result<W, RecordError>>>,
    substeps: bool,
}

/// The writer thread's state.
struct Encoder<W: Write + Seek> {
    writer: McapWriter<W>,
    channel_ids: Vec<u16>,
    sequences: Vec<u32>,
}

impl<W: Write + Seek> Encoder<W> {
    fn run(mut self, frames: FrameReceiver) -> Result<W, RecordError> {
        frames.for_each(|ch, log_time, data| {
            let ch = ch as usize;
            let sequence = self.sequences[ch];
            self.sequences[ch] = sequence.wrapping_add(1);
            self.writer
                .write_message(self.channel_ids[ch], sequence, log_time, log_time, data)
        })?;
        Ok(self.writer.finish()?)
    }
}

impl<W: Write + Seek + Send + 'static> McapSink<W> {
    /// Starts a recording of `cfg` on `out`: header, schemas, channels and the metadata record.
    pub fn new(out: W, cfg: &Config, substeps: bool) -> Result<Self, RecordError> {
        let library = format!("uwhunt {PROGRAM_VERSION}");
        let mut writer = McapWriter::new(out, PROFILE, &library, ZSTD_LEVEL, CHUNK_BYTES)?;
        let mut channel_ids = Vec::with_capacity(CHANNELS.len());
        for (spec, schema) in CHANNELS.iter().zip(SCHEMAS) {
            let sid = writer.add_schema(spec.schema, "jsonschema", schema.as_bytes())?;
            let mut meta = BTreeMap::new();
            meta.insert("format_version".to_string(), FORMAT_VERSION.to_string());
            channel_ids.push(writer.add_channel(sid, spec.topic, "msgpack", &meta)?);
        }
        let mut metadata = BTreeMap::new();
        metadata.insert("program".into(), crate::msg::PROGRAM.into());
        metadata.insert("program_version".into(), PROGRAM_VERSION.into());
        metadata.insert("format_version".into(), FORMAT_VERSION.to_string());
        metadata.insert(
            "stream_derivation_version".into(),
            STREAM_DERIVATION_VERSION.to_string(),
        );
        metadata.insert("seed".into(), cfg.run.seed.to_string());
        metadata.insert("config_digest".into(), cfg.digest());
        metadata.insert("config_toml".into(), cfg.to_canonical_toml());
        writer.write_metadata("uwhunt", &metadata)?;
        let encoder = Encoder {
            writer,
            channel_ids,
            sequences: vec![0; CHANNELS.len()],
        };
        let (pipe, frames) = pipe();
        let worker = std::thread::Builder::new()
            .name("uwhunt-mcap-writer".into())
            .spawn(move || encoder.run(frames))
            .map_err(|source| RecordError::Thread {
                what: "cannot start the writer thread",
                source,
            })?;
        Ok(McapSink {
            pipe,
            worker: Some(worker),
            substeps,
        })
    }

    /// The writer stopped early: its error says why.
    fn writer_error(&mut self) -> RecordError {
        match self.join() {
            Err(e) => e,
            Ok(_) => RecordError::Thread {
                what: "the writer thread stopped early",
                source: std::io::Error::other("writer thread ended"),
            },
        }
    }

    /// Writes an already-encoded message as it is (for tools that rewrite recordings).
    pub fn write_raw(&mut self, m: &super::RawMessage) -> Result<(), RecordError> {
        self.pipe.push_raw(m).map_err(|Closed| self.writer_error())
    }

    fn join(&mut self) -> Result<W, RecordError> {
        let _ = self.pipe.finish();
        let worker = self
            .worker
            .take()
            .expect("the writer thread is joined once");
        match worker.join() {
            Ok(r) => r,
            Err(panic) => std::panic::resume_unwind(panic),
        }
    }

    /// Writes the remaining messages and the summary section and returns the stream.
    pub fn finish(mut self) -> Result<W, RecordError> {
        if self.pipe.finish().is_err() {
            return Err(self.writer_error());
        }
        self.join()
    }
}

impl<W: Write + Seek + Send + 'static> Drop for McapSink<W> {
    fn drop(&mut self) {
        // Dropped without finish (an error upstream): stop the writer and discard its result.
        let _ = self.pipe.finish();
        if let Some(w) = self.worker.take() {
            let _ = w.join();
        }
    }
}

impl<W: Write + Seek + Send + 'static> Sink for McapSink<W> {
    type Error = RecordError;

    fn substeps(&self) -> bool {
        self.substeps
    }

    fn record(&mut self, t: u64, rec: &Message) -> Result<(), RecordError> {
        self.pipe.push(t, rec).map_err(|Closed| self.writer_error())
    }
}

/// Writes `messages` (the first a `/run/start`) as a recording, each message's bytes as they
/// are: what a tool that edits a recording (or a test that tampers with one) needs.
pub fn write_raw_recording(messages: &[super::RawMessage]) -> Result<Vec<u8>, RecordError> {
    let rs: crate::msg::RunStart = messages
        .first()
        .and_then(|m| rmp_serde::from_slice(&m.data).ok())
        .ok_or_else(|| {
            RecordError::Write(std::io::Error::other(
                "the first message must be a /run/start",
            ))
        })?;
    let cfg = Config::from_recorded_toml(&rs.config_toml)
        .map_err(|e| RecordError::Write(std::io::Error::other(e.to_string())))?;
    let mut sink = McapSink::new(Cursor::new(Vec::new()), &cfg, rs.substeps)?;
    for m in messages {
        sink.write_raw(m)?;
    }
    Ok(sink.finish()?.into_inner())
}

/// Records a whole run of `cfg` into memory.
pub fn record_run_to_vec(
    cfg: &Config,
    substeps: bool,
    on_episode: impl FnMut(&EpisodeEnd),
) -> Result<(Vec<u8>, RunEnd), RecordError> {
    record_sim_to_vec(
        &crate::policies::World::new(cfg, None)?,
        substeps,
        on_episode,
    )
}

/// Records a whole run of `sim` (a config with its model, if any) into memory.
pub fn record_sim_to_vec(
    sim: &World,
    substeps: bool,
    on_episode: impl FnMut(&EpisodeEnd),
) -> Result<(Vec<u8>, RunEnd), RecordError> {
    let mut sink = McapSink::new(Cursor::new(Vec::new()), &sim.cfg, substeps)?;
    let end = sim.run(&mut sink, on_episode)?;
    Ok((sink.finish()?.into_inner(), end))
}

/// Records a whole run of `cfg` to `path`, atomically: the file appears under `path` only when
/// complete (see [`AtomicFile`]).
pub fn record_run_to_path(
    cfg: &Config,
    path: &Path,
    substeps: bool,
    on_episode: impl FnMut(&EpisodeEnd),
) -> Result<RunEnd, RecordError> {
    record_sim_to_path(
        &crate::policies::World::new(cfg, None)?,
        path,
        substeps,
        on_episode,
    )
}

/// [`record_run_to_path`] for a `sim` (a config with its model, if any).
pub fn record_sim_to_path(
    sim: &World,
    path: &Path,
    substeps: bool,
    on_episode: impl FnMut(&EpisodeEnd),
) -> Result<RunEnd, RecordError> {
    let mut file = AtomicRecording::create(path, &sim.cfg, substeps)?;
    let end = (sim.run(&mut Stoppable(&mut file.sink), on_episode)).map_err(|e| file.at_path(e))?;
    file.commit()?;
    Ok(end)
}

/// A sink that refuses the next record once a signal has asked to stop (see
/// [`super::stop`]), so the run ends at once and its temporary file is removed.
struct Stoppable<'a, S>(&'a mut S);

impl<S: Sink<Error = RecordError>> Sink for Stoppable<'_, S> {
    type Error = RecordError;
    fn enabled(&self) -> bool {
        self.0.enabled()
    }
    fn substeps(&self) -> bool {
        self.0.substeps()
    }
    fn record(&mut self, log_time_ns: u64, rec: &Message) -> Result<(), RecordError> {
        super::stop::check()?;
        self.0.record(log_time_ns, rec)
    }
}

/// A recording being written to a file that appears under its name only when complete (see
/// [`AtomicFile`]): record into `sink`, then [`AtomicRecording::commit`].
pub struct AtomicRecording {
    pub sink: McapSink<BufWriter<super::fault::Out>>,
    atomic: AtomicFile,
    path: std::path::PathBuf,
}

impl AtomicRecording {
    pub fn create(path: &Path, cfg: &Config, substeps: bool) -> Result<Self, RecordError> {
        let mut atomic =
            AtomicFile::create(path).map_err(crate::record::IoError::at("cannot create", path))?;
        let file = atomic.take();
        Ok(AtomicRecording {
            sink: McapSink::new(BufWriter::new(file), cfg, substeps)
                .map_err(|e| at_path(e, path))?,
            atomic,
            path: path.to_path_buf(),
        })
    }

    /// Writes the summary, syncs and renames the file to its final name.
    pub fn commit(self) -> Result<(), RecordError> {
        let path = self.path;
        let at = |e: RecordError| at_path(e, &path);
        let file = self
            .sink
            .finish()
            .map_err(at)?
            .into_inner()
            .map_err(|e| crate::record::IoError::at("cannot write", &path)(e.into_error()))?;
        self.atomic
            .commit_file(file)
            .map_err(crate::record::IoError::at("cannot finish", &path))?;
        Ok(())
    }

    /// `e` with the file's name when it is a write error of the stream (what the writer
    /// thread reports without a path).
    pub fn at_path(&self, e: RecordError) -> RecordError {
        at_path(e, &self.path)
    }
}

fn at_path(e: RecordError, path: &Path) -> RecordError {
    match e {
        RecordError::Write(error) => RecordError::Io(crate::record::IoError {
            what: "cannot write",
            path: path.to_path_buf(),
            error,
        }),
        e => e,
    }
}
