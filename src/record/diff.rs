//! `uwhunt diff`: compares two recordings message by message, aligned by channel, episode and
//! position within the episode (for `/sim/step` that is the slot). Config differences come
//! first, as key paths; then per channel the messages compared, the first divergence (episode,
//! slot, field, both values) and the largest absolute difference of every numeric field.
//! Numbers within the tolerance count as equal. Runs of different seeds, configs and lengths
//! compare; messages on one side only are counted, not a failure.

use std::collections::BTreeMap;

use serde::Serialize;

use super::compare::{decode, show};
use super::{ReadError, read_messages};
use crate::msg::{CHANNELS, Channel};

/// A config key whose value differs.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ConfigDifference {
    pub key: String,
    pub a: String,
    pub b: String,
}

/// The first divergent message of a channel.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FirstDivergence {
    pub episode: Option<u32>,
    pub slot: Option<u32>,
    /// Position of the message within its channel and episode.
    pub position: u64,
    pub field: String,
    pub a: String,
    pub b: String,
}

/// One channel's comparison.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ChannelDiff {
    pub topic: String,
    pub compared: u64,
    pub differing: u64,
    pub only_in_a: u64,
    pub only_in_b: u64,
    pub first: Option<FirstDivergence>,
    /// Largest |a - b| per numeric field (array indices folded to `[]`), over all compared
    /// messages; fields that never differ are left out.
    pub max_abs_diff: BTreeMap<String, f64>,
}

/// The whole comparison.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct DiffReport {
    pub tolerance: f64,
    pub config: Vec<ConfigDifference>,
    pub channels: Vec<ChannelDiff>,
    /// No config difference and every channel the same (within the tolerance).
    pub same: bool,
}

fn flatten(prefix: &str, v: &toml::Value, out: &mut BTreeMap<String, String>) {
    match v {
        toml::Value::Table(t) => {
            for (k, v) in t {
                let p = if prefix.is_empty() {
                    k.clone()
                } else {
                    format!("{prefix}.{k}")
                };
                flatten(&p, v, out);
            }
        }
        other => {
            out.insert(prefix.to_string(), other.to_string());
        }
    }
}

/// Config differences as key paths, in key order.
pub fn config_differences(a_toml: &str, b_toml: &str) -> Vec<ConfigDifference> {
    let parse = |s: &str| {
        let mut out = BTreeMap::new();
        if let Ok(t) = s.parse::<toml::Table>() {
            flatten("", &toml::Value::Table(t), &mut out);
        }
        out
    };
    let (a, b) = (parse(a_toml), parse(b_toml));
    let mut keys: Vec<&String> = a.keys().chain(b.keys()).collect();
    keys.sort();
    keys.dedup();
    keys.into_iter()
        .filter_map(|k| {
            let (va, vb) = (a.get(k), b.get(k));
            (va != vb).then(|| ConfigDifference {
                key: k.clone(),
                a: va.cloned().unwrap_or_else(|| "<absent>".into()),
                b: vb.cloned().unwrap_or_else(|| "<absent>".into()),
            })
        })
        .collect()
}

fn number(v: &rmpv::Value) -> Option<f64> {
    v.as_f64()
        .or_else(|| v.as_u64().map(|x| x as f64))
        .or_else(|| v.as_i64().map(|x| x as f64))
}

/// Walks two messages; records the largest numeric differences per folded path and returns the
/// first field that differs beyond the tolerance.
fn compare_values(
    a: &rmpv::Value,
    b: &rmpv::Value,
    tol: f64,
    path: &mut String,
    folded: &mut String,
    max_abs: &mut BTreeMap<String, f64>,
    first: &mut Option<(String, String, String)>,
) {
    use rmpv::Value::{Array, Map};
    match (a, b) {
        (Map(x), Map(y)) => {
            for (k, va) in x {
                let key = k.as_str().unwrap_or("?");
                let (pl, fl) = (path.len(), folded.len());
                for p in [&mut *path, &mut *folded] {
                    if !p.is_empty() {
                        p.push('.');
                    }
                    p.push_str(key);
                }
                match y.iter().find(|(kb, _)| kb == k) {
                    Some((_, vb)) => compare_values(va, vb, tol, path, folded, max_abs, first),
                    None => {
                        first.get_or_insert_with(|| (path.clone(), show(va), "<absent>".into()));
                    }
                }
                path.truncate(pl);
                folded.truncate(fl);
            }
        }
        (Array(x), Array(y)) => {
            for (i, (va, vb)) in x.iter().zip(y).enumerate() {
                let (pl, fl) = (path.len(), folded.len());
                path.push_str(&format!("[{i}]"));
                folded.push_str("[]");
                compare_values(va, vb, tol, path, folded, max_abs, first);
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
        _ => match (number(a), number(b)) {
            (Some(x), Some(y)) => {
                let d = (x - y).abs();
                let differs = if x.is_finite() && y.is_finite() {
                    d > tol
                } else {
                    x.to_bits() != y.to_bits()
                };
                if d > 0.0 && d.is_finite() {
                    let e = max_abs.entry(folded.clone()).or_insert(0.0);
                    *e = e.max(d);
                }
                if differs {
                    first.get_or_insert_with(|| (path.clone(), show(a), show(b)));
                }
            }
            _ => {
                if a != b {
                    first.get_or_insert_with(|| (path.clone(), show(a), show(b)));
                }
            }
        },
    }
}

type Groups = BTreeMap<(usize, Option<u32>), Vec<rmpv::Value>>;

fn group(bytes: &[u8], channels: &[String]) -> Result<(String, Groups), ReadError> {
    let (rs, msgs) = read_messages(bytes)?;
    let mut groups: Groups = BTreeMap::new();
    for m in msgs {
        let topic = m.channel.spec().topic;
        if !channels.is_empty() && !channels.iter().any(|c| c == topic) {
            continue;
        }
        let v = decode(&m.data);
        let episode = field(&v, "episode")
            .and_then(|e| e.as_u64())
            .map(|e| e as u32);
        groups
            .entry((m.channel as usize, episode))
            .or_default()
            .push(v);
    }
    Ok((rs.config_toml, groups))
}

fn field<'a>(v: &'a rmpv::Value, name: &str) -> Option<&'a rmpv::Value> {
    v.as_map()?
        .iter()
        .find(|(k, _)| k.as_str() == Some(name))
        .map(|(_, v)| v)
}

