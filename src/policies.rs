//! The registry: the policies of a config, of every kind. It sits above `core` (the world and
//! its baselines), `game` (the LQ game's policy) and `learn` (the greedy DQN), so `core`
//! constructs no game or learning policy. A `dqn` team's model is part of its variant: a
//! registry exists only once the model is checked against the config.

use std::sync::Arc;

use crate::config::{Config, HunterPolicyKind, TargetPolicyKind};
use crate::core::policy::{BaselineHunters, BaselineTarget, Policy, PolicySource};
use crate::core::world::{EpisodeSummary, Sim, Sink};
use crate::game::policy::GamePolicy;
use crate::learn::dqn::{DqnPolicy, Model, ModelError};
use crate::msg::{Command, EpisodeEnd, RunEnd, RunStart};

#[derive(Clone)]
enum Hunters {
    Baseline(BaselineHunters),
    Game,
    /// The greedy policy of the model, cloned for every episode.
    Dqn(DqnPolicy),
    /// Commands taken back from a recording of hunters driven from outside.
    External(Arc<dyn CommandTape>),
}

impl std::fmt::Debug for Hunters {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Hunters::Baseline(b) => write!(f, "Baseline({b:?})"),
            Hunters::Game => write!(f, "Game"),
            Hunters::Dqn(p) => write!(f, "Dqn({p:?})"),
            Hunters::External(_) => write!(f, "External"),
        }
    }
}

/// The commands of a run driven from outside, slot by slot in the order they were applied (a
/// recording's `/sim/step` commands: `record` implements it over a file).
pub trait CommandTape: Send + Sync {
    /// Moves on to the next slot. A tape that has run out (or cannot be read further) holds
    /// no commands: the caller's own reading of the same source names the cause.
    fn advance(&self);
    /// Node `node`'s command in the current slot (zero when the tape has run out).
    fn command(&self, node: usize) -> Command;
}

/// Hunters or a target that play a [`CommandTape`] back: the slot's first node moves the tape
/// on (the first UUV, or the target when the hunters are not on the tape). A tape that has run
/// out gives zero commands (the replay's comparison then names where).
struct TapePolicy {
    tape: Arc<dyn CommandTape>,
    /// This policy's first node moves the tape on.
    advances_at: usize,
}

impl Policy for TapePolicy {
    fn decide(
        &mut self,
        obs: &crate::core::policy::Observation,
        _p: &crate::core::vehicle::VehicleParams,
        _rng: &mut crate::core::rng::Stream,
    ) -> Command {
        if obs.node == self.advances_at {
            self.tape.advance();
        }
        self.tape.command(obs.node)
    }
}

#[derive(Clone)]
enum Target {
    Baseline(BaselineTarget),
    Game,
    /// The model's target network, greedy, cloned for every episode.
    Dqn(DqnPolicy),
    /// The target's commands taken back from a recording (after the hunters' of the slot).
    External(Arc<dyn CommandTape>),
}

impl std::fmt::Debug for Target {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Target::Baseline(b) => write!(f, "Baseline({b:?})"),
            Target::Game => write!(f, "Game"),
            Target::Dqn(p) => write!(f, "Dqn({p:?})"),
            Target::External(_) => write!(f, "External"),
        }
    }
}

/// The configured hunters and target, ready to be built for each episode.
#[derive(Debug, Clone)]
pub struct Registry {
    cfg: Config,
    hunters: Hunters,
    target: Target,
    model: Option<Arc<Model>>,
}

impl Registry {
    /// The policies of `cfg`. Refuses a model that does not fit the config, a `dqn` team
    /// without a model, and a `dqn` target without a target network in the model.
    pub fn new(cfg: &Config, model: Option<Arc<Model>>) -> Result<Registry, ModelError> {
        Registry::build(cfg, model, None)
    }

    /// The policies of a recorded run whose hunters were driven from outside
    /// (`policy.hunters = "external"`): they play `tape` back.
    pub fn with_tape(
        cfg: &Config,
        model: Option<Arc<Model>>,
        tape: Arc<dyn CommandTape>,
    ) -> Result<Registry, ModelError> {
        Registry::build(cfg, model, Some(tape))
    }

