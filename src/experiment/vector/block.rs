//! A block of a vector's worlds, stepped in turn on one thread, and how blocks are handed to
//! the vector's workers.

use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Mutex, PoisonError};

use super::VecError;
use crate::experiment::env::{Actions, Env, EnvError, StepInto, StepScratch};
use crate::msg::Outcome;

/// While a block steps its world i, the state of world i + ahead is asked for at `level`
/// ([`Env::prefetch`]): each pointer level two worlds before the next one reads it, so its
/// pointers are in cache when they are read, and a world's state arrives some 25 µs of work
/// before its step. Measured with a Rust loop over [`VecEnv::step`](super::VecEnv::step)
/// (1024 worlds, one thread, random actions, a shared 2-core AMD EPYC; medians of eight
/// alternating runs): 67 k world-steps/s without, 74 k with (3, 0), (2, 1), (1, 2), 77 k with
/// these. It changes no number (the pinned digest; the thread-count test steps 8 worlds on one
/// thread, every level).
const AHEAD: [(usize, u8); 3] = [(6, 0), (4, 1), (2, 2)];

/// `f` of every part, each with the part its thread steps next, if any (to ask the cache for
/// its first worlds), and the working value of that thread (`scratch`, one per thread: this
/// one's first, then each worker's). Without a pool, every part on this thread in turn, up to
/// the first that fails. With a pool, part 0 on this thread and part i + 1 on worker i (a
/// broadcast runs once on each worker, with its index) while this one runs; each thread takes
/// its next part (the next not yet taken: one counter) as it starts one, so a thread that was
/// slowed waits for no other. One part per thread keeps every block on its
/// thread, in its core's caches; more parts (the vector's chunks) balance the threads. Which
/// thread steps a part changes no number: a part's worlds are its own, and a working value is
/// refilled before it is read. Every part runs, up to its own first failure (so which worlds
/// moved does not depend on timing), and the error of the first part that failed, by index, is
/// returned.
pub(super) fn on_workers<P: Send, S: Send>(
    pool: Option<&rayon::ThreadPool>,
    parts: Vec<P>,
    scratch: &mut [S],
    f: impl Fn(P, Option<&P>, &mut S) -> Result<(), VecError> + Sync,
) -> Result<(), VecError> {
    let (mine, theirs) = scratch
        .split_first_mut()
        .expect("a working value for this thread");
    let Some(pool) = pool else {
        let mut parts = parts.into_iter().peekable();
        while let Some(p) = parts.next() {
            f(p, parts.peek(), mine)?;
        }
        return Ok(());
    };
    assert_eq!(
        theirs.len(),
        pool.current_num_threads(),
        "one working value per worker"
    );
    let parts: Vec<Mutex<Option<P>>> = parts.into_iter().map(|p| Mutex::new(Some(p))).collect();
    let theirs: Vec<Mutex<&mut S>> = theirs.iter_mut().map(Mutex::new).collect();
    // Parts 0 to `workers` are each thread's first; the counter hands out the rest.
    let next = AtomicUsize::new(theirs.len() + 1);
    let failed: Mutex<Vec<(usize, VecError)>> = Mutex::new(Vec::new());
    let take = |i: usize| {
        let part = parts.get(i)?;
        part.lock().unwrap_or_else(PoisonError::into_inner).take()
    };
    let run = |first: usize, s: &mut S| {
        let (mut i, mut part) = (first, take(first));
        while let Some(p) = part {
            let j = next.fetch_add(1, Ordering::Relaxed);
            let after = take(j);
            if let Err(e) = f(p, after.as_ref(), s) {
                let mut failed = failed.lock().unwrap_or_else(PoisonError::into_inner);
                failed.push((i, e));
            }
            (i, part) = (j, after);
        }
    };
    pool.in_place_scope(|sc| {
        sc.spawn_broadcast(|_, ctx| {
            let mut s = theirs[ctx.index()]
                .lock()
                .unwrap_or_else(PoisonError::into_inner);
            run(ctx.index() + 1, &mut s);
        });
        run(0, mine);
    });
    let failed = failed.into_inner().unwrap_or_else(PoisonError::into_inner);
    let first_failed = failed.into_iter().min_by_key(|(i, _)| *i);
    first_failed.map_or(Ok(()), |(_, e)| Err(e))
}

