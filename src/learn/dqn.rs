//! The modified DQN of Algorithm 1 (SPEC 10): observations with and without delay awareness,
//! the 15 actions, a replay memory ring buffer, the shared Q-network with its target network,
//! epsilon-greedy, and the model file that `dqn` policies load.
//!
//! Pure: a [`Learner`] is a [`Policy`] the world drives slot by slot; it takes values and
//! returns commands, and its whole state is a value ([`LearnerState`]) a checkpoint can hold.
//!
//! # Order of work in a slot (a choice SPEC 10 leaves open, documented here)
//!
//! At the decision of slot k the world first closes slot k-1, which hands the team reward
//! r_{k-1} to [`Policy::reward`]. Then each UUV decides in index order: its observation s_k
//! completes its transition (s_{k-1}, a_{k-1}, r_{k-1}, s_k) into the memory, and it picks a_k
//! with the network as it is. After every node has decided, [`Policy::after_decisions`] runs
//! the slot's gradient steps. So the step learns from every UUV's newest transition, and the
//! actions of slot k come from the network before that step. An episode's last transitions are
//! terminal (no bootstrap), timeouts included.
//!
//! # Randomness
//!
//! Exploration draws from the episode's `policy` stream (the `decide` argument); minibatch
//! sampling from the `replay-memory` stream of scope (seed, episode), made afresh every
//! episode; the initial weights from `net-init` of the run scope. No stream outlives an
//! episode, so a checkpoint between episodes needs no generator state.

use serde::{Deserialize, Serialize};
use thiserror::Error;

use super::nn::{Adam, Backprop, Grads, Loss, Mlp, Trace, loss_and_grad_into, update_target};
use crate::config::{Config, DqnCfg, LossKind, ObservationKind};
use crate::core::policy::{Observation, Policy};
use crate::core::rng::{RUN_SCOPE, Stream};
use crate::core::vehicle::{Command, VehicleParams};

mod episode;
mod learner;
mod memory;
mod mixer;
mod model;
mod qmix;
mod scratch;
mod shield;

pub use episode::*;
pub use learner::*;
pub use memory::*;
pub use mixer::*;
pub use model::*;
pub use qmix::*;
use scratch::Scratch;
pub use shield::Shield;

/// Number of actions: {-a_max, 0, +a_max} x {-1, -1/2, 0, 1/2, 1} x the turn range.
pub const NUM_ACTIONS: usize = 15;

/// The model file's format version (inside the file). Version 2: weights input-major (see
/// [`super::nn::Dense`]) and the fma arithmetic of [`super::nn`]; a version-1 file (weights
/// output-major) is read by transposing them ([`Model::from_bytes`]).
pub const MODEL_FORMAT_VERSION: u32 = 2;

/// The magic string at the start of a model file's map.
pub const MODEL_MAGIC: &str = "uwhunt-model";

/// The command of action `a` (acceleration index a / 5, turn index a % 5).
pub fn action_command(a: usize, p: &VehicleParams) -> Command {
    const TURN: [f64; 5] = [-1.0, -0.5, 0.0, 0.5, 1.0];
    let accel = [-p.max_accel_mps2, 0.0, p.max_accel_mps2][a / 5];
    Command {
        accel_mps2: accel,
        dpsi_rad: TURN[a % 5] * p.turn_range_rad,
    }
}

/// Length of a UUV's observation: own velocity (2) and heading (2), then per other node
/// (the other UUVs in index order, then the target) the relative position (2) and velocity
/// (2), and in the delay-aware variant the belief's age (1) and dead-reckoned position (2).
pub fn observation_len(kind: ObservationKind, num_uuvs: usize) -> usize {
    let per = match kind {
        ObservationKind::DelayAware => 7,
        ObservationKind::Baseline => 4,
    };
    4 + per * num_uuvs
}

/// Length of the hunters' network input: the observation, then with `dqn.agent_id` a one-hot
/// of the UUV's index (M values). A learning target's input is the observation alone.
pub fn input_len(kind: ObservationKind, num_uuvs: usize, agent_id: bool) -> usize {
    observation_len(kind, num_uuvs) + if agent_id { num_uuvs } else { 0 }
}

