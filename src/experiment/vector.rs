//! Many worlds at once (issue 28): `num_envs` independent [`Env`]s of one config, stepped
//! together on threads, the shared-policy view of each (every UUV's observation, one action
//! per UUV, the team's reward), as a Gymnasium `VectorEnv` wants them: flat arrays, env-major.
//!
//! - **Seeds:** `reset(Some(s))` seeds env k with `s + k` (wrapping), Gymnasium's convention
//!   (`SyncVectorEnv` seeds its k-th copy so), so env k's episodes are those of the single
//!   environment seeded `s + k`; `reset(None)` starts every env's next episode.
//! - **Autoreset** ([`Autoreset`]): Gymnasium's `NEXT_STEP` mode by default: the step after an
//!   env's episode ended resets that env (its next episode) and ignores its actions, returning
//!   the new episode's first observation with reward 0 and neither flag set. In `SAME_STEP` mode
//!   (what Stable-Baselines3's vectorised environments expect) the step that ends an episode
//!   resets the env at once: it returns the next episode's first observation, the ended one's
//!   last in [`VecStep::final_observations`], and that step's reward, flags and outcome. Both
//!   modes step the same episodes; only where the boundary shows differs.
//! - **Threads:** the envs are split into contiguous blocks, one per thread; each env's state and
//!   arithmetic are its own, so the arrays are the same bits at any thread count.
//! - **Reward:** the mean of the UUVs' rewards in node order (the team's reward; each UUV's own
//!   with `reward.individual_progress`), as the single shared-policy environment gives.
//! - A refused step (a wrong count, an action out of range) changes nothing: every action is
//!   checked before any world moves.

mod block;

use self::block::{Block, Own, begin, on_workers};
use super::env::{Env, EnvError, StepScratch};
use crate::config::{Config, ExternalActions, TargetPolicyKind};
use crate::learn::dqn::NUM_ACTIONS;
use crate::msg::Outcome;

/// The default thread count gives each thread at least this many worlds: a smaller block costs
/// more in the hand-over to the vector's pool (a wake-up of each worker and a wait for the
/// last, every step) than it saves, and a second thread competes with the learner's own
/// (torch's) for the cores. Measured: 8
/// worlds under a PPO trained 2.3 times faster on one thread than on two in one measurement
/// (`examples/cleanrl_ppo.py`, a shared 2-core machine).
pub const WORLDS_PER_DEFAULT_THREAD: usize = 32;

/// How a vector's worlds are split over its threads ([`VecEnv::blocks`]): with more than one
/// thread and at least `from` worlds per thread, into chunks of `len` worlds that the threads
/// take as they finish (block.rs's `on_workers`), so no thread waits for a slower one at the
/// end of a step; otherwise one contiguous block per thread, which stays on its thread.
/// - `from` is 128: so many worlds (about 9 KB each) overflow a core's L2 (1 MB on the Zen 5
///   machine it was measured on, 512 KB on Zen 3), so a block's worlds come back from L3 at
///   every step whichever core steps them, and moving a chunk to the other core costs nothing
///   a block did not already pay. Fewer stay on their core, whose caches hold them (64
///   worlds: 32 per thread in L2).
/// - `len` is 32 worlds (about 0.2 ms of work): the wait at the end is at most about one
///   chunk, a twentieth of a step at 1024 worlds on two threads, and a chunk's first two
///   worlds, which the one before cannot ask the cache for (the prefetch stays inside its
///   chunk), are a sixteenth of it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Chunking {
    from: usize,
    len: usize,
}

const CHUNKING: Chunking = Chunking { from: 128, len: 32 };

/// Why a vector step was refused.
#[derive(Debug, thiserror::Error)]
pub enum VecError {
    #[error(transparent)]
    Env(#[from] EnvError),
    #[error("num_envs = {0}: at least 1")]
    NoEnvs(usize),
    #[error(
        "policy.target = \"external\": the vector environment is the hunters' shared-policy view (use parallel_env for an external target)"
    )]
    ExternalTarget,
    #[error("{got} actions: num_envs x num_uuvs = {want} ({per} per env)")]
    ActionCount { got: usize, want: usize, per: usize },
    #[error("cannot start the vector's {threads} threads: {reason}")]
    Threads { threads: usize, reason: String },
    #[error("env {env}: {source}")]
    At {
        env: usize,
        #[source]
        source: EnvError,
    },
}

