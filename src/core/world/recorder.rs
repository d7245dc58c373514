//! The recorder stage: projects the other stages' state into messages for the [`Sink`], at
//! the run's global time (the episode's start plus its own clock). When the sink wants
//! nothing, nothing is built.

use super::fleet::Fleet;
use super::network::Reception;
use super::outcome::Check;
use super::score::{Closed, OpenSlot};
use super::{Sim, Sink};
use crate::core::acoustics::LossReason;
use crate::core::policy::Diagnostics;
use crate::msg::{
    EpisodeEnd, EpisodeStart, GameDecision, Message, Packet, PacketEvent, SimStep, SubStep,
};

/// An episode time and the slot a message is about.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) struct At {
    pub t_ns: u64,
    pub slot: u32,
}

#[derive(Debug, Clone)]
pub(super) struct Recorder {
    /// Records are wanted at all.
    pub on: bool,
    /// `/sim/substep` records are wanted.
    substeps: bool,
    episode: u32,
    t0_ns: u64,
    /// The last `/sim/step`, kept so the next one is written into its buffers (a sink reads
    /// a message and lets it go; seven of its vectors would otherwise be new every slot).
    /// Made at the first slot of a recorded episode.
    step_msg: Option<Box<Message>>,
}

impl Recorder {
    pub fn new(on: bool, substeps: bool, episode: u32, t0_ns: u64) -> Recorder {
        Recorder {
            on,
            substeps: on && substeps,
            episode,
            t0_ns,
            step_msg: None,
        }
    }

    fn put<S: Sink>(&self, sink: &mut S, t: u64, msg: Message) -> Result<(), S::Error> {
        sink.record(self.t0_ns + t, &msg)
    }

    pub fn episode_start<S: Sink>(
        &self,
        sink: &mut S,
        sim: &Sim,
        fleet: &Fleet,
    ) -> Result<(), S::Error> {
        if !self.on {
            return Ok(());
        }
        let start = EpisodeStart {
            episode: self.episode,
            t0_ns: self.t0_ns,
            vehicles: fleet.vehicle_msgs(),
            current: fleet.dist.current,
            sound_speed_mps: sim.sound_speed_mps,
            tx_time_ns: sim.mac.tx_ns,
            mac_slot_ns: sim.mac.slot_ns,
            mac_frame_ns: sim.mac.frame_ns,
        };
        self.put(sink, 0, Message::EpisodeStart(start))
    }

    /// `/acoustic/packet` of an emission.
    pub fn emitted<S: Sink>(
        &self,
        sink: &mut S,
        t: u64,
        packet_id: u64,
        sender: usize,
    ) -> Result<(), S::Error> {
        if !self.on {
            return Ok(());
        }
        let msg = Packet {
            episode: self.episode,
            packet_id,
            event: PacketEvent::Emit,
            sender: sender as u32,
            receiver: None,
            t_emit_ns: t,
            t_ns: t,
            t_decode_ns: None,
            distance_m: None,
            delay_s: None,
            snr_db: None,
            per: None,
            reason: None,
        };
        self.put(sink, t, Message::Packet(msg))
    }

    /// `/acoustic/packet` of a reception's end at `t`: decoded, or lost for `reason`.
    pub fn received<S: Sink>(
        &self,
        sink: &mut S,
        t: u64,
        r: &Reception,
        reason: Option<LossReason>,
    ) -> Result<(), S::Error> {
        if !self.on {
            return Ok(());
        }
        self.put(
            sink,
            t,
            Message::Packet(reception_msg(self.episode, t, r, reason)),
        )
    }