/// Scales of the observation: positions by R1 (the other UUVs' in a UUV's observation by
/// `uuv_position_scale_m` when it is above 0), velocities by V1, ages by `age_scale_s`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ObsScale {
    pub kind: ObservationKind,
    pub sensing_radius_m: f64,
    pub max_speed_mps: f64,
    pub age_scale_s: f64,
    pub uuv_position_scale_m: f64,
    /// `dqn.agent_id`: a UUV's observation ends with a one-hot of its index.
    pub agent_id: bool,
}

impl ObsScale {
    pub fn new(cfg: &Config) -> ObsScale {
        ObsScale {
            kind: cfg.dqn.observation,
            sensing_radius_m: cfg.scenario.sensing_radius_m,
            max_speed_mps: cfg.uuv.max_speed_kn * crate::config::KNOT_MPS,
            age_scale_s: cfg.dqn.age_scale_s,
            uuv_position_scale_m: cfg.dqn.uuv_position_scale_m,
            agent_id: cfg.dqn.agent_id,
        }
    }
}

/// Writes node `obs.node`'s observation into `out` (cleared first): a UUV's (the other UUVs in
/// index order, then the target) or, for a learning target (`policy.target = "dqn"`), the
/// target's own (every UUV in index order). Both have [`observation_len`] values, since each
/// node sees M others.
///
/// Departure from SPEC 10's wording, documented: relative positions and velocities are
/// expressed in the UUV's own frame (rotated by -psi), not the Earth frame. The actions are
/// turns relative to the heading, so the egocentric frame lets one network generalise over
/// every bearing; the heading itself (sin, cos) is still observed as SPEC 10 lists it.
pub fn observe(obs: &Observation, sc: &ObsScale, out: &mut Vec<f32>) {
    out.clear();
    let own = obs.views[obs.node];
    let (s, c) = libm::sincos(own.psi_rad);
    let rot = |dx: f64, dy: f64| (c * dx + s * dy, -s * dx + c * dy);
    let inv_r = 1.0 / sc.sensing_radius_m;
    let inv_near = if sc.uuv_position_scale_m > 0.0 && obs.node < obs.num_uuvs {
        1.0 / sc.uuv_position_scale_m
    } else {
        inv_r
    };
    let inv_v = 1.0 / sc.max_speed_mps;
    let (vx, vy) = rot(own.vx_mps, own.vy_mps);
    out.extend_from_slice(&[(vx * inv_v) as f32, (vy * inv_v) as f32, s as f32, c as f32]);
    for j in (0..=obs.num_uuvs).filter(|&j| j != obs.node) {
        let b = obs.views[j];
        let inv_r = if j < obs.num_uuvs { inv_near } else { inv_r };
        let (px, py) = rot(b.x_m - own.x_m, b.y_m - own.y_m);
        let (wx, wy) = rot(b.vx_mps - own.vx_mps, b.vy_mps - own.vy_mps);
        out.extend_from_slice(&[
            (px * inv_r) as f32,
            (py * inv_r) as f32,
            (wx * inv_v) as f32,
            (wy * inv_v) as f32,
        ]);
        if sc.kind == ObservationKind::DelayAware {
            let age_s = b.age_ns as f64 / 1e9;
            let (dx, dy) = rot(
                b.x_m + b.vx_mps * age_s - own.x_m,
                b.y_m + b.vy_mps * age_s - own.y_m,
            );
            out.extend_from_slice(&[
                (age_s / sc.age_scale_s) as f32,
                (dx * inv_r) as f32,
                (dy * inv_r) as f32,
            ]);
        }
    }
    if sc.agent_id && obs.node < obs.num_uuvs {
        out.extend((0..obs.num_uuvs).map(|i| if i == obs.node { 1.0 } else { 0.0 }));
    }
}

