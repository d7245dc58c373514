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
/// values. `None` when they are equal. (Exact: [`compare_values`] with tolerance 0.)
pub fn first_field_difference(
    a: &rmpv::Value,
    b: &rmpv::Value,
) -> Option<(String, String, String)> {
    compare_values(a, b, 0.0, &mut std::collections::BTreeMap::new())
}

/// A number of a message: an integer (compared exactly) or a float.
enum Number {
    Int(i128),
    Float(f64),
}

fn number(v: &rmpv::Value) -> Option<Number> {
    match v {
        rmpv::Value::F64(x) => Some(Number::Float(*x)),
        rmpv::Value::F32(x) => Some(Number::Float(f64::from(*x))),
        rmpv::Value::Integer(i) => i
            .as_i64()
            .map(i128::from)
            .or_else(|| i.as_u64().map(i128::from))
            .map(Number::Int),
        _ => None,
    }
}

/// The one walker of two decoded messages, used by replay, diff and the golden tests. Returns
/// the first field that differs (path, both values) and records in `max_abs`, by folded path
/// (array indices as `[]`), the largest absolute difference of every numeric leaf.
///
/// - maps: every key of `a` in its order, then the first key only `b` has (`<absent>`);
/// - arrays: element by element, then their lengths (`path.len`);
/// - numbers of any msgpack type compare by value: two integers exactly; otherwise as f64,
///   differing beyond `tolerance` when both are finite and bit for bit when not (NaN equals
///   NaN only with the same bits: the comparison is of recorded values);
/// - anything else by equality.
pub fn compare_values(
    a: &rmpv::Value,
    b: &rmpv::Value,
    tolerance: f64,
    max_abs: &mut std::collections::BTreeMap<String, f64>,
) -> Option<(String, String, String)> {
    let mut first = None;
    walk(
        a,
        b,
        tolerance,
        &mut String::new(),
        &mut String::new(),
        max_abs,
        &mut first,
    );
    first
}

fn walk(
    a: &rmpv::Value,
    b: &rmpv::Value,
    tol: f64,
    path: &mut String,
    folded: &mut String,
    max_abs: &mut std::collections::BTreeMap<String, f64>,
    first: &mut Option<(String, String, String)>,
) {
    use rmpv::Value::{Array, Map};
    let push = |p: &mut String, key: &str| {
        if !p.is_empty() {
            p.push('.');
        }
        p.push_str(key);
    };
    match (a, b) {
        (Map(x), Map(y)) => {
            for (k, va) in x {
                let key = k.as_str().unwrap_or("?");
                let (pl, fl) = (path.len(), folded.len());
                push(path, key);
                push(folded, key);
                match y.iter().find(|(kb, _)| kb == k) {
                    Some((_, vb)) => walk(va, vb, tol, path, folded, max_abs, first),
                    None => {
                        first.get_or_insert_with(|| (path.clone(), show(va), "<absent>".into()));
                    }
                }
                path.truncate(pl);
                folded.truncate(fl);
            }
            if let Some((k, v)) = y.iter().find(|(k, _)| !x.iter().any(|(ka, _)| ka == k)) {
                let mut p = path.clone();
                push(&mut p, k.as_str().unwrap_or("?"));
                first.get_or_insert_with(|| (p, "<absent>".into(), show(v)));
            }
        }
        (Array(x), Array(y)) => {
            for (i, (va, vb)) in x.iter().zip(y).enumerate() {
                let (pl, fl) = (path.len(), folded.len());
                path.push_str(&format!("[{i}]"));
                folded.push_str("[]");
                walk(va, vb, tol, path, folded, max_abs, first);
                path.truncate(pl);
                folded.truncate(fl);
            }
            if x.len() != y.len() {
                first.get_or_insert_with(|| {
                    (
                        format!("{path}.len"),
                        x.len().to_string(),
                        y.len().to_string(),
                    )
                });
            }
        }
        _ => {
            let (differs, d) = leaf_difference(a, b, tol);
            if d > 0.0 && d.is_finite() {
                let e = max_abs.entry(folded.clone()).or_insert(0.0);
                *e = e.max(d);
            }
            if differs {
                first.get_or_insert_with(|| (path.clone(), show(a), show(b)));
            }
        }
    }
}

/// Whether two leaves differ (beyond `tol` for finite numbers; integers exactly, as integers;
/// non-finite floats by their bits; anything else by value), and by how much.
fn leaf_difference(a: &rmpv::Value, b: &rmpv::Value, tol: f64) -> (bool, f64) {
    match (number(a), number(b)) {
        (Some(Number::Int(x)), Some(Number::Int(y))) => (x != y, (x - y).abs() as f64),
        (Some(x), Some(y)) => {
            let f = |n: Number| match n {
                Number::Int(i) => i as f64,
                Number::Float(v) => v,
            };
            let (x, y) = (f(x), f(y));
            let d = (x - y).abs();
            if x.is_finite() && y.is_finite() {
                (d > tol, d)
            } else {
                (x.to_bits() != y.to_bits(), d)
            }
        }
        _ => (a != b, 0.0),
    }
}

/// Decodes a message's msgpack bytes (an undecodable one becomes its byte count).
pub fn decode(data: &[u8]) -> rmpv::Value {
    rmpv::decode::read_value(&mut &data[..])
        .unwrap_or_else(|_| rmpv::Value::from(format!("<{} undecodable bytes>", data.len())))
}

#[cfg(test)]
mod tests {
    use super::*;
    use rmpv::Value;

    fn map(entries: Vec<(&str, Value)>) -> Value {
        Value::Map(entries.into_iter().map(|(k, v)| (k.into(), v)).collect())
    }

    /// The one walker's rules: a key only the second value has is named; integers compare
    /// exactly (beyond f64's 53 bits); floats within the tolerance, NaN by its bits; the
    /// largest difference is kept per folded path.
    #[test]
    fn one_walker_for_replay_diff_and_goldens() {
        let a = map(vec![("x", Value::F64(1.0))]);
        let b = map(vec![("x", Value::F64(1.0)), ("y", Value::from(2))]);
        assert_eq!(
            first_field_difference(&a, &b),
            Some(("y".into(), "<absent>".into(), "2".into()))
        );
        let big = |v: u64| map(vec![("seed", Value::from(v))]);
        assert!(first_field_difference(&big(1 << 60), &big((1 << 60) + 1)).is_some());
        let f = |v: f64| {
            map(vec![(
                "v",
                Value::Array(vec![Value::F64(0.0), Value::F64(v)]),
            )])
        };
        let mut max = std::collections::BTreeMap::new();
        assert_eq!(compare_values(&f(1.0), &f(1.25), 0.5, &mut max), None);
        assert_eq!(max.get("v[]"), Some(&0.25));
        let d = compare_values(&f(1.0), &f(2.0), 0.5, &mut max).expect("beyond tolerance");
        assert_eq!(d.0, "v[1]");
        assert_eq!(max.get("v[]"), Some(&1.0));
        assert!(first_field_difference(&f(f64::NAN), &f(f64::NAN)).is_none());
        assert!(first_field_difference(&f(f64::NAN), &f(-f64::NAN)).is_some());
        assert!(first_field_difference(&f(f64::INFINITY), &f(f64::INFINITY)).is_none());
        let short = map(vec![("v", Value::Array(vec![Value::F64(0.0)]))]);
        assert_eq!(
            first_field_difference(&f(1.0), &short).map(|d| d.0),
            Some("v.len".into())
        );
    }
}
