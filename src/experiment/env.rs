//! An environment over the event-time world for a learner outside the program (the Python
//! front of issue 14 builds on it): one step is one decision slot of the same world `record`
//! runs, acoustic delays, losses, collisions and disturbances included. The hunters' commands
//! come from the caller, as the DQN's actions (15, [`action_command`]; [`Env::step`]) or, with
//! `policy.external_actions = "continuous"`, as (acceleration, turn) in [-1, 1] scaled by the
//! vehicle's limits ([`continuous_command`]; [`Env::step_continuous`]); the target's from its
//! configured policy. Each UUV observes what the DQN observes
//! ([`observe`](crate::learn::dqn::observe): its own state and its beliefs of the others,
//! with their ages, scaled). The actions are applied as given: the
//! DQN's safety shield (`dqn.shield_m`, on in the tuned preset) is uwhunt's learner's, not the
//! environment's, so an outside learner meets collisions as they come.
//!
//! Seeds: `reset(Some(seed))` starts episode 0 of a run with that master seed, and every
//! `reset(None)` after it the run's next episode, so the k-th episode after a seeded reset is
//! episode k of `uwhunt record --seed seed` (the same spawn, disturbance, acoustic and policy
//! streams; the same episode when the recorded hunters draw nothing from the policy stream, as
//! greedy ones: the target's draws come after theirs). Nothing is drawn from entropy.
//!
//! Rewards are the shaped per-slot reward the learner gets (SPEC 10; each UUV's own with
//! `reward.individual_progress`). An episode ends `terminated` by capture, escape or
//! collision, `truncated` by the slot limit.

use crate::config::{Config, ExternalActions, HunterPolicyKind, TargetPolicyKind};
use crate::core::policy::Policy;
use crate::core::rng::Stream;
use crate::core::world::{Episode, Sim, Sink, SlotResult};
use crate::learn::dqn::{ModelError, NUM_ACTIONS, ObsScale, action_command, observation_len};
use crate::msg::{Command, EpisodeEnd, Outcome};
use crate::policies::Registry;
use std::sync::Arc;

mod arrays;
mod recorder;

pub use arrays::{
    Actions, Ended, EnvStep, STATE_FIELDS, StepInto, StepScratch, continuous_command, true_state,
};
use arrays::{observations, per_agent, write_observations, write_true_state};

pub use recorder::Closed;
use recorder::{EnvSink, Recorder};

/// Why a step was refused.
#[derive(Debug, thiserror::Error)]
pub enum EnvError {
    #[error("the recording failed: {0}")]
    Record(#[from] crate::record::RecordError),
    #[error(
        "a recording holds one run: its seed is given at the first reset only (record to another file for another seed)"
    )]
    RecordingSeed,
    #[error(
        "the recording is complete: it holds its {0} episodes (a recording holds one run; record to another file for more)"
    )]
    RecordingComplete(u32),
    #[error("the target's policy cannot be built: {0}")]
    Target(#[from] ModelError),
    #[error("{got} actions for {want} UUVs: one per UUV")]
    ActionCount { got: usize, want: usize },
    #[error("action {action} of agent {uuv} is out of range: 0 to {}", NUM_ACTIONS - 1)]
    Action { uuv: usize, action: usize },
    #[error(
        "action ({}, {}) of agent {uuv} is outside the action space: acceleration and turn in [-1, 1] (gymnasium.wrappers.ClipAction clips a policy's)",
        action[0], action[1]
    )]
    ContinuousAction { uuv: usize, action: [f64; 2] },
    #[error(
        "policy.external_actions = \"{}\": {} actions were given",
        configured.as_str(),
        configured.other().as_str()
    )]
    ActionSpace { configured: ExternalActions },
    #[error("no episode is running: call reset first (after an episode ends, too)")]
    NotRunning,
}

/// The running episode: its state, the target's policy and the episode's `policy` stream.
struct Running {
    episode: Episode,
    target: Box<dyn Policy>,
    rng: Stream,
    /// The boundary waiting for the actions.
    at: SlotResult,
}

