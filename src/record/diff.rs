//! `uwhunt diff`: compares two recordings message by message, aligned by channel, episode and
//! position within the episode (for `/sim/step` that is the slot). Config differences come
//! first, as key paths; then per channel the messages compared, the first divergence (episode,
//! slot, field, both values) and the largest absolute difference of every numeric field.
//! Numbers within the tolerance count as equal. Runs of different seeds, configs and lengths
//! compare; messages on one side only are counted, not a failure. Both files are streamed side
//! by side, an episode at a time.

use std::collections::BTreeMap;

use serde::Serialize;

use std::io::Read;

use super::compare::{compare_values, decode};
use super::{ReadError, Recording};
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
    /// Why the divergence was not measured (runs of different sizes), if it was not.
    pub unpaired: Option<String>,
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

/// One episode's messages of one side, by channel; decoded.
type Batch = BTreeMap<usize, Vec<rmpv::Value>>;

/// One side's messages an episode at a time (uwhunt writes episodes ascending), so that a
/// comparison holds one episode of each file; the run-level messages (without an episode:
/// `/run/start`, `/run/end`) are kept aside.
struct Episodes<'c, R: Read> {
    /// `first` or `second`, for errors.
    name: &'static str,
    recording: Recording<R>,
    channels: &'c [String],
    index: u64,
    /// The first message of the next episode, read ahead.
    pending: Option<(u32, usize, rmpv::Value)>,
    run_level: Batch,
    last: Option<u32>,
}

impl<'c, R: Read> Episodes<'c, R> {
    fn new(name: &'static str, recording: Recording<R>, channels: &'c [String]) -> Self {
        Episodes {
            name,
            recording,
            channels,
            index: 0,
            pending: None,
            run_level: Batch::new(),
            last: None,
        }
    }

    fn next_batch(&mut self) -> Result<Option<(u32, Batch)>, ReadError> {
        let mut batch = Batch::new();
        let mut current = None;
        if let Some((e, ch, v)) = self.pending.take() {
            batch.entry(ch).or_default().push(v);
            current = Some(e);
        }
        for m in self.recording.by_ref() {
            let m = m?;
            let index = self.index;
            self.index += 1;
            let topic = m.channel.spec().topic;
            if !self.channels.is_empty() && !self.channels.iter().any(|c| c == topic) {
                continue;
            }
            let v = decode(&m.data);
            let ch = m.channel as usize;
            let Some(e) = field(&v, "episode")
                .and_then(|e| e.as_u64())
                .map(|e| e as u32)
            else {
                self.run_level.entry(ch).or_default().push(v);
                continue;
            };
            if self.last.is_some_and(|last| e < last) {
                return Err(ReadError::OutOfOrder {
                    index,
                    topic: topic.into(),
                    what: format!(
                        "in the {} recording, episode {e} after episode {} (uwhunt writes episodes ascending)",
                        self.name,
                        self.last.unwrap_or_default()
                    ),
                });
            }
            self.last = Some(e);
            match current {
                Some(c) if c != e => {
                    self.pending = Some((e, ch, v));
                    return Ok(Some((c, batch)));
                }
                _ => {
                    current = Some(e);
                    batch.entry(ch).or_default().push(v);
                }
            }
        }
        Ok(current.map(|c| (c, batch)))
    }
}

fn field<'a>(v: &'a rmpv::Value, name: &str) -> Option<&'a rmpv::Value> {
    v.as_map()?
        .iter()
        .find(|(k, _)| k.as_str() == Some(name))
        .map(|(_, v)| v)
}

/// The per-channel comparison being built.
struct Channels {
    tolerance: f64,
    per: BTreeMap<usize, ChannelDiff>,
}

impl Channels {
    /// Compares one episode's (or the run level's) messages of every channel either side has.
    fn compare(&mut self, episode: Option<u32>, xa: &Batch, xb: &Batch) {
        let empty = Vec::new();
        let mut keys: Vec<&usize> = xa.keys().chain(xb.keys()).collect();
        keys.sort();
        keys.dedup();
        for &ch in keys {
            let cd = self.per.entry(ch).or_insert_with(|| ChannelDiff {
                topic: CHANNELS[ch].topic.to_string(),
                compared: 0,
                differing: 0,
                only_in_a: 0,
                only_in_b: 0,
                first: None,
                max_abs_diff: BTreeMap::new(),
            });
            let va = xa.get(&ch).unwrap_or(&empty);
            let vb = xb.get(&ch).unwrap_or(&empty);
            for (pos, (ma, mb)) in va.iter().zip(vb).enumerate() {
                cd.compared += 1;
                if let Some((f, sa, sb)) =
                    compare_values(ma, mb, self.tolerance, &mut cd.max_abs_diff)
                {
                    cd.differing += 1;
                    cd.first.get_or_insert_with(|| FirstDivergence {
                        episode,
                        slot: field(ma, "slot").and_then(|s| s.as_u64()).map(|s| s as u32),
                        position: pos as u64,
                        field: f,
                        a: sa,
                        b: sb,
                    });
                }
            }
            cd.only_in_a += va.len().saturating_sub(vb.len()) as u64;
            cd.only_in_b += vb.len().saturating_sub(va.len()) as u64;
        }
    }
}