/// A value on cache lines of its own (128 bytes: a line pair, which x86's adjacent-line
/// prefetcher fetches together): the blocks' working arrays sit side by side in one `Vec`, and
/// their headers (each `Vec`'s length, written at every push) would otherwise share a line that
/// two workers write at once. Measured within the machine's noise (medians of alternating
/// runs, 2 threads: 1.08 at 64 worlds, 1.01 at 1024); it is kept because the sharing it rules
/// out costs a line's round trip between cores at each write.
#[derive(Debug, Default)]
#[repr(align(128))]
pub(super) struct Own<T>(pub(super) T);

/// One thread's envs and their slices of the outputs.
pub(super) struct Block<'a> {
    pub(super) envs: &'a mut [Env],
    pub(super) ended: &'a mut [bool],
    pub(super) obs: &'a mut [f32],
    pub(super) rewards: &'a mut [f64],
    pub(super) uuv_rewards: &'a mut [f64],
    pub(super) states: &'a mut [f32],
    pub(super) terminated: &'a mut [bool],
    pub(super) truncated: &'a mut [bool],
    pub(super) outcomes: &'a mut [Option<Outcome>],
    /// Empty in `NextStep` mode.
    pub(super) finals: &'a mut [f32],
}

impl<'a> Block<'a> {
    pub(super) fn split(
        self,
        len: usize,
        (m, per, sl): (usize, usize, usize),
    ) -> (Block<'a>, Block<'a>) {
        let (e, e2) = self.envs.split_at_mut(len);
        let (d, d2) = self.ended.split_at_mut(len);
        let (o, o2) = self.obs.split_at_mut(len * per);
        let (r, r2) = self.rewards.split_at_mut(len);
        let (q, q2) = self.uuv_rewards.split_at_mut(len * m);
        let (w, w2) = self.states.split_at_mut(len * sl);
        let (t, t2) = self.terminated.split_at_mut(len);
        let (u, u2) = self.truncated.split_at_mut(len);
        let (c, c2) = self.outcomes.split_at_mut(len);
        let (f, f2) = self
            .finals
            .split_at_mut(if self.finals.is_empty() { 0 } else { len * per });
        (
            Block {
                envs: e,
                ended: d,
                obs: o,
                rewards: r,
                uuv_rewards: q,
                states: w,
                terminated: t,
                truncated: u,
                outcomes: c,
                finals: f,
            },
            Block {
                envs: e2,
                ended: d2,
                obs: o2,
                rewards: r2,
                uuv_rewards: q2,
                states: w2,
                terminated: t2,
                truncated: u2,
                outcomes: c2,
                finals: f2,
            },
        )
    }

    /// Steps (or, after an ended episode, resets) each env of the block; `base` is the first
    /// env's index, `after` the envs this thread steps next (whose first ones are asked for
    /// while the block's last ones step).
    pub(super) fn step(
        self,
        base: usize,
        (m, per, sl): (usize, usize, usize),
        actions: Actions<'_>,
        after: &[Env],
        scratch: &mut StepScratch,
    ) -> Result<(), VecError> {
        let len = self.envs.len();
        for i in 0..len {
            // The worlds ahead are asked for, one pointer level per world ([`Env::prefetch`]).
            for (ahead, level) in AHEAD {
                let j = i + ahead;
                let next = self.envs.get(j).or_else(|| after.get(j - len));
                if let Some(next) = next {
                    next.prefetch(level);
                }
            }
            let env = &mut self.envs[i];
            let k = base + i;
            let at = |source| VecError::At { env: k, source };
            let o = &mut self.obs[i * per..(i + 1) * per];
            let w = &mut self.states[i * sl..(i + 1) * sl];
            if !self.finals.is_empty() {
                self.finals[i * per..(i + 1) * per].fill(0.0);
            }
            if self.ended[i] {
                // NEXT_STEP: this step starts the next episode (reward 0, no flag).
                begin(env, None, o, w).map_err(at)?;
                self.ended[i] = false;
                self.uuv_rewards[i * m..(i + 1) * m].fill(0.0);
                self.rewards[i] = 0.0;
                (self.terminated[i], self.truncated[i]) = (false, false);
                self.outcomes[i] = None;
                continue;
            }
            let mine = match actions {
                Actions::Discrete(a) => Actions::Discrete(&a[k * m..(k + 1) * m]),
                Actions::Continuous(a) => Actions::Continuous(&a[k * m..(k + 1) * m]),
            };
            let own = &mut self.uuv_rewards[i * m..(i + 1) * m];
            let into = StepInto {
                observations: o,
                rewards: own,
                state: w,
            };
            let s = env.step_into(mine, into, scratch).map_err(at)?;
            let mut sum = 0.0;
            for r in own.iter() {
                sum += r;
            }
            self.rewards[i] = sum / m as f64;
            self.terminated[i] = s.terminated;
            self.truncated[i] = s.truncated;
            self.outcomes[i] = s.end.as_ref().map(|e| e.outcome);
            self.ended[i] = s.end.is_some();
            if self.ended[i] && !self.finals.is_empty() {
                // SAME_STEP: the next episode starts now; the ended one's view is kept.
                self.finals[i * per..(i + 1) * per].copy_from_slice(o);
                begin(env, None, o, w).map_err(at)?;
                self.ended[i] = false;
            }
        }
        Ok(())
    }
}

