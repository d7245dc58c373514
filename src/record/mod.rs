//! The IO shell around the core: writing runs to MCAP, reading them back, describing any MCAP
//! file (`info`), and comparing two recordings message by message.
//!
//! File layout (format version [`crate::msg::FORMAT_VERSION`]):
//! - header profile `uwhunt`, library `uwhunt <version>`;
//! - one schema per channel (encoding `jsonschema`, the text of `schemas/<file>`), one channel
//!   per topic (message encoding `msgpack`), registered in [`crate::msg::CHANNELS`] order;
//! - a metadata record `uwhunt` with the program and format versions, seed and config;
//! - messages in simulation order, log_time = publish_time = the global simulated clock, the
//!   sequence number counting messages per channel from 0;
//! - zstd chunks (level 1, one single-threaded call per 1 MiB chunk), each followed by its
//!   message indexes; a summary with schemas, channels, statistics, chunk and metadata
//!   indexes. Written by [`mcapw`] (uwhunt's own writer); read by the `mcap` crate.

mod atomic;
pub mod compare;
pub mod diff;
pub mod divergence;
pub mod fault;
pub mod frame;
pub mod grid;
pub mod info;
pub(crate) mod mcapw;
mod pipe;
pub mod replay;
pub mod stop;
pub mod train;
pub mod train_replay;
pub mod whatif;
mod writer;

pub use atomic::{AtomicFile, FileSet, IoError, write_atomic};
pub use writer::{
    AtomicRecording, McapSink, RecordError, record_run_to_path, record_run_to_vec,
    record_sim_to_path, record_sim_to_vec, write_raw_recording,
};

use std::collections::BTreeSet;
use std::io::{Read, Seek, SeekFrom};

use crate::msg::{Channel, RunStart};

/// The header profile of a uwhunt recording.
pub const PROFILE: &str = "uwhunt";

/// Why a file cannot be used as a uwhunt recording.
#[derive(Debug, thiserror::Error)]
pub enum ReadError {
    #[error("not an MCAP file: {0}")]
    NotMcap(String),
    #[error("not a uwhunt recording: {0}")]
    Foreign(String),
    #[error("damaged recording after {intact} intact messages: {what}")]
    Damaged { intact: u64, what: String },
    /// The file's uwhunt messages do not start with a `/run/start` (a filtered copy, say).
    #[error(
        "no /run/start: the first uwhunt message is on {first}; the run's config, seed and versions are in /run/start, and replay and export need it (uwhunt info lists what the file holds)"
    )]
    NoRunStart { first: String },
    /// A message out of uwhunt's order (a file another tool wrote or re-sorted).
    #[error("message {index} on {topic} is out of order: {what}")]
    OutOfOrder {
        index: u64,
        topic: String,
        what: String,
    },
    /// Two recordings that cannot be compared vehicle by vehicle.
    #[error("the recordings do not pair: {0}")]
    Unpaired(String),
    #[error("message {index} on {topic} does not decode as {schema}: {what}")]
    Decode {
        index: u64,
        topic: String,
        schema: String,
        what: String,
    },
}

/// One raw message of a recording, with its channel resolved.
#[derive(Debug, Clone, PartialEq)]
pub struct RawMessage {
    pub channel: Channel,
    pub log_time_ns: u64,
    pub data: Vec<u8>,
}

/// Reads every message of a uwhunt recording held in memory, checking that it is one: the first
/// uwhunt message must be a `/run/start` from `uwhunt`, and every uwhunt topic must have its
/// schema and `msgpack` encoding. Messages on other channels (an operator's notes written by
/// another tool) are skipped. Returns the decoded `/run/start` and all uwhunt messages.
pub fn read_messages(bytes: &[u8]) -> Result<(RunStart, Vec<RawMessage>), ReadError> {
    let rec = Recording::open(bytes)?;
    let run_start = rec.run_start.clone();
    let messages = rec.collect::<Result<Vec<_>, _>>()?;
    Ok((run_start, messages))
}

