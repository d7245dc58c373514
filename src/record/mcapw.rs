//! uwhunt's own MCAP writer (MCAP v0, <https://mcap.dev/spec>), written for one purpose: fast,
//! byte-stable recordings.
//!
//! Why not `mcap::Writer`: it feeds every field of every record through a streaming zstd
//! encoder, and those small writes cost about a third of the writer thread's time. Here a chunk's
//! records are gathered in memory and compressed in one zstd call when the chunk is full. The
//! bytes depend only on this code and the zstd library (not on the mcap crate's version), and
//! every file is read back by the mcap crate and by the Python `mcap` package in the tests and CI.
//!
//! Layout: magic, Header, Schema and Channel records, Metadata records, then zstd Chunks each
//! followed by its MessageIndex records (one per channel, by channel id), DataEnd with the data
//! section CRC, and a summary section: Schemas, Channels, Statistics, ChunkIndexes,
//! MetadataIndexes, SummaryOffsets, Footer (with the summary CRC), magic.

use std::collections::BTreeMap;
use std::io::{self, Write};

const MAGIC: &[u8] = b"\x89MCAP0\r\n";

mod op {
    pub const HEADER: u8 = 0x01;
    pub const FOOTER: u8 = 0x02;
    pub const SCHEMA: u8 = 0x03;
    pub const CHANNEL: u8 = 0x04;
    pub const MESSAGE: u8 = 0x05;
    pub const CHUNK: u8 = 0x06;
    pub const MESSAGE_INDEX: u8 = 0x07;
    pub const CHUNK_INDEX: u8 = 0x08;
    pub const STATISTICS: u8 = 0x0b;
    pub const METADATA: u8 = 0x0c;
    pub const METADATA_INDEX: u8 = 0x0d;
    pub const SUMMARY_OFFSET: u8 = 0x0e;
    pub const DATA_END: u8 = 0x0f;
}

/// Little-endian record-body builder.
#[derive(Default)]
struct Body(Vec<u8>);

impl Body {
    fn u8(&mut self, v: u8) -> &mut Self {
        self.0.push(v);
        self
    }
    fn u16(&mut self, v: u16) -> &mut Self {
        self.0.extend_from_slice(&v.to_le_bytes());
        self
    }
    fn u32(&mut self, v: u32) -> &mut Self {
        self.0.extend_from_slice(&v.to_le_bytes());
        self
    }
    fn u64(&mut self, v: u64) -> &mut Self {
        self.0.extend_from_slice(&v.to_le_bytes());
        self
    }
    fn len32(n: usize) -> u32 {
        u32::try_from(n).expect("a string or map in an MCAP record is under 4 GiB")
    }
    fn str(&mut self, s: &str) -> &mut Self {
        self.u32(Self::len32(s.len()));
        self.0.extend_from_slice(s.as_bytes());
        self
    }
    fn bytes32(&mut self, b: &[u8]) -> &mut Self {
        self.u32(Self::len32(b.len()));
        self.0.extend_from_slice(b);
        self
    }
    fn str_map(&mut self, m: &BTreeMap<String, String>) -> &mut Self {
        let mut inner = Body::default();
        for (k, v) in m {
            inner.str(k).str(v);
        }
        self.bytes32(&inner.0)
    }
    fn int_map(&mut self, m: &BTreeMap<u16, u64>) -> &mut Self {
        let mut inner = Body::default();
        for (&k, &v) in m {
            inner.u16(k).u64(v);
        }
        self.bytes32(&inner.0)
    }
}

/// The start of a record whose body is `body_len` bytes, `first` the first of them.
fn record_head(opcode: u8, body_len: usize, first: &[u8]) -> Vec<u8> {
    let mut r = Vec::with_capacity(9 + first.len());
    r.push(opcode);
    r.extend_from_slice(&(body_len as u64).to_le_bytes());
    r.extend_from_slice(first);
    r
}

/// A record: opcode, u64 length, body.
fn record(opcode: u8, body: &[u8]) -> Vec<u8> {
    record_head(opcode, body.len(), body)
}