/// Compares two recordings held in memory. `channels` (topics) narrows the comparison; empty
/// means every channel.
pub fn diff(
    a: &[u8],
    b: &[u8],
    tolerance: f64,
    channels: &[String],
) -> Result<DiffReport, ReadError> {
    if let Some(bad) = channels.iter().find(|c| Channel::from_topic(c).is_none()) {
        let known: Vec<&str> = CHANNELS.iter().map(|c| c.topic).collect();
        return Err(ReadError::Foreign(format!(
            "--channel {bad} is not a uwhunt channel (channels: {})",
            known.join(", ")
        )));
    }
    let (cfg_a, ga) = group(a, channels)?;
    let (cfg_b, gb) = group(b, channels)?;
    let config = config_differences(&cfg_a, &cfg_b);
    let mut per: BTreeMap<usize, ChannelDiff> = BTreeMap::new();
    let mut keys: Vec<&(usize, Option<u32>)> = ga.keys().chain(gb.keys()).collect();
    keys.sort();
    keys.dedup();
    let empty = Vec::new();
    for key in keys {
        let (ch, episode) = *key;
        let cd = per.entry(ch).or_insert_with(|| ChannelDiff {
            topic: CHANNELS[ch].topic.to_string(),
            compared: 0,
            differing: 0,
            only_in_a: 0,
            only_in_b: 0,
            first: None,
            max_abs_diff: BTreeMap::new(),
        });
        let xa = ga.get(key).unwrap_or(&empty);
        let xb = gb.get(key).unwrap_or(&empty);
        for (pos, (va, vb)) in xa.iter().zip(xb).enumerate() {
            cd.compared += 1;
            let mut first = None;
            compare_values(
                va,
                vb,
                tolerance,
                &mut String::new(),
                &mut String::new(),
                &mut cd.max_abs_diff,
                &mut first,
            );
            if let Some((f, sa, sb)) = first {
                cd.differing += 1;
                cd.first.get_or_insert_with(|| FirstDivergence {
                    episode,
                    slot: field(va, "slot").and_then(|s| s.as_u64()).map(|s| s as u32),
                    position: pos as u64,
                    field: f,
                    a: sa,
                    b: sb,
                });
            }
        }
        cd.only_in_a += xa.len().saturating_sub(xb.len()) as u64;
        cd.only_in_b += xb.len().saturating_sub(xa.len()) as u64;
    }
    let channels: Vec<ChannelDiff> = per.into_values().collect();
    let same = config.is_empty()
        && channels
            .iter()
            .all(|c| c.differing == 0 && c.only_in_a == 0 && c.only_in_b == 0);
    Ok(DiffReport {
        tolerance,
        config,
        channels,
        same,
    })
}

impl DiffReport {
    /// Human-readable report: config first, then channels.
    pub fn to_text(&self) -> String {
        use std::fmt::Write;
        let mut s = String::new();
        if self.config.is_empty() {
            let _ = writeln!(s, "config: identical");
        } else {
            let _ = writeln!(s, "config: {} key(s) differ", self.config.len());
            for d in &self.config {
                let _ = writeln!(s, "  {}: {} -> {}", d.key, d.a, d.b);
            }
        }
        for c in &self.channels {
            let _ = write!(
                s,
                "{}: {} compared, {} differ",
                c.topic, c.compared, c.differing
            );
            if c.only_in_a > 0 {
                let _ = write!(s, ", {} only in the first", c.only_in_a);
            }
            if c.only_in_b > 0 {
                let _ = write!(s, ", {} only in the second", c.only_in_b);
            }
            let _ = writeln!(s);
            if let Some(f) = &c.first {
                let mut at = String::new();
                if let Some(e) = f.episode {
                    let _ = write!(at, "episode {e}, ");
                }
                match f.slot {
                    Some(slot) => {
                        let _ = write!(at, "slot {slot}");
                    }
                    None => {
                        let _ = write!(at, "message {}", f.position);
                    }
                }
                let _ = writeln!(
                    s,
                    "  first divergence at {at}: {}: {} vs {}",
                    f.field, f.a, f.b
                );
            }
            let mut largest: Vec<(&String, &f64)> = c.max_abs_diff.iter().collect();
            largest.sort_by(|x, y| y.1.total_cmp(x.1));
            for (k, v) in largest.iter().take(8) {
                let _ = writeln!(s, "  max |diff| {k}: {v:e}");
            }
        }
        let _ = writeln!(s, "{}", if self.same { "same" } else { "different" });
        s
    }
}
