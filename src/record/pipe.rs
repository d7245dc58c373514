//! A pipe of encoded messages from the simulation thread to one consumer thread (the MCAP
//! writer, or replay's comparer). The simulation encodes each record into a batch of frames;
//! full batches cross a bounded channel; emptied batches come back to be reused (a fresh
//! 320 KiB buffer per batch would cost an mmap and page faults each time). The consumer sees
//! the messages in exactly the order they were sent, so nothing downstream depends on timing.

use std::sync::mpsc::{Receiver, SyncSender, sync_channel};

use super::{RawMessage, fastenc};
use crate::msg::Channel;
use crate::msg::Message;

/// Bytes of frames per batch.
const BATCH_BYTES: usize = 256 * 1024;

/// A frame: channel index (u8), log time (u64 LE), length (u32 LE), then the msgpack bytes.
const FRAME_HEADER: usize = 1 + 8 + 4;

/// The simulation's end.
pub(crate) struct FrameSender {
    batch: Vec<u8>,
    tx: Option<SyncSender<Vec<u8>>>,
    spare: Receiver<Vec<u8>>,
}

/// The consumer's end.
pub(crate) struct FrameReceiver {
    rx: Receiver<Vec<u8>>,
    spare: SyncSender<Vec<u8>>,
}

/// A new pipe.
pub(crate) fn pipe() -> (FrameSender, FrameReceiver) {
    let (tx, rx) = sync_channel::<Vec<u8>>(8);
    let (spare_tx, spare_rx) = sync_channel::<Vec<u8>>(10);
    (
        FrameSender {
            batch: Vec::with_capacity(BATCH_BYTES + 64 * 1024),
            tx: Some(tx),
            spare: spare_rx,
        },
        FrameReceiver {
            rx,
            spare: spare_tx,
        },
    )
}

/// The consumer hung up: it stopped on an error of its own, which its result explains.
#[derive(Debug)]
pub(crate) struct Closed;

impl FrameSender {
    /// Encodes `rec` (as [`fastenc::encode`] does) into the batch.
    pub fn push(
        &mut self,
        log_time_ns: u64,
        rec: &Message,
    ) -> Result<Result<(), Closed>, rmp_serde::encode::Error> {
        let at = self.batch.len();
        self.batch.extend_from_slice(&[0; FRAME_HEADER]);
        let ch = fastenc::encode(&mut self.batch, rec)?;
        self.seal(at, ch, log_time_ns);
        Ok(self.flush_if_full())
    }

    /// Sends an already-encoded message as it is.
    pub fn push_raw(&mut self, m: &RawMessage) -> Result<(), Closed> {
        let at = self.batch.len();
        self.batch.extend_from_slice(&[0; FRAME_HEADER]);
        self.batch.extend_from_slice(&m.data);
        self.seal(at, m.channel, m.log_time_ns);
        self.flush_if_full()
    }

    fn seal(&mut self, at: usize, ch: Channel, log_time_ns: u64) {
        let len =
            u32::try_from(self.batch.len() - at - FRAME_HEADER).expect("a message is under 4 GiB");
        self.batch[at] = ch as u8;
        self.batch[at + 1..at + 9].copy_from_slice(&log_time_ns.to_le_bytes());
        self.batch[at + 9..at + FRAME_HEADER].copy_from_slice(&len.to_le_bytes());
    }

    fn flush_if_full(&mut self) -> Result<(), Closed> {
        if self.batch.len() >= BATCH_BYTES {
            self.flush()
        } else {
            Ok(())
        }
    }

    fn flush(&mut self) -> Result<(), Closed> {
        if self.batch.is_empty() {
            return Ok(());
        }
        let next = self
            .spare
            .try_recv()
            .unwrap_or_else(|_| Vec::with_capacity(BATCH_BYTES + 64 * 1024));
        let full = std::mem::replace(&mut self.batch, next);
        match &self.tx {
            Some(tx) => tx.send(full).map_err(|_| Closed),
            None => Err(Closed),
        }
    }

    /// Sends what is left and closes the pipe.
    pub fn finish(&mut self) -> Result<(), Closed> {
        let r = self.flush();
        self.tx = None;
        r
    }
}

impl FrameReceiver {
    /// Calls `f` with (channel, log time, bytes) for every message, in order, until the pipe
    /// closes or `f` fails.
    pub fn for_each<E>(
        self,
        mut f: impl FnMut(Channel, u64, &[u8]) -> Result<(), E>,
    ) -> Result<(), E> {
        for mut batch in self.rx {
            let mut at = 0;
            while at < batch.len() {
                let h = &batch[at..at + FRAME_HEADER];
                let ch = crate::msg::ALL_CHANNELS[usize::from(h[0])];
                let log_time = u64::from_le_bytes(h[1..9].try_into().expect("8 bytes"));
                let len = u32::from_le_bytes(h[9..13].try_into().expect("4 bytes")) as usize;
                f(
                    ch,
                    log_time,
                    &batch[at + FRAME_HEADER..at + FRAME_HEADER + len],
                )?;
                at += FRAME_HEADER + len;
            }
            batch.clear();
            // The sender may have stopped taking spares; then the buffer is just freed.
            let _ = self.spare.try_send(batch);
        }
        Ok(())
    }
}
