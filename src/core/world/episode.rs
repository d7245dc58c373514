//! One episode as a pull-style state machine over the event-time world.
//!
//! [`Episode::step`] runs the episode's events up to the next slot boundary and returns a
//! [`SlotResult`]: the slot just closed (its reward) and, while the episode goes on, every
//! node's observation. [`Episode::act`] takes the slot's commands, one per node. Whoever
//! chooses the commands drives the episode: [`Team`] (the configured policies, what record,
//! replay, train, eval and bench run) or a caller outside Rust.
//!
//! The order of the stages at one instant follows the event kinds' ranks
//! ([`crate::core::sched::Kind`]); at a boundary: check the outcome, close the slot with it
//! (payoff terms, reward, `/sim/step`), then, if the episode goes on, queue the disturbance
//! resample at the same instant, compute the views, and wait for the commands. [`Team`] hands
//! the closed slot's reward to the policies after those records are written (the old loop
//! did it before; nothing a policy does reads the sink, so the bytes are the same).

use super::fleet::Fleet;
use super::network::Network;
use super::outcome;
use super::recorder::{At, Recorder};
use super::score::{Closed, OpenSlot, Score};
use super::slot::{Scratch, SlotResult};
use super::{Sim, Sink};
use crate::config::DelayModel;
use crate::core::acoustics;
use crate::core::policy::{Diagnostics, NodeView, Policy};
use crate::core::rng::Stream;
use crate::core::sched::{Kind, Ranked, Scheduler};
use crate::msg::{BeliefMsg, Command, EpisodeEnd};

/// The events of an episode, with what each acts on.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Event {
    /// A reception (an index into the network's receptions) ends.
    Decode { reception: usize },
    /// A slot boundary.
    Decision,
    /// The held disturbance is resampled.
    Disturbance,
    /// A node emits its state.
    Emission { node: usize },
    /// Physics advances one sub-step.
    Substep,
}

impl Ranked for Event {
    fn kind(&self) -> Kind {
        match self {
            Event::Decode { .. } => Kind::Decode,
            Event::Decision => Kind::Decision,
            Event::Disturbance => Kind::Disturbance,
            Event::Emission { .. } => Kind::Emission,
            Event::Substep => Kind::Substep,
        }
    }
}

/// One episode of the world. Built by [`Episode::begin`], then `step`, `act`, `step`, ...
/// until a [`SlotResult`] carries the end. It holds the episode's state only: every call
/// takes the [`Sim`] (the run's constants) it began with, so an episode is a plain value its
/// driver can own (an environment stepped from outside Rust).
pub struct Episode {
    episode: u32,
    recorder: Recorder,
    fleet: Fleet,
    network: Network,
    score: Score,
    sched: Scheduler<Event>,
    open: OpenSlot,
    /// The boundary waiting for its commands: (time, slot, the paper's delta, the beliefs).
    pending: Option<Pending>,
    ended: bool,
}

#[derive(Debug)]
struct Pending {
    t_ns: u64,
    slot: u32,
    delta_paper_s: f64,
    beliefs: Vec<BeliefMsg>,
}

impl Episode {
    /// Asks the CPU for the memory the episode's next slot reads, one pointer level at a time
    /// ([`crate::core::prefetch`]; it changes no number): at `level` 0 the blocks its own
    /// fields point to, at 1 the blocks those point to. A caller stepping many episodes asks
    /// for level 1 of the next one after level 0 of it, so each level's pointers are in cache
    /// when they are read.
    pub fn prefetch(&self, level: u8) {
        if level == 0 {
            self.fleet.prefetch();
            self.sched.prefetch();
            self.score.prefetch();
            // The open slot's arrays, which the next boundary reads and `act` fills again.
            crate::core::prefetch::slice(&self.open.start);
            crate::core::prefetch::slice(&self.open.commands);
            if let Some(p) = &self.pending {
                crate::core::prefetch::slice(&p.beliefs);
            }
        }
        self.network.prefetch(level);
    }

