//! QMIX (Rashid et al., "QMIX: Monotonic Value Function Factorisation for Deep Multi-Agent
//! Reinforcement Learning", ICML 2018; `dqn.mixer = "qmix"`, issue 26): the team's Q is a
//! monotonic function of the agents' Q, mixed by a network whose weights hypernetworks make
//! from the team's state.
//!
//! # What the mixer sees
//!
//! The "state" the hypernetworks read is the M UUVs' observations concatenated in node order
//! (M × the observation length): what the team could know, each UUV's own beliefs (with their
//! ages under the delay-aware observation), never the true state the simulator holds. With
//! acoustic delay the paper's hunters never see the true state, so neither does their mixer.
//!
//! # The network (PyMARL's QMIX with one-layer hypernetworks)
//!
//! With s the state, q the agents' Q of their actions (length M) and E = `dqn.mixing_embed`:
//! - `W1 = |A_1 s + c_1|` (M × E), `b1 = A_2 s + c_2` (E), `w2 = |A_3 s + c_3|` (E),
//!   `V = v · relu(A_4 s + c_4) + v_0` (the state's value, E hidden units);
//! - `Q_tot = sum_e w2[e] elu(b1[e] + sum_i q[i] W1[i][e]) + V`, elu(z) = z for z > 0, else
//!   `expm1(z)` (libm).
//!
//! The absolute values make every mixing weight non-negative, so Q_tot is non-decreasing in
//! every agent's Q: each UUV's greedy action is the team's (the monotonicity QMIX is built on),
//! and execution stays decentralised, each UUV acting on its own network's argmax.
//!
//! The four linear maps are one dense layer `S -> (M + 3) E` (its columns W1's M × E, then b1,
//! w2 and V's hidden units), run by the network's GEMM kernels (the same bits on every
//! instruction set); `v`, `v_0` is a second layer `E -> 1`. Both sit in one [`Mlp`] (its
//! layers are not chained), so Adam and the target copies treat the mixer like a network.
//! Everything per group after the GEMM is plain f32 arithmetic in a fixed order (no fused
//! multiply-add), sums over e and i ascending.

use super::super::nn::kernels::{Epilogue, Gemm, Init};
use super::super::nn::{Adam, Backprop, Grads, Loss, Mlp, Real, loss_and_grad_into};
use super::*;

/// The mixer's learned state: its parameters, their target copy, and their optimiser.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct QmixState {
    pub mixer: Mlp<f32>,
    pub target: Mlp<f32>,
    pub adam: Adam<f32>,
}

impl QmixState {
    /// A fresh mixer for the hunters of `cfg` (weights uniform in ±1/sqrt(fan_in), PyTorch's
    /// linear default, from the run's `mixer-init` stream; biases zero).
    pub fn new(cfg: &Config) -> QmixState {
        let m = cfg.scenario.num_uuvs as usize;
        let d = Role::Hunters.input_len(cfg);
        let e = cfg.dqn.mixing_embed as usize;
        let mut rng = Stream::new(cfg.run.seed, RUN_SCOPE, "mixer-init");
        let mixer = mixer_layers(m * d, m, e, |fan_in| {
            let bound = 1.0 / libm::sqrt(fan_in as f64);
            rng.uniform(-bound, bound) as f32
        });
        QmixState {
            target: mixer.clone(),
            adam: Adam::new(&mixer, cfg.dqn.learning_rate as f32),
            mixer,
        }
    }
}

/// A mixer's two layers for states of length `s`, `m` agents and `e` units: the
/// hypernetworks `s -> (m + 3) e`, then V's output `e -> 1` (not chained), weights from
/// `init(fan_in)` in that order (as [`Mlp::new`]), biases zero.
pub fn mixer_layers<T: Real>(
    s: usize,
    m: usize,
    e: usize,
    mut init: impl FnMut(usize) -> T,
) -> Mlp<T> {
    let mut mixer = Mlp::new(&[s, (m + 3) * e], &mut init);
    let v = Mlp::new(&[e, 1], &mut init);
    mixer.layers.extend(v.layers);
    mixer
}

/// A mixer's shape: M agents, E embedding units.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct MixShape {
    pub agents: usize,
    pub embed: usize,
}