/// The actions of one step (one per UUV, env-major): [`Env`]'s kinds.
pub use super::env::Actions;

/// When an env whose episode ended starts its next one (Gymnasium's `AutoresetMode`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Autoreset {
    /// At the next step, whose actions for that env are ignored (reward 0, no flag).
    #[default]
    NextStep,
    /// At the step that ended it: the final observation is returned beside the new one.
    SameStep,
}

/// What one vector step gives, env-major.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct VecStep {
    /// `num_envs x num_uuvs x observation_len`.
    pub observations: Vec<f32>,
    pub rewards: Vec<f64>,
    /// Each UUV's own reward, `num_envs x num_uuvs` (for independent learners).
    pub uuv_rewards: Vec<f64>,
    /// The worlds' true states, `num_envs x state_len` ([`super::env::true_state`]): for a
    /// centralised critic; no agent observes them.
    pub states: Vec<f32>,
    pub terminated: Vec<bool>,
    pub truncated: Vec<bool>,
    /// The episode's outcome where one ended this step.
    pub outcomes: Vec<Option<Outcome>>,
    /// [`Autoreset::SameStep`]: the ended episode's last observations, `num_envs x num_uuvs x
    /// observation_len`, zeros where no episode ended (empty in `NextStep` mode).
    pub final_observations: Vec<f32>,
}

/// The worlds and whether each one's episode ended at the last step.
pub struct VecEnv {
    envs: Vec<Env>,
    ended: Vec<bool>,
    threads: usize,
    m: usize,
    n: usize,
    autoreset: Autoreset,
    /// The last step's arrays (see [`VecEnv::step`]).
    out: VecStep,
    /// Each thread's working arrays, which the worlds it steps share (see [`StepScratch`]),
    /// each on cache lines of its own ([`Own`]).
    scratch: Vec<Own<StepScratch>>,
    /// With more than one thread: one worker per thread but the caller's, living with the
    /// vector, so a step starts no thread. The caller's thread steps part 0 while worker i
    /// steps part i + 1; one block per thread stays on its thread, in its core's caches
    /// ([`Chunking`]).
    pool: Option<rayon::ThreadPool>,
    chunking: Chunking,
}

impl VecEnv {
    /// `num_envs` worlds of the validated `cfg`, stepped on `threads` threads (0: one per
    /// [`WORLDS_PER_DEFAULT_THREAD`] worlds, at most one per available core; never more than
    /// one per world).
    pub fn new(cfg: &Config, num_envs: usize, threads: usize) -> Result<VecEnv, VecError> {
        if num_envs == 0 {
            return Err(VecError::NoEnvs(num_envs));
        }
        if cfg.policy.target == TargetPolicyKind::External {
            return Err(VecError::ExternalTarget);
        }
        // One `Sim` and target registry for every world (Env::sharing): 2.8 KB less of each
        // world's memory to bring back to the cache at its turn.
        let first = Env::new(cfg)?;
        let envs: Vec<Env> = (0..num_envs).map(|_| first.sharing()).collect();
        let threads = match threads {
            0 => std::thread::available_parallelism()
                .map_or(1, |n| n.get())
                .min(num_envs.div_ceil(WORLDS_PER_DEFAULT_THREAD)),
            t => t,
        }
        .min(num_envs);
        let (m, n) = (envs[0].num_uuvs(), envs[0].observation_len());
        let pool = match threads {
            1 => None,
            _ => Some(
                rayon::ThreadPoolBuilder::new()
                    .num_threads(threads - 1)
                    .thread_name(|i| format!("uwhunt-worlds-{}", i + 1))
                    .build()
                    .map_err(|e| VecError::Threads {
                        threads,
                        reason: e.to_string(),
                    })?,
            ),
        };
        let mut v = VecEnv {
            ended: vec![false; num_envs],
            envs,
            threads,
            m,
            n,
            autoreset: Autoreset::NextStep,
            out: VecStep::default(),
            scratch: (0..threads).map(|_| Own::default()).collect(),
            pool,
            chunking: CHUNKING,
        };
        v.out = v.arrays();
        Ok(v)
    }