    /// Spawns episode `episode` of the run's seed (`sim.cfg.run.seed`), starting at global
    /// time `t0_ns`, and records its `/episode/start` when `sink` wants records.
    pub fn begin<S: Sink>(
        sim: &Sim,
        episode: u32,
        t0_ns: u64,
        sink: &mut S,
    ) -> Result<Episode, S::Error> {
        Episode::begin_seeded(sim, sim.cfg.run.seed, episode, t0_ns, sink)
    }

    /// [`Episode::begin`] with the streams of `seed` instead of `sim.cfg.run.seed`: the same
    /// episode as `begin` on the `Sim` of the config with `run.seed = seed`, since nothing
    /// else in a `Sim` depends on the seed. So worlds of different seeds share one `Sim`
    /// ([`crate::experiment::vector`]).
    pub fn begin_seeded<S: Sink>(
        sim: &Sim,
        seed: u64,
        episode: u32,
        t0_ns: u64,
        sink: &mut S,
    ) -> Result<Episode, S::Error> {
        let fleet = Fleet::spawn(sim, seed, episode);
        let network = Network::new(sim, seed, episode, &fleet.true_views());
        let mut ep = Episode {
            episode,
            recorder: Recorder::new(sink.enabled(), sink.substeps(), episode, t0_ns),
            fleet,
            network,
            score: Score::new(sim.num_uuvs),
            sched: Scheduler::new(),
            open: OpenSlot::default(),
            pending: None,
            ended: false,
        };
        ep.recorder.episode_start(sink, sim, &ep.fleet)?;
        ep.sched.push(0, Event::Decision);
        ep.sched.push(0, Event::Substep);
        if sim.cfg.delay.model == DelayModel::Acoustic {
            for node in 0..sim.num_nodes {
                let t = ep.network.first_emission_ns(sim, node);
                ep.sched.push(t, Event::Emission { node });
            }
        }
        Ok(ep)
    }

    /// Whether records are built (then policies' diagnostics are worth taking).
    pub fn recording(&self) -> bool {
        self.recorder.on
    }

    /// Runs the events up to the next slot boundary.
    ///
    /// # Panics
    /// When called again before [`Episode::act`] answered a boundary, or after the end: the
    /// protocol is step, act, step, ... and nothing after an end.
    pub fn step<S: Sink>(&mut self, sim: &Sim, sink: &mut S) -> Result<SlotResult, S::Error> {
        self.step_with(sim, sink, &mut Scratch::default())
    }

    /// [`Episode::step`] with the caller's working arrays (see [`Scratch`]); the same result.
    pub fn step_with<S: Sink>(
        &mut self,
        sim: &Sim,
        sink: &mut S,
        scratch: &mut Scratch,
    ) -> Result<SlotResult, S::Error> {
        let mut out = SlotResult::default();
        self.step_into(sim, sink, scratch, &mut out)?;
        Ok(out)
    }

