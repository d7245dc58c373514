//! Where two runs part and how far they drift (issue 16): the two recordings are streamed side
//! by side (memory bounded by one message of each, and a summary per episode), their
//! `/sim/step`s aligned by (episode, slot), and each aligned slot measured: the position gap of
//! every vehicle (m), its heading gap (rad, wrapped to [0, pi]), the difference of every belief
//! age (s, B minus A, per observer and subject), and the differences of the running system
//! payoff and the reward (B minus A). Per episode: the first slot whose step differs in any
//! byte and the field that differed first there, the largest and the final position gap, and
//! both outcomes. A slot one run has and the other not is a divergence too (its field is
//! `slot`).

use std::io::Read;
use std::iter::Peekable;

use serde::Serialize;

use super::compare::{decode, first_field_difference};
use super::{RawMessage, ReadError, Recording};
use crate::msg::{Channel, EpisodeEnd, Outcome, SimStep};

/// One aligned slot's gaps.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SlotGap {
    pub episode: u32,
    pub slot: u32,
    /// Whether the two steps are the same bytes.
    pub identical: bool,
    /// Per vehicle (the UUVs, then the target): the distance between its two positions.
    pub position_gap_m: Vec<f64>,
    /// Per vehicle: the angle between its two headings, in [0, pi].
    pub heading_gap_rad: Vec<f64>,
    /// Per belief of A's step (observer, subject): B's age minus A's, or NaN where B has none.
    pub belief_age_gap_s: Vec<(u32, u32, f64)>,
    /// B's running system payoff minus A's.
    pub payoff_gap: f64,
    /// B's reward minus A's.
    pub reward_gap: f64,
}

/// One episode's divergence.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct EpisodeDivergence {
    pub episode: u32,
    /// The first slot whose steps differ (or that one run lacks).
    pub first_divergent_slot: Option<u32>,
    /// The field that differed first in that slot, with both values.
    pub first_field: Option<String>,
    pub first_a: Option<String>,
    pub first_b: Option<String>,
    /// The largest position gap of any vehicle in any aligned slot.
    pub max_position_gap_m: f64,
    /// The largest position gap of any vehicle in the last aligned slot.
    pub final_position_gap_m: f64,
    pub aligned_slots: u32,
    pub outcome_a: Option<Outcome>,
    pub outcome_b: Option<Outcome>,
    pub outcome_changed: bool,
}

impl EpisodeDivergence {
    fn new(episode: u32) -> EpisodeDivergence {
        EpisodeDivergence {
            episode,
            first_divergent_slot: None,
            first_field: None,
            first_a: None,
            first_b: None,
            max_position_gap_m: 0.0,
            final_position_gap_m: 0.0,
            aligned_slots: 0,
            outcome_a: None,
            outcome_b: None,
            outcome_changed: false,
        }
    }

    /// One line: where it parts, how far it drifts, the outcomes.
    pub fn to_text(&self) -> String {
        let outcome = |o: Option<Outcome>| o.map_or("-", |o| o.as_str());
        let outcomes = format!("{} / {}", outcome(self.outcome_a), outcome(self.outcome_b));
        match (&self.first_divergent_slot, &self.first_field) {
            (Some(slot), Some(field)) => format!(
                "episode {}: diverges at slot {slot} ({field}: {} vs {}), position gap max {:.3} m, final {:.3} m over {} aligned slots; outcomes {outcomes}{}",
                self.episode,
                self.first_a.as_deref().unwrap_or(""),
                self.first_b.as_deref().unwrap_or(""),
                self.max_position_gap_m,
                self.final_position_gap_m,
                self.aligned_slots,
                if self.outcome_changed {
                    " (changed)"
                } else {
                    ""
                }
            ),
            _ => format!(
                "episode {}: no divergence over {} aligned slots; outcomes {outcomes}",
                self.episode, self.aligned_slots
            ),
        }
    }

    fn diverged(&mut self, slot: u32, field: String, a: String, b: String) {
        if self.first_divergent_slot.is_none() {
            self.first_divergent_slot = Some(slot);
            self.first_field = Some(field);
            self.first_a = Some(a);
            self.first_b = Some(b);
        }
    }
}

/// What one side holds next: a step (decoded, with its bytes) or an episode's end.
enum Event {
    Step(Box<SimStep>, Vec<u8>),
    End(EpisodeEnd),
}

impl Event {
    /// The order the two sides are aligned in: (episode, slot), an end after its steps.
    fn key(&self) -> (u32, u32) {
        match self {
            Event::Step(s, _) => (s.episode, s.slot),
            Event::End(e) => (e.episode, u32::MAX),
        }
    }
}

/// One side's events, in file order.
struct Side<R: Read> {
    recording: Recording<R>,
    index: u64,
}

impl<R: Read> Iterator for Side<R> {
    type Item = Result<Event, ReadError>;

    fn next(&mut self) -> Option<Self::Item> {
        for m in self.recording.by_ref() {
            let index = self.index;
            self.index += 1;
            let RawMessage { channel, data, .. } = match m {
                Ok(m) => m,
                Err(e) => return Some(Err(e)),
            };
            let bad = |e: rmp_serde::decode::Error| ReadError::Decode {
                index,
                topic: channel.spec().topic.into(),
                schema: channel.spec().schema.into(),
                what: e.to_string(),
            };
            match channel {
                Channel::SimStep => {
                    return Some(
                        rmp_serde::from_slice(&data)
                            .map(|s| Event::Step(Box::new(s), data))
                            .map_err(bad),
                    );
                }
                Channel::EpisodeEnd => {
                    return Some(rmp_serde::from_slice(&data).map(Event::End).map_err(bad));
                }
                _ => {}
            }
        }
        None
    }
}