    /// The state at `t` (> 0), the end of a sub-step, when sub-steps are recorded. It is
    /// recorded at `t` itself, not when it is computed (one sub-step earlier), so log times
    /// never go back: decodes and emissions inside the sub-step come first.
    pub fn substep<S: Sink>(
        &self,
        sink: &mut S,
        sim: &Sim,
        t: u64,
        fleet: &Fleet,
    ) -> Result<(), S::Error> {
        if !self.substeps {
            return Ok(());
        }
        let begun = t - sim.substep_ns;
        let msg = SubStep {
            episode: self.episode,
            slot: (begun / sim.slot_ns) as u32,
            substep: ((begun % sim.slot_ns) / sim.substep_ns) as u32,
            t_ns: t,
            vehicles: fleet.vehicle_msgs(),
        };
        self.put(sink, t, Message::SubStep(msg))
    }

    /// `/game/decision` of `node` at the boundary `at` (the slot it starts).
    pub fn decision<S: Sink>(
        &self,
        sink: &mut S,
        at: At,
        node: usize,
        d: &Diagnostics,
    ) -> Result<(), S::Error> {
        let At { t_ns: t, slot } = at;
        if !self.on {
            return Ok(());
        }
        let msg = GameDecision {
            episode: self.episode,
            slot,
            node: node as u32,
            horizon_s: d.horizon_s,
            fallback: d.conjugate_tau_s.is_some(),
            conjugate_tau_s: d.conjugate_tau_s,
            gain_norm: d.gain_norm,
            value: d.value,
        };
        self.put(sink, t, Message::GameDecision(msg))
    }

    /// `/sim/step` of the slot `closed_at` closes (`slot` is the slot that ends at `t_ns`);
    /// takes the open slot's commands and beliefs.
    pub fn step<S: Sink>(
        &mut self,
        sink: &mut S,
        closed_at: At,
        fleet: &Fleet,
        open: &mut OpenSlot,
        closed: &Closed,
        check: &Check,
    ) -> Result<(), S::Error> {
        if !self.on {
            return Ok(());
        }
        let At { t_ns: t, slot } = closed_at;
        let msg = self
            .step_msg
            .get_or_insert_with(|| Box::new(Message::SimStep(SimStep::default())));
        let Message::SimStep(m) = &mut **msg else {
            unreachable!("step_msg holds a /sim/step")
        };
        let sp = &closed.payoff;
        // Every field by name, so a field added to the message cannot be left stale.
        let SimStep {
            episode,
            slot: slot_field,
            t_ns,
            vehicles,
            commands,
            disturbance,
            current,
            beliefs,
            g_d,
            g_c,
            running_uuv,
            running_target,
            running_system,
            delta_paper_s,
            target_distance_m,
            collided,
            reward,
            reward_guarded,
        } = m;
        *episode = self.episode;
        *slot_field = slot;
        *t_ns = t;
        fleet.vehicle_msgs_into(vehicles);
        // Swapped, not taken: the slot's commands go into the message and the message's last
        // buffer back to the slot, which fills it again.
        std::mem::swap(commands, &mut open.commands);
        refill(disturbance, &fleet.dist.forces);
        *current = fleet.dist.current;
        *beliefs = std::mem::take(&mut open.beliefs);
        refill(g_d, &sp.g_d);
        refill(g_c, &sp.g_c);
        refill(running_uuv, &sp.running_uuv);
        refill(running_target, &sp.running_target);
        *running_system = sp.running_system;
        *delta_paper_s = open.delta_paper_s;
        refill(target_distance_m, &check.e);
        *collided = check.collided;
        *reward = closed.reward;
        *reward_guarded = closed.reward_guarded;
        sink.record(self.t0_ns + t, msg)
    }

    pub fn episode_end<S: Sink>(
        &self,
        sink: &mut S,
        t: u64,
        end: &EpisodeEnd,
    ) -> Result<(), S::Error> {
        if !self.on {
            return Ok(());
        }
        self.put(sink, t, Message::EpisodeEnd(end.clone()))
    }
}

/// `dst` set to a copy of `src`, in the buffer it has.
fn refill<T: Copy>(dst: &mut Vec<T>, src: &[T]) {
    dst.clear();
    dst.extend_from_slice(src);
}