    /// [`Episode::step_with`] into `out` (the last boundary's result, say), whose arrays are
    /// filled again rather than allocated: the same result. `out` is written only once nothing
    /// can fail, so after an error it holds what it held.
    ///
    /// A driver that keeps each world's last result (an environment stepped from outside,
    /// many worlds in turn) steps into it: its arrays are reused where they are, not freed a
    /// world's turn later, when they have left the core's caches, and allocated anew.
    pub fn step_into<S: Sink>(
        &mut self,
        sim: &Sim,
        sink: &mut S,
        scratch: &mut Scratch,
        out: &mut SlotResult,
    ) -> Result<(), S::Error> {
        assert!(
            self.pending.is_none(),
            "Episode::step before act answered the last slot"
        );
        assert!(!self.ended, "Episode::step after the episode ended");
        loop {
            let ev = self
                .sched
                .pop()
                .expect("the decision chain keeps the queue non-empty");
            let t = ev.t_ns;
            match ev.event {
                Event::Decode { reception } => {
                    let reason = self.network.decode(sim, t, reception);
                    let r = self.network.reception(reception);
                    self.recorder.received(sink, t, r, reason)?;
                }
                Event::Decision => return self.boundary(sim, t, sink, scratch, out),
                Event::Disturbance => self.fleet.resample(sim),
                Event::Emission { node } => {
                    self.fleet.true_views_into(&mut scratch.truth);
                    let e = self.network.emit(sim, t, node, &scratch.truth);
                    self.recorder.emitted(sink, t, e.packet_id, node)?;
                    for idx in e.receptions {
                        let end_ns = self.network.reception(idx).interval.end_ns;
                        self.sched.push(end_ns, Event::Decode { reception: idx });
                    }
                    self.sched
                        .push(e.next_emission_ns, Event::Emission { node });
                }
                Event::Substep => {
                    if t > 0 {
                        self.recorder.substep(sink, sim, t, &self.fleet)?;
                    }
                    self.fleet.substep(sim);
                    self.sched.push(t + sim.substep_ns, Event::Substep);
                }
            }
        }
    }

    /// The slot boundary at `t`: closes the slot that ends here, checks the outcome, and
    /// (if the episode goes on) prepares the views the nodes decide from.
    fn boundary<S: Sink>(
        &mut self,
        sim: &Sim,
        t: u64,
        sink: &mut S,
        scratch: &mut Scratch,
        out: &mut SlotResult,
    ) -> Result<(), S::Error> {
        let m = sim.num_uuvs;
        let slot = (t / sim.slot_ns) as u32;
        // The true views at t serve both the closed slot's record and this slot's decision
        // (the disturbance resample at t runs after the decision, so the current is the same).
        let truth = &mut scratch.truth;
        self.fleet.true_views_into(truth);
        let positions = &mut scratch.positions;
        positions.clear();
        positions.extend(truth.iter().map(|v| [v.x_m, v.y_m]));
        let check = outcome::check(&sim.cfg.scenario, positions, slot);
        self.fleet.states_into(&mut scratch.own);
        let own = &scratch.own;
        let mut closed = None;
        if slot > 0 {
            let c = self
                .score
                .close(sim, &self.open, own, &check, &mut scratch.close);
            let at = At {
                t_ns: t,
                slot: slot - 1,
            };
            self.recorder
                .step(sink, at, &self.fleet, &mut self.open, &c, &check)?;
            closed = Some(c);
        }
        if let Some(outcome) = check.outcome {
            if t > 0 {
                // The last sub-step's state: no Substep event at t runs after the end.
                self.recorder.substep(sink, sim, t, &self.fleet)?;
            }
            let counts = self.network.counts();
            let at = At { t_ns: t, slot };
            let end = self
                .score
                .finish(sim, self.episode, at, outcome, &check.e, counts);
            self.recorder.episode_end(sink, t, &end)?;
            self.ended = true;
            // The final state's observations (a terminal observation), after the end is
            // summed up, so they count in nothing recorded.
            self.network.boundary(truth);
            self.views_into(sim, slot, t, truth, &mut out.views);
            out.fill(slot, t, closed, Some(end), m, own);
            return Ok(());
        }
        // The slot goes on: resample the disturbance at this instant, after the decision.
        self.sched.push(t, Event::Disturbance);
        self.network.boundary(&scratch.truth);
        let beliefs = self.views_into(sim, slot, t, &scratch.truth, &mut out.views);
        let delta_paper_s = delta_paper_s(sim, scratch);
        self.pending = Some(Pending {
            t_ns: t,
            slot,
            delta_paper_s,
            beliefs,
        });
        out.fill(slot, t, closed, None, m, &scratch.own);
        Ok(())
    }

