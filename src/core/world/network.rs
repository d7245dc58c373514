//! The acoustic network as one stage: emissions under the MAC, receptions in flight, their
//! decoding (collision, half duplex, SNR, drop), and what every node believes of every other,
//! under each delay model.

use std::ops::Range;

use super::Sim;
use super::fleet::dist;
use crate::config::{DelayModel, Fading, Mac};
use crate::core::acoustics::{self, Interval, LossReason, NodeAir};
use crate::core::policy::NodeView;
use crate::core::rng::Stream;

/// A node's latest decoded knowledge of another node.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
struct Belief {
    view: NodeView,
    t_emit_ns: u64,
}

/// One reception in flight or done.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Reception {
    pub packet_id: u64,
    pub sender: usize,
    pub receiver: usize,
    pub t_emit_ns: u64,
    pub interval: Interval,
    pub distance_m: f64,
    pub delay_s: f64,
    pub snr_db: f64,
    pub per: f64,
    pub content: NodeView,
}

/// The episode's packet counters.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub(super) struct PacketCounts {
    pub emitted: u64,
    pub decoded: u64,
    pub lost: u64,
    pub collided: u64,
}

/// What an emission started: its packet, the receptions it put in flight (indices for
/// [`Network::reception`], one per other node in node order) and the sender's next emission.
#[derive(Debug, Clone, PartialEq)]
pub(super) struct Emitted {
    pub packet_id: u64,
    pub receptions: Range<usize>,
    pub next_emission_ns: u64,
}

#[derive(Debug, Clone)]
pub(super) struct Network {
    model: DelayModel,
    num_nodes: usize,
    /// beliefs[observer * n + subject]
    beliefs: Vec<Belief>,
    /// Fixed-delay model: views of every node at each slot boundary so far.
    history: Vec<Vec<NodeView>>,
    air: Vec<NodeAir>,
    /// The receptions in flight, in groups of `num_nodes - 1` (one emission's, in node order):
    /// a group is reused once all its receptions have been decoded, so the store stays as
    /// large as what is in flight, not the episode's history, and each emission's indices
    /// stay one range. Storage only: which group an emission gets changes no number.
    receptions: Vec<Reception>,
    /// Per group, its receptions not decoded yet.
    group_pending: Vec<u32>,
    free_groups: Vec<usize>,
    /// The receptions emitted so far: the next one's interval id (unique in the episode).
    next_reception_id: u64,
    next_packet_id: u64,
    counts: PacketCounts,
    rng: Stream,
    /// The per-reception fading draws (SPEC 5): their own stream, so turning fading on moves
    /// no other draw, and no draw at all under `fading = "none"`.
    fading: Stream,
}

impl Network {
    /// Asks for what the next slot reads ([`crate::core::prefetch`]): at `level` 0 the
    /// blocks this network's fields point to, at 1 the blocks those point to. The fixed-delay
    /// model's history is left out: a slot reads one entry of it, deep in the past.
    pub fn prefetch(&self, level: u8) {
        use crate::core::prefetch::slice;
        if level == 0 {
            slice(&self.beliefs);
            slice(&self.air);
            slice(&self.receptions);
            slice(&self.group_pending);
        } else {
            self.air.iter().for_each(NodeAir::prefetch);
        }
    }

    /// Every belief starts at the initial state ("waking with initial settings"); the
    /// channel's streams are `seed`'s episode `episode`'s.
    pub fn new(sim: &Sim, seed: u64, episode: u32, initial: &[NodeView]) -> Network {
        let n = sim.num_nodes;
        Network {
            model: sim.cfg.delay.model,
            num_nodes: n,
            beliefs: (0..n * n)
                .map(|k| Belief {
                    view: initial[k % n],
                    t_emit_ns: 0,
                })
                .collect(),
            history: Vec::new(),
            air: vec![NodeAir::default(); n],
            receptions: Vec::new(),
            group_pending: Vec::new(),
            free_groups: Vec::new(),
            next_reception_id: 0,
            next_packet_id: 0,
            counts: PacketCounts::default(),
            rng: Stream::new(seed, u64::from(episode), "acoustic"),
            fading: Stream::new(seed, u64::from(episode), "fading"),
        }
    }

    pub fn counts(&self) -> PacketCounts {
        self.counts
    }

    pub fn reception(&self, idx: usize) -> &Reception {
        &self.receptions[idx]
    }

    /// The first emission time of `node` under the MAC.
    pub fn first_emission_ns(&mut self, sim: &Sim, node: usize) -> u64 {
        match sim.mac.mac {
            Mac::Tdma => node as u64 * sim.mac.slot_ns,
            Mac::Aloha => self.aloha_offset_ns(sim),
        }
    }

