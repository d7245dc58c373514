//! The Foxglove export's writer thread (issue 30): the exporter encodes each message into a
//! batch; full batches cross a bounded channel to one thread that owns the [`McapWriter`] (chunks,
//! zstd, CRCs), so compression runs beside the encoding. The writer sees the messages in the
//! order they were sent, so the file's bytes do not depend on timing or on the thread count.

use std::io::{self, Write};
use std::sync::mpsc::{Receiver, SyncSender, sync_channel};
use std::thread::JoinHandle;

use crate::record::mcapw::McapWriter;

/// Bytes of frames per batch.
const BATCH_BYTES: usize = 256 * 1024;

/// Bytes before a frame's message: channel (u16), sequence (u32), log time (u64), length (u32).
const HEADER: usize = 2 + 4 + 8 + 4;

/// Why a message was not written.
#[derive(Debug)]
pub enum SendError<E> {
    /// The message could not be encoded.
    Encode(E),
    /// The writer thread stopped: the OS's error.
    Write(io::Error),
}

/// The exporter's end: batches frames and hands them to the writer thread.
pub struct FoxWriter<W: Write + Send + 'static> {
    batch: Vec<u8>,
    tx: Option<SyncSender<Vec<u8>>>,
    spare: Receiver<Vec<u8>>,
    worker: Option<JoinHandle<io::Result<W>>>,
}

impl<W: Write + Send + 'static> FoxWriter<W> {
    /// Starts the writer thread on `writer` (its schemas and channels already added).
    pub fn start(writer: McapWriter<W>) -> io::Result<Self> {
        // Eight full batches in flight (about 2 MB) let the encoder run ahead of a slow
        // write; the spares (two more) come back to be reused, as the recorder's pipe does.
        let (tx, rx) = sync_channel::<Vec<u8>>(8);
        let (spare_tx, spare) = sync_channel::<Vec<u8>>(10);
        let worker = std::thread::Builder::new()
            .name("uwhunt-foxglove-writer".into())
            .spawn(move || write_batches(writer, rx, spare_tx))?;
        Ok(FoxWriter {
            batch: Vec::with_capacity(BATCH_BYTES + 64 * 1024),
            tx: Some(tx),
            spare,
            worker: Some(worker),
        })
    }

    /// Encodes one message with `encode` (which appends its bytes) and queues it.
    pub fn message<E>(
        &mut self,
        (channel, sequence, t_ns): (u16, u32, u64),
        encode: impl FnOnce(&mut Vec<u8>) -> Result<(), E>,
    ) -> Result<(), SendError<E>> {
        let at = self.batch.len();
        self.batch.extend_from_slice(&channel.to_le_bytes());
        self.batch.extend_from_slice(&sequence.to_le_bytes());
        self.batch.extend_from_slice(&t_ns.to_le_bytes());
        self.batch.extend_from_slice(&[0; 4]);
        if let Err(e) = encode(&mut self.batch) {
            self.batch.truncate(at);
            return Err(SendError::Encode(e));
        }
        let len = u32::try_from(self.batch.len() - at - HEADER).expect("a message under 4 GiB");
        self.batch[at + HEADER - 4..at + HEADER].copy_from_slice(&len.to_le_bytes());
        if self.batch.len() >= BATCH_BYTES {
            self.flush().map_err(SendError::Write)?;
        }
        Ok(())
    }

    fn flush(&mut self) -> io::Result<()> {
        if self.batch.is_empty() {
            return Ok(());
        }
        let next =
            (self.spare.try_recv()).unwrap_or_else(|_| Vec::with_capacity(BATCH_BYTES + 64 * 1024));
        let full = std::mem::replace(&mut self.batch, next);
        let sent = self.tx.as_ref().is_some_and(|tx| tx.send(full).is_ok());
        if sent {
            Ok(())
        } else {
            // The writer stopped on an error of its own: its result says which.
            Err(self
                .join()
                .err()
                .unwrap_or_else(|| io::Error::other("the Foxglove writer thread stopped early")))
        }
    }

    fn join(&mut self) -> io::Result<W> {
        self.tx = None;
        let worker = (self.worker.take())
            .ok_or_else(|| io::Error::other("the Foxglove writer thread has already ended"))?;
        match worker.join() {
            Ok(r) => r,
            Err(panic) => std::panic::resume_unwind(panic),
        }
    }

    /// Writes the remaining messages and the file's summary; returns the output.
    pub fn finish(mut self) -> io::Result<W> {
        self.flush()?;
        self.join()
    }
}

impl<W: Write + Send + 'static> Drop for FoxWriter<W> {
    /// Dropped without `finish` (an error upstream): the thread is stopped and waited for, so
    /// nothing writes to the output after the export has returned.
    fn drop(&mut self) {
        if self.worker.is_some() {
            let _ = self.join();
        }
    }
}

/// The writer thread: every frame of every batch, in order, then the summary.
fn write_batches<W: Write>(
    mut w: McapWriter<W>,
    rx: Receiver<Vec<u8>>,
    spare: SyncSender<Vec<u8>>,
) -> io::Result<W> {
    for mut batch in rx {
        let mut at = 0;
        while at < batch.len() {
            let h = &batch[at..at + HEADER];
            let channel = u16::from_le_bytes([h[0], h[1]]);
            let sequence = u32::from_le_bytes(h[2..6].try_into().expect("4 bytes"));
            let t_ns = u64::from_le_bytes(h[6..14].try_into().expect("8 bytes"));
            let len = u32::from_le_bytes(h[14..18].try_into().expect("4 bytes")) as usize;
            let data = &batch[at + HEADER..at + HEADER + len];
            w.write_message(channel, sequence, t_ns, t_ns, data)?;
            at += HEADER + len;
        }
        batch.clear();
        let _ = spare.try_send(batch);
    }
    w.finish()
}