/// Starts `env`'s episode (`seed`'s first, or its next) and writes its first observations into
/// `obs` and its true state into `state`.
pub(super) fn begin(
    env: &mut Env,
    seed: Option<u64>,
    obs: &mut [f32],
    state: &mut [f32],
) -> Result<(), EnvError> {
    flatten(&env.reset(seed)?, obs);
    state.copy_from_slice(&env.state().expect("an episode has begun"));
    Ok(())
}

/// Each UUV's observation, one after another, into `out`.
fn flatten(observations: &[Vec<f32>], out: &mut [f32]) {
    let n = out.len() / observations.len().max(1);
    for (u, o) in observations.iter().enumerate() {
        out[u * n..(u + 1) * n].copy_from_slice(o);
    }
}

#[cfg(test)]
mod tests {
    use std::sync::atomic::{AtomicUsize, Ordering};

    use super::*;

    fn pool(threads: usize) -> rayon::ThreadPool {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .expect("a test pool")
    }

    #[test]
    fn every_part_runs_once_whatever_the_workers() {
        for (workers, parts) in [
            (None, 5),
            (Some(1), 2),
            (Some(2), 5),
            (Some(3), 1),
            (Some(2), 0),
            (Some(1), 9),
        ] {
            let p = workers.map(pool);
            let mut scratch = vec![0usize; 1 + workers.unwrap_or(0)];
            let seen: Vec<AtomicUsize> = (0..parts).map(|_| AtomicUsize::new(0)).collect();
            on_workers(
                p.as_ref(),
                (0..parts).collect(),
                &mut scratch,
                |i: usize, _, s| {
                    seen[i].fetch_add(1, Ordering::Relaxed);
                    *s += 1;
                    Ok(())
                },
            )
            .expect("no part fails");
            let counts: Vec<usize> = seen.iter().map(|c| c.load(Ordering::Relaxed)).collect();
            assert_eq!(counts, vec![1; parts], "{workers:?} workers, {parts} parts");
            assert_eq!(
                scratch.iter().sum::<usize>(),
                parts,
                "each run had one value"
            );
        }
    }

    /// A thread held up in its first part leaves every other part to the others but the one
    /// it took next: worker 0's first part (1) waits until six others have run, which a fixed
    /// share of parts per thread (1, 3, 5, 7 for worker 0) would never let happen.
    #[test]
    fn a_held_thread_leaves_the_rest_to_the_others() {
        let p = pool(2);
        let done = AtomicUsize::new(0);
        let mut scratch = vec![(); 3];
        let r = on_workers(
            Some(&p),
            (0..8).collect(),
            &mut scratch,
            |i: usize, _, _| {
                if i == 1 {
                    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(20);
                    while done.load(Ordering::Acquire) < 6 {
                        if std::time::Instant::now() > deadline {
                            return Err(VecError::NoEnvs(i));
                        }
                        std::thread::yield_now();
                    }
                } else {
                    done.fetch_add(1, Ordering::Release);
                }
                Ok(())
            },
        );
        assert!(
            r.is_ok(),
            "the others took six of parts 0 and 2 to 7: {r:?}"
        );
    }

    #[test]
    fn a_part_error_is_returned() {
        let p = pool(2);
        for bad in [[0, 2], [1, 2], [2, 3], [3, 3]] {
            let mut scratch = vec![(); 3];
            let ran = AtomicUsize::new(0);
            let r = on_workers(Some(&p), vec![0usize, 1, 2, 3], &mut scratch, |i, _, _| {
                ran.fetch_add(1, Ordering::Relaxed);
                match bad.contains(&i) {
                    true => Err(VecError::NoEnvs(i)),
                    false => Ok(()),
                }
            });
            assert!(
                matches!(r, Err(VecError::NoEnvs(k)) if k == bad[0]),
                "{bad:?}: {r:?}"
            );
            assert_eq!(ran.load(Ordering::Relaxed), 4, "{bad:?}: every part ran");
        }
    }
}
