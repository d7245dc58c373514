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
pub mod fastenc;
pub mod info;
mod mcapw;
mod writer;

pub use atomic::AtomicFile;
pub use writer::{McapSink, RecordError, record_run_to_path, record_run_to_vec};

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
/// message must be a `/run/start` from `uwhunt`, every topic must be a uwhunt channel with its
/// schema and `msgpack` encoding. Returns the decoded `/run/start` and all raw messages.
pub fn read_messages(bytes: &[u8]) -> Result<(RunStart, Vec<RawMessage>), ReadError> {
    check_magic(bytes)?;
    let stream = message_reader(bytes);
    let mut out = Vec::new();
    let mut run_start: Option<RunStart> = None;
    for (index, m) in stream.enumerate() {
        let m = m.map_err(|e| ReadError::Damaged {
            intact: index as u64,
            what: e.to_string(),
        })?;
        let topic = m.channel.topic.as_str();
        let channel = Channel::from_topic(topic).ok_or_else(|| {
            ReadError::Foreign(format!(
                "message {index} is on channel {topic}, not a uwhunt channel"
            ))
        })?;
        let spec = channel.spec();
        let schema_name = m
            .channel
            .schema
            .as_ref()
            .map(|s| s.name.as_str())
            .unwrap_or("");
        if schema_name != spec.schema || m.channel.message_encoding != "msgpack" {
            return Err(ReadError::Foreign(format!(
                "channel {topic} has schema `{schema_name}` and encoding `{}`, expected `{}` and `msgpack`",
                m.channel.message_encoding, spec.schema
            )));
        }
        if index == 0 {
            if channel != Channel::RunStart {
                return Err(ReadError::Foreign(format!(
                    "the first message is on {topic}, not /run/start"
                )));
            }
            let rs: RunStart = rmp_serde::from_slice(&m.data).map_err(|e| ReadError::Decode {
                index: 0,
                topic: topic.to_string(),
                schema: spec.schema.to_string(),
                what: e.to_string(),
            })?;
            if rs.program != crate::msg::PROGRAM {
                return Err(ReadError::Foreign(format!("written by `{}`", rs.program)));
            }
            run_start = Some(rs);
        }
        out.push(RawMessage {
            channel,
            log_time_ns: m.log_time,
            data: m.data.into_owned(),
        });
    }
    let rs = run_start.ok_or_else(|| ReadError::Foreign("the file holds no messages".into()))?;
    Ok((rs, out))
}

/// Largest record the readers accept. The mcap reader reserves a record's declared length
/// before reading it, so without a bound one flipped byte inside a chunk could make it try to
/// allocate exabytes and abort; with it, the damage is reported as an error.
pub const MAX_RECORD_BYTES: usize = 256 * 1024 * 1024;

/// A streaming message reader over `bytes` with the record length bound.
pub(crate) fn message_reader(bytes: &[u8]) -> mcap::io::MessageReader<std::io::Cursor<&[u8]>> {
    // Every CRC is checked (chunks, data section, summary): damage is reported, not decoded.
    let opts = mcap::sans_io::LinearReaderOptions::default()
        .with_record_length_limit(MAX_RECORD_BYTES.min(bytes.len().saturating_mul(64).max(1 << 20)))
        .with_validate_chunk_crcs(true)
        .with_validate_data_section_crc(true)
        .with_validate_summary_section_crc(true);
    mcap::io::MessageReader::new_with_options(std::io::Cursor::new(bytes), opts)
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
