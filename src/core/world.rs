//! The simulated world: spawn, the event loop of one episode, and a run of episodes.
//!
//! Everything here is a pure function of (config, seed, episode index): the records go to a
//! [`Sink`] the caller provides (the MCAP writer, a comparer, or nothing), and summaries are
//! returned as values.
//!
//! # Timeline of one episode (episode clock, integer ns, starting at 0)
//!
//! - A `Decision` event at every slot boundary t_k = k * slot. It first closes slot k-1 (its
//!   `/sim/step` record and payoff terms), then checks the outcome on the true state at t_k,
//!   and, if the episode goes on, schedules the disturbance resample at t_k and asks every
//!   node's policy for the slot's command.
//! - A `Substep` event every sub-step integrates all vehicles over [t, t + h].
//! - Under `delay = acoustic`, `Emission` events follow the MAC schedule and each reception
//!   ends in a `Decode` event that decodes it or records why it was lost.
//!
//! Packets still in flight when the episode ends are dropped without a record.

use super::acoustics::{self, Interval, LinkBudget, LossReason, MacTiming, NodeAir};
use super::disturbance::Disturbances;
use super::payoff::{self, PayoffTotals};
use super::policy::{NodeView, Observation, Policy, PolicySource};
use super::rng::{STREAM_DERIVATION_VERSION, Stream};
use super::sched::{Kind, Scheduler};
use super::vehicle::{Command, Environment, Vehicle, VehicleParams, VehicleState, ground_velocity};
use crate::config::{Config, DelayModel, Mac, RewardKind};
use crate::msg::{
    BeliefMsg, EpisodeEnd, EpisodeStart, FORMAT_VERSION, GameDecision, Message, Outcome, PROGRAM,
    PROGRAM_VERSION, Packet, PacketEvent, RunEnd, RunStart, SimStep, SubStep, VehicleMsg,
};

/// Where records go. `log_time_ns` is the run's global simulated clock.
pub trait Sink {
    type Error;
    /// Whether records are wanted at all; when false the world does not build them.
    fn enabled(&self) -> bool {
        true
    }
    /// Whether `/sim/substep` records are wanted.
    fn substeps(&self) -> bool {
        false
    }
    fn record(&mut self, log_time_ns: u64, rec: Message) -> Result<(), Self::Error>;
}

/// A sink that wants nothing (benchmarks, evaluation).
#[derive(Debug, Default, Clone, Copy)]
pub struct NullSink;

impl Sink for NullSink {
    type Error = std::convert::Infallible;
    fn enabled(&self) -> bool {
        false
    }
    fn record(&mut self, _: u64, _: Message) -> Result<(), Self::Error> {
        Ok(())
    }
}

/// What the caller gets back from one episode.
#[derive(Debug, Clone, PartialEq)]
pub struct EpisodeSummary {
    pub end: EpisodeEnd,
}

/// Quantities derived once from a validated config.
#[derive(Debug, Clone)]
pub struct Sim {
    pub cfg: Config,
    pub slot_ns: u64,
    pub substep_ns: u64,
    pub substeps_per_slot: u32,
    pub slot_s: f64,
    pub substep_s: f64,
    pub sound_speed_mps: f64,
    pub link: LinkBudget,
    pub mac: MacTiming,
    pub uuv: VehicleParams,
    pub target: VehicleParams,
    pub num_uuvs: usize,
    pub num_nodes: usize,
}

impl Sim {
    /// Derives the run's constants. `cfg` must have passed [`crate::config::validate`].
    pub fn new(cfg: &Config) -> Sim {
        let slot_ns = acoustics::s_to_ns(cfg.time.slot_s);
        let substep_ns = acoustics::s_to_ns(cfg.time.substep_s);
        let c = acoustics::sound_speed(&cfg.acoustics, cfg.scenario.depth_m);
        let num_uuvs = cfg.scenario.num_uuvs as usize;
        let num_nodes = num_uuvs + 1;
        Sim {
            slot_ns,
            substep_ns,
            substeps_per_slot: (slot_ns / substep_ns) as u32,
            // The float lengths are taken from the integer ones, so time and dynamics agree.
            slot_s: slot_ns as f64 / 1e9,
            substep_s: substep_ns as f64 / 1e9,
            sound_speed_mps: c,
            link: LinkBudget::new(&cfg.acoustics),
            mac: MacTiming::new(&cfg.acoustics, num_nodes, cfg.scenario.sensing_radius_m, c),
            uuv: VehicleParams::from(&cfg.uuv),
            target: VehicleParams::from(&cfg.target),
            num_uuvs,
            num_nodes,
            cfg: cfg.clone(),
        }
    }

