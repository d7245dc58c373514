//! A training run of the modified DQN (SPEC 10) as a pure state machine: one call trains one
//! episode and returns its `/train/episode` record. The shell (`uwhunt train`, `uwhunt paper`)
//! decides where records go, when to checkpoint and what to print.
//!
//! The run's state between episodes is a value ([`TrainState`]): the learner (weights, target
//! network, Adam moments, replay memory, counters), the per-UUV payoff history the consistency
//! is computed from, and the run's totals. Every random stream is derived per episode (see
//! [`super::dqn`]), so that value is the whole state: training on from it gives the same
//! numbers as never having stopped.

use serde::{Deserialize, Serialize};

use super::dqn::{Learner, LearnerState, Model, Role};
use super::kendall::{Tau, consistency};
use super::select::{self, Selection};
use crate::config::{Config, HunterPolicyKind, TargetPolicyKind};
use crate::core::world::{NullSink, RunAccumulator, Sim, Sink};
use crate::msg::Message;
use crate::msg::{RunEnd, RunStart, TrainEpisode, TrainTarget};

/// Everything a training run carries between episodes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrainState {
    pub learner: LearnerState,
    /// The learning target's learner (`policy.target = "dqn"`); absent otherwise, and then
    /// absent from the checkpoint's bytes too.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub target_learner: Option<LearnerState>,
    pub next_episode: u32,
    /// The run's global clock at the start of the next episode.
    pub t0_ns: u64,
    /// P_i of every finished episode, per UUV.
    pub payoffs: Vec<Vec<f64>>,
    pub totals: RunAccumulator,
    /// Model selection's network so far (`dqn.select_every`); absent otherwise, and then absent
    /// from the checkpoint's bytes too.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub selection: Option<Selection>,
}

/// A [`TrainState`] by reference: the same serialised form, for writing a checkpoint without
/// copying the learner.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct TrainStateRef<'a> {
    pub learner: &'a LearnerState,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub target_learner: Option<&'a LearnerState>,
    pub next_episode: u32,
    pub t0_ns: u64,
    pub payoffs: &'a [Vec<f64>],
    pub totals: &'a RunAccumulator,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub selection: Option<&'a Selection>,
}

impl TrainState {
    pub fn view(&self) -> TrainStateRef<'_> {
        TrainStateRef {
            learner: &self.learner,
            target_learner: self.target_learner.as_ref(),
            next_episode: self.next_episode,
            t0_ns: self.t0_ns,
            payoffs: &self.payoffs,
            totals: &self.totals,
            selection: self.selection.as_ref(),
        }
    }
}

/// The config a training run of `cfg` uses: hunters are the learner (`policy.hunters = dqn`)
/// and the run has `dqn.episodes` episodes. The training recording holds this config.
///
/// The target keeps `cfg`'s `policy.target`: a scripted one (`flee` by default) does not
/// learn. Departure from Algorithm 1, documented: the paper's Q-update takes the target's best
/// reply (a minimum over the joint action of hunters and target); here the hunters learn
/// against a fixed target policy. With `policy.target = "dqn"` the target learns too, in the
/// same run (simultaneous training: each side an independent DQN, the target's reward the
/// negative of the hunters', so the game is zero-sum), the nearest to the paper's two-player
/// game that independent learners give.
///
/// With `dqn.fixed_hunters` the hunters keep `cfg`'s scripted `policy.hunters` and only the
/// target learns: a best response to a fixed team (issue 29), whose gain over the scripted
/// target measures how exploitable the team is.
pub fn training_config(cfg: &Config) -> Config {
    let mut c = cfg.clone();
    if !c.dqn.fixed_hunters {
        c.policy.hunters = HunterPolicyKind::Dqn;
    }
    c.run.episodes = c.dqn.episodes;
    c
}

/// A training run.
pub struct Trainer {
    sim: Sim,
    learner: Learner,
    target_learner: Option<Learner>,
    next_episode: u32,
    t0_ns: u64,
    payoffs: Vec<Vec<f64>>,
    totals: RunAccumulator,
    selection: Option<Selection>,
}

fn finite(x: f64) -> Option<f64> {
    x.is_finite().then_some(x)
}

fn split(t: Option<Tau>) -> (Option<f64>, Option<f64>) {
    match t {
        Some(t) => (finite(t.a), finite(t.b)),
        None => (None, None),
    }
}