struct SchemaRec {
    id: u16,
    name: String,
    encoding: String,
    data: Vec<u8>,
}

struct ChannelRec {
    id: u16,
    schema_id: u16,
    topic: String,
    message_encoding: String,
    metadata: BTreeMap<String, String>,
}

/// The writer. `W` only needs `Write`: offsets are counted, never sought.
pub struct McapWriter<W: Write> {
    out: W,
    pos: u64,
    data_crc: crc32fast::Hasher,
    compressor: zstd::bulk::Compressor<'static>,
    compressed: Vec<u8>,
    chunk_target: usize,
    schemas: Vec<SchemaRec>,
    channels: Vec<ChannelRec>,
    // The open chunk.
    chunk: Vec<u8>,
    chunk_times: Option<(u64, u64)>,
    chunk_index_entries: BTreeMap<u16, Vec<(u64, u64)>>,
    // The summary's material.
    chunk_indexes: Vec<Vec<u8>>,
    metadata_indexes: Vec<Vec<u8>>,
    channel_counts: BTreeMap<u16, u64>,
    message_count: u64,
    message_times: Option<(u64, u64)>,
}

impl<W: Write> McapWriter<W> {
    /// Writes the magic and the header. `chunk_target` is the uncompressed chunk size at which
    /// a chunk is closed.
    pub fn new(
        out: W,
        profile: &str,
        library: &str,
        zstd_level: i32,
        chunk_target: usize,
    ) -> io::Result<Self> {
        let mut w = McapWriter {
            out,
            pos: 0,
            data_crc: crc32fast::Hasher::new(),
            compressor: zstd::bulk::Compressor::new(zstd_level)?,
            compressed: Vec::new(),
            chunk_target,
            schemas: Vec::new(),
            channels: Vec::new(),
            chunk: Vec::with_capacity(chunk_target + 64 * 1024),
            chunk_times: None,
            chunk_index_entries: BTreeMap::new(),
            chunk_indexes: Vec::new(),
            metadata_indexes: Vec::new(),
            channel_counts: BTreeMap::new(),
            message_count: 0,
            message_times: None,
        };
        w.data(MAGIC)?;
        let mut b = Body::default();
        b.str(profile).str(library);
        w.data(&record(op::HEADER, &b.0))?;
        Ok(w)
    }

    /// Writes data-section bytes.
    fn data(&mut self, bytes: &[u8]) -> io::Result<()> {
        self.out.write_all(bytes)?;
        self.data_crc.update(bytes);
        self.pos += bytes.len() as u64;
        Ok(())
    }

    fn schema_record(s: &SchemaRec) -> Vec<u8> {
        let mut b = Body::default();
        b.u16(s.id).str(&s.name).str(&s.encoding).bytes32(&s.data);
        record(op::SCHEMA, &b.0)
    }

    fn channel_record(c: &ChannelRec) -> Vec<u8> {
        let mut b = Body::default();
        b.u16(c.id)
            .u16(c.schema_id)
            .str(&c.topic)
            .str(&c.message_encoding)
            .str_map(&c.metadata);
        record(op::CHANNEL, &b.0)
    }

    /// Adds a schema (ids count from 1) and returns its id.
    pub fn add_schema(&mut self, name: &str, encoding: &str, data: &[u8]) -> io::Result<u16> {
        let id = u16::try_from(self.schemas.len() + 1).expect("fewer than 65535 schemas");
        let s = SchemaRec {
            id,
            name: name.into(),
            encoding: encoding.into(),
            data: data.to_vec(),
        };
        self.data(&Self::schema_record(&s))?;
        self.schemas.push(s);
        Ok(id)
    }

    /// Adds a channel (ids count from 0) and returns its id.
    pub fn add_channel(
        &mut self,
        schema_id: u16,
        topic: &str,
        message_encoding: &str,
        metadata: &BTreeMap<String, String>,
    ) -> io::Result<u16> {
        let id = u16::try_from(self.channels.len()).expect("fewer than 65536 channels");
        let c = ChannelRec {
            id,
            schema_id,
            topic: topic.into(),
            message_encoding: message_encoding.into(),
            metadata: metadata.clone(),
        };
        self.data(&Self::channel_record(&c))?;
        self.channels.push(c);
        Ok(id)
    }