    /// The `/run/start` record of a run of this config (with the model its policies use).
    pub fn run_start(&self, substeps: bool, model: Option<&crate::msg::Model>) -> RunStart {
        RunStart {
            program: PROGRAM.to_string(),
            program_version: PROGRAM_VERSION.to_string(),
            format_version: FORMAT_VERSION,
            stream_derivation_version: STREAM_DERIVATION_VERSION,
            seed: self.cfg.run.seed,
            episodes: self.cfg.run.episodes,
            num_uuvs: self.cfg.scenario.num_uuvs,
            config_digest: self.cfg.digest(),
            config_toml: self.cfg.to_canonical_toml(),
            substeps,
            model: model.cloned(),
            training: false,
        }
    }

    /// Runs one episode starting at global time `t0_ns`.
    pub fn run_episode<S: Sink>(
        &self,
        policies: &dyn PolicySource,
        episode: u32,
        t0_ns: u64,
        sink: &mut S,
    ) -> Result<EpisodeSummary, S::Error> {
        let mut hunters = policies.hunters();
        let mut target = policies.target();
        self.run_episode_with_target(episode, t0_ns, sink, hunters.as_mut(), target.as_mut())
    }

    /// Runs one episode with the caller's hunters' and target's policies (a learning target).
    /// The target's policy is handed the hunters' reward of every slot, like the hunters'.
    pub fn run_episode_with_target<S: Sink>(
        &self,
        episode: u32,
        t0_ns: u64,
        sink: &mut S,
        hunters: &mut dyn Policy,
        target: &mut dyn Policy,
    ) -> Result<EpisodeSummary, S::Error> {
        let mut ep = Episode::new(
            self,
            episode,
            t0_ns,
            sink.enabled(),
            sink.substeps(),
            hunters,
            target,
        );
        ep.run(sink)
    }

    /// Runs the configured number of episodes, recording `/run/start` ... `/run/end`.
    /// `on_episode` is called after each episode (for progress reporting).
    pub fn run<S: Sink>(
        &self,
        policies: &dyn PolicySource,
        sink: &mut S,
        mut on_episode: impl FnMut(&EpisodeEnd),
    ) -> Result<RunEnd, S::Error> {
        if sink.enabled() {
            let start = self.run_start(sink.substeps(), policies.model());
            sink.record(0, Message::RunStart(start))?;
        }
        let mut acc = RunAccumulator::default();
        let mut t0_ns = 0u64;
        for e in 0..self.cfg.run.episodes {
            let summary = self.run_episode(policies, e, t0_ns, sink)?;
            t0_ns += summary.end.t_ns;
            acc.add(&summary.end);
            on_episode(&summary.end);
        }
        let end = acc.finish(t0_ns);
        if sink.enabled() {
            sink.record(t0_ns, Message::RunEnd(end.clone()))?;
        }
        Ok(end)
    }
}

/// Sums episode ends into a [`RunEnd`].
#[derive(Debug, Default, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct RunAccumulator {
    end: Option<RunEnd>,
    capture_slots: u64,
    payoff_sum: f64,
}

impl RunAccumulator {
    pub fn add(&mut self, e: &EpisodeEnd) {
        let r = self.end.get_or_insert(RunEnd {
            episodes: 0,
            captures: 0,
            escapes: 0,
            collisions: 0,
            timeouts: 0,
            total_slots: 0,
            sim_duration_ns: 0,
            capture_rate: 0.0,
            mean_capture_slots: None,
            mean_payoff_system: 0.0,
            packets_emitted: 0,
            packets_decoded: 0,
            packets_lost: 0,
            packets_collided: 0,
        });
        r.episodes += 1;
        match e.outcome {
            Outcome::Capture => {
                r.captures += 1;
                self.capture_slots += u64::from(e.slots);
            }
            Outcome::Escape => r.escapes += 1,
            Outcome::Collision => r.collisions += 1,
            Outcome::Timeout => r.timeouts += 1,
        }
        r.total_slots += u64::from(e.slots);
        r.packets_emitted += e.packets_emitted;
        r.packets_decoded += e.packets_decoded;
        r.packets_lost += e.packets_lost;
        r.packets_collided += e.packets_collided;
        self.payoff_sum += e.payoff_system;
    }