/// Index of the largest value; the first one on ties (a fixed rule, so greedy choices are
/// reproducible).
pub fn argmax(q: &[f32]) -> usize {
    let mut best = 0;
    for (i, &v) in q.iter().enumerate() {
        if v > q[best] {
            best = i;
        }
    }
    best
}

/// The layer sizes of the hunters' Q-network for a config.
pub fn layer_sizes(cfg: &Config) -> Vec<usize> {
    layer_sizes_for(cfg, Role::Hunters)
}

/// The layer sizes of `role`'s Q-network ([`Role::input_len`] inputs).
pub fn layer_sizes_for(cfg: &Config, role: Role) -> Vec<usize> {
    let mut sizes = vec![role.input_len(cfg)];
    sizes.extend(cfg.dqn.hidden.iter().map(|&h| h as usize));
    sizes.push(NUM_ACTIONS);
    sizes
}

/// Who a learner drives: the hunters (the shared network of every UUV, learning the hunters'
/// reward) or a learning target (`policy.target = "dqn"`: its own network, learning the
/// negative of the hunters' reward, so the game is zero-sum). Each role has its own
/// initial-weight and minibatch streams (`net-init` / `target-net-init`, `replay-memory` /
/// `target-replay-memory`), so the hunters' initial network and minibatch draws do not depend on
/// the target. Exploration draws come from the episode's `policy` stream in node order, as for
/// every policy: a learning target draws from it (the scripted `flee` does not), so it shifts
/// the hunters' later exploration draws, and a run with a learning target is not paired
/// draw for draw with one against `flee`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Role {
    Hunters,
    Target,
}

impl Role {
    /// The transitions stored together per slot for value decomposition: the UUVs' number
    /// under `dqn.mixer = "vdn"` or `"qmix"` for the hunters, 0 otherwise (a learning target
    /// learns alone).
    pub fn team_group(self, cfg: &Config) -> usize {
        match (self, cfg.dqn.mixer) {
            (Role::Hunters, crate::config::Mixer::Vdn | crate::config::Mixer::Qmix) => {
                cfg.scenario.num_uuvs as usize
            }
            _ => 0,
        }
    }

    /// The length of this role's network input ([`input_len`] for the hunters, the
    /// observation alone for a learning target).
    pub fn input_len(self, cfg: &Config) -> usize {
        let m = cfg.scenario.num_uuvs as usize;
        match self {
            Role::Hunters => input_len(cfg.dqn.observation, m, cfg.dqn.agent_id),
            Role::Target => observation_len(cfg.dqn.observation, m),
        }
    }

    /// Whether this role's learner mixes with QMIX (the hunters under `dqn.mixer = "qmix"`).
    pub fn qmix(self, cfg: &Config) -> bool {
        self == Role::Hunters && cfg.dqn.mixer == crate::config::Mixer::Qmix
    }

    fn stream(self, name: &'static str) -> String {
        match self {
            Role::Hunters => name.to_string(),
            Role::Target => format!("target-{name}"),
        }
    }

    /// The sign of the hunters' reward in this role's reward.
    fn reward_sign(self) -> f64 {
        match self {
            Role::Hunters => 1.0,
            Role::Target => -1.0,
        }
    }
}

/// A fresh network: weights uniform in ±1/sqrt(fan_in) (PyTorch's default for linear layers)
/// from the run's `net-init` stream, biases zero.
pub fn initial_network(cfg: &Config) -> Mlp<f32> {
    initial_network_for(cfg, Role::Hunters)
}

/// A fresh network of `role` (the target's from the `target-net-init` stream).
pub fn initial_network_for(cfg: &Config, role: Role) -> Mlp<f32> {
    let mut rng = Stream::new(cfg.run.seed, RUN_SCOPE, &role.stream("net-init"));
    Mlp::new(&layer_sizes_for(cfg, role), |fan_in| {
        let bound = 1.0 / libm::sqrt(fan_in as f64);
        rng.uniform(-bound, bound) as f32
    })
}

