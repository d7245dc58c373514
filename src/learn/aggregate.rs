//! Statistics of experiments (SPEC 12a and 12b): the percentile bootstrap interval of a mean
//! over seeds, the trend test over a numeric factor, and the aggregate views of rliable
//! (Agarwal et al. 2021): the interquartile mean with its stratified bootstrap interval, the
//! probability of improvement and performance profiles. Pure and deterministic: every sum runs
//! in a fixed order and every resample draws from a stream the caller names.
//!
//! rliable's definitions, which `tools/check_rliable.py` checks these against in CI:
//! - IQM: `scipy.stats.trim_mean(scores, 0.25, axis=None)` over every run of every task (the
//!   lowest and highest `floor(0.25 n)` values cut, the mean of the rest);
//! - stratified bootstrap: every replicate resamples, within each task, that task's runs with
//!   replacement, and the interval is the percentile one (numpy's linear interpolation);
//! - probability of improvement P(X > Y): per task the Mann-Whitney U of X's runs against Y's
//!   divided by the pairs (a tie counts one half), averaged over the tasks;
//! - a performance profile at tau: per task the share of runs scoring strictly above tau,
//!   averaged over the tasks.

use serde::{Deserialize, Serialize};

use super::stats::{self, mean};
use crate::core::rng::Stream;

/// Resamples of every bootstrap interval (SPEC 12a).
pub const BOOTSTRAP_REPS: u32 = 10_000;
/// The fewest seeds an interval needs (SPEC 12a: with fewer, no interval).
pub const MIN_SEEDS_FOR_INTERVAL: usize = 3;

/// A mean (or another point estimate) with its percentile bootstrap interval.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Estimate {
    pub n: usize,
    pub value: f64,
    /// The sample standard deviation of the values (None with one).
    pub sd: Option<f64>,
    /// The interval's ends (None under [`MIN_SEEDS_FOR_INTERVAL`] values).
    pub lo: Option<f64>,
    pub hi: Option<f64>,
}

impl Estimate {
    /// `0.812 [0.700, 0.901]`, or the value alone without an interval.
    pub fn show(&self, digits: usize) -> String {
        match (self.lo, self.hi) {
            (Some(lo), Some(hi)) => {
                format!("{:.d$} [{:.d$}, {:.d$}]", self.value, lo, hi, d = digits)
            }
            _ => format!("{:.d$}", self.value, d = digits),
        }
    }
}

/// numpy's `percentile(x, 100 q)` (the linear method, with numpy's two-sided interpolation,
/// so the bits are numpy's); None when empty.
pub fn percentile(x: &[f64], q: f64) -> Option<f64> {
    if x.is_empty() {
        return None;
    }
    let mut v = x.to_vec();
    v.sort_by(f64::total_cmp);
    let h = (v.len() - 1) as f64 * (100.0 * q / 100.0).clamp(0.0, 1.0);
    let lo = libm::floor(h) as usize;
    let hi = (lo + 1).min(v.len() - 1);
    let (a, b, t) = (v[lo], v[hi], h - lo as f64);
    Some(if t >= 0.5 {
        b - (b - a) * (1.0 - t)
    } else {
        a + (b - a) * t
    })
}

/// The percentile interval at `level` of bootstrap replicates (arch's percentile method).
fn percentile_interval(reps: &[f64], level: f64) -> (Option<f64>, Option<f64>) {
    let a = (1.0 - level) / 2.0;
    (percentile(reps, a), percentile(reps, 1.0 - a))
}

/// The mean of `x` with its 95 % percentile bootstrap interval over the values (resampled with
/// replacement, [`BOOTSTRAP_REPS`] times, from `rng`): an interval of means stays inside the
/// values' range, so a rate's interval stays in [0, 1]. None when `x` is empty.
pub fn bootstrap_mean(x: &[f64], level: f64, rng: &mut Stream) -> Option<Estimate> {
    let m = mean(x)?;
    let n = x.len();
    let (lo, hi) = if n >= MIN_SEEDS_FOR_INTERVAL {
        let reps: Vec<f64> = (0..BOOTSTRAP_REPS)
            .map(|_| {
                let mut s = 0.0;
                for _ in 0..n {
                    s += x[rng.below(n as u64) as usize];
                }
                s / n as f64
            })
            .collect();
        percentile_interval(&reps, level)
    } else {
        (None, None)
    };
    Some(Estimate {
        n,
        value: m,
        sd: stats::sd(x),
        lo,
        hi,
    })
}