/// The environment: a config's world, its target's policy and the episode being stepped.
///
/// What every world reads alike (the run's constants) or reads at resets only (the target's
/// registry) is shared behind one pointer; what a step does not read (the config) is out of
/// line; the rest, a step's own state, sits in the value or behind the episode's arrays. So a
/// vector's world is a small value and its turn brings few lines back to the cache.
pub struct Env {
    /// The config, its `run.seed` the last seeded reset's: the seed of the episodes. Read at
    /// resets and by the recording (a step reads the two fields below).
    cfg: Box<Config>,
    /// `cfg.policy.external_actions`.
    actions_kind: ExternalActions,
    /// `cfg.policy.target` is `external`.
    external_target: bool,
    /// The run's constants, which do not depend on the seed ([`Episode::begin_seeded`]): the
    /// worlds of a vector share one ([`Env::sharing`]). Its `cfg.run.seed` is the first
    /// config's and is never read here: the episodes take `cfg.run.seed` above.
    sim: Arc<Sim>,
    /// The target's policies, read at resets (shared as `sim` is).
    target: Arc<Registry>,
    scale: ObsScale,
    next_episode: u32,
    t0_ns: u64,
    running: Option<Running>,
    recording: Option<Recorder>,
    /// The recording is finished (its file in place) with this many episodes: no more.
    recording_done: Option<u32>,
    /// The working arrays of [`Env::step`].
    scratch: StepScratch,
}

impl Env {
    /// The environment of a validated `cfg`. Its `policy.hunters` is not used (the caller
    /// drives the UUVs); its target is built as `record` builds it (a `dqn` target needs a
    /// model, which this environment does not take yet).
    pub fn new(cfg: &Config) -> Result<Env, EnvError> {
        Env::create(cfg, None)
    }

    /// [`Env::new`], recording to `record_to`: the run of `run.episodes` episodes the caller
    /// drives, with `policy.hunters = "external"`, as `record` would write it (the hunters'
    /// commands in `/sim/step`, which `uwhunt replay` takes back). The file appears under its
    /// name when the last episode ends, or when the environment is closed
    /// ([`Env::close_recording`]) or dropped before: then it holds the complete episodes, as
    /// the run of that many they were (see [`recorder`]). A reset after the run's last episode
    /// is refused ([`EnvError::RecordingComplete`]): a recording holds one run.
    pub fn create(cfg: &Config, record_to: Option<&std::path::Path>) -> Result<Env, EnvError> {
        let mut scripted = cfg.clone();
        scripted.policy.hunters = HunterPolicyKind::Pursuit;
        if scripted.policy.target == TargetPolicyKind::External {
            // The caller drives the target too; the registry's target is never asked.
            scripted.policy.target = TargetPolicyKind::Flee;
        }
        let mut cfg = cfg.clone();
        cfg.policy.hunters = HunterPolicyKind::External;
        let recording = record_to.map(Recorder::create).transpose()?;
        let (sim, target) = (Sim::new(&cfg), Registry::new(&scripted, None)?);
        Ok(Env::fresh(cfg, Arc::new(sim), Arc::new(target), recording))
    }

    /// An environment of `cfg` (its hunters external) before its first reset, over the run's
    /// constants and the target's registry of that config: the one place its fields are made.
    fn fresh(
        cfg: Config,
        sim: Arc<Sim>,
        target: Arc<Registry>,
        recording: Option<Recorder>,
    ) -> Env {
        Env {
            target,
            actions_kind: cfg.policy.external_actions,
            external_target: cfg.policy.target == TargetPolicyKind::External,
            sim,
            // The environment's observation is the paper's, never with `dqn.agent_id`'s
            // one-hot: that is a feature of uwhunt's learner, and an external learner adds its
            // own (the agent's name says which UUV it is).
            scale: ObsScale {
                agent_id: false,
                ..ObsScale::new(&cfg)
            },
            cfg: Box::new(cfg),
            next_episode: 0,
            t0_ns: 0,
            running: None,
            recording,
            recording_done: None,
            scratch: StepScratch::default(),
        }
    }