    pub fn finish(self, sim_duration_ns: u64) -> RunEnd {
        let mut r = self.end.expect("a validated run has at least one episode");
        r.sim_duration_ns = sim_duration_ns;
        r.capture_rate = f64::from(r.captures) / f64::from(r.episodes);
        r.mean_capture_slots =
            (r.captures > 0).then(|| self.capture_slots as f64 / f64::from(r.captures));
        r.mean_payoff_system = self.payoff_sum / f64::from(r.episodes);
        r
    }
}

/// A node's latest decoded knowledge of another node.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
struct Belief {
    view: NodeView,
    t_emit_ns: u64,
}

/// One reception in flight or done.
#[derive(Debug, Clone, Copy)]
struct Reception {
    packet_id: u64,
    sender: usize,
    receiver: usize,
    t_emit_ns: u64,
    interval: Interval,
    distance_m: f64,
    delay_s: f64,
    snr_db: f64,
    per: f64,
    content: NodeView,
}

/// What a slot's decision saw and chose; closed into a `/sim/step` at the slot's end.
#[derive(Debug, Clone, Default)]
struct OpenSlot {
    start: Vec<VehicleState>,
    commands: Vec<Command>,
    /// What every node believed of every other at the decision (recording only).
    beliefs: Vec<BeliefMsg>,
    delta_paper_s: f64,
}

struct Episode<'a, 'p> {
    sim: &'a Sim,
    episode: u32,
    t0_ns: u64,
    recording: bool,
    record_substeps: bool,
    vehicles: Vec<Vehicle>,
    dist: Disturbances,
    rng_dist: Stream,
    rng_acoustic: Stream,
    rng_policy: Stream,
    hunters: &'p mut dyn Policy,
    target: &'p mut dyn Policy,
    sched: Scheduler,
    /// beliefs[observer * n + subject]
    beliefs: Vec<Belief>,
    /// Fixed-delay model: views of every node at each slot boundary so far.
    history: Vec<Vec<NodeView>>,
    air: Vec<NodeAir>,
    receptions: Vec<Reception>,
    next_packet_id: u64,
    open: OpenSlot,
    totals: PayoffTotals,
    packets_emitted: u64,
    packets_decoded: u64,
    packets_lost: u64,
    packets_collided: u64,
    age_sum_s: f64,
    age_count: u64,
    collision_slots: u32,
    reward_total: f64,
    reward_guard_count: u32,
}

fn vehicle_msg(s: &VehicleState, current: [f64; 2]) -> VehicleMsg {
    let v = ground_velocity(s, current);
    VehicleMsg {
        x_m: s.x_m,
        y_m: s.y_m,
        psi_rad: s.psi_rad,
        u_mps: s.u_mps,
        v_mps: s.v_mps,
        r_radps: s.r_radps,
        vx_mps: v[0],
        vy_mps: v[1],
    }
}

fn dist(a: [f64; 2], b: [f64; 2]) -> f64 {
    let dx = a[0] - b[0];
    let dy = a[1] - b[1];
    libm::sqrt(dx * dx + dy * dy)
}

