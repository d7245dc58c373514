//! The learner: the hunters' (or target's) epsilon-greedy policy that fills the replay memory
//! and takes one gradient step per slot, with its whole state as a value.

use super::*;

/// Everything a learner carries from one episode to the next: what a checkpoint holds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LearnerState {
    pub net: Mlp<f32>,
    pub target: Mlp<f32>,
    pub adam: Adam<f32>,
    pub memory: ReplayMemory,
    /// Gradient steps taken so far (the target copy counts these).
    pub learn_steps: u64,
    /// Transitions stored so far.
    pub transitions: u64,
    /// QMIX's mixer (`dqn.mixer = "qmix"`); absent otherwise, and then left out of the
    /// checkpoint, so the plain DQN's and VDN's checkpoints keep their bytes.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub qmix: Option<QmixState>,
}

impl LearnerState {
    pub fn new(cfg: &Config) -> LearnerState {
        LearnerState::new_for(cfg, Role::Hunters)
    }

    /// A fresh learner of `role`.
    pub fn new_for(cfg: &Config, role: Role) -> LearnerState {
        let net = initial_network_for(cfg, role);
        let d = role.input_len(cfg);
        // Under VDN and QMIX the memory holds whole slots: its capacity rounded down to a multiple of
        // the group (at least one group).
        let capacity = match role.team_group(cfg) {
            0 => cfg.dqn.memory as usize,
            m => (cfg.dqn.memory as usize / m).max(1) * m,
        };
        LearnerState {
            target: net.clone(),
            adam: Adam::new(&net, cfg.dqn.learning_rate as f32),
            net,
            memory: ReplayMemory::new(capacity, d),
            learn_steps: 0,
            transitions: 0,
            qmix: role.qmix(cfg).then(|| QmixState::new(cfg)),
        }
    }
}

/// The training-time hunters' policy: epsilon-greedy on the shared network, storing every
/// UUV's transitions and learning once per slot.
#[derive(Debug, Clone)]
pub struct Learner {
    pub state: LearnerState,
    role: Role,
    cfg: DqnCfg,
    scale: ObsScale,
    /// gamma, and gamma^n (the bootstrap discount of an n-step transition; gamma for n = 1).
    gamma: f64,
    discount_n: f32,
    /// The greedy probability of the current episode.
    greedy: f64,
    seed: u64,
    rng_memory: Stream,
    pending: Vec<NStepQueue>,
    pub episode: EpisodeLearning,
    work: Scratch,
    /// VDN and QMIX: the transitions of one slot stored and sampled together (the UUVs'
    /// number); 0: independent transitions.
    group: usize,
    /// The hunters' safety shield (`dqn.shield_m`); a learning target has none.
    shield: Option<Shield>,
}

impl Learner {
    /// The hunters' learner.
    pub fn new(cfg: &Config, state: LearnerState) -> Learner {
        Learner::new_for(cfg, state, Role::Hunters)
    }

    /// A learner of `role`.
    pub fn new_for(cfg: &Config, state: LearnerState, role: Role) -> Learner {
        Learner {
            role,
            work: Scratch::new(&state),
            group: role.team_group(cfg),
            shield: Shield::of(cfg).filter(|_| role == Role::Hunters),
            state,
            cfg: cfg.dqn.clone(),
            scale: ObsScale::new(cfg),
            gamma: cfg.reward.discount,
            discount_n: {
                let mut g = 1.0f64;
                for _ in 0..cfg.dqn.n_step {
                    g *= cfg.reward.discount;
                }
                g as f32
            },
            greedy: cfg.dqn.greedy_probability,
            seed: cfg.run.seed,
            rng_memory: Stream::new(cfg.run.seed, 0, &role.stream("replay-memory")),
            // Indexed by node: the hunters' use 0..M, a target's node M.
            pending: vec![NStepQueue::default(); cfg.scenario.num_uuvs as usize + 1],
            episode: EpisodeLearning::default(),
        }
    }

    /// Prepares episode `episode`: its replay-memory stream and fresh statistics.
    pub fn begin_episode(&mut self, episode: u32) {
        self.rng_memory = Stream::new(
            self.seed,
            u64::from(episode),
            &self.role.stream("replay-memory"),
        );
        self.episode = EpisodeLearning::default();
        self.greedy = greedy_probability_at(&self.cfg, episode);
        self.pending.iter_mut().for_each(NStepQueue::clear);
    }