/// The greedy probability of training episode `episode`: `greedy_probability` when the schedule
/// is off (`greedy_ramp_episodes = 0`, the paper's), else linear from `greedy_start` at episode 0
/// to `greedy_probability` at episode `greedy_ramp_episodes` and constant after.
pub fn greedy_probability_at(d: &DqnCfg, episode: u32) -> f64 {
    if d.greedy_ramp_episodes == 0 || episode >= d.greedy_ramp_episodes {
        return d.greedy_probability;
    }
    let f = f64::from(episode) / f64::from(d.greedy_ramp_episodes);
    d.greedy_start + (d.greedy_probability - d.greedy_start) * f
}

/// The bootstrap value of one next state: the target network's max over actions (DQN, the
/// paper's), or with Double DQN the target network's value of the online network's greedy
/// action (the first on ties, as [`argmax`]).
pub fn bootstrap_value(target_q: &[f32], online_q: Option<&[f32]>) -> f32 {
    match online_q {
        None => target_q[argmax(target_q)],
        Some(q) => target_q[argmax(q)],
    }
}

/// Scales `g` so its global L2 norm is at most `max_norm` (0: no clipping) and returns the norm
/// before scaling. The squares are summed in f64 in a fixed order (layer by layer, weights
/// then biases, in index order), so the result is the same on every instruction set.
pub fn clip_global_norm(g: &mut Grads<f32>, max_norm: f64) -> f64 {
    clip_global_norm_all(&mut [g], max_norm)
}

/// [`clip_global_norm`] over several networks' gradients together (the agents' and QMIX's
/// mixer, as PyMARL clips): one norm. The first network's squares are summed as
/// [`clip_global_norm`] sums them; every later network's, vector by vector (layer by layer,
/// weights then biases), each vector in eight partial sums (element j into sum j mod 8,
/// combined as ((s0 + s1) + (s2 + s3)) + ((s4 + s5) + (s6 + s7))) added to the running sum: a
/// fixed layout, the same bits everywhere, and the plain DQN's sum unchanged.
pub fn clip_global_norm_all(gs: &mut [&mut Grads<f32>], max_norm: f64) -> f64 {
    let mut sum = 0.0f64;
    for (n, g) in gs.iter().enumerate() {
        for v in g.w.iter().chain(g.b.iter()) {
            if n == 0 {
                for &x in v {
                    sum += f64::from(x) * f64::from(x);
                }
            } else {
                sum += squares_in_eight(v);
            }
        }
    }
    let norm = sum.sqrt();
    if max_norm > 0.0 && norm > max_norm {
        let scale = (max_norm / norm) as f32;
        for g in gs.iter_mut() {
            for v in g.w.iter_mut().chain(g.b.iter_mut()) {
                for x in v.iter_mut() {
                    *x *= scale;
                }
            }
        }
    }
    norm
}

/// The sum of squares of `v` in f64, in eight partial sums (see [`clip_global_norm_all`]).
fn squares_in_eight(v: &[f32]) -> f64 {
    let mut s = [0.0f64; 8];
    let chunks = v.chunks_exact(8);
    let rest = chunks.remainder();
    for c in chunks {
        for j in 0..8 {
            s[j] += f64::from(c[j]) * f64::from(c[j]);
        }
    }
    for (j, &x) in rest.iter().enumerate() {
        s[j] += f64::from(x) * f64::from(x);
    }
    ((s[0] + s[1]) + (s[2] + s[3])) + ((s[4] + s[5]) + (s[6] + s[7]))
}

/// The evaluation-time hunters' policy: greedy (epsilon 0) on a trained model. It observes
/// as the model was trained (its observation kind and age scale) under the run's R1 and V1.
#[derive(Debug, Clone)]
pub struct DqnPolicy {
    net: std::sync::Arc<Mlp<f32>>,
    scale: ObsScale,
    /// The model's shield (the hunters' only).
    shield: Option<Shield>,
    scratch: Vec<f32>,
    trace: Trace<f32>,
}