impl MixShape {
    /// The shape of `mixer` (its first layer's width is (M + 3) E, its second layer's input E).
    pub fn of<T>(mixer: &Mlp<T>) -> MixShape {
        let embed = mixer.layers[1].inputs;
        MixShape {
            agents: mixer.layers[0].outputs / embed - 3,
            embed,
        }
    }
    fn width(self) -> usize {
        (self.agents + 3) * self.embed
    }
}

/// A mixing pass over a batch of groups, kept for its backward pass; reused between steps
/// (every value recomputed before it is read).
#[derive(Debug, Clone, Default)]
pub struct MixTrace<T> {
    /// Per group: the hypernetworks' (M + 3) E outputs, before the absolute values.
    h: Vec<T>,
    /// Per group: the E pre-activations z and activations elu(z).
    z: Vec<T>,
    act: Vec<T>,
    /// Per group: Q_tot.
    pub q_tot: Vec<T>,
}

/// The derivative of `|x|`: 1, -1, or 0 at 0 (as PyTorch's).
fn abs_slope<T: Real>(x: T) -> T {
    if x > T::zero() {
        T::one()
    } else if x < T::zero() {
        -T::one()
    } else {
        T::zero()
    }
}

fn relu<T: Real>(x: T) -> T {
    if x > T::zero() { x } else { T::zero() }
}

/// Q_tot of `groups` groups: `states` (groups × S, row-major), `q` (groups × M, each group's
/// agents in node order). Per group: `z[e] = b1[e]`, plus `q[i] |W1[i][e]|` for i ascending;
/// `Q_tot = sum over e ascending of |w2[e]| elu(z[e])`, then plus V (`v_0`, plus `v[e] relu(.)`
/// for e ascending).
pub fn mix_forward<T: Real>(
    mixer: &Mlp<T>,
    states: &[T],
    q: &[T],
    groups: usize,
    tr: &mut MixTrace<T>,
) {
    let sh = MixShape::of(mixer);
    let (m, e, w) = (sh.agents, sh.embed, sh.width());
    let hyper = &mixer.layers[0];
    let v = &mixer.layers[1];
    assert_eq!(q.len(), groups * m, "M values per group");
    tr.h.resize(groups * w, T::zero());
    T::gemm(
        &Gemm {
            rows: groups,
            cols: w,
            depth: hyper.inputs,
            a: states,
            a_row: hyper.inputs,
            a_depth: 1,
            b: &hyper.w,
            ldb: w,
            init: Init::Bias(&hyper.b),
            epilogue: Epilogue::None,
        },
        &mut tr.h,
    );
    tr.z.resize(groups * e, T::zero());
    tr.act.resize(groups * e, T::zero());
    tr.q_tot.clear();
    for g in 0..groups {
        let h = &tr.h[g * w..(g + 1) * w];
        let z = &mut tr.z[g * e..(g + 1) * e];
        z.copy_from_slice(&h[m * e..(m + 1) * e]);
        for (i, &qi) in q[g * m..(g + 1) * m].iter().enumerate() {
            for (zk, &hk) in z.iter_mut().zip(&h[i * e..(i + 1) * e]) {
                *zk = *zk + qi * hk.abs();
            }
        }
        let act = &mut tr.act[g * e..(g + 1) * e];
        for (a, &zk) in act.iter_mut().zip(z.iter()) {
            *a = if zk > T::zero() { zk } else { zk.expm1() };
        }
        let mut total = T::zero();
        for (&a, &hk) in act.iter().zip(&h[(m + 1) * e..(m + 2) * e]) {
            total = total + hk.abs() * a;
        }
        let mut value = v.b[0];
        for (&vk, &u) in v.w.iter().zip(&h[(m + 2) * e..(m + 3) * e]) {
            value = value + vk * relu(u);
        }
        tr.q_tot.push(total + value);
    }
}

/// The mixer's buffers of a backward pass, reused between steps.
#[derive(Debug, Clone, Default)]
pub struct MixBackprop<T> {
    /// Per group: dL/dh.
    dh: Vec<T>,
    /// One group's dL/dz.
    dz: Vec<T>,
    /// Per group and agent: dL/dq.
    pub q_grad: Vec<T>,
}