    /// Every node's views at the boundary into `views` (its contents replaced; node `node`'s
    /// view of `j` at `node * n + j`), their ages counted; returns what each believed of every
    /// other for the record (when recording).
    fn views_into(
        &mut self,
        sim: &Sim,
        slot: u32,
        t: u64,
        truth: &[NodeView],
        views: &mut Vec<NodeView>,
    ) -> Vec<BeliefMsg> {
        let n = sim.num_nodes;
        views.clear();
        let mut beliefs = Vec::with_capacity(if self.recording() { n * (n - 1) } else { 0 });
        for node in 0..n {
            let first = views.len();
            self.network.views_for(sim, node, slot, t, truth, views);
            for (j, v) in views[first..].iter().enumerate() {
                if j != node {
                    self.score.belief_age(v.age_ns);
                    if self.recording() {
                        beliefs.push(belief_msg(node, j, v));
                    }
                }
            }
        }
        beliefs
    }

    /// Records what a game policy's decision for `node` at the pending boundary used.
    pub fn record_diagnostics<S: Sink>(
        &self,
        node: usize,
        d: &Diagnostics,
        sink: &mut S,
    ) -> Result<(), S::Error> {
        let p = self
            .pending
            .as_ref()
            .expect("diagnostics belong to a pending boundary");
        let at = At {
            t_ns: p.t_ns,
            slot: p.slot,
        };
        self.recorder.decision(sink, at, node, d)
    }

    /// The pending boundary's commands, one per node (UUVs 0..M, the target M), before
    /// clamping; returns them as applied (clamped to each vehicle's limits), as the slot's
    /// `/sim/step` will record them.
    ///
    /// # Panics
    /// Without a pending boundary, or with a number of commands other than the nodes'.
    pub fn act(&mut self, sim: &Sim, raw: &[Command]) -> &[Command] {
        let p = self
            .pending
            .take()
            .expect("Episode::act without a pending boundary");
        assert_eq!(raw.len(), sim.num_nodes, "one command per node");
        // The last slot's buffers are filled again (the recorder hands back those it took).
        let open = &mut self.open;
        open.commands.clear();
        for (node, c) in raw.iter().enumerate() {
            open.commands
                .push(self.fleet.command(sim.params(node), node, *c));
        }
        self.fleet.states_into(&mut open.start);
        open.beliefs = p.beliefs;
        open.delta_paper_s = p.delta_paper_s;
        self.sched.push(p.t_ns + sim.slot_ns, Event::Decision);
        &self.open.commands
    }
}

/// The paper's average delay (Eq. 7) for the true views at a boundary.
fn delta_paper_s(sim: &Sim, scratch: &mut Scratch) -> f64 {
    let m = sim.num_uuvs;
    let truth = &scratch.truth;
    let (uuv_pos, uuv_vel) = (&mut scratch.uuv_pos, &mut scratch.uuv_vel);
    uuv_pos.clear();
    uuv_pos.extend(truth[..m].iter().map(|v| [v.x_m, v.y_m]));
    uuv_vel.clear();
    uuv_vel.extend(truth[..m].iter().map(|v| [v.vx_mps, v.vy_mps]));
    acoustics::delta_paper_s(
        uuv_pos,
        uuv_vel,
        [truth[m].x_m, truth[m].y_m],
        [truth[m].vx_mps, truth[m].vy_mps],
        sim.sound_speed_mps,
    )
}

fn belief_msg(observer: usize, subject: usize, v: &NodeView) -> BeliefMsg {
    BeliefMsg {
        observer: observer as u32,
        subject: subject as u32,
        x_m: v.x_m,
        y_m: v.y_m,
        psi_rad: v.psi_rad,
        vx_mps: v.vx_mps,
        vy_mps: v.vy_mps,
        age_ns: v.age_ns,
    }
}

/// The configured policies of one episode with its `policy` stream: the driver that answers
/// every boundary of an [`Episode`] (record, replay, train, eval and bench all play this way).
pub struct Team<'p> {
    hunters: &'p mut dyn Policy,
    target: &'p mut dyn Policy,
    rng: Stream,
}