    /// Writes a metadata record (outside any chunk) and indexes it.
    pub fn write_metadata(
        &mut self,
        name: &str,
        metadata: &BTreeMap<String, String>,
    ) -> io::Result<()> {
        self.finish_chunk()?;
        let mut b = Body::default();
        b.str(name).str_map(metadata);
        let rec = record(op::METADATA, &b.0);
        let mut idx = Body::default();
        idx.u64(self.pos).u64(rec.len() as u64).str(name);
        self.metadata_indexes
            .push(record(op::METADATA_INDEX, &idx.0));
        self.data(&rec)
    }

    /// Appends a message to the open chunk; closes the chunk when it reaches the target size.
    pub fn write_message(
        &mut self,
        channel_id: u16,
        sequence: u32,
        log_time: u64,
        publish_time: u64,
        data: &[u8],
    ) -> io::Result<()> {
        let offset = self.chunk.len() as u64;
        let c = &mut self.chunk;
        c.push(op::MESSAGE);
        c.extend_from_slice(&((2 + 4 + 8 + 8 + data.len()) as u64).to_le_bytes());
        c.extend_from_slice(&channel_id.to_le_bytes());
        c.extend_from_slice(&sequence.to_le_bytes());
        c.extend_from_slice(&log_time.to_le_bytes());
        c.extend_from_slice(&publish_time.to_le_bytes());
        c.extend_from_slice(data);
        self.chunk_index_entries
            .entry(channel_id)
            .or_default()
            .push((log_time, offset));
        self.chunk_times = Some(match self.chunk_times {
            None => (log_time, log_time),
            Some((a, b)) => (a.min(log_time), b.max(log_time)),
        });
        self.message_times = Some(match self.message_times {
            None => (log_time, log_time),
            Some((a, b)) => (a.min(log_time), b.max(log_time)),
        });
        *self.channel_counts.entry(channel_id).or_default() += 1;
        self.message_count += 1;
        if self.chunk.len() >= self.chunk_target {
            self.finish_chunk()?;
        }
        Ok(())
    }

    /// Compresses and writes the open chunk and its message indexes.
    fn finish_chunk(&mut self) -> io::Result<()> {
        if self.chunk.is_empty() {
            return Ok(());
        }
        let (start, end) = self
            .chunk_times
            .take()
            .expect("a non-empty chunk has messages");
        let uncompressed_crc = crc32fast::hash(&self.chunk);
        // One zstd context and one output buffer for every chunk (a new context's tables and
        // a new buffer would be fresh pages each time); the same bytes as a one-off call.
        let mut compressed = std::mem::take(&mut self.compressed);
        compressed.clear();
        compressed.reserve(zstd::zstd_safe::compress_bound(self.chunk.len()));
        self.compressor
            .compress_to_buffer(&self.chunk, &mut compressed)?;
        let mut b = Body::default();
        b.u64(start)
            .u64(end)
            .u64(self.chunk.len() as u64)
            .u32(uncompressed_crc)
            .str("zstd")
            .u64(compressed.len() as u64);
        // The record (opcode, length, body) is written in two pieces, so the compressed bytes
        // are not copied into it.
        let head = record_head(op::CHUNK, b.0.len() + compressed.len(), &b.0);
        let chunk_rec_len = head.len() + compressed.len();
        let chunk_start = self.pos;
        self.data(&head)?;
        self.data(&compressed)?;
        let index_start = self.pos;
        let mut offsets = BTreeMap::new();
        for (&ch, entries) in &std::mem::take(&mut self.chunk_index_entries) {
            let mut entries_body = Body::default();
            for &(t, o) in entries {
                entries_body.u64(t).u64(o);
            }
            let mut mi = Body::default();
            mi.u16(ch).bytes32(&entries_body.0);
            offsets.insert(ch, self.pos);
            self.data(&record(op::MESSAGE_INDEX, &mi.0))?;
        }
        let mut ci = Body::default();
        ci.u64(start)
            .u64(end)
            .u64(chunk_start)
            .u64(chunk_rec_len as u64)
            .int_map(&offsets)
            .u64(self.pos - index_start)
            .str("zstd")
            .u64(compressed.len() as u64)
            .u64(self.chunk.len() as u64);
        self.chunk_indexes.push(record(op::CHUNK_INDEX, &ci.0));
        self.chunk.clear();
        self.compressed = compressed;
        Ok(())
    }