/// Refuses a `--channel` that is not uwhunt's.
fn check_channels(channels: &[String]) -> Result<(), ReadError> {
    match channels.iter().find(|c| Channel::from_topic(c).is_none()) {
        Some(bad) => {
            let known: Vec<&str> = CHANNELS.iter().map(|c| c.topic).collect();
            Err(ReadError::Foreign(format!(
                "--channel {bad} is not a uwhunt channel (channels: {})",
                known.join(", ")
            )))
        }
        None => Ok(()),
    }
}

/// Compares two recordings message by message, streamed side by side an episode at a time
/// (memory bounded by one episode of each, whatever the runs' length). `channels` (topics)
/// narrows the comparison; empty means every channel. The report's `divergence` is left
/// empty: [`DiffReport::add_divergence`] streams the files once more for it.
pub fn diff_streams<A: Read, B: Read>(
    a: Recording<A>,
    b: Recording<B>,
    tolerance: f64,
    channels: &[String],
) -> Result<DiffReport, ReadError> {
    check_channels(channels)?;
    let config = config_differences(&a.run_start.config_toml, &b.run_start.config_toml);
    let unpaired = super::divergence::unpaired(&a.run_start, &b.run_start)
        .map(|why| format!("not measured: {why}"));
    let (mut a, mut b) = (
        Episodes::new("first", a, channels),
        Episodes::new("second", b, channels),
    );
    let mut acc = Channels {
        tolerance,
        per: BTreeMap::new(),
    };
    let (mut xa, mut xb) = (a.next_batch()?, b.next_batch()?);
    let empty = Batch::new();
    loop {
        let (ka, kb) = (xa.as_ref().map(|x| x.0), xb.as_ref().map(|x| x.0));
        let episode = match (ka, kb) {
            (None, None) => break,
            (Some(x), Some(y)) => x.min(y),
            (x, y) => x.or(y).unwrap_or_default(),
        };
        let ga = xa
            .as_ref()
            .filter(|x| x.0 == episode)
            .map_or(&empty, |x| &x.1);
        let gb = xb
            .as_ref()
            .filter(|x| x.0 == episode)
            .map_or(&empty, |x| &x.1);
        acc.compare(Some(episode), ga, gb);
        if ka == Some(episode) {
            xa = a.next_batch()?;
        }
        if kb == Some(episode) {
            xb = b.next_batch()?;
        }
    }
    acc.compare(None, &a.run_level, &b.run_level);
    let channels: Vec<ChannelDiff> = acc.per.into_values().collect();
    let same = config.is_empty()
        && channels
            .iter()
            .all(|c| c.differing == 0 && c.only_in_a == 0 && c.only_in_b == 0);
    Ok(DiffReport {
        tolerance,
        config,
        channels,
        divergence: Vec::new(),
        unpaired,
        same,
    })
}

/// Compares two recordings held in memory: [`diff_streams`], then the divergence.
pub fn diff(
    a: &[u8],
    b: &[u8],
    tolerance: f64,
    channels: &[String],
) -> Result<DiffReport, ReadError> {
    let mut report = diff_streams(
        Recording::open(a)?,
        Recording::open(b)?,
        tolerance,
        channels,
    )?;
    report.add_divergence(Recording::open(a)?, Recording::open(b)?)?;
    Ok(report)
}

impl DiffReport {
    /// Whether the divergence belongs in the report: the steps were compared (either run has
    /// them, and `--channel` kept them) and the runs pair.
    pub fn wants_divergence(&self) -> bool {
        self.unpaired.is_none() && self.channels.iter().any(|c| c.topic == "/sim/step")
    }

    /// Streams both recordings (opened afresh) for the divergence, when
    /// [`Self::wants_divergence`].
    pub fn add_divergence<A: Read, B: Read>(
        &mut self,
        a: Recording<A>,
        b: Recording<B>,
    ) -> Result<(), ReadError> {
        if self.wants_divergence() {
            self.divergence = super::divergence::divergence(a, b, self.tolerance, |_, _, _| {})?;
        }
        Ok(())
    }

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
        if let Some(why) = &self.unpaired {
            let _ = writeln!(s, "divergence: {why}");
        }
        let _ = writeln!(s, "{}", if self.same { "same" } else { "different" });
        s
    }
}