    fn build(
        cfg: &Config,
        model: Option<Arc<Model>>,
        tape: Option<Arc<dyn CommandTape>>,
    ) -> Result<Registry, ModelError> {
        if let Some(m) = &model {
            m.check_compatible(cfg)?;
        }
        let hunters = match (cfg.policy.hunters, &model) {
            (HunterPolicyKind::Game, _) => Hunters::Game,
            (HunterPolicyKind::Dqn, Some(m)) => Hunters::Dqn(DqnPolicy::new(cfg, m)),
            (HunterPolicyKind::Dqn, None) => return Err(ModelError::Missing),
            (HunterPolicyKind::External, _) => match &tape {
                Some(t) => Hunters::External(Arc::clone(t)),
                None => return Err(ModelError::External),
            },
            (kind, _) => match BaselineHunters::of(kind) {
                Some(b) => Hunters::Baseline(b),
                None => return Err(ModelError::Missing),
            },
        };
        let target = match cfg.policy.target {
            TargetPolicyKind::Game => Target::Game,
            TargetPolicyKind::External => match &tape {
                Some(t) => Target::External(Arc::clone(t)),
                None => return Err(ModelError::External),
            },
            TargetPolicyKind::Dqn => Target::Dqn(
                model
                    .as_ref()
                    .and_then(|m| DqnPolicy::target(cfg, m))
                    .ok_or(ModelError::MissingTarget)?,
            ),
            kind => match BaselineTarget::of(kind) {
                Some(b) => Target::Baseline(b),
                None => return Err(ModelError::MissingTarget),
            },
        };
        Ok(Registry {
            cfg: cfg.clone(),
            hunters,
            target,
            model,
        })
    }
}

impl PolicySource for Registry {
    fn hunters(&self) -> Box<dyn Policy> {
        match &self.hunters {
            Hunters::Baseline(b) => b.build(&self.cfg),
            Hunters::Game => Box::new(GamePolicy::new(&self.cfg)),
            Hunters::Dqn(p) => Box::new(p.clone()),
            Hunters::External(tape) => Box::new(TapePolicy {
                tape: Arc::clone(tape),
                advances_at: 0,
            }),
        }
    }

    fn target(&self) -> Box<dyn Policy> {
        match &self.target {
            Target::Baseline(b) => b.build(),
            Target::Game => Box::new(GamePolicy::new(&self.cfg)),
            Target::Dqn(p) => Box::new(p.clone()),
            Target::External(tape) => Box::new(TapePolicy {
                tape: Arc::clone(tape),
                // With the hunters on the tape too, their first UUV has moved it on.
                advances_at: match self.hunters {
                    Hunters::External(_) => usize::MAX,
                    _ => self.cfg.scenario.num_uuvs as usize,
                },
            }),
        }
    }

    fn model(&self) -> Option<&crate::msg::Model> {
        self.model.as_deref()
    }
}

/// A run's constants and its policies: what record, replay, eval and bench drive. It derefs
/// to the [`Sim`] (its config and constants).
#[derive(Debug, Clone)]
pub struct World {
    pub sim: Sim,
    pub policies: Registry,
}

impl std::ops::Deref for World {
    type Target = Sim;
    fn deref(&self) -> &Sim {
        &self.sim
    }
}

impl World {
    /// The world of `cfg` with the model a `dqn` team needs (see [`Registry::new`]).
    pub fn new(cfg: &Config, model: Option<Arc<Model>>) -> Result<World, ModelError> {
        Ok(World {
            policies: Registry::new(cfg, model)?,
            sim: Sim::new(cfg),
        })
    }

    /// The `/run/start` record of a run of this world.
    pub fn run_start(&self, substeps: bool) -> RunStart {
        self.sim.run_start(substeps, self.policies.model())
    }

    /// Runs one episode starting at global time `t0_ns`.
    pub fn run_episode<S: Sink>(
        &self,
        episode: u32,
        t0_ns: u64,
        sink: &mut S,
    ) -> Result<EpisodeSummary, S::Error> {
        self.sim.run_episode(&self.policies, episode, t0_ns, sink)
    }

    /// Runs the configured number of episodes, recording `/run/start` ... `/run/end`.
    pub fn run<S: Sink>(
        &self,
        sink: &mut S,
        on_episode: impl FnMut(&EpisodeEnd),
    ) -> Result<RunEnd, S::Error> {
        self.sim.run(&self.policies, sink, on_episode)
    }
}
