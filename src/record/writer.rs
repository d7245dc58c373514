//! The MCAP writer: a [`Sink`] that encodes each record as a named msgpack map.

use std::collections::BTreeMap;
use std::io::{BufWriter, Cursor, Seek, Write};
use std::path::Path;

use mcap::records::{MessageHeader, Metadata};
use mcap::{Compression, WriteOptions};
use serde::Serialize;

use super::{AtomicFile, PROFILE};
use crate::config::Config;
use crate::core::rng::STREAM_DERIVATION_VERSION;
use crate::core::world::{Record, Sim, Sink};
use crate::msg::{Channel, EpisodeEnd, RunEnd, CHANNELS, FORMAT_VERSION, PROGRAM_VERSION, SCHEMAS};

/// Why a recording could not be written.
#[derive(Debug, thiserror::Error)]
pub enum RecordError {
    #[error("MCAP write failed: {0}")]
    Mcap(#[from] mcap::McapError),
    #[error("msgpack encoding failed: {0}")]
    Encode(#[from] rmp_serde::encode::Error),
    #[error("{what} {path}: {source}")]
    Io {
        what: &'static str,
        path: String,
        source: std::io::Error,
    },
}

/// Writes records to an MCAP stream.
pub struct McapSink<W: Write + Seek> {
    writer: mcap::Writer<W>,
    channel_ids: Vec<u16>,
    sequences: Vec<u32>,
    substeps: bool,
    buf: Vec<u8>,
}

impl<W: Write + Seek> McapSink<W> {
    /// Starts a recording of `cfg` on `out`: header, schemas, channels and the metadata record.
    pub fn new(out: W, cfg: &Config, substeps: bool) -> Result<Self, RecordError> {
        let opts = WriteOptions::new()
            .profile(PROFILE)
            .library(format!("uwhunt {PROGRAM_VERSION}"))
            .compression(Some(Compression::Zstd))
            .compression_level(3)
            // Multi-threaded zstd would make the bytes depend on the thread count (SPEC 13).
            .compression_threads(0)
            .chunk_size(Some(1024 * 1024));
        let mut writer = opts.create(out)?;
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
        metadata.insert("stream_derivation_version".into(), STREAM_DERIVATION_VERSION.to_string());
        metadata.insert("seed".into(), cfg.run.seed.to_string());
        metadata.insert("config_digest".into(), cfg.digest());
        metadata.insert("config_toml".into(), cfg.to_canonical_toml());
        writer.write_metadata(&Metadata { name: "uwhunt".into(), metadata })?;
        Ok(McapSink {
            writer,
            channel_ids,
            sequences: vec![0; CHANNELS.len()],
            substeps,
            buf: Vec::with_capacity(4096),
        })
    }

    fn write<T: Serialize>(&mut self, ch: Channel, log_time_ns: u64, msg: &T) -> Result<(), RecordError> {
        self.buf.clear();
        rmp_serde::encode::write_named(&mut self.buf, msg)?;
        let i = ch as usize;
        let header = MessageHeader {
            channel_id: self.channel_ids[i],
            sequence: self.sequences[i],
            log_time: log_time_ns,
            publish_time: log_time_ns,
        };
        self.sequences[i] = self.sequences[i].wrapping_add(1);
        self.writer.write_to_known_channel(&header, &self.buf)?;
        Ok(())
    }

    /// Writes the summary section and returns the stream.
    pub fn finish(mut self) -> Result<W, RecordError> {
        self.writer.finish()?;
        Ok(self.writer.into_inner())
    }
}

impl<W: Write + Seek> Sink for McapSink<W> {
    type Error = RecordError;

    fn substeps(&self) -> bool {
        self.substeps
    }

    fn record(&mut self, t: u64, rec: Record<'_>) -> Result<(), RecordError> {
        match rec {
            Record::RunStart(m) => self.write(Channel::RunStart, t, m),
            Record::EpisodeStart(m) => self.write(Channel::EpisodeStart, t, m),
            Record::SimStep(m) => self.write(Channel::SimStep, t, m),
            Record::SubStep(m) => self.write(Channel::SubStep, t, m),
            Record::Packet(m) => self.write(Channel::Packet, t, m),
            Record::EpisodeEnd(m) => self.write(Channel::EpisodeEnd, t, m),
            Record::RunEnd(m) => self.write(Channel::RunEnd, t, m),
        }
    }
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
    let file = buffered
        .into_inner()
        .map_err(|e| RecordError::Io { what: "cannot write", path: tmp.display().to_string(), source: e.into_error() })?;
    atomic.commit_file(file).map_err(io("cannot finish", path))?;
    Ok(end)
}