    /// Another environment of this one's config ([`Env::config`], with the last seeded
    /// reset's seed), not recording, that shares its run's constants (`Sim`) and its target's
    /// registry instead of holding copies: what [`Env::new`] of that config gives, with the
    /// same episodes for a seed (the vector's tests assert it against `Env::new`). A vector's
    /// worlds are made so.
    pub fn sharing(&self) -> Env {
        let (sim, target) = (Arc::clone(&self.sim), Arc::clone(&self.target));
        Env::fresh((*self.cfg).clone(), sim, target, None)
    }

    /// The config, its `run.seed` the last seeded reset's.
    pub fn config(&self) -> &Config {
        &self.cfg
    }

    /// The number of UUVs.
    pub fn num_uuvs(&self) -> usize {
        self.sim.num_uuvs
    }

    /// Whether the caller drives the target too (`policy.target = "external"`): then it is
    /// an agent after the UUVs, with the same actions and observations.
    pub fn external_target(&self) -> bool {
        self.external_target
    }

    /// The agents: the UUVs, and the target when it is external.
    pub fn num_agents(&self) -> usize {
        self.sim.num_uuvs + usize::from(self.external_target())
    }

    /// The length of each UUV's observation.
    pub fn observation_len(&self) -> usize {
        observation_len(self.scale.kind, self.sim.num_uuvs)
    }

    /// Starts an episode: episode 0 of `seed`'s run, or without a seed the run's next one.
    /// Returns each UUV's observation at its first boundary. When recording, the seed is
    /// taken at the first reset only, and a run holds `run.episodes` episodes.
    pub fn reset(&mut self, seed: Option<u64>) -> Result<Vec<Vec<f32>>, EnvError> {
        if let Some(held) = self.recording_done {
            return Err(EnvError::RecordingComplete(held));
        }
        if let Some(r) = &self.recording {
            if r.started && seed.is_some() {
                return Err(EnvError::RecordingSeed);
            }
            if r.episodes >= self.cfg.run.episodes {
                return Err(EnvError::RecordingComplete(self.cfg.run.episodes));
            }
        }
        if let Some(seed) = seed {
            // The episodes read the seed from here; the run's constants, the target's
            // registry and the observation scale do not read it.
            self.cfg.run.seed = seed;
            self.next_episode = 0;
            self.t0_ns = 0;
        }
        let e = self.next_episode;
        self.next_episode += 1;
        let sim = &self.sim;
        if let Some(r) = &mut self.recording {
            // The run's `/run/start` is written with the file (the run's length known).
            r.started = true;
        }
        let mut sink = EnvSink(self.recording.as_mut().map(|r| r.frames()));
        let mut episode = Episode::begin_seeded(sim, self.cfg.run.seed, e, self.t0_ns, &mut sink)?;
        let at = episode.step(sim, &mut sink)?;
        let observations = observations(&self.sim, &self.scale, &at, self.num_agents());
        self.running = Some(Running {
            episode,
            target: crate::core::policy::PolicySource::target(&*self.target),
            rng: Stream::new(self.cfg.run.seed, u64::from(e), "policy"),
            at,
        });
        Ok(observations)
    }

    /// The world's true state at the boundary waiting for actions ([`true_state`]); `None`
    /// between episodes.
    pub fn state(&self) -> Option<Vec<f32>> {
        self.running.as_ref().map(|r| true_state(&r.at))
    }

    /// Asks the CPU for the memory the next step reads, one pointer level at a time (levels 0
    /// to 2; [`crate::core::prefetch`], which changes no number): [`crate::experiment::vector`]
    /// asks for each level of the worlds ahead of the one it steps.
    pub fn prefetch(&self, level: u8) {
        match (level, &self.running) {
            (0, _) => crate::core::prefetch::value(self),
            (1, Some(r)) => {
                crate::core::prefetch::value(&*r.target);
                r.at.prefetch();
                r.episode.prefetch(0);
            }
            (_, Some(r)) => r.episode.prefetch(1),
            (_, None) => {}
        }
    }