/// The backward pass of [`mix_forward`] from `team_grad` (dL/dQ_tot per group): the mixer's
/// gradients into `grads`, and dL/dq of every agent of every group into `bp.q_grad` (each a
/// sum over e ascending). V's gradients sum over the groups in order; the hypernetworks' are
/// the GEMMs of the network's hidden layers (see [`super::super::nn`]).
#[allow(clippy::too_many_arguments)]
pub fn mix_backward<T: Real>(
    mixer: &Mlp<T>,
    states: &[T],
    q: &[T],
    tr: &MixTrace<T>,
    team_grad: &[T],
    grads: &mut Grads<T>,
    bp: &mut MixBackprop<T>,
) {
    let sh = MixShape::of(mixer);
    let (m, e, w) = (sh.agents, sh.embed, sh.width());
    let groups = team_grad.len();
    let v = &mixer.layers[1];
    bp.dh.resize(groups * w, T::zero());
    bp.dz.resize(e, T::zero());
    bp.q_grad.clear();
    bp.q_grad.resize(groups * m, T::zero());
    let (gv_w, gv_b) = (&mut grads.w[1], &mut grads.b[1]);
    gv_w.iter_mut().for_each(|x| *x = T::zero());
    gv_b[0] = T::zero();
    for (g, &gt) in team_grad.iter().enumerate() {
        gv_b[0] = gv_b[0] + gt;
        group_backward(sh, &v.w, &q[g * m..(g + 1) * m], tr, g, gt, gv_w, bp);
    }
    let hyper = &mixer.layers[0];
    T::gemm(
        &Gemm {
            rows: hyper.inputs,
            cols: w,
            depth: groups,
            a: states,
            a_row: 1,
            a_depth: hyper.inputs,
            b: &bp.dh,
            ldb: w,
            init: Init::Zero,
            epilogue: Epilogue::None,
        },
        &mut grads.w[0],
    );
    T::gemm(
        &Gemm {
            rows: 1,
            cols: w,
            depth: groups,
            a: &[T::one()],
            a_row: 0,
            a_depth: 0,
            b: &bp.dh,
            ldb: w,
            init: Init::Zero,
            epilogue: Epilogue::None,
        },
        &mut grads.b[0],
    );
}

/// One group's part of [`mix_backward`]: its dL/dh into `bp.dh`, its agents' dL/dq into
/// `bp.q_grad`, and its terms of V's weight gradient added to `gv_w`.
#[allow(clippy::too_many_arguments)]
fn group_backward<T: Real>(
    sh: MixShape,
    vw: &[T],
    q: &[T],
    tr: &MixTrace<T>,
    g: usize,
    gt: T,
    gv_w: &mut [T],
    bp: &mut MixBackprop<T>,
) {
    let (m, e, w) = (sh.agents, sh.embed, sh.width());
    // The group's slices, each of e values (W1's m rows of them first).
    let h = &tr.h[g * w..(g + 1) * w];
    let (h_w1, h) = h.split_at(m * e);
    let (_b1, h) = h.split_at(e);
    let (h_w2, h_v) = h.split_at(e);
    let dh = &mut bp.dh[g * w..(g + 1) * w];
    let (dh_w1, dh) = dh.split_at_mut(m * e);
    let (dh_b1, dh) = dh.split_at_mut(e);
    let (dh_w2, dh_v) = dh.split_at_mut(e);
    let (z, act) = (&tr.z[g * e..(g + 1) * e], &tr.act[g * e..(g + 1) * e]);
    let (dz, vw, gv_w) = (&mut bp.dz[..e], &vw[..e], &mut gv_w[..e]);
    for k in 0..e {
        dh_w2[k] = gt * act[k] * abs_slope(h_w2[k]);
        // d elu / dz: 1 above 0, exp(z) = elu(z) + 1 below.
        let slope = if z[k] > T::zero() {
            T::one()
        } else {
            act[k] + T::one()
        };
        dz[k] = gt * h_w2[k].abs() * slope;
        dh_b1[k] = dz[k];
        gv_w[k] = gv_w[k] + gt * relu(h_v[k]);
        dh_v[k] = if h_v[k] > T::zero() {
            gt * vw[k]
        } else {
            T::zero()
        };
    }
    let q_grad = &mut bp.q_grad[g * m..(g + 1) * m];
    for (i, (hi, dhi)) in h_w1
        .chunks_exact(e)
        .zip(dh_w1.chunks_exact_mut(e))
        .enumerate()
    {
        for ((d, &hk), &dzk) in dhi.iter_mut().zip(hi).zip(dz.iter()) {
            *d = dzk * q[i] * abs_slope(hk);
        }
        let mut dq = T::zero();
        for (&hk, &dzk) in hi.iter().zip(dz.iter()) {
            dq = dq + dzk * hk.abs();
        }
        q_grad[i] = dq;
    }
}