impl DqnPolicy {
    /// The hunters of a model.
    pub fn new(cfg: &Config, model: &std::sync::Arc<Model>) -> DqnPolicy {
        DqnPolicy {
            shield: model.shield,
            ..DqnPolicy::with_net(cfg, model, &model.net)
        }
    }

    /// The learning target of a model, if it has one.
    pub fn target(cfg: &Config, model: &std::sync::Arc<Model>) -> Option<DqnPolicy> {
        model
            .target_net
            .as_ref()
            .map(|net| DqnPolicy::with_net(cfg, model, net))
    }

    /// The greedy hunters of a network trained under `cfg` itself (model selection's
    /// validation episodes, before any model file exists).
    pub fn of_network(cfg: &Config, net: &Mlp<f32>) -> DqnPolicy {
        DqnPolicy {
            net: std::sync::Arc::new(net.clone()),
            scale: ObsScale::new(cfg),
            shield: Shield::of(cfg),
            scratch: Vec::new(),
            trace: Trace::default(),
        }
    }

    fn with_net(cfg: &Config, model: &Model, net: &Mlp<f32>) -> DqnPolicy {
        DqnPolicy {
            net: std::sync::Arc::new(net.clone()),
            scale: ObsScale {
                kind: model.observation,
                age_scale_s: model.age_scale_s,
                uuv_position_scale_m: model.uuv_position_scale_m,
                agent_id: model.agent_id,
                ..ObsScale::new(cfg)
            },
            shield: None,
            scratch: Vec::new(),
            trace: Trace::default(),
        }
    }
}