    /// Which actions [`Env::step`] and [`Env::step_continuous`] take: the config's
    /// `policy.external_actions`.
    pub fn external_actions(&self) -> ExternalActions {
        self.actions_kind
    }

    /// One decision slot with the DQN's actions (`policy.external_actions = "discrete"`):
    /// `actions[i]` is agent i's action (0 to 14; the UUVs, then an external target). Returns
    /// the observations at the next boundary, the slot's rewards (an external target's is the
    /// negative of the hunters' team reward) and whether the episode ended. A refused step
    /// changes nothing.
    pub fn step(&mut self, actions: &[usize]) -> Result<EnvStep, EnvError> {
        self.step_owned(Actions::Discrete(actions))
    }

    /// [`Env::step`] with continuous actions (`policy.external_actions = "continuous"`):
    /// `actions[i]` is agent i's (acceleration, turn), each in [-1, 1] (refused outside it, and
    /// when not finite), as [`continuous_command`] maps them.
    pub fn step_continuous(&mut self, actions: &[[f64; 2]]) -> Result<EnvStep, EnvError> {
        self.step_owned(Actions::Continuous(actions))
    }

    /// [`Env::step_into`] into new arrays.
    fn step_owned(&mut self, actions: Actions<'_>) -> Result<EnvStep, EnvError> {
        let (agents, n) = (self.num_agents(), self.observation_len());
        let mut observations = vec![0.0; agents * n];
        let mut rewards = vec![0.0; agents];
        let mut state = vec![0.0; self.state_len()];
        let into = StepInto {
            observations: &mut observations,
            rewards: &mut rewards,
            state: &mut state,
        };
        let mut scratch = std::mem::take(&mut self.scratch);
        let ended = self.step_into(actions, into, &mut scratch);
        self.scratch = scratch;
        let ended = ended?;
        Ok(EnvStep {
            observations: per_agent(&observations, n),
            rewards,
            terminated: ended.terminated,
            truncated: ended.truncated,
            end: ended.end,
            state,
        })
    }

    /// The length of the true state ([`true_state`]): [`STATE_FIELDS`] of every vehicle.
    pub fn state_len(&self) -> usize {
        self.sim.num_nodes * STATE_FIELDS.len()
    }

    /// [`Env::step`] or [`Env::step_continuous`] (by the actions' kind) into the caller's
    /// arrays, which must have [`StepInto`]'s lengths, with the caller's working arrays
    /// ([`StepScratch`]; one serves any number of environments stepped in turn): what
    /// [`crate::experiment::vector`] steps its worlds with. A refused step (a wrong count or
    /// kind, an action out of range) changes nothing.
    pub fn step_into(
        &mut self,
        actions: Actions<'_>,
        out: StepInto<'_>,
        scratch: &mut StepScratch,
    ) -> Result<Ended, EnvError> {
        scratch.raw.clear();
        self.commands(actions, &mut scratch.raw)?;
        self.step_commands(scratch, out)
    }

    /// The agents' commands of checked `actions`, into `raw`.
    fn commands(&self, actions: Actions<'_>, raw: &mut Vec<Command>) -> Result<(), EnvError> {
        let sim = &self.sim;
        match actions {
            Actions::Discrete(actions) => {
                self.check_actions(ExternalActions::Discrete, actions.len())?;
                if let Some((uuv, &action)) =
                    actions.iter().enumerate().find(|(_, a)| **a >= NUM_ACTIONS)
                {
                    return Err(EnvError::Action { uuv, action });
                }
                let command = |(i, &a): (usize, &usize)| action_command(a, sim.params(i));
                raw.extend(actions.iter().enumerate().map(command));
            }
            Actions::Continuous(actions) => {
                self.check_actions(ExternalActions::Continuous, actions.len())?;
                let outside = |a: &[f64; 2]| a.iter().any(|x| !(-1.0..=1.0).contains(x));
                if let Some((uuv, &action)) = actions.iter().enumerate().find(|(_, a)| outside(a)) {
                    return Err(EnvError::ContinuousAction { uuv, action });
                }
                let command = |(i, &a): (usize, &[f64; 2])| continuous_command(a, sim.params(i));
                raw.extend(actions.iter().enumerate().map(command));
            }
        }
        Ok(())
    }

