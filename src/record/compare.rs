//! Message-by-message comparison of two recordings: names the first differing message by
//! channel, episode and slot. Used by the golden tests (and by replay and diff).

use std::fmt;

use serde::Deserialize;

use super::{RawMessage, ReadError, read_messages};

/// Where a message sits in a run.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Location {
    pub topic: &'static str,
    /// Index of the message in the file (all channels).
    pub index: u64,
    pub log_time_ns: u64,
    pub episode: Option<u32>,
    pub slot: Option<u32>,
}

impl fmt::Display for Location {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "message #{} on {}", self.index, self.topic)?;
        if let Some(e) = self.episode {
            write!(f, ", episode {e}")?;
        }
        if let Some(s) = self.slot {
            write!(f, ", slot {s}")?;
        }
        write!(f, " (log time {} ns)", self.log_time_ns)
    }
}

#[derive(Deserialize)]
struct Locator {
    episode: Option<u32>,
    slot: Option<u32>,
}

/// The location of message `index` of a recording.
pub fn locate(index: u64, m: &RawMessage) -> Location {
    let loc: Option<Locator> = rmp_serde::from_slice(&m.data).ok();
    Location {
        topic: m.channel.spec().topic,
        index,
        log_time_ns: m.log_time_ns,
        episode: loc.as_ref().and_then(|l| l.episode),
        slot: loc.as_ref().and_then(|l| l.slot),
    }
}

/// How two recordings differ.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Difference {
    /// The message at this location differs (located in the first file).
    Message(Location),
    /// One file has more messages; the first extra one is here.
    Extra { in_first: bool, at: Location },
    /// Every message is identical but the bytes differ (header, metadata or layout).
    Container { first_byte: u64 },
}

impl fmt::Display for Difference {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Difference::Message(l) => write!(f, "first differing message: {l}"),
            Difference::Extra { in_first, at } => write!(
                f,
                "the {} file has extra messages, the first is {at}",
                if *in_first { "first" } else { "second" }
            ),
            Difference::Container { first_byte } => write!(
                f,
                "all messages are identical but the files differ from byte {first_byte}"
            ),
        }
    }
}

/// The first difference between two recordings, or `None` when they are byte-identical.
pub fn first_difference(a: &[u8], b: &[u8]) -> Result<Option<Difference>, ReadError> {
    if a == b {
        return Ok(None);
    }
    let (_, ma) = read_messages(a)?;
    let (_, mb) = read_messages(b)?;
    for (i, (x, y)) in ma.iter().zip(&mb).enumerate() {
        if x != y {
            return Ok(Some(Difference::Message(locate(i as u64, x))));
        }
    }
    if ma.len() != mb.len() {
        let in_first = ma.len() > mb.len();
        let n = ma.len().min(mb.len());
        let m = if in_first { &ma[n] } else { &mb[n] };
        return Ok(Some(Difference::Extra {
            in_first,
            at: locate(n as u64, m),
        }));
    }
    let first_byte = a
        .iter()
        .zip(b)
        .position(|(x, y)| x != y)
        .unwrap_or(a.len().min(b.len()));
    Ok(Some(Difference::Container {
        first_byte: first_byte as u64,
    }))
}

/// Renders a msgpack value for a message: floats with all their digits.
pub fn show(v: &rmpv::Value) -> String {
    match v {
        rmpv::Value::F64(x) => format!("{x:?}"),
        rmpv::Value::F32(x) => format!("{x:?}"),
        rmpv::Value::String(s) => format!("{:?}", s.as_str().unwrap_or("<not utf-8>")),
        other => other.to_string(),
    }
}

/// The first leaf where two msgpack values differ: its path (`vehicles[2].x_m`) and both
/// values. `None` when they are equal.
pub fn first_field_difference(
    a: &rmpv::Value,
    b: &rmpv::Value,
) -> Option<(String, String, String)> {
    fn walk(
        a: &rmpv::Value,
        b: &rmpv::Value,
        path: &mut String,
    ) -> Option<(String, String, String)> {
        use rmpv::Value::{Array, Map};
        match (a, b) {
            (Map(x), Map(y)) => {
                for (k, va) in x {
                    let key = k.as_str().unwrap_or("?");
                    let len = path.len();
                    if !path.is_empty() {
                        path.push('.');
                    }
                    path.push_str(key);
                    let vb = y.iter().find(|(kb, _)| kb == k).map(|(_, v)| v);
                    let found = match vb {
                        Some(vb) => walk(va, vb, path),
                        None => Some((path.clone(), show(va), "<absent>".into())),
                    };
                    path.truncate(len);
                    if found.is_some() {
                        return found;
                    }
                }
                y.iter()
                    .find(|(k, _)| !x.iter().any(|(ka, _)| ka == k))
                    .map(|(k, v)| {
                        (
                            format!("{path}.{}", k.as_str().unwrap_or("?")),
                            "<absent>".into(),
                            show(v),
                        )
                    })
            }
            (Array(x), Array(y)) => {
                for (i, (va, vb)) in x.iter().zip(y).enumerate() {
                    let len = path.len();
                    path.push_str(&format!("[{i}]"));
                    let found = walk(va, vb, path);
                    path.truncate(len);
                    if found.is_some() {
                        return found;
                    }
                }
                (x.len() != y.len()).then(|| {
                    (
                        format!("{path}.len"),
                        x.len().to_string(),
                        y.len().to_string(),
                    )
                })
            }
            _ if a == b => None,
            // NaN equals NaN bit for bit here: the comparison is of the recorded bytes.
            (rmpv::Value::F64(x), rmpv::Value::F64(y)) if x.to_bits() == y.to_bits() => None,
            _ => Some((path.clone(), show(a), show(b))),
        }
    }
    walk(a, b, &mut String::new())
}

/// Decodes a message's msgpack bytes (an undecodable one becomes its byte count).
pub fn decode(data: &[u8]) -> rmpv::Value {
    rmpv::decode::read_value(&mut &data[..])
        .unwrap_or_else(|_| rmpv::Value::from(format!("<{} undecodable bytes>", data.len())))
}
