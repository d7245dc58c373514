//! The MCAP writer: a [`Sink`] that encodes each record as a named msgpack map.

use std::collections::BTreeMap;
use std::io::{BufWriter, Cursor, Seek, Write};
use std::path::Path;
use std::sync::mpsc::{Receiver, SyncSender, sync_channel};
use std::thread::JoinHandle;

use super::mcapw::McapWriter;
use super::{AtomicFile, PROFILE, fastenc};
use crate::config::Config;
use crate::core::rng::STREAM_DERIVATION_VERSION;
use crate::core::world::{Record, Sim, Sink};
use crate::msg::{CHANNELS, EpisodeEnd, FORMAT_VERSION, PROGRAM_VERSION, RunEnd, SCHEMAS};

/// Why a recording could not be written.
#[derive(Debug, thiserror::Error)]
pub enum RecordError {
    #[error("MCAP write failed: {0}")]
    Write(#[from] std::io::Error),
    #[error("msgpack encoding failed: {0}")]
    Encode(#[from] rmp_serde::encode::Error),
    #[error("{what} {path}: {source}")]
    Io {
        what: &'static str,
        path: String,
        source: std::io::Error,
    },
}

/// zstd level of the chunks (part of the format: it changes the bytes). zstd is used
/// single-threaded, one call per chunk, so the bytes do not depend on the thread count.
pub const ZSTD_LEVEL: i32 = 1;

/// Uncompressed size at which a chunk is closed.
pub const CHUNK_BYTES: usize = 1024 * 1024;

/// Bytes of encoded messages the simulation hands to the writer thread at a time.
const BATCH_BYTES: usize = 256 * 1024;

/// A batch frames each message as: channel index (u8), log time (u64 LE), length (u32 LE),
/// then the msgpack bytes.
const FRAME_HEADER: usize = 1 + 8 + 4;

/// Writes records to an MCAP stream.
///
/// The simulation thread encodes each record to msgpack into a batch; full batches go over a
/// bounded channel to one writer thread that owns the [`McapWriter`] and does the chunking,
/// zstd compression and CRCs. The writer sees exactly the same sequence of messages whatever
/// the timing, so the bytes do not depend on threads; the pipeline only lets compression run
/// beside the simulation on a second core.
pub struct McapSink<W: Write + Seek + Send + 'static> {
    batch: Vec<u8>,
    tx: Option<SyncSender<Vec<u8>>>,
    /// Emptied batches coming back from the writer thread, to reuse: a fresh 320 KiB buffer
    /// per batch would cost an mmap and page faults each time.
    spare: Receiver<Vec<u8>>,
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
    fn run(mut self, rx: Receiver<Vec<u8>>, spare: SyncSender<Vec<u8>>) -> Result<W, RecordError> {
        for mut batch in rx {
            let mut at = 0;
            while at < batch.len() {
                let h = &batch[at..at + FRAME_HEADER];
                let ch = usize::from(h[0]);
                let log_time = u64::from_le_bytes(h[1..9].try_into().expect("8 bytes"));
                let len = u32::from_le_bytes(h[9..13].try_into().expect("4 bytes")) as usize;
                let data = &batch[at + FRAME_HEADER..at + FRAME_HEADER + len];
                let sequence = self.sequences[ch];
                self.sequences[ch] = sequence.wrapping_add(1);
                self.writer.write_message(
                    self.channel_ids[ch],
                    sequence,
                    log_time,
                    log_time,
                    data,
                )?;
                at += FRAME_HEADER + len;
            }
            batch.clear();
            // The simulation may have stopped taking spares; then the buffer is just freed.
            let _ = spare.try_send(batch);
        }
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
        let (tx, rx) = sync_channel::<Vec<u8>>(8);
        let (spare_tx, spare_rx) = sync_channel::<Vec<u8>>(10);
        let worker = std::thread::Builder::new()
            .name("uwhunt-mcap-writer".into())
            .spawn(move || encoder.run(rx, spare_tx))
            .map_err(|source| RecordError::Io {
                what: "cannot start the writer thread",
                path: String::new(),
                source,
            })?;
        Ok(McapSink {
            batch: Vec::with_capacity(BATCH_BYTES + 64 * 1024),
            tx: Some(tx),
            spare: spare_rx,
            worker: Some(worker),
            substeps,
        })
    }

    /// Frames one record: its channel, log time, length and msgpack bytes.
    fn encode(&mut self, log_time_ns: u64, rec: &Record) -> Result<(), RecordError> {
        let at = self.batch.len();
        self.batch.extend_from_slice(&[0; FRAME_HEADER]);
        let ch = fastenc::encode(&mut self.batch, rec)?;
        let len =
            u32::try_from(self.batch.len() - at - FRAME_HEADER).expect("a message is under 4 GiB");
        self.batch[at] = ch as u8;
        self.batch[at + 1..at + 9].copy_from_slice(&log_time_ns.to_le_bytes());
        self.batch[at + 9..at + FRAME_HEADER].copy_from_slice(&len.to_le_bytes());
        if self.batch.len() >= BATCH_BYTES {
            self.flush_batch()?;
        }
        Ok(())
    }

    /// Writes an already-encoded message as it is (for tools that rewrite recordings).
    pub fn write_raw(&mut self, m: &super::RawMessage) -> Result<(), RecordError> {
        let len = u32::try_from(m.data.len()).expect("a message is under 4 GiB");
        self.batch.push(m.channel as u8);
        self.batch.extend_from_slice(&m.log_time_ns.to_le_bytes());
        self.batch.extend_from_slice(&len.to_le_bytes());
        self.batch.extend_from_slice(&m.data);
        if self.batch.len() >= BATCH_BYTES {
            self.flush_batch()?;
        }
        Ok(())
    }

    fn flush_batch(&mut self) -> Result<(), RecordError> {
        if self.batch.is_empty() {
            return Ok(());
        }
        let next = self
            .spare
            .try_recv()
            .unwrap_or_else(|_| Vec::with_capacity(BATCH_BYTES + 64 * 1024));
        let full = std::mem::replace(&mut self.batch, next);
        let tx = self.tx.as_ref().expect("the channel is open until finish");
        if tx.send(full).is_err() {
            // The writer stopped early: its error says why.
            return Err(match self.join() {
                Err(e) => e,
                Ok(_) => RecordError::Io {
                    what: "the writer thread stopped early",
                    path: String::new(),
                    source: std::io::Error::other("writer thread ended"),
                },
            });
        }
        Ok(())
    }

    fn join(&mut self) -> Result<W, RecordError> {
        self.tx.take();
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
        self.flush_batch()?;
        self.join()
    }
}

impl<W: Write + Seek + Send + 'static> Drop for McapSink<W> {
    fn drop(&mut self) {
        // Dropped without finish (an error upstream): stop the writer and discard its result.
        self.tx.take();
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

    fn record(&mut self, t: u64, rec: Record) -> Result<(), RecordError> {
        self.encode(t, &rec)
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
    let cfg = Config::from_toml(&rs.config_toml)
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
    let mut sink = McapSink::new(Cursor::new(Vec::new()), cfg, substeps)?;
    let end = Sim::new(cfg).run(&mut sink, on_episode)?;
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
    let io = |what: &'static str, p: &Path| {
        let path = p.display().to_string();
        move |source| RecordError::Io { what, path, source }
    };
    let mut atomic = AtomicFile::create(path).map_err(io("cannot create", path))?;
    let tmp = atomic.temp_path().to_path_buf();
    let file = atomic.take();
    let mut sink = McapSink::new(BufWriter::new(file), cfg, substeps)?;
    let end = Sim::new(cfg).run(&mut sink, on_episode)?;
    let buffered = sink.finish()?;
    let file = buffered.into_inner().map_err(|e| RecordError::Io {
        what: "cannot write",
        path: tmp.display().to_string(),
        source: e.into_error(),
    })?;
    atomic
        .commit_file(file)
        .map_err(io("cannot finish", path))?;
    Ok(end)
}
