//! The simulated world: spawn, the event loop of one episode, and a run of episodes.
//!
//! Everything here is a pure function of (config, seed, episode index): the records go to a
//! [`Sink`] the caller provides (the MCAP writer, a comparer, or nothing), and summaries are
//! returned as values.
//!
//! # Timeline of one episode (episode clock, integer ns, starting at 0)
//!
//! - A `Decision` event at every slot boundary t_k = k * slot. It checks the outcome on the
//!   true state at t_k, closes slot k-1 with it (its payoff terms, reward and `/sim/step`
//!   record), and, if the episode goes on, schedules the disturbance resample at t_k and
//!   waits for every node's command for the slot (the `SlotResult` carries their
//!   observations; the policies get the closed slot's reward from it first).
//! - A `Substep` event every sub-step integrates all vehicles over [t, t + h].
//! - Under `delay = acoustic`, `Emission` events follow the MAC schedule and each reception
//!   ends in a `Decode` event that decodes it or records why it was lost.
//!
//! Packets still in flight when the episode ends are dropped without a record.
//!
//! # Stages
//!
//! [`Episode`] only orchestrates; each stage keeps its own state and has its own tests:
//! `fleet` (the vehicles and disturbances), `network` (emissions, receptions, decoding and
//! beliefs), `outcome` (the check at a boundary), `score` (payoff terms, rewards, the
//! episode's end) and `recorder` (state projected into messages). An episode is pull-style:
//! [`Episode::step`] runs to the next boundary, [`Episode::act`] takes its commands; [`Team`]
//! answers with the configured policies.

mod episode;
mod fleet;
mod network;
mod outcome;
mod recorder;
mod score;
mod slot;

pub use episode::{Episode, Team};
pub use score::Closed;
pub use slot::{Scratch, SlotResult};

use super::acoustics::{self, LinkBudget, MacTiming};
use super::policy::{Policy, PolicySource};
use super::rng::STREAM_DERIVATION_VERSION;
use super::vehicle::VehicleParams;
use crate::config::{Config, VehicleModel};
use crate::msg::{
    EpisodeEnd, FORMAT_VERSION, Message, Outcome, PROGRAM, PROGRAM_VERSION, RunEnd, RunStart,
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
    /// Takes one record. It is lent, not given: the recorder fills the next `/sim/step` into
    /// the same buffers, so a sink that keeps a message clones it.
    fn record(&mut self, log_time_ns: u64, rec: &Message) -> Result<(), Self::Error>;
}

/// A sink that wants nothing (benchmarks, evaluation).
#[derive(Debug, Default, Clone, Copy)]
pub struct NullSink;

impl Sink for NullSink {
    type Error = std::convert::Infallible;
    fn enabled(&self) -> bool {
        false
    }
    fn record(&mut self, _: u64, _: &Message) -> Result<(), Self::Error> {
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
    /// The config. Its `run.seed` is read by [`Episode::begin`], [`Team::new`] and
    /// [`Sim::run_start`] alone; nothing else here depends on it, so worlds of other seeds
    /// share one `Sim` through [`Episode::begin_seeded`] (whose seed is then the one read).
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
    /// The Fossen vehicles' nodes in groups of [`crate::core::lanes::LANES`], in node order
    /// (the last may hold fewer), for [`crate::core::lanes::fossen_substep`].
    pub fossen_groups: Vec<crate::core::lanes::Group>,
    /// The other (kinematic) vehicles' nodes.
    pub other_nodes: Vec<usize>,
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
            fossen_groups: Vec::new(),
            other_nodes: Vec::new(),
            cfg: cfg.clone(),
        }
        .with_groups()
    }

    /// Fills [`Sim::fossen_groups`] and [`Sim::other_nodes`] from [`Sim::params`].
    fn with_groups(mut self) -> Sim {
        let (fossen, other): (Vec<usize>, Vec<usize>) =
            (0..self.num_nodes).partition(|&i| self.params(i).model == VehicleModel::Fossen3dof);
        let groups = fossen
            .chunks(crate::core::lanes::LANES)
            .map(|c| {
                let members: Vec<(usize, &VehicleParams)> =
                    c.iter().map(|&i| (i, self.params(i))).collect();
                crate::core::lanes::Group::new(&members)
            })
            .collect();
        self.fossen_groups = groups;
        self.other_nodes = other;
        self
    }

    /// The limits of `node`'s vehicle (UUVs 0..M, the target M).
    pub fn params(&self, node: usize) -> &VehicleParams {
        if node < self.num_uuvs {
            &self.uuv
        } else {
            &self.target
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
        let mut ep = Episode::begin(self, episode, t0_ns, sink)?;
        let end = Team::new(self, episode, hunters, target).play(self, &mut ep, sink)?;
        Ok(EpisodeSummary { end })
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
            sink.record(0, &Message::RunStart(start))?;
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
            sink.record(t0_ns, &Message::RunEnd(end.clone()))?;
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

    /// The capture rate of the episodes added so far (0 before the first).
    pub fn capture_rate(&self) -> f64 {
        self.end
            .as_ref()
            .map_or(0.0, |r| f64::from(r.captures) / f64::from(r.episodes))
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