/// The learner's QMIX buffers, reused between steps.
#[derive(Debug, Clone)]
pub struct QmixScratch {
    /// The batch's selected Q (groups × M), its next states (groups × S) and their agents'
    /// bootstrap values (groups × M).
    pub q: Vec<f32>,
    pub next_states: Vec<f32>,
    pub next_values: Vec<f32>,
    pub online: MixTrace<f32>,
    pub target: MixTrace<f32>,
    pub team_grad: Vec<f32>,
    pub zeros: Vec<usize>,
    pub bp: MixBackprop<f32>,
    pub grads: Grads<f32>,
}

impl QmixScratch {
    pub fn new(mixer: &Mlp<f32>) -> QmixScratch {
        QmixScratch {
            q: Vec::new(),
            next_states: Vec::new(),
            next_values: Vec::new(),
            online: MixTrace::default(),
            target: MixTrace::default(),
            team_grad: Vec::new(),
            zeros: Vec::new(),
            bp: MixBackprop::default(),
            grads: Backprop::new(mixer).grads,
        }
    }
}

/// The QMIX loss of a batch of groups (`output`: the agents' Q-values per row, `selected`:
/// each row's action, `states`: the groups' states, `target`: one y per group), the mixer's
/// gradients in `w.grads` and each row's gradient at its selected output in `w.bp.q_grad`.
/// Returns the mean loss over groups ([`loss_and_grad_into`]'s conventions).
#[allow(clippy::too_many_arguments)]
pub fn qmix_loss_and_grad_into(
    loss: Loss,
    mixer: &Mlp<f32>,
    output: &[f32],
    outputs: usize,
    selected: &[usize],
    states: &[f32],
    target: &[f32],
    w: &mut QmixScratch,
) -> f32 {
    let groups = target.len();
    w.q.clear();
    w.q.extend(
        selected
            .iter()
            .enumerate()
            .map(|(r, &a)| output[r * outputs + a]),
    );
    mix_forward(mixer, states, &w.q, groups, &mut w.online);
    w.zeros.clear();
    w.zeros.resize(groups, 0);
    let l = loss_and_grad_into(loss, &w.online.q_tot, 1, &w.zeros, target, &mut w.team_grad);
    mix_backward(
        mixer,
        states,
        &w.q,
        &w.online,
        &w.team_grad,
        &mut w.grads,
        &mut w.bp,
    );
    l
}