impl<'a, 'p> Episode<'a, 'p> {
    fn new(
        sim: &'a Sim,
        episode: u32,
        t0_ns: u64,
        recording: bool,
        record_substeps: bool,
        hunters: &'p mut dyn Policy,
        target: &'p mut dyn Policy,
    ) -> Self {
        let cfg = &sim.cfg;
        let seed = cfg.run.seed;
        let scope = u64::from(episode);
        let mut rng_spawn = Stream::new(seed, scope, "spawn");
        let mut rng_dist = Stream::new(seed, scope, "disturbance");
        let n = sim.num_nodes;
        let m = sim.num_uuvs;

        // Spawn (SPEC 2): UUVs on a ring around O from a seeded angle, the target at a seeded
        // bearing, UUVs heading at the target, the target at a seeded heading.
        use std::f64::consts::{PI, TAU};
        let sc = &cfg.scenario;
        let theta0 = rng_spawn.uniform(-PI, PI);
        let bearing = rng_spawn.uniform(-PI, PI);
        let target_heading = rng_spawn.uniform(-PI, PI);
        let (bs, bc) = libm::sincos(bearing);
        let tx = sc.center_x_m + sc.target_distance_m * bc;
        let ty = sc.center_y_m + sc.target_distance_m * bs;
        let mut vehicles = Vec::with_capacity(n);
        for i in 0..m {
            let a = theta0 + TAU * i as f64 / m as f64;
            let (s, c) = libm::sincos(a);
            let x = sc.center_x_m + sc.uuv_ring_radius_m * c;
            let y = sc.center_y_m + sc.uuv_ring_radius_m * s;
            vehicles.push(Vehicle::new(VehicleState {
                x_m: x,
                y_m: y,
                psi_rad: libm::atan2(ty - y, tx - x),
                u_mps: cfg.uuv.initial_speed_mps(),
                ..Default::default()
            }));
        }
        vehicles.push(Vehicle::new(VehicleState {
            x_m: tx,
            y_m: ty,
            psi_rad: target_heading,
            u_mps: cfg.target.initial_speed_mps(),
            ..Default::default()
        }));
        let dist_model = Disturbances::new(&cfg.disturbance, n, &mut rng_dist);

        let mut ep = Episode {
            sim,
            episode,
            t0_ns,
            recording,
            record_substeps: recording && record_substeps,
            vehicles,
            dist: dist_model,
            rng_dist,
            rng_acoustic: Stream::new(seed, scope, "acoustic"),
            rng_policy: Stream::new(seed, scope, "policy"),
            hunters,
            target,
            sched: Scheduler::new(),
            beliefs: Vec::new(),
            history: Vec::new(),
            air: vec![NodeAir::default(); n],
            receptions: Vec::new(),
            next_packet_id: 0,
            open: OpenSlot::default(),
            totals: PayoffTotals::new(m),
            packets_emitted: 0,
            packets_decoded: 0,
            packets_lost: 0,
            packets_collided: 0,
            age_sum_s: 0.0,
            age_count: 0,
            collision_slots: 0,
            reward_total: 0.0,
            reward_guard_count: 0,
        };
        // Every belief starts at the initial state ("waking with initial settings").
        let initial = ep.true_views();
        ep.beliefs = (0..n * n)
            .map(|k| Belief {
                view: initial[k % n],
                t_emit_ns: 0,
            })
            .collect();
        ep
    }