    /// The greedy probability of the current episode (see [`greedy_probability_at`]).
    pub fn greedy_probability(&self) -> f64 {
        self.greedy
    }

    /// Gives each node's newest decision its reward (`of(node)`); at an episode's end, stores
    /// every queued decision as a terminal transition. Under VDN and QMIX the queues are
    /// flushed slot by slot (every UUV's oldest first), so the memory keeps one slot's
    /// transitions together.
    fn hand_out(&mut self, of: impl Fn(usize) -> f64, terminal: bool) {
        for node in 0..self.pending.len() {
            self.pending[node].reward(of(node));
        }
        if !terminal {
            return;
        }
        let flushed: Vec<Vec<NStepTransition>> = self
            .pending
            .iter_mut()
            .map(|q| q.flush(self.gamma))
            .collect();
        if self.group == 0 {
            for (s, a, r) in flushed.into_iter().flatten() {
                self.store(&s, a, r, None);
            }
            return;
        }
        let steps = flushed[0].len();
        assert!(
            flushed[..self.group].iter().all(|f| f.len() == steps),
            "every UUV decides in every slot"
        );
        for j in 0..steps {
            for f in &flushed[..self.group] {
                let (s, a, r) = &f[j];
                self.store(s, *a, *r, None);
            }
        }
    }

    /// Stores one transition (the target cache of its slot goes stale).
    fn store(&mut self, s: &[f32], a: usize, r: f64, next: Option<&[f32]>) {
        self.work.target_gen[self.state.memory.head] = 0;
        self.state.memory.push(s, a, r as f32, next);
        self.state.transitions += 1;
    }

    /// The minibatch's draws: `dqn.batch` transitions, or under VDN `dqn.batch / M` slots of M
    /// transitions (at least one), so a step costs the same network rows either way.
    fn batch_draws(&self) -> usize {
        let b = self.cfg.batch as usize;
        match self.group {
            0 => b,
            m => (b / m).max(1),
        }
    }

    /// One gradient step on a minibatch sampled uniformly (with replacement).
    fn learn(&mut self) {
        self.sample_batch();
        self.bootstrap_targets();
        let st = &mut self.state;
        let w = &mut self.work;
        // Rows of the batch: one per draw, or a slot's group per draw under VDN and QMIX.
        let b = w.selected.len();
        st.net.forward_into(&w.s, b, &mut w.trace);
        let loss = match self.cfg.loss {
            LossKind::Mse => Loss::Mse,
            LossKind::Huber => Loss::Huber,
        };
        let (l, grad) = if let (Some(q), Some(qw)) = (&st.qmix, &mut w.qmix) {
            // A group's rows are consecutive, so the batch's states are its groups' states.
            let l = qmix_loss_and_grad_into(
                loss,
                &q.mixer,
                &w.trace.output,
                NUM_ACTIONS,
                &w.selected,
                &w.s,
                &w.target,
                qw,
            );
            (l, &qw.bp.q_grad)
        } else if self.group == 0 {
            let l = loss_and_grad_into(
                loss,
                &w.trace.output,
                NUM_ACTIONS,
                &w.selected,
                &w.target,
                &mut w.grad,
            );
            (l, &w.grad)
        } else {
            let l = vdn_loss_and_grad_into(
                loss,
                &w.trace.output,
                NUM_ACTIONS,
                &w.selected,
                self.group,
                &w.target,
                &mut w.vdn,
            );
            (l, &w.vdn.row_grad)
        };
        st.net
            .backward_into(&w.s, &w.trace, &w.selected, grad, &mut w.bp);
        if self.cfg.grad_clip_norm > 0.0 {
            match &mut w.qmix {
                Some(q) => clip_global_norm_all(
                    &mut [&mut w.bp.grads, &mut q.grads],
                    self.cfg.grad_clip_norm,
                ),
                None => clip_global_norm(&mut w.bp.grads, self.cfg.grad_clip_norm),
            };
        }
        st.adam.step(&mut st.net, &w.bp.grads);
        if let (Some(q), Some(qw)) = (&mut st.qmix, &w.qmix) {
            q.adam.step(&mut q.mixer, &qw.grads);
        }
        st.learn_steps += 1;
        let tau = self.cfg.target_tau as f32;
        let copy = st
            .learn_steps
            .is_multiple_of(u64::from(self.cfg.target_update_steps));
        update_target(&mut st.target, &st.net, tau, copy);
        if let Some(q) = &mut st.qmix {
            update_target(&mut q.target, &q.mixer, tau, copy);
        }
        let e = &mut self.episode;
        e.gradient_steps += 1;
        e.loss_sum += f64::from(l);
        for (n, &a) in w.selected.iter().enumerate() {
            e.abs_q_sum += f64::from(w.trace.output[n * NUM_ACTIONS + a].abs());
        }
        e.q_count += b as u64;
    }