impl Policy for DqnPolicy {
    fn decide(&mut self, obs: &Observation, p: &VehicleParams, _rng: &mut Stream) -> Command {
        observe(obs, &self.scale, &mut self.scratch);
        self.net.forward_into(&self.scratch, 1, &mut self.trace);
        let mut a = argmax(&self.trace.output);
        if let Some(sh) = self.shield
            && let Some(clear) = sh.unsafe_clearances(obs, p, a)
        {
            a = sh.replace(&clear, &self.trace.output);
        }
        action_command(a, p)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_greedy_schedule_ramps_and_the_papers_is_constant() {
        let paper = Config::from_toml_with_overrides("", &["dqn.preset=paper".into()]);
        let mut d = paper.expect("valid").dqn;
        for e in [0, 1, 100, 4999] {
            assert_eq!(greedy_probability_at(&d, e), 0.9);
        }
        d.greedy_start = 0.1;
        d.greedy_ramp_episodes = 100;
        assert_eq!(greedy_probability_at(&d, 0), 0.1);
        assert!((greedy_probability_at(&d, 50) - 0.5).abs() < 1e-12);
        assert_eq!(greedy_probability_at(&d, 100), 0.9);
        assert_eq!(greedy_probability_at(&d, 1000), 0.9);
    }

    #[test]
    fn double_dqn_values_the_online_networks_action() {
        // The target network's best action is 1; the online network prefers action 0.
        let target = [0.5f32, 2.0, -1.0];
        let online = [3.0f32, 1.0, 0.0];
        assert_eq!(bootstrap_value(&target, None), 2.0);
        assert_eq!(bootstrap_value(&target, Some(&online)), 0.5);
        // Ties go to the first action on both.
        assert_eq!(bootstrap_value(&[1.0, 1.0], Some(&[0.0, 0.0])), 1.0);
    }

    #[test]
    fn gradient_clipping_bounds_the_global_norm() {
        let mut g = Grads {
            w: vec![vec![3.0f32, 0.0], vec![0.0]],
            b: vec![vec![4.0f32], vec![0.0]],
        };
        let before = g.clone();
        assert_eq!(clip_global_norm(&mut g, 0.0), 5.0);
        assert_eq!(g, before, "0: no clipping");
        assert_eq!(clip_global_norm(&mut g, 10.0), 5.0);
        assert_eq!(g, before, "under the bound: unchanged");
        assert_eq!(clip_global_norm(&mut g, 1.0), 5.0);
        assert_eq!(g.w[0][0], 0.6);
        assert_eq!(g.b[0][0], 0.8);
    }

    #[test]
    fn n_step_returns_sum_the_discounted_rewards() {
        let gamma = 0.5;
        let mut q = NStepQueue::default();
        let rewards = [1.0, 2.0, 4.0, 8.0];
        let mut out = Vec::new();
        for (k, r) in rewards.iter().enumerate() {
            if let Some(t) = q.pop_ready(3, gamma) {
                out.push(t);
            }
            q.push(vec![k as f32], k);
            q.reward(*r);
        }
        // Decision 0's 3-step return is ready at decision 3: 1 + 0.5 * 2 + 0.25 * 4.
        assert_eq!(out, vec![(vec![0.0], 0, 3.0)]);
        // The episode ends: decisions 1..=3 get their truncated returns, oldest first.
        let rest = q.flush(gamma);
        assert_eq!(
            rest,
            vec![
                (vec![1.0], 1, 2.0 + 0.5 * 4.0 + 0.25 * 8.0),
                (vec![2.0], 2, 4.0 + 0.5 * 8.0),
                (vec![3.0], 3, 8.0),
            ]
        );
        assert!(q.is_empty());
        // One step: a decision's own reward, exactly (-0.0 included).
        assert!(q.pop_ready(1, gamma).is_none(), "nothing queued");
        let mut one = NStepQueue::default();
        one.push(vec![0.0], 0);
        one.reward(-0.0);
        let (_, _, r) = one.pop_ready(1, gamma).expect("ready");
        assert!(r == 0.0 && r.is_sign_negative());
    }

    #[test]
    fn actions_cover_the_grid() {
        let p = VehicleParams::from(&crate::config::VehicleCfg::uuv_default());
        let cmds: Vec<Command> = (0..NUM_ACTIONS).map(|a| action_command(a, &p)).collect();
        assert_eq!(cmds[0].accel_mps2, -p.max_accel_mps2);
        assert_eq!(cmds[0].dpsi_rad, -p.turn_range_rad);
        assert_eq!(cmds[7].accel_mps2, 0.0);
        assert_eq!(cmds[7].dpsi_rad, 0.0);
        assert_eq!(cmds[14].accel_mps2, p.max_accel_mps2);
        assert_eq!(cmds[14].dpsi_rad, p.turn_range_rad);
        for i in 0..NUM_ACTIONS {
            for j in i + 1..NUM_ACTIONS {
                assert_ne!(cmds[i], cmds[j], "actions {i} and {j}");
            }
        }
    }

    #[test]
    fn ring_buffer_overwrites_the_oldest() {
        let mut m = ReplayMemory::new(3, 2);
        for k in 0..5 {
            let s = [k as f32, 0.0];
            m.push(&s, k, k as f32, if k == 4 { None } else { Some(&s) });
        }
        assert_eq!(m.len, 3);
        assert_eq!(m.head, 2);
        // Slots hold transitions 3, 4, 2.
        assert_eq!(m.rewards, vec![3.0, 4.0, 2.0]);
        assert_eq!(m.terminal, vec![false, true, false]);
        assert_eq!(&m.next_states[2..4], &[0.0, 0.0]);
    }

    #[test]
    fn model_file_round_trips_and_refuses_tampering() {
        let cfg = Config::default();
        let m = Model::from_training(&cfg, &initial_network(&cfg), 0);
        let bytes = m.to_bytes();
        assert_eq!(Model::from_bytes(&bytes).expect("round trip"), m);
        // Flip a byte inside the weights (the end of the file is the last layer's biases).
        let mut bad = bytes.clone();
        let k = bad.len() - 3;
        bad[k] ^= 0x40;
        assert!(Model::from_bytes(&bad).is_err());
        assert!(matches!(
            Model::from_bytes(b"\x81\xa1x\x01"),
            Err(ModelError::Foreign(_))
        ));
        let mut cfg4 = cfg.clone();
        cfg4.scenario.num_uuvs = 4;
        assert!(m.check_compatible(&cfg4).is_err());
    }

    #[test]
    fn observation_lengths() {
        assert_eq!(observation_len(ObservationKind::Baseline, 3), 16);
        assert_eq!(observation_len(ObservationKind::DelayAware, 3), 25);
    }

    /// Observation scaling divides only the other UUVs' positions in a UUV's observation; a
    /// target's observation (every UUV, in index order) keeps R1 and has the same length.
    #[test]
    fn observation_scaling_and_the_targets_observation() {
        use crate::core::policy::NodeView;
        use crate::core::vehicle::VehicleState;
        let view = |x: f64, y: f64| NodeView {
            x_m: x,
            y_m: y,
            vx_mps: 0.5,
            age_ns: 2_000_000_000,
            ..Default::default()
        };
        // Heading 0: the egocentric frame is the Earth frame.
        let views = [
            view(0.0, 0.0),
            view(8.0, 0.0),
            view(0.0, -16.0),
            view(40.0, 0.0),
        ];
        let own = VehicleState::default();
        let obs = |node| Observation {
            node,
            num_uuvs: 3,
            own: &own,
            views: &views,
        };
        let mut sc = ObsScale::new(&Config::default());
        sc.uuv_position_scale_m = 0.0;
        sc.agent_id = false;
        let (mut plain, mut scaled) = (Vec::new(), Vec::new());
        observe(&obs(0), &sc, &mut plain);
        let mut sc20 = sc;
        sc20.uuv_position_scale_m = 20.0;
        observe(&obs(0), &sc20, &mut scaled);
        assert_eq!(plain.len(), 25);
        // Block of UUV 1: x 8 m over 80 m, then over 20 m; its dead-reckoned x (8 + 0.5 x 2).
        assert_eq!((plain[4], scaled[4]), (0.1, 0.4));
        assert_eq!((plain[9], scaled[9]), (9.0 / 80.0, 9.0 / 20.0));
        let r1 = |x_m: f64| (x_m * (1.0 / 80.0)) as f32;
        // Block of UUV 2 (from index 11): y -16 m.
        assert_eq!((plain[11], scaled[11]), (0.0, 0.0));
        assert_eq!((plain[12], scaled[12]), (r1(-16.0), -0.8));
        // The target's block keeps R1; velocities and ages are not scaled.
        assert_eq!(plain[18..], scaled[18..]);
        assert_eq!(plain[18], 0.5);
        assert_eq!(
            (plain[6], scaled[6], plain[8], scaled[8]),
            (0.0, 0.0, 0.2, 0.2)
        );
        // The target sees the three UUVs in order, at R1 whatever the UUV scale.
        let (mut t0, mut t20) = (Vec::new(), Vec::new());
        observe(&obs(3), &sc, &mut t0);
        observe(&obs(3), &sc20, &mut t20);
        assert_eq!(t0, t20);
        assert_eq!(t0.len(), 25);
        assert_eq!((t0[4], t0[11], t0[18]), (r1(-40.0), r1(-32.0), r1(-40.0)));
        assert_eq!((t0[5], t0[12], t0[19]), (0.0, 0.0, r1(-16.0)));
        // dqn.agent_id: each UUV's observation ends with the one-hot of its index, after the
        // same 25 values; the target's has none.
        let mut sc_id = sc;
        sc_id.agent_id = true;
        for node in 0..3 {
            let (mut without, mut with) = (Vec::new(), Vec::new());
            observe(&obs(node), &sc, &mut without);
            observe(&obs(node), &sc_id, &mut with);
            assert_eq!(with.len(), input_len(ObservationKind::DelayAware, 3, true));
            assert_eq!(with[..25], without[..]);
            let hot: Vec<f32> = (0..3).map(|i| if i == node { 1.0 } else { 0.0 }).collect();
            assert_eq!(with[25..], hot[..]);
        }
        let mut t_id = Vec::new();
        observe(&obs(3), &sc_id, &mut t_id);
        assert_eq!(t_id, t0);
    }
}