    fn params(&self, node: usize) -> &'a VehicleParams {
        if node < self.sim.num_uuvs {
            &self.sim.uuv
        } else {
            &self.sim.target
        }
    }

    fn current_mps(&self) -> [f64; 2] {
        self.dist.current.velocity_mps()
    }

    fn true_view(&self, node: usize) -> NodeView {
        let s = &self.vehicles[node].state;
        let v = ground_velocity(s, self.current_mps());
        NodeView {
            x_m: s.x_m,
            y_m: s.y_m,
            psi_rad: s.psi_rad,
            vx_mps: v[0],
            vy_mps: v[1],
            age_ns: 0,
        }
    }

    fn true_views(&self) -> Vec<NodeView> {
        (0..self.sim.num_nodes).map(|i| self.true_view(i)).collect()
    }

    fn vehicle_msgs(&self) -> Vec<VehicleMsg> {
        let c = self.current_mps();
        self.vehicles
            .iter()
            .map(|v| vehicle_msg(&v.state, c))
            .collect()
    }

    fn pos(&self, node: usize) -> [f64; 2] {
        let s = &self.vehicles[node].state;
        [s.x_m, s.y_m]
    }

    fn run<S: Sink>(&mut self, sink: &mut S) -> Result<EpisodeSummary, S::Error> {
        let sim = self.sim;
        if self.recording {
            let start = EpisodeStart {
                episode: self.episode,
                t0_ns: self.t0_ns,
                vehicles: self.vehicle_msgs(),
                current: self.dist.current,
                sound_speed_mps: sim.sound_speed_mps,
                tx_time_ns: sim.mac.tx_ns,
                mac_slot_ns: sim.mac.slot_ns,
                mac_frame_ns: sim.mac.frame_ns,
            };
            sink.record(self.t0_ns, Message::EpisodeStart(start))?;
        }
        self.sched.push(0, Kind::Decision, 0);
        self.sched.push(0, Kind::Substep, 0);
        if sim.cfg.delay.model == DelayModel::Acoustic {
            for node in 0..sim.num_nodes {
                let t = self.first_emission_ns(node);
                self.sched.push(t, Kind::Emission, node as u64);
            }
        }
        loop {
            let ev = self
                .sched
                .pop()
                .expect("the decision chain keeps the queue non-empty");
            match ev.kind {
                Kind::Decode => self.on_decode(ev.t_ns, ev.payload as usize, sink)?,
                Kind::Decision => {
                    let slot = (ev.t_ns / sim.slot_ns) as u32;
                    if let Some(end) = self.on_decision(ev.t_ns, slot, sink)? {
                        return Ok(EpisodeSummary { end });
                    }
                }
                Kind::Disturbance => self.dist.resample(sim.slot_s, &mut self.rng_dist),
                Kind::Emission => self.on_emission(ev.t_ns, ev.payload as usize, sink)?,
                Kind::Substep => self.on_substep(ev.t_ns, sink)?,
            }
        }
    }

    /// The first emission time of `node` under the MAC.
    fn first_emission_ns(&mut self, node: usize) -> u64 {
        let mac = &self.sim.mac;
        match mac.mac {
            Mac::Tdma => node as u64 * mac.slot_ns,
            Mac::Aloha => self.aloha_offset_ns(),
        }
    }

    /// ALOHA: a uniform offset in [0, period - tx] ns within a period.
    fn aloha_offset_ns(&mut self) -> u64 {
        let mac = &self.sim.mac;
        self.rng_acoustic.below(mac.slot_ns - mac.tx_ns + 1)
    }

    fn on_emission<S: Sink>(
        &mut self,
        t: u64,
        sender: usize,
        sink: &mut S,
    ) -> Result<(), S::Error> {
        let sim = self.sim;
        let mac = &sim.mac;
        let packet_id = self.next_packet_id;
        self.next_packet_id += 1;
        self.packets_emitted += 1;
        self.air[sender].add_transmission(Interval {
            start_ns: t,
            end_ns: t + mac.tx_ns,
            id: packet_id,
        });
        let content = self.true_view(sender);
        let p_s = self.pos(sender);
        if self.recording {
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
            sink.record(self.t0_ns + t, Message::Packet(msg))?;
        }
        for receiver in 0..sim.num_nodes {
            if receiver == sender {
                continue;
            }
            let rv = self.true_view(receiver);
            let p_n = [rv.x_m, rv.y_m];
            let d = dist(p_s, p_n);
            let delay_s = acoustics::propagation_delay_s(
                p_s,
                p_n,
                [rv.vx_mps, rv.vy_mps],
                sim.sound_speed_mps,
            );
            let start_ns = t + acoustics::s_to_ns(delay_s);
            let end_ns = start_ns + mac.tx_ns;
            let snr_db = sim.link.snr_db(d);
            let idx = self.receptions.len();
            let interval = Interval {
                start_ns,
                end_ns,
                id: idx as u64,
            };
            self.receptions.push(Reception {
                packet_id,
                sender,
                receiver,
                t_emit_ns: t,
                interval,
                distance_m: d,
                delay_s,
                snr_db,
                per: sim.link.per(snr_db),
                content,
            });
            self.air[receiver].add_reception(interval);
            self.sched.push(end_ns, Kind::Decode, idx as u64);
        }
        let next = match mac.mac {
            Mac::Tdma => t + mac.frame_ns,
            Mac::Aloha => (t / mac.slot_ns + 1) * mac.slot_ns + self.aloha_offset_ns(),
        };
        self.sched.push(next, Kind::Emission, sender as u64);
        Ok(())
    }

    fn on_decode<S: Sink>(&mut self, t: u64, idx: usize, sink: &mut S) -> Result<(), S::Error> {
        let r = self.receptions[idx];
        let n = self.sim.num_nodes;
        // Two draws per reception, always, so a collision never shifts later draws.
        let u_snr = self.rng_acoustic.unit();
        let u_drop = self.rng_acoustic.unit();
        let channel_loss = if u_snr < r.per {
            Some(LossReason::Snr)
        } else if u_drop < self.sim.cfg.acoustics.drop_probability {
            Some(LossReason::Drop)
        } else {
            None
        };
        let reason = self.air[r.receiver]
            .interference(&r.interval)
            .or(channel_loss);
        match reason {
            None => {
                self.packets_decoded += 1;
                let b = &mut self.beliefs[r.receiver * n + r.sender];
                if r.t_emit_ns >= b.t_emit_ns {
                    *b = Belief {
                        view: r.content,
                        t_emit_ns: r.t_emit_ns,
                    };
                }
            }
            Some(why) => {
                self.packets_lost += 1;
                if why == LossReason::Collision {
                    self.packets_collided += 1;
                }
            }
        }
        self.air[r.receiver].prune(t.saturating_sub(self.sim.mac.tx_ns));
        if self.recording {
            let msg = Packet {
                episode: self.episode,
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
            };
            sink.record(self.t0_ns + t, Message::Packet(msg))?;
        }
        Ok(())
    }

    fn on_substep<S: Sink>(&mut self, t: u64, sink: &mut S) -> Result<(), S::Error> {
        let sim = self.sim;
        if t > 0 {
            self.record_substep_state(t, sink)?;
        }
        let current = self.current_mps();
        for i in 0..sim.num_nodes {
            let env = Environment {
                tau_d: self.dist.forces[i],
                current_mps: current,
            };
            let p = self.params(i);
            self.vehicles[i].substep(p, &env, sim.substep_s, sim.slot_s);
        }
        self.sched.push(t + sim.substep_ns, Kind::Substep, 0);
        Ok(())
    }

    /// Records the state at `t` (> 0), the end of a sub-step, when sub-steps are recorded.
    /// It is recorded at `t` itself, not when it is computed (one sub-step earlier), so log
    /// times never go back: decodes and emissions inside the sub-step come first.
    fn record_substep_state<S: Sink>(&mut self, t: u64, sink: &mut S) -> Result<(), S::Error> {
        if !self.record_substeps {
            return Ok(());
        }
        let sim = self.sim;
        let begun = t - sim.substep_ns;
        let msg = SubStep {
            episode: self.episode,
            slot: (begun / sim.slot_ns) as u32,
            substep: ((begun % sim.slot_ns) / sim.substep_ns) as u32,
            t_ns: t,
            vehicles: self.vehicle_msgs(),
        };
        sink.record(self.t0_ns + t, Message::SubStep(msg))
    }

    /// The views node `node` decides from at slot `slot`.
    fn views_for(&self, node: usize, slot: u32, t: u64, truth: &[NodeView]) -> Vec<NodeView> {
        let n = self.sim.num_nodes;
        match self.sim.cfg.delay.model {
            DelayModel::None => truth.to_vec(),
            DelayModel::Fixed => {
                let back = slot.saturating_sub(self.sim.cfg.delay.fixed_slots) as usize;
                let age_ns = (slot as usize - back) as u64 * self.sim.slot_ns;
                let mut v: Vec<NodeView> = self.history[back]
                    .iter()
                    .map(|x| NodeView { age_ns, ..*x })
                    .collect();
                v[node] = truth[node];
                v
            }
            DelayModel::Acoustic => (0..n)
                .map(|j| {
                    if j == node {
                        truth[node]
                    } else {
                        let b = &self.beliefs[node * n + j];
                        NodeView {
                            age_ns: t - b.t_emit_ns,
                            ..b.view
                        }
                    }
                })
                .collect(),
        }
    }

    fn on_decision<S: Sink>(
        &mut self,
        t: u64,
        slot: u32,
        sink: &mut S,
    ) -> Result<Option<EpisodeEnd>, S::Error> {
        let sim = self.sim;
        let m = sim.num_uuvs;
        let sc = &sim.cfg.scenario;
        // The true views at t serve both the closed slot's record and this slot's decision
        // (the disturbance resample at t runs after the decision, so the current is the same).
        let truth = self.true_views();
        let tpos = self.pos(m);
        let e: Vec<f64> = (0..m).map(|i| dist(self.pos(i), tpos)).collect();
        let mut collided = false;
        for i in 0..m {
            for j in i + 1..m {
                collided |= dist(self.pos(i), self.pos(j)) < sc.safe_radius_m;
            }
        }
        let captured = e.iter().any(|&d| d < sc.attack_radius_m);
        let escaped = e.iter().any(|&d| d > sc.sensing_radius_m);
        // Priority: capture (wins a tie with escape, SPEC 2), then collision (when it ends the
        // episode), then escape, then timeout.
        let outcome = if captured {
            Some(Outcome::Capture)
        } else if collided && sc.end_on_collision {
            Some(Outcome::Collision)
        } else if escaped {
            Some(Outcome::Escape)
        } else if slot >= sc.max_slots {
            Some(Outcome::Timeout)
        } else {
            None
        };
        if slot > 0 {
            self.close_slot(t, slot - 1, &truth, &e, collided, outcome, sink)?;
        }
        if let Some(outcome) = outcome {
            if t > 0 {
                // The last sub-step's state: no Substep event at t runs after the end.
                self.record_substep_state(t, sink)?;
            }
            let end = self.finish(t, slot, outcome, &e);
            if self.recording {
                sink.record(self.t0_ns + t, Message::EpisodeEnd(end.clone()))?;
            }
            return Ok(Some(end));
        }

        // The slot goes on: resample the disturbance at this instant, then decide.
        self.sched.push(t, Kind::Disturbance, 0);
        if sim.cfg.delay.model == DelayModel::Fixed {
            self.history.push(truth.clone());
        }
        let n = sim.num_nodes;
        let mut commands = Vec::with_capacity(n);
        let mut beliefs = Vec::with_capacity(if self.recording { n * (n - 1) } else { 0 });
        for node in 0..n {
            let views = self.views_for(node, slot, t, &truth);
            for (j, v) in views.iter().enumerate() {
                if j != node {
                    self.age_sum_s += v.age_ns as f64 / 1e9;
                    self.age_count += 1;
                }
            }
            let own = self.vehicles[node].state;
            let obs = Observation {
                node,
                num_uuvs: m,
                own: &own,
                views: &views,
            };
            let p = self.params(node);
            let raw = if node < m {
                self.hunters.decide(&obs, p, &mut self.rng_policy)
            } else {
                self.target.decide(&obs, p, &mut self.rng_policy)
            };
            commands.push(self.vehicles[node].set_command(p, raw));
            if self.recording {
                let d = if node < m {
                    self.hunters.take_diagnostics()
                } else {
                    self.target.take_diagnostics()
                };
                if let Some(d) = d {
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
                    sink.record(self.t0_ns + t, Message::GameDecision(msg))?;
                }
            }
            if self.recording {
                for (subj, v) in views.iter().enumerate().filter(|(j, _)| *j != node) {
                    beliefs.push(BeliefMsg {
                        observer: node as u32,
                        subject: subj as u32,
                        x_m: v.x_m,
                        y_m: v.y_m,
                        psi_rad: v.psi_rad,
                        vx_mps: v.vx_mps,
                        vy_mps: v.vy_mps,
                        age_ns: v.age_ns,
                    });
                }
            }
        }
        self.hunters.after_decisions();
        self.target.after_decisions();
        let uuv_pos: Vec<[f64; 2]> = (0..m).map(|i| self.pos(i)).collect();
        let uuv_vel: Vec<[f64; 2]> = (0..m).map(|i| [truth[i].vx_mps, truth[i].vy_mps]).collect();
        let delta = acoustics::delta_paper_s(
            &uuv_pos,
            &uuv_vel,
            tpos,
            [truth[m].vx_mps, truth[m].vy_mps],
            sim.sound_speed_mps,
        );
        self.open = OpenSlot {
            start: self.vehicles.iter().map(|v| v.state).collect(),
            commands,
            beliefs,
            delta_paper_s: delta,
        };
        self.sched.push(t + sim.slot_ns, Kind::Decision, 0);
        Ok(None)
    }

    /// Closes slot `slot` at time `t`: payoff terms and the `/sim/step` record.
    // Eight arguments until the world is split into stages (issue 13).
    #[allow(clippy::too_many_arguments)]
    fn close_slot<S: Sink>(
        &mut self,
        t: u64,
        slot: u32,
        truth: &[NodeView],
        e: &[f64],
        collided: bool,
        outcome: Option<Outcome>,
        sink: &mut S,
    ) -> Result<(), S::Error> {
        let sim = self.sim;
        let m = sim.num_uuvs;
        let dt = sim.slot_s;
        // p_i = [u_dot, v_dot, r_dot, dpsi_cmd]: the slot's mean body accelerations and the
        // commanded heading change (SPEC 7).
        let control = |i: usize, veh: &[Vehicle], open: &OpenSlot| -> [f64; 4] {
            let (a, b) = (&open.start[i], &veh[i].state);
            [
                (b.u_mps - a.u_mps) / dt,
                (b.v_mps - a.v_mps) / dt,
                (b.r_radps - a.r_radps) / dt,
                open.commands[i].dpsi_rad,
            ]
        };
        let p: Vec<[f64; 4]> = (0..m)
            .map(|i| control(i, &self.vehicles, &self.open))
            .collect();
        let q = control(m, &self.vehicles, &self.open);
        let start_pos: Vec<[f64; 2]> = (0..m)
            .map(|i| [self.open.start[i].x_m, self.open.start[i].y_m])
            .collect();
        let tstart = [self.open.start[m].x_m, self.open.start[m].y_m];
        let sp = payoff::slot_payoff(
            &sim.cfg.payoff,
            sim.cfg.scenario.safe_radius_m,
            dt,
            &start_pos,
            tstart,
            &p,
            &q,
        );
        self.totals.add(&sp, dt);
        let e_start: Vec<f64> = start_pos.iter().map(|&p| dist(p, tstart)).collect();
        let (mut reward, reward_guarded) =
            payoff::slot_reward(&sim.cfg, &e_start, e, sp.running_system, outcome);
        if sim.cfg.reward.w_sep != 0.0 {
            let end_pos: Vec<[f64; 2]> = (0..m).map(|i| [truth[i].x_m, truth[i].y_m]).collect();
            reward += payoff::separation_shaping(&sim.cfg, &start_pos, &end_pos);
        }
        self.reward_total += reward;
        self.reward_guard_count += u32::from(reward_guarded);
        if sim.cfg.reward.individual_progress && sim.cfg.reward.kind == RewardKind::Shaped {
            let per: Vec<f64> = payoff::individual_progress(&sim.cfg, &e_start, e)
                .into_iter()
                .map(|d| reward + d)
                .collect();
            self.hunters.reward_uuvs(reward, &per, outcome.is_some());
        } else {
            self.hunters.reward(reward, outcome.is_some());
        }
        self.target.reward(reward, outcome.is_some());
        if collided {
            self.collision_slots += 1;
        }
        if self.recording {
            let msg = SimStep {
                episode: self.episode,
                slot,
                t_ns: t,
                vehicles: self
                    .vehicles
                    .iter()
                    .zip(truth)
                    .map(|(v, view)| VehicleMsg {
                        x_m: v.state.x_m,
                        y_m: v.state.y_m,
                        psi_rad: v.state.psi_rad,
                        u_mps: v.state.u_mps,
                        v_mps: v.state.v_mps,
                        r_radps: v.state.r_radps,
                        vx_mps: view.vx_mps,
                        vy_mps: view.vy_mps,
                    })
                    .collect(),
                commands: std::mem::take(&mut self.open.commands),
                disturbance: self.dist.forces.clone(),
                current: self.dist.current,
                beliefs: std::mem::take(&mut self.open.beliefs),
                g_d: sp.g_d,
                g_c: sp.g_c,
                running_uuv: sp.running_uuv,
                running_target: sp.running_target,
                running_system: sp.running_system,
                delta_paper_s: self.open.delta_paper_s,
                target_distance_m: e.to_vec(),
                collided,
                reward,
                reward_guarded,
            };
            sink.record(self.t0_ns + t, Message::SimStep(msg))?;
        }
        Ok(())
    }

    fn finish(&self, t: u64, slots: u32, outcome: Outcome, e: &[f64]) -> EpisodeEnd {
        let cfg = &self.sim.cfg.payoff;
        let phi = payoff::phi(cfg, outcome == Outcome::Escape, outcome == Outcome::Capture);
        let terminal: Vec<f64> = e.iter().map(|d| -phi * d * d).collect();
        let payoff_uuv: Vec<f64> = self
            .totals
            .running_uuv
            .iter()
            .zip(&terminal)
            .map(|(r, t)| r + t)
            .collect();
        let payoff_target = self.totals.running_target.clone();
        let payoff_system = payoff_uuv
            .iter()
            .zip(&payoff_target)
            .map(|(a, b)| a - b)
            .sum();
        EpisodeEnd {
            episode: self.episode,
            outcome,
            slots,
            t_ns: t,
            payoff_uuv,
            payoff_target,
            terminal_uuv: terminal,
            payoff_system,
            packets_emitted: self.packets_emitted,
            packets_decoded: self.packets_decoded,
            packets_lost: self.packets_lost,
            packets_collided: self.packets_collided,
            mean_belief_age_s: if self.age_count > 0 {
                self.age_sum_s / self.age_count as f64
            } else {
                0.0
            },
            collision_slots: self.collision_slots,
            reward_total: self.reward_total,
            reward_guard_count: self.reward_guard_count,
        }
    }
}