    /// ALOHA: a uniform offset in [0, period - tx] ns within a period.
    fn aloha_offset_ns(&mut self, sim: &Sim) -> u64 {
        self.rng.below(sim.mac.slot_ns - sim.mac.tx_ns + 1)
    }

    /// `sender` emits its true state (`truth`, every node's at `t`) at `t`: a reception at
    /// every other node, starting after the propagation delay to where that node is now.
    pub fn emit(&mut self, sim: &Sim, t: u64, sender: usize, truth: &[NodeView]) -> Emitted {
        let mac = &sim.mac;
        let packet_id = self.next_packet_id;
        self.next_packet_id += 1;
        self.counts.emitted += 1;
        self.air[sender].add_transmission(Interval {
            start_ns: t,
            end_ns: t + mac.tx_ns,
            id: packet_id,
        });
        let content = truth[sender];
        let p_s = [content.x_m, content.y_m];
        let first = self.take_group();
        let mut idx = first;
        for (receiver, rv) in truth.iter().enumerate() {
            if receiver == sender {
                continue;
            }
            let p_n = [rv.x_m, rv.y_m];
            let delay_s = acoustics::propagation_delay_s(
                p_s,
                p_n,
                [rv.vx_mps, rv.vy_mps],
                sim.sound_speed_mps,
            );
            let start_ns = t + acoustics::s_to_ns(delay_s);
            let interval = Interval {
                start_ns,
                end_ns: start_ns + mac.tx_ns,
                id: self.next_reception_id,
            };
            self.next_reception_id += 1;
            let distance_m = dist(p_s, p_n);
            // The received SNR: the mean link budget times this reception's fading gain
            // (floored at 10^-30 so that a gain of zero stays a finite number of dB).
            let a = &sim.cfg.acoustics;
            let gain = acoustics::fading_gain(a.fading, a.rician_k, &mut self.fading);
            let snr_db = if a.fading == Fading::None {
                sim.link.snr_db(distance_m)
            } else {
                sim.link.snr_db(distance_m) + 10.0 * libm::log10(gain.max(1e-30))
            };
            let reception = Reception {
                packet_id,
                sender,
                receiver,
                t_emit_ns: t,
                interval,
                distance_m,
                delay_s,
                snr_db,
                per: sim.link.per(snr_db),
                content,
            };
            if idx == self.receptions.len() {
                self.receptions.push(reception);
            } else {
                self.receptions[idx] = reception;
            }
            self.air[receiver].add_reception(interval);
            idx += 1;
        }
        let next_emission_ns = match mac.mac {
            Mac::Tdma => t + mac.frame_ns,
            Mac::Aloha => (t / mac.slot_ns + 1) * mac.slot_ns + self.aloha_offset_ns(sim),
        };
        Emitted {
            packet_id,
            receptions: first..idx,
            next_emission_ns,
        }
    }

    /// A free group of `num_nodes - 1` reception slots for one emission, all pending: its
    /// first index.
    fn take_group(&mut self) -> usize {
        let group_len = self.num_nodes - 1;
        let group = self.free_groups.pop().unwrap_or_else(|| {
            self.group_pending.push(0);
            self.group_pending.len() - 1
        });
        self.group_pending[group] = group_len as u32;
        group * group_len
    }

    /// Reception `idx` ends at `t`: decoded (the receiver's belief of the sender updated when
    /// the packet is newer than what it holds) or lost, with the reason.
    pub fn decode(&mut self, sim: &Sim, t: u64, idx: usize) -> Option<LossReason> {
        let r = self.receptions[idx];
        let n = self.num_nodes;
        // Two draws per reception, always, so a collision never shifts later draws.
        let u_snr = self.rng.unit();
        let u_drop = self.rng.unit();
        let channel_loss = if u_snr < r.per {
            Some(LossReason::Snr)
        } else if u_drop < sim.cfg.acoustics.drop_probability {
            Some(LossReason::Drop)
        } else {
            None
        };
        let reason = self.air[r.receiver]
            .interference(&r.interval)
            .or(channel_loss);
        match reason {
            None => {
                self.counts.decoded += 1;
                let b = &mut self.beliefs[r.receiver * n + r.sender];
                if r.t_emit_ns >= b.t_emit_ns {
                    *b = Belief {
                        view: r.content,
                        t_emit_ns: r.t_emit_ns,
                    };
                }
            }
            Some(why) => {
                self.counts.lost += 1;
                if why == LossReason::Collision {
                    self.counts.collided += 1;
                }
            }
        }
        self.air[r.receiver].prune(t.saturating_sub(sim.mac.tx_ns));
        // The group is free once its last reception is decoded (its contents stay readable
        // until the next emission).
        let group = idx / (n - 1);
        self.group_pending[group] -= 1;
        if self.group_pending[group] == 0 {
            self.free_groups.push(group);
        }
        reason
    }