/// QMIX's regression targets, one per group of `m` rows (`idx`: the rows' memory slots, their
/// agents' bootstrap values in `w.next_values`): y = r + discount Q_tot' with the target mixer
/// on the group's next states, or r at an episode's end. Appended to `out`.
pub fn qmix_targets(
    memory: &ReplayMemory,
    target_mixer: &Mlp<f32>,
    m: usize,
    discount: f32,
    idx: &[usize],
    w: &mut QmixScratch,
    out: &mut Vec<f32>,
) {
    let d = memory.obs_len;
    let groups = idx.len() / m;
    w.next_states.clear();
    for &i in idx {
        w.next_states
            .extend_from_slice(&memory.next_states[i * d..(i + 1) * d]);
    }
    mix_forward(
        target_mixer,
        &w.next_states,
        &w.next_values,
        groups,
        &mut w.target,
    );
    for g in 0..groups {
        let i = idx[g * m];
        let r = memory.rewards[i];
        out.push(if memory.terminal[i] {
            r
        } else {
            r + discount * w.target.q_tot[g]
        });
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::learn::nn::tests::worst_fd_error;

    fn random_mixer(rng: &mut Stream, s: usize, m: usize, e: usize) -> Mlp<f64> {
        let mut mixer = mixer_layers(s, m, e, |_| rng.uniform(-1.0, 1.0));
        for l in &mut mixer.layers {
            l.b.iter_mut().for_each(|b| *b = rng.uniform(-1.0, 1.0));
        }
        mixer
    }

    /// For random mixers and states, every mixing weight is non-negative: raising any one
    /// agent's Q never lowers Q_tot, and dQ_tot/dq_i (the backward pass at dL/dQ_tot = 1) is
    /// non-negative for every agent. A mixer without the absolute values would fail (its hypernetworks'
    /// raw outputs are of both signs here, checked).
    #[test]
    fn qmix_mixing_weights_are_non_negative_for_any_input() {
        let mut rng = Stream::new(7, 0, "qmix-test");
        let (s, m, e, groups) = (6, 3, 4, 64);
        let mut negative_raw = 0;
        for _ in 0..20 {
            let mixer = random_mixer(&mut rng, s, m, e);
            let states: Vec<f64> = (0..groups * s).map(|_| rng.uniform(-3.0, 3.0)).collect();
            let q: Vec<f64> = (0..groups * m).map(|_| rng.uniform(-5.0, 5.0)).collect();
            let mut tr = MixTrace::default();
            mix_forward(&mixer, &states, &q, groups, &mut tr);
            negative_raw += tr.h.iter().filter(|&&h| h < 0.0).count();
            let mut grads = Backprop::new(&mixer).grads;
            let mut bp = MixBackprop::default();
            let ones = vec![1.0; groups];
            mix_backward(&mixer, &states, &q, &tr, &ones, &mut grads, &mut bp);
            assert!(bp.q_grad.iter().all(|&g| g >= 0.0), "{:?}", bp.q_grad);
            for i in 0..groups * m {
                let mut up = q.clone();
                up[i] += 0.5;
                let mut t2 = MixTrace::default();
                mix_forward(&mixer, &states, &up, groups, &mut t2);
                assert!(t2.q_tot[i / m] >= tr.q_tot[i / m], "agent {i} lowers Q_tot");
            }
        }
        assert!(negative_raw > 1000, "the raw weights take both signs");
    }

    /// The mixer's gradients (every hypernetwork weight and bias, and V's) and the gradients
    /// into the agents' Q match central finite differences of the team loss, MSE and Huber.
    #[test]
    fn qmix_gradients_match_finite_differences() {
        for (loss, seed) in [(Loss::Mse, 1), (Loss::Huber, 2)] {
            let mut rng = Stream::new(seed, 0, "qmix-fd");
            let (s, m, e, groups) = (5, 3, 4, 6);
            let mut mixer = random_mixer(&mut rng, s, m, e);
            let states: Vec<f64> = (0..groups * s).map(|_| rng.uniform(-1.0, 1.0)).collect();
            let q: Vec<f64> = (0..groups * m).map(|_| rng.uniform(-2.0, 2.0)).collect();
            let target: Vec<f64> = (0..groups).map(|_| rng.uniform(-3.0, 3.0)).collect();
            let team_loss = |mixer: &Mlp<f64>, q: &[f64]| {
                let mut tr = MixTrace::default();
                mix_forward(mixer, &states, q, groups, &mut tr);
                let mut g = Vec::new();
                let zeros = vec![0; groups];
                (
                    loss_and_grad_into(loss, &tr.q_tot, 1, &zeros, &target, &mut g),
                    tr,
                    g,
                )
            };
            let (_, tr, team_grad) = team_loss(&mixer, &q);
            let mut grads = Backprop::new(&mixer).grads;
            let mut bp = MixBackprop::default();
            mix_backward(&mixer, &states, &q, &tr, &team_grad, &mut grads, &mut bp);
            let worst = worst_fd_error(&mut mixer, &grads, |n| team_loss(n, &q).0);
            assert!(
                worst < 1e-5,
                "{loss:?}: mixer, worst relative error {worst:e}"
            );
            let h = 1e-6;
            for i in 0..q.len() {
                let (mut up, mut down) = (q.clone(), q.clone());
                up[i] += h;
                down[i] -= h;
                let fd = (team_loss(&mixer, &up).0 - team_loss(&mixer, &down).0) / (2.0 * h);
                let err = (fd - bp.q_grad[i]).abs() / fd.abs().max(1e-3);
                assert!(
                    err < 1e-5,
                    "{loss:?}: dL/dq[{i}] {} against {fd}",
                    bp.q_grad[i]
                );
            }
            assert!(
                bp.q_grad.iter().all(|&g| g != 0.0),
                "every agent gets a gradient"
            );
        }
    }
}