/// scipy's `trim_mean(x, 0.25)`: the mean after cutting `floor(n / 4)` values at each end.
/// None when empty.
pub fn iqm(x: &[f64]) -> Option<f64> {
    if x.is_empty() {
        return None;
    }
    let mut v = x.to_vec();
    v.sort_by(f64::total_cmp);
    let cut = v.len() / 4;
    mean(&v[cut..v.len() - cut])
}

/// The IQM over every run of every task (`tasks[t][r]`: task t's run r) with its stratified
/// bootstrap interval: each of `reps` replicates resamples every task's runs within the task,
/// from the named stream `rng`.
pub fn iqm_stratified(
    tasks: &[Vec<f64>],
    reps: u32,
    level: f64,
    rng: &mut Stream,
) -> Option<Estimate> {
    iqm_stratified_with(tasks, reps, level, &mut |n| rng.below(n))
}

/// [`iqm_stratified`] with the resample indices from `draw(n)` (an index below n). Indices are
/// drawn run by run and, within a run, task by task, as numpy fills rliable's (runs, tasks)
/// index array, so a test can replay rliable's own draws.
pub fn iqm_stratified_with(
    tasks: &[Vec<f64>],
    reps: u32,
    level: f64,
    draw: &mut dyn FnMut(u64) -> u64,
) -> Option<Estimate> {
    let all: Vec<f64> = tasks.iter().flatten().copied().collect();
    let value = iqm(&all)?;
    let runs = tasks.iter().map(Vec::len).min().unwrap_or(0);
    let longest = tasks.iter().map(Vec::len).max().unwrap_or(0);
    let (lo, hi) = if runs >= MIN_SEEDS_FOR_INTERVAL {
        let mut buf = Vec::with_capacity(all.len());
        let r: Vec<f64> = (0..reps)
            .map(|_| {
                buf.clear();
                for k in 0..longest {
                    for t in tasks.iter().filter(|t| k < t.len()) {
                        buf.push(t[draw(t.len() as u64) as usize]);
                    }
                }
                iqm(&buf).unwrap_or(f64::NAN)
            })
            .collect();
        percentile_interval(&r, level)
    } else {
        (None, None)
    };
    Some(Estimate {
        n: all.len(),
        value,
        sd: stats::sd(&all),
        lo,
        hi,
    })
}

/// rliable's probability of improvement P(X > Y): per task the share of (x, y) pairs with
/// x > y (a tie one half), averaged over the tasks. None without a task with runs on both sides.
pub fn probability_of_improvement(x: &[Vec<f64>], y: &[Vec<f64>]) -> Option<f64> {
    let per_task: Vec<f64> = x
        .iter()
        .zip(y)
        .filter(|(a, b)| !a.is_empty() && !b.is_empty())
        .map(|(a, b)| {
            let mut u = 0.0;
            for &xi in a {
                for &yj in b {
                    u += if xi > yj {
                        1.0
                    } else if xi == yj {
                        0.5
                    } else {
                        0.0
                    };
                }
            }
            u / (a.len() * b.len()) as f64
        })
        .collect();
    mean(&per_task)
}

/// rliable's performance profile at each `tau`: per task the share of runs scoring strictly
/// above tau, averaged over the tasks.
pub fn performance_profile(tasks: &[Vec<f64>], taus: &[f64]) -> Vec<f64> {
    taus.iter()
        .map(|&tau| {
            let shares: Vec<f64> = tasks
                .iter()
                .filter(|t| !t.is_empty())
                .map(|t| t.iter().filter(|&&v| v > tau).count() as f64 / t.len() as f64)
                .collect();
            mean(&shares).unwrap_or(0.0)
        })
        .collect()
}

/// The trend of one seed's responses over a numeric factor: the least-squares slope of the
/// response on the level's value (`levels[k]`, `y[k]`); None with fewer than two levels with
/// a response.
pub fn seed_slope(levels: &[f64], y: &[Option<f64>]) -> Option<f64> {
    let (x, v): (Vec<f64>, Vec<f64>) = levels
        .iter()
        .zip(y)
        .filter_map(|(&l, r)| r.map(|r| (l, r)))
        .unzip();
    stats::slope(&x, &v)
}

/// The trend test of SPEC 12b: per seed the slope of the response on the level
/// (`per_seed[s][k]`: seed s at level k), then the exact sign-flip test of "the mean slope is
/// 0" (two-sided). Returns the slopes (seeds without one left out) and p.
pub fn trend_test(
    levels: &[f64],
    per_seed: &[Vec<Option<f64>>],
    rng: &mut Stream,
) -> (Vec<f64>, f64) {
    let slopes: Vec<f64> = per_seed
        .iter()
        .filter_map(|y| seed_slope(levels, y))
        .collect();
    let p = stats::sign_flip_p(&slopes, rng);
    (slopes, p)
}

#[cfg(test)]
mod tests;