    /// The vector with autoreset mode `mode` (the default is [`Autoreset::NextStep`]).
    pub fn with_autoreset(mut self, mode: Autoreset) -> VecEnv {
        self.autoreset = mode;
        self.out = self.arrays();
        self
    }

    /// The step's arrays, sized for this vector and its autoreset mode (the final
    /// observations only in `SameStep` mode).
    fn arrays(&self) -> VecStep {
        let (k, m, per) = (self.envs.len(), self.m, self.m * self.n);
        VecStep {
            observations: vec![0.0; k * per],
            rewards: vec![0.0; k],
            uuv_rewards: vec![0.0; k * m],
            states: vec![0.0; k * self.state_len()],
            terminated: vec![false; k],
            truncated: vec![false; k],
            outcomes: vec![None; k],
            final_observations: match self.autoreset {
                Autoreset::NextStep => Vec::new(),
                Autoreset::SameStep => vec![0.0; k * per],
            },
        }
    }

    pub fn autoreset(&self) -> Autoreset {
        self.autoreset
    }

    pub fn num_envs(&self) -> usize {
        self.envs.len()
    }

    pub fn num_uuvs(&self) -> usize {
        self.m
    }

    pub fn observation_len(&self) -> usize {
        self.n
    }

    pub fn threads(&self) -> usize {
        self.threads
    }

    pub fn external_actions(&self) -> ExternalActions {
        self.envs[0].external_actions()
    }

    /// The length of a world's true state: [`super::env::STATE_FIELDS`] of every vehicle.
    pub fn state_len(&self) -> usize {
        self.envs[0].state_len()
    }

    /// Starts an episode in every env: env k seeded `seed + k`, or without a seed each env's
    /// next episode. Returns the observations and the true states, env-major.
    pub fn reset(&mut self, seed: Option<u64>) -> Result<(Vec<f32>, Vec<f32>), VecError> {
        let per = self.m * self.n;
        let sl = self.state_len();
        let mut obs = vec![0.0f32; self.envs.len() * per];
        let mut states = vec![0.0f32; self.envs.len() * sl];
        let (mut parts, mut first) = (Vec::new(), 0);
        let blocks = self.blocks();
        let (mut envs, mut out, mut st) = (&mut self.envs[..], &mut obs[..], &mut states[..]);
        for len in blocks {
            let (e, rest) = envs.split_at_mut(len);
            let (o, orest) = out.split_at_mut(len * per);
            let (w, wrest) = st.split_at_mut(len * sl);
            (envs, out, st) = (rest, orest, wrest);
            parts.push((first, e, o, w));
            first += len;
        }
        let mut none = vec![(); self.threads];
        on_workers(
            self.pool.as_ref(),
            parts,
            &mut none,
            |(base, e, o, w), _, ()| {
                for (i, env) in e.iter_mut().enumerate() {
                    let k = base + i;
                    let sd = seed.map(|s| s.wrapping_add(k as u64));
                    let (o_k, w_k) = (&mut o[i * per..(i + 1) * per], &mut w[i * sl..(i + 1) * sl]);
                    begin(env, sd, o_k, w_k).map_err(|source| VecError::At { env: k, source })?;
                }
                Ok(())
            },
        )?;
        self.ended.iter_mut().for_each(|e| *e = false);
        Ok((obs, states))
    }

    /// One decision slot in every env (see the module's doc for autoreset and the reward).
    pub fn step(&mut self, actions: Actions<'_>) -> Result<&VecStep, VecError> {
        self.check(actions)?;
        // The arrays are the vector's own, made with it and reused from step to step (every
        // element is written at every step), so a step allocates nothing here.
        let mut out = std::mem::take(&mut self.out);
        let result = self.step_into(&mut out, actions);
        self.out = out;
        result.map(|()| &self.out)
    }

