//! Where two runs part and how far they drift (issue 16): the two recordings are streamed side
//! by side (memory bounded by one message of each, and a summary per episode), their
//! `/sim/step`s aligned by (episode, slot), and each aligned slot measured: the position gap of
//! every vehicle (m), its heading gap (rad, wrapped to [0, pi]), the difference of every belief
//! age (s, B minus A, per observer and subject), the difference of every link's packet delay
//! (below), and the differences of the running system payoff and the reward (B minus A). Per
//! episode: the first slot whose step differs (beyond the tolerance: see
//! [`super::compare::compare_values`]) and the field that differed first there, the largest
//! and the final gaps, and both outcomes. A slot one run has and the other not is a divergence
//! too (its field is `slot`).
//!
//! **Packet delays are aligned by link and slot, not by packet.** The two runs' packets need
//! not pair (a what-if moves, drops and adds receptions), so a link's delay at a slot is the
//! propagation delay of the last packet the receiver decoded from the sender before that
//! slot's step in the file, in this episode; the gap is B's minus A's, NaN until both have
//! decoded one. The links are the beliefs' (observer = receiver, subject = sender).
//!
//! **The spawn.** An episode's first aligned slot also carries the gap of the two runs' spawns
//! (each run's `/episode/start`, before any step: [`SpawnGap`]), so the series can start where
//! the runs start; the per-episode summary stays over the slots.
//!
//! Both recordings must be in uwhunt's order (episodes ascending, slots ascending within one,
//! the end after its steps; `OutOfOrder` otherwise) and have the same number of UUVs
//! (`Unpaired` otherwise: vehicles pair by index).

use std::collections::BTreeMap;
use std::io::Read;

use serde::Serialize;

use super::compare::{compare_values, decode};
use super::{RawMessage, ReadError, Recording};
use crate::msg::{
    Channel, EpisodeEnd, EpisodeStart, Outcome, Packet, PacketEvent, SimStep, VehicleMsg,
};

/// Each link's last decoded delay (s), by (receiver, sender).
type Delays = BTreeMap<(u32, u32), f64>;

/// One aligned slot's gaps.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SlotGap {
    pub episode: u32,
    pub slot: u32,
    /// Whether the two steps are equal within the tolerance, by value (see
    /// [`compare_values`]: with 0, 0.0 equals -0.0 and an f32 equals the same f64; replay is
    /// the bit-for-bit check).
    pub identical: bool,
    /// Per vehicle (the UUVs, then the target): the distance between its two positions.
    pub position_gap_m: Vec<f64>,
    /// Per vehicle: the angle between its two headings, in [0, pi].
    pub heading_gap_rad: Vec<f64>,
    /// Per belief of A's step (observer, subject): B's age minus A's, or NaN where B has none.
    pub belief_age_gap_s: Vec<(u32, u32, f64)>,
    /// Per belief of A's step (observer = receiver, subject = sender): B's last decoded delay
    /// on the link minus A's (s), NaN until both have one (see the module's doc).
    pub packet_delay_gap_s: Vec<(u32, u32, f64)>,
    /// B's running system payoff minus A's.
    pub payoff_gap: f64,
    /// B's reward minus A's.
    pub reward_gap: f64,
    /// On an episode's first aligned slot, when both runs recorded the episode's start: the
    /// gaps of the two spawns (before any step).
    pub spawn: Option<SpawnGap>,
}