    /// A slot boundary's truth, kept for the fixed-delay model.
    pub fn boundary(&mut self, truth: &[NodeView]) {
        if self.model == DelayModel::Fixed {
            self.history.push(truth.to_vec());
        }
    }

    /// Appends the views node `node` decides from at slot `slot` (time `t`) to `out`: every
    /// node's, its own the truth.
    pub fn views_for(
        &self,
        sim: &Sim,
        node: usize,
        slot: u32,
        t: u64,
        truth: &[NodeView],
        out: &mut Vec<NodeView>,
    ) {
        let n = self.num_nodes;
        match self.model {
            DelayModel::None => out.extend_from_slice(truth),
            DelayModel::Fixed => {
                let back = slot.saturating_sub(sim.cfg.delay.fixed_slots) as usize;
                let age_ns = (slot as usize - back) as u64 * sim.slot_ns;
                let start = out.len();
                out.extend(self.history[back].iter().map(|x| NodeView { age_ns, ..*x }));
                out[start + node] = truth[node];
            }
            DelayModel::Acoustic => out.extend((0..n).map(|j| {
                if j == node {
                    truth[node]
                } else {
                    let b = &self.beliefs[node * n + j];
                    NodeView {
                        age_ns: t - b.t_emit_ns,
                        ..b.view
                    }
                }
            })),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::Config;

    fn view(x_m: f64, y_m: f64) -> NodeView {
        NodeView {
            x_m,
            y_m,
            ..Default::default()
        }
    }

    /// Three nodes on a line, 150 m apart, none moving.
    fn truth() -> Vec<NodeView> {
        vec![view(0.0, 0.0), view(150.0, 0.0), view(300.0, 0.0)]
    }

    fn sim(edit: impl FnOnce(&mut Config)) -> Sim {
        let mut cfg = Config::default();
        cfg.scenario.num_uuvs = 2;
        edit(&mut cfg);
        Sim::new(&cfg)
    }

    fn views(net: &Network, sim: &Sim, node: usize, slot: u32, t: u64) -> Vec<NodeView> {
        let mut out = Vec::new();
        net.views_for(sim, node, slot, t, &truth(), &mut out);
        out
    }

    #[test]
    fn an_emission_reaches_every_other_node_after_the_propagation_delay() {
        let sim = sim(|c| c.acoustics.drop_probability = 0.0);
        let mut net = Network::new(&sim, sim.cfg.run.seed, 0, &truth());
        let e = net.emit(&sim, 1_000, 0, &truth());
        assert_eq!(e.packet_id, 0);
        assert_eq!(e.receptions, 0..2);
        let (near, far) = (*net.reception(0), *net.reception(1));
        assert_eq!((near.receiver, far.receiver), (1, 2));
        let c = sim.sound_speed_mps;
        assert_eq!(
            near.interval.start_ns,
            1_000 + acoustics::s_to_ns(150.0 / c)
        );
        assert_eq!(near.interval.end_ns - near.interval.start_ns, sim.mac.tx_ns);
        assert!(far.interval.start_ns > near.interval.start_ns);
        assert_eq!(near.distance_m, 150.0);
        assert_eq!(e.next_emission_ns, 1_000 + sim.mac.frame_ns);
        assert_eq!(net.counts().emitted, 1);
    }

    #[test]
    fn the_reception_store_holds_what_is_in_flight_and_ids_stay_unique() {
        let sim = sim(|c| c.acoustics.drop_probability = 0.0);
        let mut net = Network::new(&sim, sim.cfg.run.seed, 0, &truth());
        let mut ids = Vec::new();
        let mut pending: Vec<usize> = Vec::new();
        for k in 0..200u64 {
            let t = k * 1_000_000_000;
            // Two emissions in flight at a time: decode the older one's receptions.
            let e = net.emit(&sim, t, (k % 3) as usize, &truth());
            ids.extend(e.receptions.clone().map(|i| net.reception(i).interval.id));
            pending.extend(e.receptions);
            while pending.len() > 4 {
                let idx = pending.remove(0);
                let end = net.reception(idx).interval.end_ns;
                net.decode(&sim, end, idx);
            }
        }
        // The ids are the receptions' running count, as when every reception had its own
        // index; the store is three emissions' groups, not two hundred.
        assert_eq!(ids, (0..400).collect::<Vec<u64>>());
        assert!(net.receptions.len() <= 3 * 2, "{}", net.receptions.len());
        assert_eq!(net.counts().decoded + net.counts().lost, 396);
    }

    #[test]
    fn a_decoded_packet_updates_the_belief_and_an_older_one_does_not() {
        let sim = sim(|c| c.acoustics.drop_probability = 0.0);
        let mut net = Network::new(&sim, sim.cfg.run.seed, 0, &truth());
        let mut moved = truth();
        moved[0].x_m = -7.0;
        let newer = net.emit(&sim, 2_000_000_000, 0, &moved);
        let older = net.emit(&sim, 1_000_000_000, 0, &truth());
        let (rn, ro) = (newer.receptions.start, older.receptions.start);
        let end = net.reception(rn).interval.end_ns;
        assert_eq!(net.decode(&sim, end, rn), None);
        let t = end + 1;
        let seen = views(&net, &sim, 1, 3, t)[0];
        assert_eq!(seen.x_m, -7.0);
        assert_eq!(seen.age_ns, t - 2_000_000_000);
        // The older packet decodes too, but does not replace the newer knowledge.
        let end_old = net.reception(ro).interval.end_ns;
        assert_eq!(net.decode(&sim, end_old.max(end), ro), None);
        assert_eq!(views(&net, &sim, 1, 3, t)[0].x_m, -7.0);
        assert_eq!(net.counts().decoded, 2);
    }

    #[test]
    fn overlapping_receptions_collide_and_every_reception_draws_twice() {
        let sim = sim(|c| c.acoustics.drop_probability = 0.0);
        let mut net = Network::new(&sim, sim.cfg.run.seed, 0, &truth());
        // Nodes 0 and 2 emit at once: node 1, midway, hears both at the same time.
        let a = net.emit(&sim, 0, 0, &truth());
        let b = net.emit(&sim, 0, 2, &truth());
        let at_1 = |e: &Emitted| {
            e.receptions
                .clone()
                .find(|&i| net.reception(i).receiver == 1)
        };
        let (ra, rb) = (at_1(&a).unwrap(), at_1(&b).unwrap());
        let mut probe = net.rng.clone();
        let end = net.reception(ra).interval.end_ns;
        assert_eq!(net.decode(&sim, end, ra), Some(LossReason::Collision));
        assert_eq!(net.decode(&sim, end, rb), Some(LossReason::Collision));
        assert_eq!(net.counts().collided, 2);
        // Four draws for the two receptions, though the collision decided both.
        for _ in 0..4 {
            probe.unit();
        }
        assert_eq!(probe.unit(), net.rng.clone().unit());
    }

    #[test]
    fn a_dropped_packet_leaves_the_belief_at_its_initial_value() {
        let sim = sim(|c| c.acoustics.drop_probability = 1.0);
        let mut net = Network::new(&sim, sim.cfg.run.seed, 0, &truth());
        let mut moved = truth();
        moved[0].x_m = -7.0;
        let e = net.emit(&sim, 0, 0, &moved);
        let r = e.receptions.start;
        let end = net.reception(r).interval.end_ns;
        let why = net.decode(&sim, end, r);
        assert!(matches!(why, Some(LossReason::Drop | LossReason::Snr)));
        assert_eq!(views(&net, &sim, 1, 1, end)[0].x_m, 0.0);
        assert_eq!(views(&net, &sim, 1, 1, end)[0].age_ns, end);
    }

    #[test]
    fn fixed_delay_views_are_that_many_slots_old_and_none_is_the_truth() {
        let sim = sim(|c| {
            c.delay.model = DelayModel::Fixed;
            c.delay.fixed_slots = 2;
        });
        let mut net = Network::new(&sim, sim.cfg.run.seed, 0, &truth());
        for k in 0..4 {
            let mut at_k = truth();
            at_k[2].x_m = 300.0 + f64::from(k);
            net.boundary(&at_k);
        }
        let v = views(&net, &sim, 0, 3, 3 * sim.slot_ns);
        assert_eq!(v[2].x_m, 301.0);
        assert_eq!(v[2].age_ns, 2 * sim.slot_ns);
        assert_eq!(v[0], truth()[0], "a node's own view is its truth");
        let none = self::sim(|c| c.delay.model = DelayModel::None);
        let net = Network::new(&none, none.cfg.run.seed, 0, &truth());
        assert_eq!(views(&net, &none, 0, 5, 7), truth());
    }
}