/// A uwhunt recording read as a stream: memory stays bounded by one chunk, whatever the file's
/// size. Yields every uwhunt message, the `/run/start` first, checked as [`read_messages`]
/// says; messages on channels that are not uwhunt's are skipped (and counted in
/// [`Recording::skipped`]), so their indexes count uwhunt's messages only.
pub struct Recording<R: Read> {
    /// The decoded first message.
    pub run_start: RunStart,
    first: Option<RawMessage>,
    inner: mcap::io::MessageReader<std::io::Chain<std::io::Cursor<Vec<u8>>, R>>,
    index: u64,
    done: bool,
    skipped: std::collections::BTreeMap<String, u64>,
    summary_channels: Option<BTreeSet<Channel>>,
}

impl<R: Read> Recording<R> {
    /// Opens a recording from any reader (a file, a byte slice).
    pub fn open(mut reader: R) -> Result<Self, ReadError> {
        let mut head = Vec::with_capacity(MAGIC.len());
        (&mut reader)
            .take(MAGIC.len() as u64)
            .read_to_end(&mut head)
            .map_err(|e| ReadError::NotMcap(format!("cannot read: {e}")))?;
        check_magic(&head)?;
        let inner = message_reader_from(std::io::Cursor::new(head).chain(reader), MAX_RECORD_BYTES);
        let mut rec = Recording {
            run_start: RunStart {
                program: String::new(),
                program_version: String::new(),
                format_version: 0,
                stream_derivation_version: 0,
                seed: 0,
                episodes: 0,
                num_uuvs: 0,
                config_digest: String::new(),
                config_toml: String::new(),
                substeps: false,
                model: None,
                training: false,
            },
            first: None,
            inner,
            index: 0,
            done: false,
            skipped: std::collections::BTreeMap::new(),
            summary_channels: None,
        };
        let Some(first) = rec.next_checked() else {
            let topics: Vec<&str> = rec.skipped.keys().map(String::as_str).collect();
            return Err(ReadError::Foreign(if topics.is_empty() {
                "the file holds no messages".into()
            } else {
                format!(
                    "no uwhunt messages: its channels are another program's ({})",
                    topics.join(", ")
                )
            }));
        };
        let first = first?;
        if first.channel != Channel::RunStart {
            return Err(ReadError::NoRunStart {
                first: first.channel.spec().topic.into(),
            });
        }
        let rs: RunStart = rmp_serde::from_slice(&first.data).map_err(|e| ReadError::Decode {
            index: 0,
            topic: "/run/start".into(),
            schema: Channel::RunStart.spec().schema.into(),
            what: e.to_string(),
        })?;
        if rs.program != crate::msg::PROGRAM {
            return Err(ReadError::Foreign(format!("written by `{}`", rs.program)));
        }
        rec.run_start = rs;
        rec.first = Some(first);
        Ok(rec)
    }

    /// The uwhunt channels that hold messages, as the file's summary section counts them
    /// (read by [`Recording::open_file`]; `None` from [`Recording::open`], and for a file
    /// without a readable summary, a truncated one). What replay and export need is checked
    /// against it, so a filtered copy is named as such.
    pub fn summary_channels(&self) -> Option<&BTreeSet<Channel>> {
        self.summary_channels.as_ref()
    }

    /// The messages skipped so far, by topic: those on channels that are not uwhunt's.
    pub fn skipped(&self) -> &std::collections::BTreeMap<String, u64> {
        &self.skipped
    }

    fn next_checked(&mut self) -> Option<Result<RawMessage, ReadError>> {
        loop {
            if self.done {
                return None;
            }
            let index = self.index;
            let m = match self.inner.next()? {
                Ok(m) => m,
                Err(e) => {
                    self.done = true;
                    return Some(Err(ReadError::Damaged {
                        intact: index,
                        what: e.to_string(),
                    }));
                }
            };
            let topic = m.channel.topic.as_str();
            let Some(channel) = Channel::from_topic(topic) else {
                *self.skipped.entry(topic.to_string()).or_default() += 1;
                continue;
            };
            self.index += 1;
            let spec = channel.spec();
            let schema_name = m
                .channel
                .schema
                .as_ref()
                .map(|s| s.name.as_str())
                .unwrap_or("");
            if schema_name != spec.schema || m.channel.message_encoding != "msgpack" {
                self.done = true;
                return Some(Err(ReadError::Foreign(format!(
                    "channel {topic} has schema `{schema_name}` and encoding `{}`, expected `{}` and `msgpack`",
                    m.channel.message_encoding, spec.schema
                ))));
            }
            return Some(Ok(RawMessage {
                channel,
                log_time_ns: m.log_time,
                data: m.data.into_owned(),
            }));
        }
    }
}