impl<'p> Team<'p> {
    /// The team of `sim`'s episode `episode`: its `policy` stream is `sim.cfg.run.seed`'s, so
    /// it plays the episodes of [`Episode::begin`], not of another seed's `begin_seeded`.
    pub fn new(
        sim: &Sim,
        episode: u32,
        hunters: &'p mut dyn Policy,
        target: &'p mut dyn Policy,
    ) -> Team<'p> {
        Team {
            hunters,
            target,
            rng: Stream::new(sim.cfg.run.seed, u64::from(episode), "policy"),
        }
    }

    /// Plays `ep` to its end.
    pub fn play<S: Sink>(
        &mut self,
        sim: &Sim,
        ep: &mut Episode,
        sink: &mut S,
    ) -> Result<EpisodeEnd, S::Error> {
        let mut scratch = Scratch::default();
        loop {
            let r = ep.step_with(sim, sink, &mut scratch)?;
            if let Some(c) = &r.closed {
                self.reward(c, r.end.is_some());
            }
            if let Some(end) = r.end {
                return Ok(end);
            }
            let raw = self.decide(sim, ep, &r, sink)?;
            ep.act(sim, &raw);
        }
    }

    /// Hands the closed slot's reward to both teams' policies (the target's is handed the
    /// hunters' reward, as the hunters' is).
    fn reward(&mut self, c: &Closed, terminal: bool) {
        match &c.uuv_rewards {
            Some(per) => self.hunters.reward_uuvs(c.reward, per, terminal),
            None => self.hunters.reward(c.reward, terminal),
        }
        self.target.reward(c.reward, terminal);
    }

    /// Every node's command for the boundary `r`, in node order from the one `policy` stream;
    /// a game policy's diagnostics are recorded as each decides.
    fn decide<S: Sink>(
        &mut self,
        sim: &Sim,
        ep: &Episode,
        r: &SlotResult,
        sink: &mut S,
    ) -> Result<Vec<Command>, S::Error> {
        let mut raw = Vec::with_capacity(r.num_nodes());
        for node in 0..r.num_nodes() {
            let policy: &mut dyn Policy = if node < sim.num_uuvs {
                self.hunters
            } else {
                self.target
            };
            raw.push(policy.decide(&r.observation(node), sim.params(node), &mut self.rng));
            if ep.recording()
                && let Some(d) = policy.take_diagnostics()
            {
                ep.record_diagnostics(node, &d, sink)?;
            }
        }
        self.hunters.after_decisions();
        self.target.after_decisions();
        Ok(raw)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::Config;
    use crate::core::world::NullSink;
    use crate::msg::Outcome;

    fn sim() -> Sim {
        let mut cfg = Config::default();
        cfg.scenario.max_slots = 30;
        Sim::new(&cfg)
    }

    fn no_sink() -> NullSink {
        NullSink
    }

    /// `begin_seeded` on one seed's `Sim` is `begin` on another seed's: a `Sim` holds
    /// nothing that depends on the seed but its config's copy of it, so the vector's worlds
    /// can share one. This would fail if a seed-dependent constant were added to `Sim`, or if
    /// an episode read `sim.cfg.run.seed` instead of its own.
    #[test]
    fn a_sim_of_one_seed_runs_every_seeds_episodes() {
        let shared = sim();
        let mut cfg = shared.cfg.clone();
        cfg.run.seed = 9;
        let own = Sim::new(&cfg);
        let mut relabelled = own.clone();
        relabelled.cfg.run.seed = shared.cfg.run.seed;
        assert_eq!(format!("{relabelled:?}"), format!("{shared:?}"));
        let mut sink = no_sink();
        let mut a = Episode::begin_seeded(&shared, 9, 2, 0, &mut sink).unwrap();
        let mut b = Episode::begin(&own, 2, 0, &mut sink).unwrap();
        let mut c = Episode::begin(&shared, 2, 0, &mut sink).unwrap();
        let commands = vec![Command::default(); shared.num_nodes];
        let (mut same, mut differs) = (true, false);
        for _ in 0..10 {
            let (ra, rb) = (
                a.step(&shared, &mut sink).unwrap(),
                b.step(&own, &mut sink).unwrap(),
            );
            let rc = c.step(&shared, &mut sink).unwrap();
            same &= format!("{ra:?}") == format!("{rb:?}");
            differs |= format!("{ra:?}") != format!("{rc:?}");
            a.act(&shared, &commands);
            b.act(&own, &commands);
            c.act(&shared, &commands);
        }
        assert!(same, "seed 9's episode on the shared Sim is its own");
        assert!(differs, "and not the shared Sim's seed's");
    }

    #[test]
    fn boundaries_come_a_slot_apart_with_every_node_observing() {
        let sim = sim();
        let mut sink = no_sink();
        let mut ep = Episode::begin(&sim, 0, 0, &mut sink).unwrap();
        let first = ep.step(&sim, &mut sink).unwrap();
        assert_eq!(
            (first.slot, first.t_ns, first.closed.is_none()),
            (0, 0, true)
        );
        assert_eq!(first.num_nodes(), sim.num_nodes);
        let obs = first.observation(sim.num_uuvs);
        assert_eq!(obs.views.len(), sim.num_nodes);
        assert_eq!(obs.views[obs.node].age_ns, 0);
        ep.act(&sim, &vec![Command::default(); sim.num_nodes]);
        let second = ep.step(&sim, &mut sink).unwrap();
        assert_eq!((second.slot, second.t_ns), (1, sim.slot_ns));
        assert!(second.closed.is_some());
    }

    #[test]
    fn commands_held_at_zero_run_to_the_timeout_and_act_clamps() {
        let mut cfg = Config::default();
        cfg.scenario.max_slots = 5;
        cfg.scenario.target_distance_m = 40.0;
        cfg.delay.model = DelayModel::None;
        let sim = Sim::new(&cfg);
        let mut sink = no_sink();
        let mut ep = Episode::begin(&sim, 1, 0, &mut sink).unwrap();
        let mut slots = 0;
        let end = loop {
            let r = ep.step(&sim, &mut sink).unwrap();
            if let Some(end) = r.end {
                break end;
            }
            let hard = Command {
                accel_mps2: 0.0,
                dpsi_rad: 1e3,
            };
            let applied = ep.act(&sim, &vec![hard; sim.num_nodes]);
            assert!(applied.iter().all(|c| c.dpsi_rad < 1e3));
            slots += 1;
        };
        assert_eq!(end.slots, slots);
        assert!(matches!(
            end.outcome,
            Outcome::Timeout | Outcome::Escape | Outcome::Collision
        ));
    }

    #[test]
    #[should_panic(expected = "before act")]
    fn stepping_twice_without_acting_is_refused() {
        let sim = sim();
        let mut sink = no_sink();
        let mut ep = Episode::begin(&sim, 0, 0, &mut sink).unwrap();
        let _ = ep.step(&sim, &mut sink);
        let _ = ep.step(&sim, &mut sink);
    }

    #[test]
    fn the_same_commands_give_the_same_episode() {
        let sim = sim();
        let run = || {
            let mut sink = no_sink();
            let mut ep = Episode::begin(&sim, 4, 0, &mut sink).unwrap();
            let mut seen = Vec::new();
            loop {
                let r = ep.step(&sim, &mut sink).unwrap();
                let done = r.end.is_some();
                seen.push(r);
                if done {
                    return seen;
                }
                let k = seen.len() as f64;
                let c = Command {
                    accel_mps2: 0.1,
                    dpsi_rad: 0.01 * k,
                };
                ep.act(&sim, &vec![c; sim.num_nodes]);
            }
        };
        assert_eq!(run(), run());
    }
}