    /// Refuses the other action space's actions and a wrong count of them.
    fn check_actions(&self, given: ExternalActions, count: usize) -> Result<(), EnvError> {
        let configured = self.actions_kind;
        if given != configured {
            return Err(EnvError::ActionSpace { configured });
        }
        let want = self.num_agents();
        if count != want {
            return Err(EnvError::ActionCount { got: count, want });
        }
        Ok(())
    }

    /// One decision slot with the agents' commands (the UUVs', then an external target's).
    fn step_commands(
        &mut self,
        scratch: &mut StepScratch,
        out: StepInto<'_>,
    ) -> Result<Ended, EnvError> {
        let StepScratch {
            world,
            raw,
            observation,
        } = scratch;
        let sim = &self.sim;
        let m = sim.num_uuvs;
        let external_target = self.external_target;
        let agents = m + usize::from(external_target);
        let run = self.running.as_mut().ok_or(EnvError::NotRunning)?;
        let mut sink = EnvSink(self.recording.as_mut().map(|r| r.frames()));
        if run.at.end.is_none() {
            // The nodes decide in node order from the one policy stream, as in a recorded
            // run: the UUVs (the caller's actions draw nothing), then the target.
            if !external_target {
                raw.push(
                    run.target
                        .decide(&run.at.observation(m), sim.params(m), &mut run.rng),
                );
                if sink.enabled()
                    && let Some(d) = run.target.take_diagnostics()
                {
                    run.episode.record_diagnostics(m, &d, &mut sink)?;
                }
                run.target.after_decisions();
            }
            run.episode.act(sim, raw);
            // Into the last boundary's result: its arrays are filled again where they are.
            run.episode.step_into(sim, &mut sink, world, &mut run.at)?;
        }
        // The closed slot is read here only: taken, so its arrays are freed at the end of this
        // step, while in cache, and not at the next step's, a world's turn later (in a vector
        // of many worlds, when they have left the core's caches).
        let closed = run.at.closed.take();
        let at = &run.at;
        let end = at.end.clone();
        let terminal = end.is_some();
        let rewards = &mut out.rewards[..agents];
        match &closed {
            Some(c) => {
                if !external_target {
                    run.target.reward(c.reward, terminal);
                }
                match &c.uuv_rewards {
                    Some(own) => rewards[..m].copy_from_slice(own),
                    None => rewards[..m].fill(c.reward),
                }
                if external_target {
                    rewards[m] = -c.reward;
                }
            }
            None => rewards.fill(0.0),
        }
        write_observations(&self.sim, &self.scale, at, observation, out.observations);
        write_true_state(at, out.state);
        if let Some(e) = &end {
            self.t0_ns += e.t_ns;
            self.running = None;
            self.recorded(e)?;
        }
        Ok(Ended {
            terminated: end.as_ref().is_some_and(|e| e.outcome != Outcome::Timeout),
            truncated: end.as_ref().is_some_and(|e| e.outcome == Outcome::Timeout),
            end,
        })
    }
}

impl Env {
    /// Counts an ended episode into the recording; after the run's last, writes the file.
    fn recorded(&mut self, end: &EpisodeEnd) -> Result<(), EnvError> {
        let Some(r) = &mut self.recording else {
            return Ok(());
        };
        r.episode_ended(end)?;
        if r.episodes < self.cfg.run.episodes {
            return Ok(());
        }
        self.close_recording()?;
        Ok(())
    }

