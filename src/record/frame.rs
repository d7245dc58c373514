//! The frame codec: how an encoded message travels inside the program (the pipe from the
//! simulation to the writer or the comparer, and a checkpoint's recording log). A frame is the
//! channel index (u8), the log time (u64 LE), the length (u32 LE), then the msgpack bytes.

use crate::msg::{ALL_CHANNELS, Channel};

/// Bytes before a frame's message.
pub const HEADER: usize = 1 + 8 + 4;

/// Starts a frame whose message the caller appends next: returns where the frame starts, to
/// hand to [`seal`] once the message is written.
pub fn open(buf: &mut Vec<u8>) -> usize {
    let at = buf.len();
    buf.extend_from_slice(&[0; HEADER]);
    at
}

/// Fills in the header of the frame started at `at` (everything after it is the message).
pub fn seal(buf: &mut [u8], at: usize, channel: Channel, log_time_ns: u64) {
    let len = u32::try_from(buf.len() - at - HEADER).expect("a message is under 4 GiB");
    buf[at] = channel as u8;
    buf[at + 1..at + 9].copy_from_slice(&log_time_ns.to_le_bytes());
    buf[at + 9..at + HEADER].copy_from_slice(&len.to_le_bytes());
}

/// Appends one whole frame.
pub fn push(buf: &mut Vec<u8>, channel: Channel, log_time_ns: u64, data: &[u8]) {
    let at = open(buf);
    buf.extend_from_slice(data);
    seal(buf, at, channel, log_time_ns);
}

/// The frames of `buf` in order: (channel, log time, message), or where and why a frame is cut
/// or names no channel.
pub fn frames(buf: &[u8]) -> impl Iterator<Item = Result<(Channel, u64, &[u8]), String>> {
    let mut at = 0;
    std::iter::from_fn(move || {
        if at >= buf.len() {
            return None;
        }
        let r = (|| {
            let h = buf
                .get(at..at + HEADER)
                .ok_or_else(|| format!("frame header cut at byte {at}"))?;
            let ch = *ALL_CHANNELS
                .get(usize::from(h[0]))
                .ok_or_else(|| format!("unknown channel {} at byte {at}", h[0]))?;
            let t = u64::from_le_bytes(h[1..9].try_into().expect("8 bytes"));
            let len = u32::from_le_bytes(h[9..HEADER].try_into().expect("4 bytes")) as usize;
            let data = buf
                .get(at + HEADER..at + HEADER + len)
                .ok_or_else(|| format!("frame cut at byte {at}"))?;
            Ok((ch, t, data, HEADER + len))
        })();
        Some(match r {
            Ok((ch, t, data, n)) => {
                at += n;
                Ok((ch, t, data))
            }
            Err(e) => {
                at = buf.len();
                Err(e)
            }
        })
    })
}

/// Parses frames back into messages.
pub fn messages(frames: &[u8]) -> Result<Vec<super::RawMessage>, String> {
    self::frames(frames)
        .map(|f| {
            f.map(|(channel, log_time_ns, data)| super::RawMessage {
                channel,
                log_time_ns,
                data: data.to_vec(),
            })
        })
        .collect()
}

/// Parses a zstd-compressed blob of frames (a checkpoint's recording log, a Python recording's
/// episode) back into messages; the error says which step failed.
pub fn blob_messages(blob: &[u8]) -> Result<Vec<super::RawMessage>, String> {
    let frames = zstd::stream::decode_all(blob)
        .map_err(|e| format!("its recording log does not decompress: {e}"))?;
    messages(&frames).map_err(|why| format!("its recording log is damaged: {why}"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frames_round_trip_and_cut_frames_are_named() {
        let mut buf = Vec::new();
        push(&mut buf, Channel::SimStep, 7, b"abc");
        let at = open(&mut buf);
        buf.extend_from_slice(b"de");
        seal(&mut buf, at, Channel::RunEnd, u64::MAX);
        let got: Vec<_> = frames(&buf).collect::<Result<_, _>>().expect("intact");
        assert_eq!(
            got,
            vec![
                (Channel::SimStep, 7, &b"abc"[..]),
                (Channel::RunEnd, u64::MAX, &b"de"[..])
            ]
        );
        for cut in 1..buf.len() {
            let r: Result<Vec<_>, _> = frames(&buf[..cut]).collect();
            assert_eq!(r.is_err(), cut != HEADER + 3, "cut at {cut}");
        }
        let mut bad = buf.clone();
        bad[0] = 250;
        assert!(frames(&bad).next().is_some_and(|r| r.is_err()));
    }
}