    /// Draws the minibatch from the memory (its states, and the next states whose target
    /// values are not cached yet) and runs the target network on those next states (and,
    /// with double DQN, the online network too, which picks the bootstrap action).
    fn sample_batch(&mut self) {
        let b = self.batch_draws();
        let st = &mut self.state;
        let w = &mut self.work;
        let d = st.memory.obs_len;
        w.s.clear();
        w.s2.clear();
        w.idx.clear();
        w.missing.clear();
        // The target network's generation: it changes at every copy, or at every step under
        // Polyak updates (then nothing stays cached from one step to the next).
        let generation = if self.cfg.target_tau > 0.0 {
            st.learn_steps + 1
        } else {
            st.learn_steps / u64::from(self.cfg.target_update_steps) + 1
        };
        let double = self.cfg.double_dqn;
        w.next_row.clear();
        // Under VDN a draw picks a slot's group of transitions, taken in node order.
        let m = self.group.max(1);
        for _ in 0..b {
            let first = if self.group == 0 {
                self.rng_memory.below(st.memory.len as u64) as usize
            } else {
                self.rng_memory.below((st.memory.len / m) as u64) as usize * m
            };
            for i in first..first + m {
                take_row(st, w, i, d, double, generation);
            }
        }
        if !w.missing.is_empty() {
            st.target
                .forward_into(&w.s2, w.missing.len(), &mut w.target_trace);
            if double {
                st.net
                    .forward_into(&w.s2, w.missing.len(), &mut w.online_next);
            } else {
                let next_q = &w.target_trace.output;
                for (n, &i) in w.missing.iter().enumerate() {
                    let row = &next_q[n * NUM_ACTIONS..(n + 1) * NUM_ACTIONS];
                    w.target_max[i] = bootstrap_value(row, None);
                }
            }
        }
    }

    /// The minibatch's regression targets y (reward plus the discounted bootstrap value, the
    /// reward alone when terminal) and the actions taken.
    fn bootstrap_targets(&mut self) {
        let st = &self.state;
        let w = &mut self.work;
        let double = self.cfg.double_dqn;
        let discount = self.discount_n;
        // The bootstrap value of batch row k's next state (a non-terminal row).
        let value = |w: &Scratch, k: usize| {
            if double {
                let n = w.next_row[k].expect("a non-terminal row has a next state");
                let row = n * NUM_ACTIONS..(n + 1) * NUM_ACTIONS;
                bootstrap_value(
                    &w.target_trace.output[row.clone()],
                    Some(&w.online_next.output[row]),
                )
            } else {
                w.target_max[w.idx[k]]
            }
        };
        w.target.clear();
        if self.group == 0 {
            for k in 0..w.idx.len() {
                let i = w.idx[k];
                let r = st.memory.rewards[i];
                let y = if st.memory.terminal[i] {
                    r
                } else {
                    r + discount * value(w, k)
                };
                w.target.push(y);
            }
        } else if let Some(q) = &st.qmix {
            // Every agent's bootstrap value (0 at an episode's end, where none is used), then
            // the target mixer on the groups' next states.
            let mut values =
                std::mem::take(&mut w.qmix.as_mut().expect("QMIX's buffers").next_values);
            values.clear();
            values.extend((0..w.idx.len()).map(|k| {
                if st.memory.terminal[w.idx[k]] {
                    0.0
                } else {
                    value(w, k)
                }
            }));
            let qw = w.qmix.as_mut().expect("QMIX's buffers");
            qw.next_values = values;
            qmix_targets(
                &st.memory,
                &q.target,
                self.group,
                discount,
                &w.idx,
                qw,
                &mut w.target,
            );
        } else {
            // A group's transitions share the team's reward and their end.
            let m = self.group;
            for g in 0..w.idx.len() / m {
                let i = w.idx[g * m];
                let r = st.memory.rewards[i];
                let y = if st.memory.terminal[i] {
                    r
                } else {
                    r + discount * vdn_team_value((g * m..(g + 1) * m).map(|k| value(w, k)))
                };
                w.target.push(y);
            }
        }
        w.selected.clear();
        w.selected
            .extend(w.idx.iter().map(|&i| st.memory.actions[i] as usize));
    }
}