    /// Ends the recording now: the file holds the complete episodes (see [`recorder`]); the
    /// episode being stepped, if any, is left out and named in the result. `None` when not
    /// recording or already closed. Later resets are refused.
    pub fn close_recording(&mut self) -> Result<Option<Closed>, EnvError> {
        let Some(r) = self.recording.take() else {
            return Ok(None);
        };
        self.recording_done = Some(r.episodes);
        let cut_off = (self.running.as_ref()).map(|run| (self.next_episode - 1, run.at.slot));
        r.finish(&self.cfg, self.t0_ns, cut_off).map(Some)
    }
}

impl Drop for Env {
    /// Keeps what was run: an environment dropped while recording writes its complete
    /// episodes (an error cannot be reported here; [`Env::close_recording`] reports it).
    fn drop(&mut self) {
        let _ = self.close_recording();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn env() -> Env {
        let mut cfg = Config::default();
        cfg.scenario.max_slots = 40;
        Env::new(&cfg).expect("a scripted target")
    }

    /// Every boundary's observations, every slot's rewards, and the end.
    type Played = (Vec<Vec<Vec<f32>>>, Vec<Vec<f64>>, EpisodeEnd);

    /// A fixed action sequence (a function of the step and the UUV).
    fn play(env: &mut Env, seed: Option<u64>) -> Played {
        play_with(env, seed, |env, k| {
            let actions: Vec<usize> = (0..env.num_uuvs()).map(|i| (k * 7 + i * 3) % 15).collect();
            env.step(&actions)
        })
    }

    /// A continuous action sequence off the grid of the discrete actions (exact in f64, and
    /// so the same computed in Python, and in f32 as a Box gives them): ((k*3 + i) % 9 / 4 - 1,
    /// (k*5 + 2i) % 17 / 8 - 1).
    fn play_continuous(env: &mut Env, seed: Option<u64>) -> Played {
        play_with(env, seed, |env, k| {
            let actions: Vec<[f64; 2]> = (0..env.num_uuvs())
                .map(|i| {
                    [
                        ((k * 3 + i) % 9) as f64 / 4.0 - 1.0,
                        ((k * 5 + 2 * i) % 17) as f64 / 8.0 - 1.0,
                    ]
                })
                .collect();
            env.step_continuous(&actions)
        })
    }

    /// Plays an episode with `step(env, k)` as the k-th step.
    fn play_with(
        env: &mut Env,
        seed: Option<u64>,
        mut step: impl FnMut(&mut Env, usize) -> Result<EnvStep, EnvError>,
    ) -> Played {
        let mut obs = vec![env.reset(seed).expect("not recording")];
        let mut rewards = Vec::new();
        for k in 0.. {
            let s = step(env, k).expect("valid actions");
            rewards.push(s.rewards);
            if let Some(end) = s.end {
                assert_eq!(
                    s.observations.len(),
                    env.num_uuvs(),
                    "terminal observations"
                );
                assert_eq!(s.truncated, end.outcome == Outcome::Timeout);
                return (obs, rewards, end);
            }
            obs.push(s.observations);
        }
        unreachable!()
    }

    /// FNV-1a 64 of every observation's f32 bits and every reward's f64 bits (little-endian,
    /// in step order).
    fn digest((obs, rewards, _): &Played) -> u64 {
        let mut bytes = Vec::new();
        for (k, o) in obs.iter().enumerate() {
            for x in o.iter().flatten() {
                bytes.extend_from_slice(&x.to_bits().to_le_bytes());
            }
            if let Some(r) = rewards.get(k) {
                for x in r {
                    bytes.extend_from_slice(&x.to_bits().to_le_bytes());
                }
            }
        }
        crate::hash::fnv1a64(&bytes)
    }

    #[test]
    fn the_same_seed_and_actions_give_the_same_bits() {
        let (a, ra, ea) = play(&mut env(), Some(5));
        let (b, rb, eb) = play(&mut env(), Some(5));
        let bits = |o: &Vec<Vec<Vec<f32>>>| -> Vec<u32> {
            o.iter().flatten().flatten().map(|x| x.to_bits()).collect()
        };
        assert_eq!(bits(&a), bits(&b));
        assert_eq!((ra, ea), (rb, eb));
        let (c, _, _) = play(&mut env(), Some(6));
        assert_ne!(bits(&a), bits(&c), "another seed, another episode");
        assert_eq!(a[0].len(), env().num_uuvs());
        assert_eq!(a[0][0].len(), env().observation_len());
    }

    /// [`digest`] of [`play`] with seed 5 on the default config at 40 slots. The Python
    /// package's test (`tests/python/test_env.py`) computes the same digest from Python: the
    /// two sides step the same world bit for bit. A change of the world changes it in both.
    const PINNED_PLAY_DIGEST: u64 = 0x8ba0_7467_d257_89e2;

    /// [`digest`] of [`play_continuous`] with seed 5 at 40 slots, continuous actions; pinned
    /// in the Python test too.
    const PINNED_CONTINUOUS_DIGEST: u64 = 0xa1e8_c7f8_6060_c1e0;

    #[test]
    fn a_pinned_action_sequence_gives_pinned_bits() {
        let d = digest(&play(&mut env(), Some(5)));
        assert_eq!(d, PINNED_PLAY_DIGEST, "digest {d:#018x}");
        let mut cfg = Config::default();
        cfg.scenario.max_slots = 40;
        cfg.policy.external_actions = ExternalActions::Continuous;
        let mut c = Env::new(&cfg).expect("a scripted target");
        let d = digest(&play_continuous(&mut c, Some(5)));
        assert_eq!(d, PINNED_CONTINUOUS_DIGEST, "continuous digest {d:#018x}");
    }

    #[test]
    fn resets_without_a_seed_walk_the_run_and_a_seed_starts_it_again() {
        let mut e = env();
        let first = play(&mut e, Some(9));
        let second = play(&mut e, None);
        assert_ne!(first.2.episode, second.2.episode);
        assert_eq!(second.2.episode, 1);
        assert_eq!(play(&mut e, Some(9)), first);
    }

    #[test]
    fn an_external_target_is_an_agent_with_the_negative_team_reward() {
        let mut cfg = Config::default();
        cfg.scenario.max_slots = 40;
        cfg.reward.individual_progress = false;
        cfg.policy.target = TargetPolicyKind::External;
        let mut e = Env::new(&cfg).expect("a target driven from outside");
        let m = e.num_uuvs();
        assert_eq!(e.num_agents(), m + 1);
        let obs = e.reset(Some(3)).expect("not recording");
        assert_eq!(obs.len(), m + 1);
        assert_eq!(obs[m].len(), e.observation_len());
        // The environment's observations are the paper's whatever dqn.agent_id says (the
        // one-hot is uwhunt's learner's): the same bits with it on.
        cfg.dqn.agent_id = true;
        let mut with_id = Env::new(&cfg).expect("a target driven from outside");
        assert_eq!(with_id.observation_len(), 25);
        assert_eq!(with_id.reset(Some(3)).expect("not recording"), obs);
        assert!(matches!(
            e.step(&vec![0; m]),
            Err(EnvError::ActionCount { got, want }) if got == m && want == m + 1
        ));
        let s = e.step(&vec![7; m + 1]).expect("one action per agent");
        assert_eq!(s.rewards.len(), m + 1);
        assert_eq!(s.rewards[m], -s.rewards[0]);
        // The target's action moves it: another action, another next observation.
        let mut other = Env::new(&cfg).expect("a target driven from outside");
        other.reset(Some(3)).expect("not recording");
        let mut actions = vec![7; m + 1];
        actions[m] = 0;
        let t = other.step(&actions).expect("one action per agent");
        assert_ne!(s.observations[m], t.observations[m]);
    }

    #[test]
    fn bad_actions_and_steps_without_an_episode_are_refused() {
        let mut e = env();
        let m = e.num_uuvs();
        assert!(matches!(e.step(&vec![0; m]), Err(EnvError::NotRunning)));
        e.reset(Some(1)).expect("not recording");
        assert!(matches!(
            e.step(&vec![0; m - 1]),
            Err(EnvError::ActionCount { got, want }) if got == m - 1 && want == m
        ));
        let mut bad = vec![0; m];
        bad[1] = 15;
        assert!(matches!(
            e.step(&bad),
            Err(EnvError::Action { uuv: 1, action: 15 })
        ));
        bad[1] = 14;
        assert!(e.step(&bad).is_ok(), "a refused step changed nothing");
    }

    /// The continuous action of discrete action `a`: (a / 5 - 1, (a % 5 - 2) / 2).
    fn grid_point(a: usize) -> [f64; 2] {
        [(a / 5) as f64 - 1.0, ((a % 5) as f64 - 2.0) / 2.0]
    }

    #[test]
    fn continuous_actions_at_the_grid_points_play_the_discrete_ones() {
        let mut cfg = Config::default();
        cfg.scenario.max_slots = 40;
        cfg.policy.external_actions = ExternalActions::Continuous;
        let mut c = Env::new(&cfg).expect("a scripted target");
        assert_eq!(c.external_actions(), ExternalActions::Continuous);
        let mut d = env();
        let first = c.reset(Some(5)).expect("not recording");
        assert_eq!(first, d.reset(Some(5)).expect("not recording"));
        for a in 0..NUM_ACTIONS {
            let p = d.sim.params(0);
            assert_eq!(continuous_command(grid_point(a), p), action_command(a, p));
        }
        for k in 0.. {
            let actions: Vec<usize> = (0..d.num_uuvs()).map(|i| (k * 7 + i * 3) % 15).collect();
            let points: Vec<[f64; 2]> = actions.iter().map(|&a| grid_point(a)).collect();
            let (sd, sc) = (d.step(&actions), c.step_continuous(&points));
            let (sd, sc) = (sd.expect("valid"), sc.expect("valid"));
            assert_eq!(sd, sc, "step {k}");
            if sd.end.is_some() {
                break;
            }
        }
        // Between the grid points: another command, another episode.
        c.reset(Some(5)).expect("not recording");
        d.reset(Some(5)).expect("not recording");
        let m = c.num_uuvs();
        let s = c.step_continuous(&vec![[0.3, -0.7]; m]).expect("in range");
        assert_ne!(
            s.observations,
            d.step(&vec![7; m]).expect("valid").observations
        );
    }

    #[test]
    fn continuous_actions_outside_the_box_and_the_other_space_are_refused() {
        let mut cfg = Config::default();
        cfg.policy.external_actions = ExternalActions::Continuous;
        let mut c = Env::new(&cfg).expect("a scripted target");
        let m = c.num_uuvs();
        c.reset(Some(1)).expect("not recording");
        assert!(matches!(
            c.step(&vec![0; m]),
            Err(EnvError::ActionSpace {
                configured: ExternalActions::Continuous
            })
        ));
        assert!(matches!(
            env().step_continuous(&vec![[0.0; 2]; m]),
            Err(EnvError::ActionSpace {
                configured: ExternalActions::Discrete
            })
        ));
        for bad in [
            [1.01, 0.0],
            [0.0, -1.5],
            [f64::NAN, 0.0],
            [0.0, f64::INFINITY],
        ] {
            let mut actions = vec![[1.0, -1.0]; m];
            actions[2] = bad;
            let e = c.step_continuous(&actions).expect_err("outside the box");
            assert!(
                matches!(e, EnvError::ContinuousAction { uuv: 2, .. }),
                "{e}"
            );
        }
        assert!(matches!(
            c.step_continuous(&vec![[0.0; 2]; m + 1]),
            Err(EnvError::ActionCount { .. })
        ));
        assert!(
            c.step_continuous(&vec![[1.0, -1.0]; m]).is_ok(),
            "refused steps changed nothing"
        );
    }
}