/// The scripted target a training faces (a `dqn` target learns instead: the trainer's
/// target learner, which a training config with `policy.target = "dqn"` always has).
pub(super) fn scripted_target(cfg: &Config) -> Box<dyn crate::core::policy::Policy> {
    match crate::core::policy::BaselineTarget::of(cfg.policy.target) {
        Some(b) => b.build(),
        None => Box::new(crate::game::policy::GamePolicy::new(cfg)),
    }
}

/// The scripted hunters of `dqn.fixed_hunters` (validation admits pursuit, game or random).
fn scripted_hunters(cfg: &Config) -> Box<dyn crate::core::policy::Policy> {
    match crate::core::policy::BaselineHunters::of(cfg.policy.hunters) {
        Some(b) => b.build(cfg),
        None => Box::new(crate::game::policy::GamePolicy::new(cfg)),
    }
}

impl Trainer {
    /// A fresh run of `cfg` (already a [`training_config`]).
    pub fn new(cfg: &Config) -> Trainer {
        let state = TrainState {
            learner: LearnerState::new(cfg),
            target_learner: (cfg.policy.target == TargetPolicyKind::Dqn)
                .then(|| LearnerState::new_for(cfg, Role::Target)),
            next_episode: 0,
            t0_ns: 0,
            payoffs: vec![Vec::new(); cfg.scenario.num_uuvs as usize],
            totals: RunAccumulator::default(),
            selection: None,
        };
        Trainer::resume(cfg, state)
    }

    /// Goes on from a checkpointed state.
    pub fn resume(cfg: &Config, state: TrainState) -> Trainer {
        Trainer {
            learner: Learner::new(cfg, state.learner),
            target_learner: state
                .target_learner
                .map(|s| Learner::new_for(cfg, s, Role::Target)),
            sim: Sim::new(cfg),
            next_episode: state.next_episode,
            t0_ns: state.t0_ns,
            payoffs: state.payoffs,
            totals: state.totals,
            selection: state.selection,
        }
    }

    pub fn config(&self) -> &Config {
        &self.sim.cfg
    }

    /// The state to checkpoint (between episodes).
    pub fn state(&self) -> TrainState {
        TrainState {
            learner: self.learner.state.clone(),
            target_learner: self.target_learner.as_ref().map(|l| l.state.clone()),
            next_episode: self.next_episode,
            t0_ns: self.t0_ns,
            payoffs: self.payoffs.clone(),
            totals: self.totals.clone(),
            selection: self.selection.clone(),
        }
    }