    /// Closes the last chunk, writes DataEnd, the summary, the footer and the end magic, and
    /// returns the output.
    pub fn finish(mut self) -> io::Result<W> {
        self.finish_chunk()?;
        let data_crc = std::mem::take(&mut self.data_crc).finalize();
        let mut de = Body::default();
        de.u32(data_crc);
        let data_end = record(op::DATA_END, &de.0);
        self.out.write_all(&data_end)?;
        self.pos += data_end.len() as u64;

        let summary_start = self.pos;
        let mut summary: Vec<u8> = Vec::new();
        let mut offsets: Vec<(u8, u64, u64)> = Vec::new();
        let mut group =
            |opcode: u8, records: &mut dyn Iterator<Item = Vec<u8>>, summary: &mut Vec<u8>| {
                let start = summary_start + summary.len() as u64;
                let mut any = false;
                for r in records {
                    summary.extend_from_slice(&r);
                    any = true;
                }
                if any {
                    offsets.push((opcode, start, summary_start + summary.len() as u64 - start));
                }
            };
        group(
            op::SCHEMA,
            &mut self.schemas.iter().map(Self::schema_record),
            &mut summary,
        );
        group(
            op::CHANNEL,
            &mut self.channels.iter().map(Self::channel_record),
            &mut summary,
        );
        let (t0, t1) = self.message_times.unwrap_or((0, 0));
        let mut st = Body::default();
        st.u64(self.message_count)
            .u16(self.schemas.len() as u16)
            .u32(self.channels.len() as u32)
            .u32(0)
            .u32(self.metadata_indexes.len() as u32)
            .u32(self.chunk_indexes.len() as u32)
            .u64(t0)
            .u64(t1)
            .int_map(&self.channel_counts);
        group(
            op::STATISTICS,
            &mut std::iter::once(record(op::STATISTICS, &st.0)),
            &mut summary,
        );
        group(
            op::CHUNK_INDEX,
            &mut self.chunk_indexes.drain(..),
            &mut summary,
        );
        group(
            op::METADATA_INDEX,
            &mut self.metadata_indexes.drain(..),
            &mut summary,
        );
        let summary_offset_start = summary_start + summary.len() as u64;
        for (opcode, start, len) in offsets {
            let mut so = Body::default();
            so.u8(opcode).u64(start).u64(len);
            summary.extend_from_slice(&record(op::SUMMARY_OFFSET, &so.0));
        }
        // The footer's CRC covers the summary and the footer up to the CRC field.
        summary.push(op::FOOTER);
        summary.extend_from_slice(&20u64.to_le_bytes());
        summary.extend_from_slice(&summary_start.to_le_bytes());
        summary.extend_from_slice(&summary_offset_start.to_le_bytes());
        let summary_crc = crc32fast::hash(&summary);
        summary.extend_from_slice(&summary_crc.to_le_bytes());
        summary.extend_from_slice(MAGIC);
        self.out.write_all(&summary)?;
        self.out.flush()?;
        Ok(self.out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample(messages: u32, chunk_target: usize) -> Vec<u8> {
        let mut w = McapWriter::new(Vec::new(), "p", "lib", 1, chunk_target).unwrap();
        let s = w.add_schema("S", "jsonschema", b"{}").unwrap();
        let mut meta = BTreeMap::new();
        meta.insert("k".to_string(), "v".to_string());
        let a = w.add_channel(s, "/a", "msgpack", &meta).unwrap();
        let b = w.add_channel(s, "/b", "msgpack", &BTreeMap::new()).unwrap();
        w.write_metadata("m", &meta).unwrap();
        for i in 0..messages {
            let ch = if i % 3 == 0 { b } else { a };
            w.write_message(ch, i, u64::from(i) * 10, u64::from(i) * 10, &[i as u8; 100])
                .unwrap();
        }
        w.finish().unwrap()
    }

    /// The one zstd context the writer keeps for every chunk gives each chunk the bytes a
    /// fresh one-off call gives it.
    #[test]
    fn every_chunk_is_what_a_fresh_zstd_call_makes_of_it() {
        let bytes = sample(1000, 8 * 1024);
        let summary = mcap::Summary::read(&bytes).unwrap().expect("a summary");
        assert!(summary.chunk_indexes.len() > 5, "several chunks");
        for ci in &summary.chunk_indexes {
            let end = (ci.chunk_start_offset + ci.chunk_length) as usize;
            let compressed = &bytes[end - ci.compressed_size as usize..end];
            let records = zstd::bulk::decompress(compressed, ci.uncompressed_size as usize)
                .expect("the chunk decompresses");
            assert_eq!(compressed, zstd::bulk::compress(&records, 1).unwrap());
        }
    }

    #[test]
    fn the_mcap_crate_reads_it_with_every_crc_checked() {
        let bytes = sample(1000, 8 * 1024);
        let summary = mcap::Summary::read(&bytes).unwrap().expect("a summary");
        let stats = summary.stats.as_ref().unwrap();
        assert_eq!(stats.message_count, 1000);
        assert_eq!(stats.channel_count, 2);
        assert_eq!(stats.metadata_count, 1);
        assert_eq!(
            (stats.message_start_time, stats.message_end_time),
            (0, 9990)
        );
        assert_eq!(stats.channel_message_counts.values().sum::<u64>(), 1000);
        assert!(
            summary.chunk_indexes.len() > 5,
            "{}",
            summary.chunk_indexes.len()
        );
        assert_eq!(summary.metadata_indexes.len(), 1);
        let meta = mcap::read::metadata(&bytes, &summary.metadata_indexes[0]).unwrap();
        assert_eq!(meta.metadata["k"], "v");
        // Indexed reading: every chunk through its index, every message index resolves.
        let mut n = 0;
        for ci in &summary.chunk_indexes {
            for m in summary.stream_chunk(&bytes, ci).unwrap() {
                let m = m.unwrap();
                assert_eq!(m.data.len(), 100);
                n += 1;
            }
            let idx = summary.read_message_indexes(&bytes, ci).unwrap();
            for entries in idx.values() {
                for e in entries {
                    let m = summary.seek_message(&bytes, ci, e).unwrap();
                    assert_eq!(m.log_time, e.log_time);
                }
            }
        }
        assert_eq!(n, 1000);
        // Linear reading with chunk, data-section and summary CRCs validated.
        let msgs: Vec<_> = crate::record::message_reader(&bytes)
            .collect::<Result<_, _>>()
            .unwrap();
        assert_eq!(msgs.len(), 1000);
        assert_eq!(msgs[1].channel.topic, "/a");
        assert_eq!(msgs[1].channel.metadata["k"], "v");
    }

    #[test]
    fn a_flipped_byte_is_caught_by_a_crc() {
        let bytes = sample(50, 1 << 20);
        let mut bad = bytes.clone();
        let at = bad.len() / 2;
        bad[at] ^= 1;
        let r: Result<Vec<_>, _> = crate::record::message_reader(&bad).collect();
        assert!(r.is_err());
    }

    #[test]
    fn an_empty_file_is_valid() {
        let bytes = McapWriter::new(Vec::new(), "p", "l", 1, 1024)
            .unwrap()
            .finish()
            .unwrap();
        let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
        assert_eq!(summary.stats.unwrap().message_count, 0);
        assert_eq!(crate::record::message_reader(&bytes).count(), 0);
    }
}