fn heading_gap(a: f64, b: f64) -> f64 {
    let d = b - a;
    libm::fabs(libm::atan2(libm::sin(d), libm::cos(d)))
}

/// The gaps of two steps of one slot.
pub fn slot_gap(a: &SimStep, b: &SimStep, identical: bool) -> SlotGap {
    let pairs = a.vehicles.iter().zip(&b.vehicles);
    let position_gap_m = pairs
        .clone()
        .map(|(va, vb)| libm::hypot(vb.x_m - va.x_m, vb.y_m - va.y_m))
        .collect();
    let heading_gap_rad = pairs
        .map(|(va, vb)| heading_gap(va.psi_rad, vb.psi_rad))
        .collect();
    let belief_age_gap_s = (a.beliefs.iter())
        .map(|ba| {
            let same = |bb: &&crate::msg::BeliefMsg| {
                bb.observer == ba.observer && bb.subject == ba.subject
            };
            let gap = b
                .beliefs
                .iter()
                .find(same)
                .map_or(f64::NAN, |bb| (bb.age_ns as f64 - ba.age_ns as f64) / 1e9);
            (ba.observer, ba.subject, gap)
        })
        .collect();
    SlotGap {
        episode: a.episode,
        slot: a.slot,
        identical,
        position_gap_m,
        heading_gap_rad,
        belief_age_gap_s,
        payoff_gap: b.running_system - a.running_system,
        reward_gap: b.reward - a.reward,
    }
}

/// The divergence of two runs, streamed; `on_slot` sees every aligned slot's gaps with both
/// steps. Returns one summary per episode either run has, in episode order.
pub fn divergence<A: Read, B: Read>(
    a: Recording<A>,
    b: Recording<B>,
    mut on_slot: impl FnMut(&SlotGap, &SimStep, &SimStep),
) -> Result<Vec<EpisodeDivergence>, ReadError> {
    let mut a = Side {
        recording: a,
        index: 0,
    }
    .peekable();
    let mut b = Side {
        recording: b,
        index: 0,
    }
    .peekable();
    let mut out: Vec<EpisodeDivergence> = Vec::new();
    loop {
        let ka = peek_key(&mut a)?;
        let kb = peek_key(&mut b)?;
        let (take_a, take_b) = match (ka, kb) {
            (None, None) => break,
            (Some(x), Some(y)) => (x <= y, y <= x),
            (x, _) => (x.is_some(), x.is_none()),
        };
        let ea = if take_a { a.next().transpose()? } else { None };
        let eb = if take_b { b.next().transpose()? } else { None };
        let episode = ka.filter(|_| take_a).or(kb).map_or(0, |k| k.0);
        if out.last().is_none_or(|d| d.episode != episode) {
            out.push(EpisodeDivergence::new(episode));
        }
        let d = out.last_mut().expect("pushed above");
        match (ea, eb) {
            (Some(Event::Step(sa, ra)), Some(Event::Step(sb, rb))) => {
                let identical = ra == rb;
                if !identical {
                    let (f, va, vb) = first_field_difference(&decode(&ra), &decode(&rb))
                        .unwrap_or_else(|| ("message".into(), "bytes".into(), "bytes".into()));
                    d.diverged(sa.slot, f, va, vb);
                }
                let gap = slot_gap(&sa, &sb, identical);
                let worst = gap.position_gap_m.iter().copied().fold(0.0, f64::max);
                d.max_position_gap_m = d.max_position_gap_m.max(worst);
                d.final_position_gap_m = worst;
                d.aligned_slots += 1;
                on_slot(&gap, &sa, &sb);
            }
            (ea, eb) => one_sided(d, ea, eb),
        }
    }
    Ok(out)
}

/// Events without a counterpart at their place: an episode's end, or a slot one run lacks.
fn one_sided(d: &mut EpisodeDivergence, ea: Option<Event>, eb: Option<Event>) {
    for (event, in_a) in [(ea, true), (eb, false)] {
        match event {
            Some(Event::End(e)) if in_a => d.outcome_a = Some(e.outcome),
            Some(Event::End(e)) => d.outcome_b = Some(e.outcome),
            Some(Event::Step(s, _)) => {
                let (va, vb) = if in_a {
                    ("present".to_string(), "absent".to_string())
                } else {
                    ("absent".to_string(), "present".to_string())
                };
                d.diverged(s.slot, "slot".into(), va, vb);
            }
            None => {}
        }
    }
    d.outcome_changed = d.outcome_a != d.outcome_b;
}

fn peek_key<R: Read>(side: &mut Peekable<Side<R>>) -> Result<Option<(u32, u32)>, ReadError> {
    match side.peek() {
        None => Ok(None),
        Some(Ok(e)) => Ok(Some(e.key())),
        Some(Err(_)) => match side.next() {
            Some(Err(e)) => Err(e),
            _ => Ok(None),
        },
    }
}