/// The gaps of two spawns (`/episode/start`), per vehicle as in [`SlotGap`].
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SpawnGap {
    pub position_gap_m: Vec<f64>,
    pub heading_gap_rad: Vec<f64>,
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
    /// The largest heading gap of any vehicle in any aligned slot (rad).
    pub max_heading_gap_rad: f64,
    /// The largest |belief age gap| and |packet delay gap| in any aligned slot (s; NaNs
    /// skipped).
    pub max_belief_age_gap_s: f64,
    pub max_packet_delay_gap_s: f64,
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
            max_heading_gap_rad: 0.0,
            max_belief_age_gap_s: 0.0,
            max_packet_delay_gap_s: 0.0,
            aligned_slots: 0,
            outcome_a: None,
            outcome_b: None,
            outcome_changed: false,
        }
    }

    /// One line: where it parts, how far it drifts, the outcomes.
    pub fn to_text(&self) -> String {
        let outcome = |o: Option<Outcome>| o.map_or("-", |o| o.as_str());
        let changed = if self.outcome_changed {
            " (changed)"
        } else {
            ""
        };
        let outcomes = format!(
            "{} / {}{changed}",
            outcome(self.outcome_a),
            outcome(self.outcome_b)
        );
        match (&self.first_divergent_slot, &self.first_field) {
            (Some(slot), Some(field)) => format!(
                "episode {}: diverges at slot {slot} ({field}: {} vs {}), position gap max {:.3} m, final {:.3} m over {} aligned slots; outcomes {outcomes}",
                self.episode,
                self.first_a.as_deref().unwrap_or(""),
                self.first_b.as_deref().unwrap_or(""),
                self.max_position_gap_m,
                self.final_position_gap_m,
                self.aligned_slots,
            ),
            _ => format!(
                "episode {}: no divergence over {} aligned slots; outcomes {outcomes}",
                self.episode, self.aligned_slots
            ),
        }
    }

    /// Whether the episode differs: a divergent slot or another outcome.
    pub fn differs(&self) -> bool {
        self.first_divergent_slot.is_some() || self.outcome_changed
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

/// What one side holds next: a step (decoded, with its bytes) or an episode's end. A side reads
/// no further than the event it holds, so its `delays` and `spawn` are those before it.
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

/// One side's events, in file order, with one event of lookahead.
struct Side<R: Read> {
    /// `first` or `second`, for errors.
    name: &'static str,
    recording: Recording<R>,
    index: u64,
    /// The key of the last event handed out (each must be greater).
    last: Option<(u32, u32)>,
    /// The links' last decoded delays in `delay_episode`.
    delays: Delays,
    delay_episode: u32,
    /// The last `/episode/start`'s episode and spawn.
    spawn: Option<(u32, Vec<VehicleMsg>)>,
    peeked: Option<Event>,
}

impl<R: Read> Side<R> {
    fn new(name: &'static str, recording: Recording<R>) -> Self {
        Side {
            name,
            recording,
            index: 0,
            last: None,
            delays: Delays::new(),
            delay_episode: 0,
            spawn: None,
            peeked: None,
        }
    }

    /// The next event's key, reading up to it.
    fn peek_key(&mut self) -> Result<Option<(u32, u32)>, ReadError> {
        if self.peeked.is_none() {
            self.peeked = self.read()?;
        }
        Ok(self.peeked.as_ref().map(Event::key))
    }

    fn take(&mut self) -> Option<Event> {
        self.peeked.take()
    }

    // `while let`: the body borrows `self` beside the recording.
    #[allow(clippy::while_let_on_iterator)]
    fn read(&mut self) -> Result<Option<Event>, ReadError> {
        while let Some(m) = self.recording.next() {
            let index = self.index;
            self.index += 1;
            let RawMessage { channel, data, .. } = m?;
            let bad = |e: rmp_serde::decode::Error| ReadError::Decode {
                index,
                topic: channel.spec().topic.into(),
                schema: channel.spec().schema.into(),
                what: e.to_string(),
            };
            let event = match channel {
                Channel::SimStep => {
                    let s: SimStep = rmp_serde::from_slice(&data).map_err(bad)?;
                    self.in_episode(s.episode);
                    Event::Step(Box::new(s), data)
                }
                Channel::EpisodeEnd => Event::End(rmp_serde::from_slice(&data).map_err(bad)?),
                Channel::EpisodeStart => {
                    let e: EpisodeStart = rmp_serde::from_slice(&data).map_err(bad)?;
                    self.spawn = Some((e.episode, e.vehicles));
                    continue;
                }
                Channel::Packet => {
                    let p: Packet = rmp_serde::from_slice(&data).map_err(bad)?;
                    self.in_episode(p.episode);
                    if let (PacketEvent::Decode, Some(r), Some(d)) =
                        (p.event, p.receiver, p.delay_s)
                    {
                        self.delays.insert((r, p.sender), d);
                    }
                    continue;
                }
                _ => continue,
            };
            let key = event.key();
            if self.last.is_some_and(|last| key <= last) {
                let (e, s) = self.last.unwrap_or_default();
                return Err(ReadError::OutOfOrder {
                    index,
                    topic: channel.spec().topic.into(),
                    what: format!(
                        "in the {} recording, episode {} {} after episode {e} {} (uwhunt writes episodes and slots ascending)",
                        self.name,
                        key.0,
                        show_slot(key.1),
                        show_slot(s)
                    ),
                });
            }
            self.last = Some(key);
            return Ok(Some(event));
        }
        Ok(None)
    }

    /// Forgets the delays of an earlier episode.
    fn in_episode(&mut self, episode: u32) {
        if episode != self.delay_episode {
            self.delays.clear();
            self.delay_episode = episode;
        }
    }
}

/// A key's slot as text: `slot N`, or `end` for an episode's end.
fn show_slot(slot: u32) -> String {
    if slot == u32::MAX {
        "end".into()
    } else {
        format!("slot {slot}")
    }
}

fn heading_gap(a: f64, b: f64) -> f64 {
    let d = b - a;
    libm::fabs(libm::atan2(libm::sin(d), libm::cos(d)))
}

/// Per vehicle pair: the position gaps (m) and the heading gaps (rad).
fn vehicle_gaps(a: &[VehicleMsg], b: &[VehicleMsg]) -> (Vec<f64>, Vec<f64>) {
    let pairs = a.iter().zip(b);
    let position_gap_m = pairs
        .clone()
        .map(|(va, vb)| libm::hypot(vb.x_m - va.x_m, vb.y_m - va.y_m))
        .collect();
    let heading_gap_rad = pairs
        .map(|(va, vb)| heading_gap(va.psi_rad, vb.psi_rad))
        .collect();
    (position_gap_m, heading_gap_rad)
}

/// The gaps of two steps of one slot (`da`, `db`: each run's links' delays before it); no
/// spawn (`divergence` adds it on an episode's first aligned slot).
pub fn slot_gap(a: &SimStep, b: &SimStep, identical: bool, da: &Delays, db: &Delays) -> SlotGap {
    let (position_gap_m, heading_gap_rad) = vehicle_gaps(&a.vehicles, &b.vehicles);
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
    let packet_delay_gap_s = (a.beliefs.iter())
        .map(|ba| {
            let link = (ba.observer, ba.subject);
            let gap = match (da.get(&link), db.get(&link)) {
                (Some(x), Some(y)) => y - x,
                _ => f64::NAN,
            };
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
        packet_delay_gap_s,
        payoff_gap: b.running_system - a.running_system,
        reward_gap: b.reward - a.reward,
        spawn: None,
    }
}

/// The spawns' gaps of `episode`, when both sides recorded its start.
fn spawn_gap<A: Read, B: Read>(a: &Side<A>, b: &Side<B>, episode: u32) -> Option<SpawnGap> {
    match (&a.spawn, &b.spawn) {
        (Some((ea, va)), Some((eb, vb))) if *ea == episode && *eb == episode => {
            let (position_gap_m, heading_gap_rad) = vehicle_gaps(va, vb);
            Some(SpawnGap {
                position_gap_m,
                heading_gap_rad,
            })
        }
        _ => None,
    }
}

/// Why two runs cannot be compared vehicle by vehicle, if they cannot: another number of UUVs.
/// The one check of `divergence`, `diff` and `diff --rrd`.
pub fn unpaired(a: &crate::msg::RunStart, b: &crate::msg::RunStart) -> Option<String> {
    (a.num_uuvs != b.num_uuvs).then(|| {
        format!(
            "the first run has {} UUVs and the second {} (vehicles pair by index)",
            a.num_uuvs, b.num_uuvs
        )
    })
}

/// The largest |x| of the third fields, NaNs skipped.
fn max_abs(xs: &[(u32, u32, f64)]) -> f64 {
    xs.iter()
        .map(|t| libm::fabs(t.2))
        .filter(|x| !x.is_nan())
        .fold(0.0, f64::max)
}

/// The divergence of two runs, streamed; numbers within `tolerance` count as equal (see
/// [`compare_values`]). `on_slot` sees every aligned slot's gaps with both steps. Returns one
/// summary per episode either run has, in episode order.
pub fn divergence<A: Read, B: Read>(
    a: Recording<A>,
    b: Recording<B>,
    tolerance: f64,
    mut on_slot: impl FnMut(&SlotGap, &SimStep, &SimStep),
) -> Result<Vec<EpisodeDivergence>, ReadError> {
    if let Some(why) = unpaired(&a.run_start, &b.run_start) {
        return Err(ReadError::Unpaired(why));
    }
    let (mut a, mut b) = (Side::new("first", a), Side::new("second", b));
    let mut out: Vec<EpisodeDivergence> = Vec::new();
    loop {
        let ka = a.peek_key()?;
        let kb = b.peek_key()?;
        let (take_a, take_b) = match (ka, kb) {
            (None, None) => break,
            (Some(x), Some(y)) => (x <= y, y <= x),
            (x, _) => (x.is_some(), x.is_none()),
        };
        let ea = if take_a { a.take() } else { None };
        let eb = if take_b { b.take() } else { None };
        let episode = ka.filter(|_| take_a).or(kb).map_or(0, |k| k.0);
        if out.last().is_none_or(|d| d.episode != episode) {
            out.push(EpisodeDivergence::new(episode));
        }
        let d = out.last_mut().expect("pushed above");
        match (ea, eb) {
            (Some(Event::Step(sa, ra)), Some(Event::Step(sb, rb))) => {
                let mut identical = ra == rb;
                if !identical {
                    let mut scratch = BTreeMap::new();
                    let first = compare_values(&decode(&ra), &decode(&rb), tolerance, &mut scratch);
                    identical = first.is_none();
                    if let Some((f, va, vb)) = first {
                        d.diverged(sa.slot, f, va, vb);
                    }
                }
                let mut gap = slot_gap(&sa, &sb, identical, &a.delays, &b.delays);
                if d.aligned_slots == 0 {
                    gap.spawn = spawn_gap(&a, &b, sa.episode);
                }
                let worst = gap.position_gap_m.iter().copied().fold(0.0, f64::max);
                d.max_position_gap_m = d.max_position_gap_m.max(worst);
                d.final_position_gap_m = worst;
                let heading = gap.heading_gap_rad.iter().copied().fold(0.0, f64::max);
                d.max_heading_gap_rad = d.max_heading_gap_rad.max(heading);
                d.max_belief_age_gap_s = d.max_belief_age_gap_s.max(max_abs(&gap.belief_age_gap_s));
                d.max_packet_delay_gap_s = d
                    .max_packet_delay_gap_s
                    .max(max_abs(&gap.packet_delay_gap_s));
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