/// Adds memory slot `i` to the minibatch: its state, and its next state when its target value
/// must be computed now (always with double DQN, whose online network changes every step;
/// otherwise when the target network's value of it is not cached for this generation).
fn take_row(st: &LearnerState, w: &mut Scratch, i: usize, d: usize, double: bool, generation: u64) {
    w.s.extend_from_slice(&st.memory.states[i * d..(i + 1) * d]);
    if double {
        if st.memory.terminal[i] {
            w.next_row.push(None);
        } else {
            w.next_row.push(Some(w.missing.len()));
            w.s2.extend_from_slice(&st.memory.next_states[i * d..(i + 1) * d]);
            w.missing.push(i);
        }
    } else if !st.memory.terminal[i] && w.target_gen[i] != generation {
        w.target_gen[i] = generation;
        w.s2.extend_from_slice(&st.memory.next_states[i * d..(i + 1) * d]);
        w.missing.push(i);
    }
    w.idx.push(i);
}

impl Policy for Learner {
    fn decide(&mut self, obs: &Observation, p: &VehicleParams, rng: &mut Stream) -> Command {
        let mut cur = Vec::with_capacity(self.state.memory.obs_len);
        observe(obs, &self.scale, &mut cur);
        // With n decisions queued (all rewarded), the oldest becomes an n-step transition
        // whose next state is this one. For n = 1: the previous decision's transition.
        let n = self.cfg.n_step as usize;
        if let Some((s, a, r)) = self.pending[obs.node].pop_ready(n, self.gamma) {
            self.store(&s, a, r, Some(&cur));
        }
        let greedy = rng.unit() < self.greedy;
        let mut action = if greedy {
            self.state.net.forward_into(&cur, 1, &mut self.work.act);
            argmax(&self.work.act.output)
        } else {
            rng.below(NUM_ACTIONS as u64) as usize
        };
        // The shield replaces an unsafe action (an exploring one too); the transition holds
        // the action taken.
        if let Some(sh) = self.shield
            && let Some(clear) = sh.unsafe_clearances(obs, p, action)
        {
            if !greedy {
                self.state.net.forward_into(&cur, 1, &mut self.work.act);
            }
            action = sh.replace(&clear, &self.work.act.output);
        }
        self.pending[obs.node].push(cur, action);
        action_command(action, p)
    }

    fn reward(&mut self, reward: f64, terminal: bool) {
        let reward = self.role.reward_sign() * reward;
        self.hand_out(|_| reward, terminal);
    }

    fn reward_uuvs(&mut self, team: f64, uuv: &[f64], terminal: bool) {
        // A learning target, and VDN's team (which learns the split of the team's reward
        // itself), take the team's reward.
        if self.role == Role::Target || self.group > 0 {
            return self.reward(team, terminal);
        }
        self.hand_out(|node| uuv.get(node).copied().unwrap_or(team), terminal);
    }

    fn after_decisions(&mut self) {
        let start = (self.cfg.batch as usize)
            .max((self.cfg.learning_starts as usize).min(self.state.memory.capacity))
            .max(self.group);
        if self.state.memory.len >= start {
            for _ in 0..self.cfg.steps_per_slot {
                self.learn();
            }
        }
    }
}

/// A trained model (a plain value of [`crate::msg`]; its methods and the model file are here).
pub use crate::msg::Model;
