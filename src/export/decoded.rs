//! A recording's messages read and decoded on a thread of their own, ahead of the exporter that
//! draws them (issue 30): reading, zstd and msgpack were a fifth to a quarter of an export's
//! main thread, which is the one every export waits on, while the second core had the writer's
//! compression only. The messages arrive in the recording's order, so nothing an export writes
//! depends on the thread; memory stays bounded by the batches alive at once (the
//! [`BATCHES_IN_FLIGHT`] queued, the one being filled and the one being drawn, each of
//! [`BATCH_MESSAGES`] decoded messages), whatever the file's size.
//!
//! Only the channels the exporter draws are decoded and sent (the rest, a run's start or a
//! game's decisions, are left on the thread undecoded). A message that does not decode comes as
//! its error, which the exporter raises only where it would have decoded the message itself (a
//! step outside the episodes asked for is skipped, as before). A read error ends the stream after it. The thread stops when the exporter drops
//! the stream (an error, a stop request), at its next batch. A panic on the thread is raised
//! again on the exporter's when the stream ends, so a truncated stream is never taken for the
//! file's end.

use std::sync::mpsc::{Receiver, sync_channel};
use std::thread::JoinHandle;

use super::ExportError;
use crate::msg::{Channel, Message};
use crate::record::Recording;

/// Messages per batch: a send per batch, not per message.
const BATCH_MESSAGES: usize = 64;
/// Batches the thread may be ahead by.
const BATCHES_IN_FLIGHT: usize = 4;

/// One message of the recording: its channel, log time and value (or why it does not decode,
/// the error naming its index among the recording's messages).
pub(crate) struct Item {
    /// The message's channel.
    pub channel: Channel,
    /// Its log time (the simulated clock).
    pub log_time_ns: u64,
    /// Its value, or why it does not decode ([`ExportError::Decode`]).
    pub message: Result<Message, ExportError>,
}

/// Whether an exporter draws a message on one of the channels it asked for ([`decoded`]): a
/// step, sub-step, packet or episode's end only inside an episode it draws (`in_episode`); the
/// others (episodes' starts, trained episodes, the run's end) always. A message it does not draw
/// is skipped, even one that does not decode.
pub(crate) fn drawn(channel: Channel, in_episode: bool) -> bool {
    match channel {
        Channel::SimStep | Channel::SubStep | Channel::Packet | Channel::EpisodeEnd => in_episode,
        _ => true,
    }
}

/// The stream of decoded messages ([`decoded`]).
pub(crate) struct Decoded {
    rx: Option<Receiver<Vec<Result<Item, ExportError>>>>,
    batch: std::vec::IntoIter<Result<Item, ExportError>>,
    thread: Option<JoinHandle<()>>,
}

/// Reads `recording` on a thread of its own and decodes its messages on the channels `draws`;
/// they come in order (a read error too, last).
pub(crate) fn decoded<R: std::io::Read + Send + 'static>(
    recording: Recording<R>,
    draws: &'static [Channel],
) -> Result<Decoded, ExportError> {
    let (tx, rx) = sync_channel(BATCHES_IN_FLIGHT);
    let thread = std::thread::Builder::new()
        .name("uwhunt-decode".into())
        .spawn(move || {
            let mut batch = Vec::with_capacity(BATCH_MESSAGES);
            for (index, m) in recording.enumerate() {
                if m.as_ref().is_ok_and(|m| !draws.contains(&m.channel)) {
                    continue;
                }
                let end = m.is_err();
                batch.push(m.map_err(ExportError::from).map(|m| {
                    let index = index as u64;
                    let message =
                        Message::decode(m.channel, &m.data).map_err(|e| ExportError::Decode {
                            index,
                            topic: m.channel.spec().topic,
                            what: e.to_string(),
                        });
                    Item {
                        channel: m.channel,
                        log_time_ns: m.log_time_ns,
                        message,
                    }
                }));
                if (end || batch.len() == BATCH_MESSAGES)
                    && tx.send(std::mem::take(&mut batch)).is_err()
                {
                    return;
                }
                if end {
                    return;
                }
            }
            let _ = tx.send(batch);
        })
        .map_err(ExportError::Thread)?;
    Ok(Decoded {
        rx: Some(rx),
        batch: Vec::new().into_iter(),
        thread: Some(thread),
    })
}

impl Iterator for Decoded {
    type Item = Result<Item, ExportError>;

    fn next(&mut self) -> Option<Self::Item> {
        loop {
            if let Some(item) = self.batch.next() {
                return Some(item);
            }
            // The thread sends each batch whole and hangs up after its last; a thread that
            // hung up without finishing panicked, and its panic goes on here.
            match self.rx.as_ref()?.recv() {
                Ok(batch) => self.batch = batch.into_iter(),
                Err(_) => {
                    self.rx = None;
                    if let Some(Err(panic)) = self.thread.take().map(JoinHandle::join) {
                        std::panic::resume_unwind(panic);
                    }
                    return None;
                }
            }
        }
    }
}

impl Drop for Decoded {
    fn drop(&mut self) {
        // Hung up first, so a thread that is ahead stops at its next send.
        self.rx = None;
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const ALL: [Channel; crate::msg::NUM_CHANNELS] = crate::msg::ALL_CHANNELS;

    #[test]
    fn the_decoded_stream_is_the_recording_in_order() {
        let golden = concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/recordings/acoustic-disturbed.mcap"
        );
        let bytes = std::fs::read(golden).unwrap();
        let direct: Vec<(Channel, u64, Message)> = Recording::open(&bytes[..])
            .unwrap()
            .map(|m| {
                let m = m.unwrap();
                let v = Message::decode(m.channel, &m.data).unwrap();
                (m.channel, m.log_time_ns, v)
            })
            .collect();
        let threaded: Vec<(Channel, u64, Message)> = decoded(
            Recording::open(std::io::Cursor::new(bytes.clone())).unwrap(),
            &ALL,
        )
        .unwrap()
        .map(|it| {
            let it = it.unwrap();
            (it.channel, it.log_time_ns, it.message.unwrap())
        })
        .collect();
        assert!(direct.len() > 2 * BATCH_MESSAGES, "more than one batch");
        assert_eq!(threaded, direct);
        // Dropped half-way: the thread stops and is joined.
        let mut d = decoded(Recording::open(std::io::Cursor::new(bytes)).unwrap(), &ALL).unwrap();
        assert!(d.next().is_some());
        drop(d);
    }

    #[test]
    fn a_damaged_recording_ends_the_stream_with_its_error() {
        let golden = concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/recordings/acoustic-disturbed.mcap"
        );
        let mut bytes = std::fs::read(golden).unwrap();
        bytes.truncate(bytes.len() / 2);
        let items: Vec<_> = decoded(Recording::open(std::io::Cursor::new(bytes)).unwrap(), &ALL)
            .unwrap()
            .collect();
        let (last, intact) = items.split_last().unwrap();
        assert!(intact.iter().all(Result::is_ok));
        assert!(
            matches!(last, Err(ExportError::Read(_))),
            "a read error last"
        );
    }
}