impl Recording<std::io::BufReader<std::fs::File>> {
    /// Opens a recording file, its summary section read first ([`Recording::summary_channels`]).
    pub fn open_file(mut file: std::fs::File) -> Result<Self, ReadError> {
        let channels = channels_with_messages(&mut file);
        let mut rec = Recording::open(std::io::BufReader::new(file))?;
        rec.summary_channels = channels;
        Ok(rec)
    }
}

/// The uwhunt channels that hold messages by the summary section's statistics of the file
/// `r` reads, or `None` when it has no readable summary with statistics. Leaves `r` where it
/// was.
pub fn channels_with_messages<R: Read + Seek>(r: &mut R) -> Option<BTreeSet<Channel>> {
    use mcap::sans_io::summary_reader::{SummaryReadEvent, SummaryReader};
    let start = r.stream_position().ok()?;
    let mut reader = SummaryReader::new();
    let mut read = || -> Option<()> {
        while let Some(event) = reader.next_event() {
            match event.ok()? {
                SummaryReadEvent::ReadRequest(need) => {
                    let n = r.read(reader.insert(need)).ok()?;
                    reader.notify_read(n);
                }
                SummaryReadEvent::SeekRequest(to) => reader.notify_seeked(r.seek(to).ok()?),
            }
        }
        Some(())
    };
    let done = read();
    r.seek(SeekFrom::Start(start)).ok()?;
    done?;
    let summary = reader.finish()?;
    let stats = summary.stats?;
    if stats.channel_message_counts.is_empty() && stats.message_count > 0 {
        // An empty map is "not available" (the MCAP spec), not "no messages".
        return None;
    }
    let mut out = BTreeSet::new();
    for (id, count) in &stats.channel_message_counts {
        if *count > 0
            && let Some(c) = summary.channels.get(id)
            && let Some(ch) = Channel::from_topic(&c.topic)
        {
            out.insert(ch);
        }
    }
    Some(out)
}

impl<R: Read> Iterator for Recording<R> {
    type Item = Result<RawMessage, ReadError>;

    fn next(&mut self) -> Option<Self::Item> {
        if let Some(first) = self.first.take() {
            return Some(Ok(first));
        }
        self.next_checked()
    }
}

/// Largest record the readers accept. The mcap reader reserves a record's declared length
/// before reading it, so without a bound one flipped byte inside a chunk could make it try to
/// allocate exabytes and abort; with it, the damage is reported as an error.
pub const MAX_RECORD_BYTES: usize = 256 * 1024 * 1024;

/// A streaming message reader over `bytes` with the record length bound.
pub(crate) fn message_reader(bytes: &[u8]) -> mcap::io::MessageReader<std::io::Cursor<&[u8]>> {
    let limit = MAX_RECORD_BYTES.min(bytes.len().saturating_mul(64).max(1 << 20));
    message_reader_from(std::io::Cursor::new(bytes), limit)
}

/// A streaming message reader over any source, records bounded by `limit` bytes, every CRC
/// checked (chunks, data section, summary): damage is reported, not decoded.
fn message_reader_from<R: Read>(source: R, limit: usize) -> mcap::io::MessageReader<R> {
    let opts = mcap::sans_io::LinearReaderOptions::default()
        .with_record_length_limit(limit)
        .with_validate_chunk_crcs(true)
        .with_validate_data_section_crc(true)
        .with_validate_summary_section_crc(true);
    mcap::io::MessageReader::new_with_options(source, opts)
}

/// The MCAP magic: 0x89 "MCAP0" "\r\n".
pub const MAGIC: &[u8] = b"\x89MCAP0\r\n";

fn check_magic(bytes: &[u8]) -> Result<(), ReadError> {
    if bytes.is_empty() {
        return Err(ReadError::NotMcap("the file is empty".into()));
    }
    if !bytes.starts_with(MAGIC) {
        return Err(ReadError::NotMcap(format!(
            "bad magic at byte 0 (found {:02x?}, expected {:02x?})",
            &bytes[..bytes.len().min(8)],
            MAGIC
        )));
    }
    Ok(())
}
