//! `uwhunt diff`: compares two recordings message by message, aligned by channel, episode and
//! position within the episode (for `/sim/step` that is the slot). Config differences come
//! first, as key paths; then per channel the messages compared, the first divergence (episode,
//! slot, field, both values) and the largest absolute difference of every numeric field.
//! Numbers within the tolerance count as equal. Runs of different seeds, configs and lengths
//! compare; messages on one side only are counted, not a failure.

use std::collections::BTreeMap;

use serde::Serialize;

use super::compare::{compare_values, decode};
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
    /// Per episode: where the runs' `/sim/step`s part and how far they drift
    /// ([`super::divergence`]; empty when `--channel` leaves `/sim/step` out).
    pub divergence: Vec<super::divergence::EpisodeDivergence>,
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
            if let Some((f, sa, sb)) = compare_values(va, vb, tolerance, &mut cd.max_abs_diff) {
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
    // The steps were compared (either run has them, and --channel kept them).
    let divergence = if channels.iter().any(|c| c.topic == "/sim/step") {
        super::divergence::divergence(
            super::Recording::open(a)?,
            super::Recording::open(b)?,
            |_, _, _| {},
        )?
    } else {
        Vec::new()
    };
    Ok(DiffReport {
        tolerance,
        config,
        channels,
        divergence,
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
        for d in &self.divergence {
            let _ = writeln!(s, "{}", d.to_text());
        }
        let _ = writeln!(s, "{}", if self.same { "same" } else { "different" });
        s
    }
}