/// The `/acoustic/packet` of a reception that ended at `t`.
fn reception_msg(episode: u32, t: u64, r: &Reception, reason: Option<LossReason>) -> Packet {
    Packet {
        episode,
        packet_id: r.packet_id,
        event: if reason.is_none() {
            PacketEvent::Decode
        } else {
            PacketEvent::Loss
        },
        sender: r.sender as u32,
        receiver: Some(r.receiver as u32),
        t_emit_ns: r.t_emit_ns,
        t_ns: t,
        t_decode_ns: Some(r.interval.end_ns),
        distance_m: Some(r.distance_m),
        delay_s: Some(r.delay_s),
        snr_db: Some(r.snr_db),
        per: Some(r.per),
        reason: reason.map(|w| w.as_str().to_string()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::Config;

    /// A sink that keeps (log time, message).
    #[derive(Default)]
    struct Keep(Vec<(u64, Message)>);

    impl Sink for Keep {
        type Error = std::convert::Infallible;
        fn substeps(&self) -> bool {
            true
        }
        fn record(&mut self, t: u64, m: &Message) -> Result<(), Self::Error> {
            self.0.push((t, m.clone()));
            Ok(())
        }
    }

    #[test]
    fn records_are_at_the_run_clock_and_name_their_slot() {
        let sim = Sim::new(&Config::default());
        let fleet = Fleet::spawn(&sim, sim.cfg.run.seed, 2);
        let rec = Recorder::new(true, true, 2, 1_000);
        let mut sink = Keep::default();
        let t = sim.slot_ns + 3 * sim.substep_ns;
        rec.substep(&mut sink, &sim, t, &fleet).unwrap();
        rec.emitted(&mut sink, 5, 9, 1).unwrap();
        let [(t_sub, Message::SubStep(s)), (t_emit, Message::Packet(p))] = &sink.0[..] else {
            panic!("{:?}", sink.0);
        };
        assert_eq!((*t_sub, s.episode, s.slot, s.substep), (1_000 + t, 2, 1, 2));
        assert_eq!(
            (*t_emit, p.packet_id, p.sender, p.event),
            (1_005, 9, 1, PacketEvent::Emit)
        );
    }

    #[test]
    fn an_off_recorder_records_nothing_and_substeps_need_both_flags() {
        let sim = Sim::new(&Config::default());
        let fleet = Fleet::spawn(&sim, sim.cfg.run.seed, 0);
        let mut sink = Keep::default();
        let t = 2 * sim.substep_ns;
        Recorder::new(false, true, 0, 0)
            .substep(&mut sink, &sim, t, &fleet)
            .unwrap();
        Recorder::new(false, true, 0, 0)
            .emitted(&mut sink, 0, 0, 0)
            .unwrap();
        Recorder::new(true, false, 0, 0)
            .substep(&mut sink, &sim, t, &fleet)
            .unwrap();
        assert!(sink.0.is_empty());
    }

    #[test]
    fn a_lost_reception_says_why() {
        let r = Reception {
            packet_id: 4,
            sender: 0,
            receiver: 2,
            t_emit_ns: 10,
            interval: crate::core::acoustics::Interval {
                start_ns: 20,
                end_ns: 30,
                id: 0,
            },
            distance_m: 1.0,
            delay_s: 0.5,
            snr_db: 3.0,
            per: 0.25,
            content: Default::default(),
        };
        let lost = reception_msg(1, 30, &r, Some(LossReason::HalfDuplex));
        assert_eq!(lost.event, PacketEvent::Loss);
        assert_eq!(lost.reason.as_deref(), Some("half_duplex"));
        assert_eq!((lost.receiver, lost.t_decode_ns), (Some(2), Some(30)));
        let ok = reception_msg(1, 30, &r, None);
        assert_eq!((ok.event, ok.reason), (PacketEvent::Decode, None));
    }
}
