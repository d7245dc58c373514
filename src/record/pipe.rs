//! A pipe of encoded messages from the simulation thread to one consumer thread (the MCAP
//! writer, or replay's comparer). The simulation encodes each record into a batch of frames;
//! full batches cross a bounded channel; emptied batches come back to be reused (a fresh
//! 320 KiB buffer per batch would cost an mmap and page faults each time). The consumer sees
//! the messages in exactly the order they were sent, so nothing downstream depends on timing.

use std::sync::mpsc::{Receiver, SyncSender, sync_channel};

use super::{RawMessage, frame};
use crate::msg::Channel;
use crate::msg::Message;

/// Bytes of frames per batch.
const BATCH_BYTES: usize = 256 * 1024;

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
    /// Encodes `rec` ([`Message::encode`]) into the batch.
    pub fn push(&mut self, log_time_ns: u64, rec: &Message) -> Result<(), Closed> {
        let at = frame::open(&mut self.batch);
        let ch = rec.encode(&mut self.batch);
        frame::seal(&mut self.batch, at, ch, log_time_ns);
        self.flush_if_full()
    }

    /// Sends an already-encoded message as it is.
    pub fn push_raw(&mut self, m: &RawMessage) -> Result<(), Closed> {
        frame::push(&mut self.batch, m.channel, m.log_time_ns, &m.data);
        self.flush_if_full()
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
            for fr in frame::frames(&batch) {
                // The sender wrote every frame of the batch whole, in this program.
                let (ch, log_time, data) = fr.expect("the pipe's frames are whole");
                f(ch, log_time, data)?;
            }
            batch.clear();
            // The sender may have stopped taking spares; then the buffer is just freed.
            let _ = self.spare.try_send(batch);
        }
        Ok(())
    }
}