    /// [`VecEnv::step`] into `out`, sized for this vector.
    fn step_into(&mut self, out: &mut VecStep, actions: Actions<'_>) -> Result<(), VecError> {
        let (m, per, sl) = (self.m, self.m * self.n, self.state_len());
        let blocks = self.blocks();
        let mut rest = Block {
            envs: &mut self.envs[..],
            ended: &mut self.ended[..],
            obs: &mut out.observations[..],
            rewards: &mut out.rewards[..],
            uuv_rewards: &mut out.uuv_rewards[..],
            states: &mut out.states[..],
            terminated: &mut out.terminated[..],
            truncated: &mut out.truncated[..],
            outcomes: &mut out.outcomes[..],
            finals: &mut out.final_observations[..],
        };
        let dims = (m, per, sl);
        let (mut parts, mut first) = (Vec::with_capacity(blocks.len()), 0);
        for len in blocks {
            let (block, tail) = rest.split(len, dims);
            rest = tail;
            parts.push((first, block));
            first += len;
        }
        let pool = self.pool.as_ref();
        on_workers(pool, parts, &mut self.scratch, |(base, block), after, s| {
            let after = after.map_or(&[][..], |(_, next)| &*next.envs);
            block.step(base, dims, actions, after, &mut s.0)
        })
    }

    /// Every action checked before any world moves.
    fn check(&self, actions: Actions<'_>) -> Result<(), VecError> {
        let want = self.envs.len() * self.m;
        let (got, given) = match actions {
            Actions::Discrete(a) => (a.len(), ExternalActions::Discrete),
            Actions::Continuous(a) => (a.len(), ExternalActions::Continuous),
        };
        let configured = self.external_actions();
        if given != configured {
            return Err(EnvError::ActionSpace { configured }.into());
        }
        if got != want {
            return Err(VecError::ActionCount {
                got,
                want,
                per: self.m,
            });
        }
        let at = |i: usize, source| VecError::At {
            env: i / self.m,
            source,
        };
        match actions {
            Actions::Discrete(a) => {
                if let Some((i, &action)) = a.iter().enumerate().find(|(_, a)| **a >= NUM_ACTIONS) {
                    return Err(at(
                        i,
                        EnvError::Action {
                            uuv: i % self.m,
                            action,
                        },
                    ));
                }
            }
            Actions::Continuous(a) => {
                let outside = |p: &[f64; 2]| p.iter().any(|x| !(-1.0..=1.0).contains(x));
                if let Some((i, &action)) = a.iter().enumerate().find(|(_, p)| outside(p)) {
                    let uuv = i % self.m;
                    return Err(at(i, EnvError::ContinuousAction { uuv, action }));
                }
            }
        }
        Ok(())
    }