    /// The state to checkpoint, by reference.
    pub fn state_view(&self) -> TrainStateRef<'_> {
        TrainStateRef {
            learner: &self.learner.state,
            target_learner: self.target_learner.as_ref().map(|l| &l.state),
            next_episode: self.next_episode,
            t0_ns: self.t0_ns,
            payoffs: &self.payoffs,
            totals: &self.totals,
            selection: self.selection.as_ref(),
        }
    }

    pub fn next_episode(&self) -> u32 {
        self.next_episode
    }

    pub fn finished(&self) -> bool {
        self.next_episode >= self.sim.cfg.dqn.episodes
    }

    /// Whether episode `e`'s slots are recorded: every `record_every`-th (from 0), or all.
    pub fn records_slots(&self, e: u32, all: bool) -> bool {
        let k = self.sim.cfg.dqn.record_every;
        all || (k > 0 && e.is_multiple_of(k))
    }

    /// The training recording's `/run/start`.
    pub fn run_start(&self) -> RunStart {
        RunStart {
            training: true,
            ..self.sim.run_start(false, None)
        }
    }

    /// Trains one episode. Its world records go to `sink` when `record_slots`; its
    /// `/train/episode` record always does (at the episode's end time).
    pub fn train_episode<S: Sink>(
        &mut self,
        sink: &mut S,
        record_slots: bool,
    ) -> Result<TrainEpisode, S::Error> {
        let e = self.next_episode;
        self.learner.begin_episode(e);
        if let Some(t) = &mut self.target_learner {
            t.begin_episode(e);
        }
        let mut scripted = None;
        let target: &mut dyn crate::core::policy::Policy = match &mut self.target_learner {
            Some(t) => t,
            None => scripted.insert(scripted_target(&self.sim.cfg)).as_mut(),
        };
        // Fixed hunters (`dqn.fixed_hunters`): the scripted team plays, the learner only waits.
        let mut fixed = self
            .sim
            .cfg
            .dqn
            .fixed_hunters
            .then(|| scripted_hunters(&self.sim.cfg));
        let hunters: &mut dyn crate::core::policy::Policy = match &mut fixed {
            Some(h) => h.as_mut(),
            None => &mut self.learner,
        };
        let summary = if record_slots && sink.enabled() {
            self.sim
                .run_episode_with_target(e, self.t0_ns, sink, hunters, target)?
        } else {
            match self
                .sim
                .run_episode_with_target(e, self.t0_ns, &mut NullSink, hunters, target)
            {
                Ok(s) => s,
                Err(never) => match never {},
            }
        };
        let end = summary.end;
        let mut msg = self.episode_msg(e, &end, record_slots);
        self.t0_ns += end.t_ns;
        self.totals.add(&end);
        self.next_episode += 1;
        if select::due(&self.sim.cfg, self.next_episode) {
            msg.validation = Some(select::validate(
                &self.sim,
                &self.learner.state.net,
                self.next_episode,
                &mut self.selection,
            ));
        }
        if sink.enabled() {
            sink.record(self.t0_ns, &Message::TrainEpisode(msg.clone()))?;
        }
        Ok(msg)
    }

    /// The `/train/episode` of episode `e` that ended with `end`: its payoffs added to the
    /// consistency series, kappa cumulative and windowed, and the learners' figures.
    fn episode_msg(
        &mut self,
        e: u32,
        end: &crate::msg::EpisodeEnd,
        record_slots: bool,
    ) -> TrainEpisode {
        for (series, p) in self.payoffs.iter_mut().zip(&end.payoff_uuv) {
            series.push(*p);
        }
        let l = self.payoffs[0].len();
        let cumulative = (l >= 2).then(|| consistency(&self.payoffs));
        let w = (self.sim.cfg.dqn.kappa_window as usize).min(l);
        let windowed = (w >= 2).then(|| {
            let tail: Vec<Vec<f64>> = self.payoffs.iter().map(|s| s[l - w..].to_vec()).collect();
            consistency(&tail)
        });
        let (kappa_a, kappa_b) = split(cumulative);
        let (kappa_window_a, kappa_window_b) = split(windowed);
        let learning = self.learner.episode;
        let greedy = self.learner.greedy_probability();
        TrainEpisode {
            episode: e,
            outcome: end.outcome,
            slots: end.slots,
            reward_total: end.reward_total,
            payoff_uuv: end.payoff_uuv.clone(),
            greedy_probability: greedy,
            epsilon: 1.0 - greedy,
            gradient_steps: learning.gradient_steps,
            mean_loss: learning.mean_loss(),
            mean_abs_q: learning.mean_abs_q(),
            learn_steps: self.learner.state.learn_steps,
            memory_len: self.learner.state.memory.len as u32,
            kappa_a,
            kappa_b,
            kappa_window_a,
            kappa_window_b,
            slots_recorded: record_slots,
            target: self.target_learner.as_ref().map(|t| TrainTarget {
                reward_total: -end.reward_total,
                greedy_probability: t.greedy_probability(),
                gradient_steps: t.episode.gradient_steps,
                mean_loss: t.episode.mean_loss(),
                mean_abs_q: t.episode.mean_abs_q(),
                learn_steps: t.state.learn_steps,
                memory_len: t.state.memory.len as u32,
            }),
            validation: None,
        }
    }

    /// The run's `/run/end` (after at least one episode).
    pub fn run_end(&self) -> RunEnd {
        self.totals.clone().finish(self.t0_ns)
    }

    /// The model of the network as it is now, or under model selection (`dqn.select_every`)
    /// the network selected so far (its `episodes_trained` the episodes it had trained when it
    /// was taken); the last network before the first validation.
    pub fn model(&self) -> Model {
        if let Some(s) = &self.selection {
            return Model::from_training(&self.sim.cfg, &s.net, s.episode);
        }
        Model::from_training_with_target(
            &self.sim.cfg,
            &self.learner.state.net,
            self.target_learner.as_ref().map(|t| &t.state.net),
            self.next_episode,
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn small() -> Config {
        small_with(&[])
    }

    fn small_with(extra: &[&str]) -> Config {
        let sets: Vec<String> = [
            "dqn.preset=paper",
            "dqn.episodes=2",
            "dqn.batch=8",
            "dqn.memory=4096",
            "dqn.hidden=[8]",
            "scenario.max_slots=40",
        ]
        .iter()
        .chain(extra)
        .map(|s| s.to_string())
        .collect();
        training_config(&Config::from_toml_with_overrides("", &sets).expect("valid"))
    }

    #[test]
    fn every_uuv_decision_becomes_one_transition_and_each_slot_one_step() {
        let cfg = small();
        let mut t = Trainer::new(&cfg);
        let e = t.train_episode(&mut NullSink, false).expect("infallible");
        let m = cfg.scenario.num_uuvs as u64;
        let st = &t.learner.state;
        // A decision at every slot 0..slots; each closes into one transition per UUV.
        assert_eq!(st.transitions, m * u64::from(e.slots));
        assert_eq!(st.memory.len as u64, st.transitions);
        // The episode's last transition of each UUV is terminal.
        let terminal = (0..st.memory.len)
            .filter(|&i| st.memory.next_state_is_terminal(i))
            .count();
        assert_eq!(terminal as u64, m);
        // One gradient step per slot once the memory holds a batch: after the decisions of
        // slot k it holds the 3k transitions of slots 0..k, so steps run from slot 3 (8 / 3
        // rounded up) to the last decision, slot slots - 1.
        let first = (cfg.dqn.batch as u64).div_ceil(m);
        assert_eq!(st.learn_steps, u64::from(e.slots) - first);
        assert_eq!(e.gradient_steps as u64, st.learn_steps);
        // A second episode goes on from the first one's state, and the curve says so.
        let e2 = t.train_episode(&mut NullSink, false).expect("infallible");
        assert_eq!(e2.episode, 1);
        assert!(e2.kappa_a.is_some() && e.kappa_a.is_none());
        assert!(t.finished());
    }

    fn trained(cfg: &Config) -> (Trainer, Vec<TrainEpisode>) {
        let mut t = Trainer::new(cfg);
        let mut eps = Vec::new();
        while !t.finished() {
            eps.push(t.train_episode(&mut NullSink, false).expect("infallible"));
        }
        (t, eps)
    }

    /// VDN stores whole slots: the memory's capacity is a multiple of the UUVs' number, and each
    /// group of transitions carries the team's reward and one end, with n-step returns and the
    /// UUVs' own progress terms configured alike; without the mixer, the same run's consecutive
    /// transitions carry different rewards (so the check could fail).
    #[test]
    fn vdn_stores_whole_slots_with_the_teams_reward() {
        let sets = [
            "reward.individual_progress=true",
            "dqn.n_step=3",
            "dqn.memory=4097",
        ];
        let groups = |extra: &str| {
            let mut all = sets.to_vec();
            all.push(extra);
            let (t, _) = trained(&small_with(&all));
            let mem = t.learner.state.memory.clone();
            let m = 3;
            let same = (0..mem.len / m).all(|g| {
                let i = g * m;
                (i..i + m).all(|j| {
                    mem.reward(j) == mem.reward(i)
                        && mem.next_state_is_terminal(j) == mem.next_state_is_terminal(i)
                })
            });
            (mem, same)
        };
        let (mem, same) = groups("dqn.mixer=vdn");
        assert_eq!((mem.capacity, mem.len % 3), (4095, 0));
        assert!(mem.len > 30 && same);
        let (mem, same) = groups("dqn.mixer=qmix");
        assert_eq!((mem.capacity, mem.len % 3), (4095, 0));
        assert!(mem.len > 30 && same);
        let (mem, same) = groups("dqn.mixer=none");
        assert_eq!(mem.capacity, 4097);
        assert!(!same);
    }

    /// Every training option changes what is learned (none is silently ignored), and the
    /// paper's values of the keys, set explicitly, change nothing (under the paper preset).
    #[test]
    fn every_training_option_acts_and_the_papers_values_are_the_defaults() {
        let (base, base_eps) = trained(&small());
        let explicit = small_with(&[
            "dqn.greedy_start=0.9",
            "dqn.greedy_ramp_episodes=0",
            "dqn.double_dqn=false",
            "dqn.n_step=1",
            "dqn.grad_clip_norm=0",
            "dqn.learning_starts=0",
            "dqn.memory=4096",
            "dqn.greedy_probability=0.9",
            "dqn.uuv_position_scale_m=0",
            "dqn.shield_m=0",
        ]);
        let (same, same_eps) = trained(&explicit);
        assert_eq!(same.learner.state, base.learner.state);
        assert_eq!(same_eps, base_eps);
        for opt in [
            "dqn.double_dqn=true",
            "dqn.n_step=3",
            "dqn.grad_clip_norm=0.01",
            "dqn.learning_starts=60",
            "dqn.uuv_position_scale_m=20",
            "reward.individual_progress=true",
            "dqn.mixer=vdn",
            "dqn.mixer=qmix",
            "dqn.target_tau=0.05",
            "dqn.agent_id=true",
            // The UUVs spawn 17 m apart: a 20 m shield overrides actions from the start.
            "dqn.shield_m=20",
        ] {
            let (t, _) = trained(&small_with(&[opt]));
            assert_ne!(
                t.learner.state.net, base.learner.state.net,
                "{opt} is ignored"
            );
            // QMIX's mixer trains (and only QMIX has one).
            let fresh = LearnerState::new(&small_with(&[opt])).qmix;
            let q = &t.learner.state.qmix;
            assert_eq!(q.is_some(), opt == "dqn.mixer=qmix", "{opt}");
            if let (Some(q), Some(fresh)) = (q, fresh) {
                // The mixer reads the three UUVs' observations, nothing else.
                let d = super::super::dqn::Role::Hunters.input_len(&small());
                assert_eq!(q.mixer.layers[0].inputs, 3 * d);
                assert_ne!(q.mixer, fresh.mixer, "the mixer does not learn");
                assert_ne!(q.adam, fresh.adam);
            }
        }
        // The separation term (UUVs spawn 17 m apart, inside 30 m) changes the rewards.
        let (t, eps) = trained(&small_with(&["reward.w_sep=100", "reward.separation_m=30"]));
        assert!(
            t.learner.state.net != base.learner.state.net,
            "reward.w_sep is ignored"
        );
        assert_ne!(eps[0].reward_total, base_eps[0].reward_total);
        // The schedule: episode 0 explores more and says so in its record.
        let (_, eps) = trained(&small_with(&[
            "dqn.greedy_start=0.1",
            "dqn.greedy_ramp_episodes=2",
        ]));
        assert_eq!(eps[0].greedy_probability, 0.1);
        assert!((eps[0].epsilon - 0.9).abs() < 1e-12);
        assert!((eps[1].greedy_probability - 0.5).abs() < 1e-12);
        assert_ne!(eps[0], base_eps[0]);
        // Learning starts later: fewer steps in the first episode.
        let (_, eps) = trained(&small_with(&["dqn.learning_starts=60"]));
        let m = u64::from(small().scenario.num_uuvs);
        assert_eq!(
            u64::from(eps[0].gradient_steps),
            u64::from(eps[0].slots).saturating_sub(60u64.div_ceil(m))
        );
        assert!(eps[0].gradient_steps < base_eps[0].gradient_steps);
    }

    /// With every option on, training on from a mid-run state gives the same learner as never
    /// stopping.
    #[test]
    fn resuming_with_every_option_on_is_seamless() {
        for extra in [
            "dqn.mixer=none",
            "dqn.mixer=vdn",
            "dqn.mixer=qmix",
            "dqn.target_tau=0.05",
            "dqn.agent_id=true",
            "dqn.shield_m=20",
        ] {
            resuming_is_seamless(extra);
        }
    }

    fn resuming_is_seamless(mixer: &str) {
        let cfg = small_with(&[
            mixer,
            "dqn.episodes=3",
            "dqn.greedy_start=0.2",
            "dqn.greedy_ramp_episodes=2",
            "dqn.double_dqn=true",
            "dqn.n_step=3",
            "dqn.grad_clip_norm=0.5",
            "dqn.learning_starts=30",
            "dqn.uuv_position_scale_m=20",
            "reward.escape_penalty=-30",
            "reward.w_sep=50",
            "reward.separation_m=30",
            "reward.individual_progress=true",
            "policy.target=dqn",
        ]);
        let (whole, whole_eps) = trained(&cfg);
        let mut first = Trainer::new(&cfg);
        let mut eps = vec![
            first
                .train_episode(&mut NullSink, false)
                .expect("infallible"),
        ];
        let state: TrainState =
            rmp_serde::from_slice(&rmp_serde::to_vec_named(&first.state()).expect("encodes"))
                .expect("decodes");
        let mut resumed = Trainer::resume(&cfg, state);
        while !resumed.finished() {
            eps.push(
                resumed
                    .train_episode(&mut NullSink, false)
                    .expect("infallible"),
            );
        }
        assert_eq!(eps, whole_eps);
        assert_eq!(resumed.learner.state, whole.learner.state);
        // The learning target's learner too.
        assert!(whole.state().target_learner.is_some());
        assert_eq!(resumed.state(), whole.state());
    }
}