    /// The parts' lengths, in env order: chunks ([`Chunking`]), or the envs split as evenly
    /// as possible over the threads.
    fn blocks(&self) -> Vec<usize> {
        let (k, t) = (self.envs.len(), self.threads.max(1));
        let Chunking { from, len } = self.chunking;
        if t > 1 && k >= from * t {
            return (0..k.div_ceil(len)).map(|c| len.min(k - c * len)).collect();
        }
        (0..t)
            .map(|i| k / t + usize::from(i < k % t))
            .filter(|&l| l > 0)
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cfg() -> Config {
        let sets: Vec<String> = ["scenario.max_slots=30"].map(String::from).to_vec();
        Config::from_toml_with_overrides("", &sets).expect("valid")
    }

    /// A run of `steps` steps with actions drawn from a fixed rule; every array, in order.
    fn run(threads: usize, num_envs: usize, steps: usize) -> Vec<VecStep> {
        run_chunked(threads, num_envs, steps, CHUNKING)
    }

    fn run_chunked(threads: usize, k: usize, steps: usize, c: Chunking) -> Vec<VecStep> {
        let num_envs = k;
        let mut v = VecEnv::new(&cfg(), num_envs, threads).expect("builds");
        v.chunking = c;
        let parts = v.blocks();
        assert_eq!(parts.iter().sum::<usize>(), k);
        if threads > 1 && k >= c.from * threads {
            assert!(parts.iter().all(|&l| l <= c.len) && parts.len() >= threads);
        }
        let (first, states) = v.reset(Some(40)).expect("resets");
        let m = v.num_uuvs();
        let mut out = vec![VecStep {
            observations: first,
            states,
            uuv_rewards: vec![],
            rewards: vec![],
            terminated: vec![],
            truncated: vec![],
            outcomes: vec![],
            final_observations: vec![],
        }];
        for t in 0..steps {
            let a: Vec<usize> = (0..num_envs * m)
                .map(|i| (i * 7 + t * 3) % NUM_ACTIONS)
                .collect();
            out.push(v.step(Actions::Discrete(&a)).expect("steps").clone());
        }
        out
    }

    #[test]
    fn the_arrays_are_the_same_at_any_thread_count() {
        let one = run(1, 8, 70);
        assert_eq!(run(2, 8, 70), one);
        assert_eq!(run(3, 8, 70), one);
        // Chunks that the threads take as they finish (3, 3 and 2 worlds; 1 and 2).
        for len in [3, 1] {
            let c = Chunking { from: 2, len };
            assert_eq!(run_chunked(2, 8, 70, c), one, "chunks of {len}");
            assert_eq!(run_chunked(3, 8, 70, c), one, "chunks of {len}");
        }
        assert!(
            one.iter().any(|s| s.outcomes.iter().any(Option::is_some)),
            "episodes end"
        );
    }

    #[test]
    fn env_k_is_the_single_environment_seeded_s_plus_k_with_next_step_autoreset() {
        let steps = run(2, 4, 70);
        let m = 3;
        for k in 0..4 {
            let mut e = Env::new(&cfg()).expect("builds");
            let per = m * e.observation_len();
            let mut obs = e.reset(Some(40 + k as u64)).expect("resets");
            let mut ended = false;
            for (t, s) in steps.iter().enumerate() {
                let mut flat = Vec::new();
                obs.iter().for_each(|o| flat.extend_from_slice(o));
                assert_eq!(
                    &s.observations[k * per..(k + 1) * per],
                    &flat[..],
                    "env {k} step {t}"
                );
                if t + 1 == steps.len() {
                    break;
                }
                if ended {
                    obs = e.reset(None).expect("the next episode");
                    ended = false;
                    continue;
                }
                let a: Vec<usize> = (0..m)
                    .map(|u| ((k * m + u) * 7 + t * 3) % NUM_ACTIONS)
                    .collect();
                let r = e.step(&a).expect("steps");
                let next = &steps[t + 1];
                assert_eq!(next.rewards[k], r.rewards.iter().sum::<f64>() / m as f64);
                assert_eq!(&next.uuv_rewards[k * m..(k + 1) * m], &r.rewards[..]);
                let sl = (m + 1) * crate::experiment::env::STATE_FIELDS.len();
                assert_eq!(&next.states[k * sl..(k + 1) * sl], &r.state[..]);
                assert_eq!(next.terminated[k], r.terminated);
                ended = r.end.is_some();
                obs = r.observations;
            }
        }
    }

    #[test]
    fn same_step_autoreset_returns_the_final_and_the_next_first_observation_at_once() {
        let (num_envs, m) = (4, 3);
        let mut v = VecEnv::new(&cfg(), num_envs, 2)
            .expect("builds")
            .with_autoreset(Autoreset::SameStep);
        let (first, _) = v.reset(Some(40)).expect("resets");
        let mut singles: Vec<Env> = (0..num_envs)
            .map(|_| Env::new(&cfg()).expect("builds"))
            .collect();
        let per = m * singles[0].observation_len();
        let flat = |o: &[Vec<f32>]| o.concat();
        for (k, e) in singles.iter_mut().enumerate() {
            let o = e.reset(Some(40 + k as u64)).expect("resets");
            assert_eq!(&first[k * per..(k + 1) * per], &flat(&o)[..]);
        }
        let mut ends = 0;
        for t in 0..70 {
            let a: Vec<usize> = (0..num_envs * m)
                .map(|i| (i * 7 + t * 3) % NUM_ACTIONS)
                .collect();
            let s = v.step(Actions::Discrete(&a)).expect("steps");
            for (k, e) in singles.iter_mut().enumerate() {
                let r = e.step(&a[k * m..(k + 1) * m]).expect("steps");
                assert_eq!(s.terminated[k], r.terminated, "env {k} step {t}");
                assert_eq!(s.rewards[k], r.rewards.iter().sum::<f64>() / m as f64);
                let o = &s.observations[k * per..(k + 1) * per];
                let fin = &s.final_observations[k * per..(k + 1) * per];
                if r.end.is_some() {
                    ends += 1;
                    assert_eq!(fin, &flat(&r.observations)[..], "env {k} step {t}");
                    assert_eq!(o, &flat(&e.reset(None).expect("next"))[..]);
                    assert_eq!(s.outcomes[k], r.end.map(|x| x.outcome));
                } else {
                    assert!(fin.iter().all(|&x| x == 0.0));
                    assert_eq!(o, &flat(&r.observations)[..], "env {k} step {t}");
                }
            }
        }
        assert!(ends >= 4, "episodes end ({ends})");
        assert!(run(1, 2, 3).iter().all(|s| s.final_observations.is_empty()));
    }

    /// FNV-1a of every array of [`run`] (observations f32, rewards f64, the flags a byte each,
    /// little-endian, step by step). The Python package's test (`tests/python/test_env.py`)
    /// computes the same digest through `uwhunt.vector_env`: the two sides step the same worlds
    /// bit for bit.
    const PINNED_VECTOR_DIGEST: u64 = 0x0686_3d46_3bc2_115d;

    fn digest(steps: &[VecStep]) -> u64 {
        let mut bytes = Vec::new();
        for s in steps {
            s.observations
                .iter()
                .for_each(|x| bytes.extend(x.to_le_bytes()));
            s.rewards.iter().for_each(|x| bytes.extend(x.to_le_bytes()));
            s.terminated.iter().for_each(|&x| bytes.push(u8::from(x)));
            s.truncated.iter().for_each(|&x| bytes.push(u8::from(x)));
        }
        crate::hash::fnv1a64(&bytes)
    }

    #[test]
    fn a_pinned_action_sequence_gives_pinned_bits() {
        let d = digest(&run(2, 8, 70));
        assert_eq!(d, PINNED_VECTOR_DIGEST, "digest {d:#018x}");
    }

    #[test]
    fn the_default_thread_count_gives_each_thread_32_worlds_at_least() {
        let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
        for (worlds, want) in [(1, 1), (8, 1), (32, 1), (33, 2), (64, 2), (1024, 32)] {
            let v = VecEnv::new(&cfg(), worlds, 0).expect("builds");
            assert_eq!(v.threads(), want.min(cores), "{worlds} worlds");
        }
        assert_eq!(VecEnv::new(&cfg(), 8, 3).expect("builds").threads(), 3);
    }

    #[test]
    fn a_refused_step_changes_nothing() {
        let mut v = VecEnv::new(&cfg(), 3, 2).expect("builds");
        v.reset(Some(1)).expect("resets");
        let mut bad = vec![0usize; 9];
        bad[7] = NUM_ACTIONS;
        let e = v.step(Actions::Discrete(&bad)).expect_err("out of range");
        assert!(e.to_string().contains("env 2"), "{e}");
        assert!(matches!(
            v.step(Actions::Discrete(&[0; 8])),
            Err(VecError::ActionCount {
                got: 8,
                want: 9,
                per: 3
            })
        ));
        // Nothing moved: the same step as a fresh vector's.
        let mut w = VecEnv::new(&cfg(), 3, 1).expect("builds");
        w.reset(Some(1)).expect("resets");
        let ok = vec![1usize; 9];
        assert_eq!(
            v.step(Actions::Discrete(&ok)).expect("steps"),
            w.step(Actions::Discrete(&ok)).expect("steps")
        );
        assert!(VecEnv::new(&cfg(), 0, 1).is_err());
    }
}
