//! The analysis of the paper's Fig. 3 grid (SPEC 12) over seeds: per-run summaries, means with
//! 95 % intervals across seeds, the conditions each cell ran under, and each of the paper's four
//! claims judged by a named test on seed-level paired differences with Holm's correction. Pure:
//! it takes curves, episode ends and records and returns values and text.
//!
//! # The rules (fixed, and calibrated on null data by the tests below before any pilot ran)
//!
//! - **Convergence** of a training run: the windowed consistency kappa (tau-a over the last
//!   `kappa_window` episodes, as recorded) read at the ends of non-overlapping windows, so the
//!   block values are independent when nothing changes. A hinge (a linear change up to block c,
//!   flat after) is fitted for every c and compared with a flat line: the sup-F statistic
//!   against its 95 % quantile under i.i.d. normal blocks (Monte Carlo from a named stream).
//!   Converged at the end of block c when the change is significant; otherwise "no convergence"
//!   (None), which the claims count as converging at the run's end. With fewer than
//!   [`CONVERGENCE_MIN_BLOCKS`] blocks a run is too short to tell (None).
//! - **Claims**: one value per seed (the paired contrast below, over the modified-DQN cells of
//!   that seed), the exact sign-flip test of "mean 0" (two-sided), Holm's correction across the
//!   four claims, family-wise level [`ALPHA`]. Supported: significant in the paper's direction;
//!   contradicted: significant against it; inconclusive otherwise (always with one seed).
//!   1. convergence episode, acoustic minus none, mean over the disturbance levels (> 0: the
//!      paper's "delay converges later");
//!   2. final windowed kappa, acoustic minus none, mean over the levels (> 0);
//!   3. least-squares slope of the final windowed kappa (mean of the two delay models) on
//!      tau_max (< 0: smaller disturbances, better consistency);
//!   4. |slope of the final reward on tau_max| with delay minus the same without (> 0: the
//!      disturbance moves rewards more with delay).

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use super::stats::{self, Interval};
use crate::core::rng::{RUN_SCOPE, Stream};
use crate::core::world::Sink;
use crate::msg::Message;
use crate::msg::{EpisodeEnd, Outcome, TrainEpisode};

/// SPEC 12's smoothing window (moving average) for the reported curves and final rewards.
pub const SMOOTH_WINDOW: usize = 100;
/// The family-wise error level of the four claims.
pub const ALPHA: f64 = 0.05;
/// The confidence level of every interval.
pub const LEVEL: f64 = 0.95;
/// The fewest non-overlapping kappa windows a run needs for a convergence test.
pub const CONVERGENCE_MIN_BLOCKS: usize = 6;
/// Monte Carlo draws of the convergence test's null distribution.
pub const CONVERGENCE_NULL_DRAWS: u32 = 4000;

/// A trailing moving average over at most `window` points (fewer at the start).
pub fn smooth(x: &[f64], window: usize) -> Vec<f64> {
    let mut out = Vec::with_capacity(x.len());
    let mut sum = 0.0;
    for i in 0..x.len() {
        sum += x[i];
        if i >= window {
            sum -= x[i - window];
        }
        out.push(sum / (i + 1).min(window) as f64);
    }
    out
}

/// The residual sum of squares of the least-squares line of `y` on `x`.
fn rss_line(x: &[f64], y: &[f64]) -> f64 {
    let n = x.len() as f64;
    let (mx, my) = (x.iter().sum::<f64>() / n, y.iter().sum::<f64>() / n);
    let sxx: f64 = x.iter().map(|v| (v - mx) * (v - mx)).sum();
    let sxy: f64 = x.iter().zip(y).map(|(a, b)| (a - mx) * (b - my)).sum();
    let syy: f64 = y.iter().map(|v| (v - my) * (v - my)).sum();
    if sxx > 0.0 {
        (syy - sxy * sxy / sxx).max(0.0)
    } else {
        syy
    }
}

/// The hinge fit of block values `y`: the breakpoint c (1..=n-2) with the smallest residual
/// sum of squares of `a + b min(j, c)`, and the sup-F statistic against a flat line.
pub fn hinge_sup_f(y: &[f64]) -> Option<(usize, f64)> {
    let n = y.len();
    if n < 4 {
        return None;
    }
    let ones = vec![0.0; n];
    let flat = rss_line(&ones, y);
    let mut best: Option<(usize, f64)> = None;
    for c in 1..n - 1 {
        let x: Vec<f64> = (0..n).map(|j| j.min(c) as f64).collect();
        let r = rss_line(&x, y);
        if best.is_none_or(|(_, b)| r < b) {
            best = Some((c, r));
        }
    }
    let (c, r) = best?;
    let dof = (n - 3) as f64;
    let f = if r > 0.0 {
        (flat - r) / (r / dof)
    } else if flat > 0.0 {
        f64::INFINITY
    } else {
        0.0
    };
    Some((c, f))
}

/// The 95 % quantile of [`hinge_sup_f`] for `n` i.i.d. normal blocks: Monte Carlo from the
/// named stream `convergence-null` (scope n), so it is the same number everywhere (computed
/// once per n and process).
pub fn hinge_critical_value(n: usize) -> f64 {
    static CACHE: std::sync::Mutex<BTreeMap<usize, f64>> = std::sync::Mutex::new(BTreeMap::new());
    if let Some(v) = CACHE.lock().ok().and_then(|c| c.get(&n).copied()) {
        return v;
    }
    let v = hinge_critical_value_uncached(n);
    if let Ok(mut c) = CACHE.lock() {
        c.insert(n, v);
    }
    v
}

fn hinge_critical_value_uncached(n: usize) -> f64 {
    let mut rng = Stream::new(0, n as u64, "convergence-null");
    let mut v: Vec<f64> = (0..CONVERGENCE_NULL_DRAWS)
        .map(|_| {
            let y: Vec<f64> = (0..n).map(|_| rng.normal()).collect();
            hinge_sup_f(&y).map_or(0.0, |(_, f)| f)
        })
        .collect();
    v.sort_by(f64::total_cmp);
    v[(v.len() as f64 * 0.95) as usize]
}

/// The convergence episode of a training curve (see the module's rules): `windowed[e]` is the
/// windowed kappa after episode e, `window` its width.
pub fn convergence_episode(windowed: &[Option<f64>], window: usize) -> Option<u32> {
    let w = window.max(1);
    let blocks: Vec<f64> = (0..windowed.len() / w)
        .map(|j| windowed[(j + 1) * w - 1])
        .collect::<Option<Vec<f64>>>()?;
    if blocks.len() < CONVERGENCE_MIN_BLOCKS {
        return None;
    }
    let (c, f) = hinge_sup_f(&blocks)?;
    (f > hinge_critical_value(blocks.len())).then(|| ((c + 1) * w) as u32)
}

pub use super::stats::OutcomeStats;

/// What a training curve (one `/train/episode` per episode) comes to.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CurveSummary {
    pub episodes: u32,
    pub convergence_episode: Option<u32>,
    pub final_kappa_a: Option<f64>,
    pub final_kappa_window_a: Option<f64>,
    /// The episode reward, moving average of [`SMOOTH_WINDOW`], at the end.
    pub final_reward_smoothed: f64,
    /// Over the last `tail` episodes (exploring).
    pub tail: u32,
    pub tail_capture_rate: f64,
    /// A learning target's episode reward (the negative of the hunters'), moving average of
    /// [`SMOOTH_WINDOW`], at the end (absent when the target is scripted).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub final_target_reward_smoothed: Option<f64>,
}

pub fn summarize_curve(curve: &[TrainEpisode], kappa_window: usize) -> CurveSummary {
    let n = curve.len();
    let windowed: Vec<Option<f64>> = curve.iter().map(|e| e.kappa_window_a).collect();
    let reward: Vec<f64> = curve.iter().map(|e| e.reward_total).collect();
    let tail = n.min(500);
    let caps = curve[n - tail..]
        .iter()
        .filter(|e| e.outcome == Outcome::Capture)
        .count();
    CurveSummary {
        episodes: n as u32,
        convergence_episode: convergence_episode(&windowed, kappa_window),
        final_kappa_a: curve.last().and_then(|e| e.kappa_a),
        final_kappa_window_a: curve.last().and_then(|e| e.kappa_window_a),
        final_reward_smoothed: smooth(&reward, SMOOTH_WINDOW)
            .last()
            .copied()
            .unwrap_or(0.0),
        tail: tail as u32,
        tail_capture_rate: caps as f64 / tail.max(1) as f64,
        final_target_reward_smoothed: curve
            .iter()
            .map(|e| e.target.as_ref().map(|t| t.reward_total))
            .collect::<Option<Vec<f64>>>()
            .and_then(|v| smooth(&v, SMOOTH_WINDOW).last().copied()),
    }
}

/// Plot every k-th episode, k chosen so a curve has at most this many points.
pub const PLOT_POINTS: usize = 500;

/// A run's curves as the report plots them: its summary and the smoothed series (reward,
/// cumulative kappa, capture rate and, with a learning target, the target's reward), every
/// k-th episode (k = episodes / [`PLOT_POINTS`], rounded up). A unit of `paper` stores it, so
/// the report needs no recording to draw its figures.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Curve {
    pub summary: CurveSummary,
    pub reward: Vec<f64>,
    pub kappa: Vec<f64>,
    pub capture: Vec<f64>,
    pub target_reward: Option<Vec<f64>>,
}

pub fn curve(episodes: &[TrainEpisode], window: usize) -> Curve {
    let step = episodes.len().div_ceil(PLOT_POINTS).max(1);
    let pick = |v: Vec<f64>| -> Vec<f64> { v.into_iter().step_by(step).collect() };
    let series = |f: &dyn Fn(&TrainEpisode) -> f64| {
        pick(smooth(
            &episodes.iter().map(f).collect::<Vec<_>>(),
            SMOOTH_WINDOW,
        ))
    };
    let target_reward = episodes
        .iter()
        .map(|e| e.target.as_ref().map(|t| t.reward_total))
        .collect::<Option<Vec<f64>>>()
        .map(|v| pick(smooth(&v, SMOOTH_WINDOW)));
    Curve {
        summary: summarize_curve(episodes, window),
        reward: series(&|e| e.reward_total),
        kappa: series(&|e| e.kappa_a.unwrap_or(0.0)),
        capture: series(&|e| f64::from(u8::from(e.outcome == Outcome::Capture))),
        target_reward,
    }
}

/// The conditions a team ran under, measured from its own records.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Conditions {
    /// Ages of every UUV's beliefs of every other node at every decision (s).
    pub belief_age_mean_s: f64,
    pub belief_age_p50_s: f64,
    pub belief_age_p95_s: f64,
    pub packets_emitted: u64,
    pub packets_decoded: u64,
    /// Losses by reason (collision, half_duplex, snr, drop).
    pub packets_lost: BTreeMap<String, u64>,
    /// The paper's average delay delta (Eq. 7) at the decisions: mean, s and in whole slots.
    pub delta_mean_s: f64,
    pub delta_mean_slots: f64,
    /// RMS distance (m) of the UUVs from where the same episodes put them without disturbance
    /// (same seed and policy), over the slots both runs reach; 0 without disturbance.
    pub rms_displacement_m: f64,
}

/// A sink that measures [`Conditions`] and keeps the UUVs' positions per slot (for the
/// displacement against another run).
#[derive(Debug, Default)]
pub struct ConditionsSink {
    pub num_uuvs: usize,
    pub slot_s: f64,
    ages_s: Vec<f64>,
    emitted: u64,
    decoded: u64,
    lost: BTreeMap<String, u64>,
    delta_sum_s: f64,
    delta_slots_sum: f64,
    decisions: u64,
    /// (episode, slot) -> the UUVs' positions.
    pub positions: BTreeMap<(u32, u32), Vec<(f64, f64)>>,
    pub ends: Vec<EpisodeEnd>,
}

impl ConditionsSink {
    pub fn new(num_uuvs: usize, slot_s: f64) -> ConditionsSink {
        ConditionsSink {
            num_uuvs,
            slot_s,
            ..ConditionsSink::default()
        }
    }

    /// The conditions, with the displacement against `undisturbed` (None: 0).
    pub fn finish(&self, undisturbed: Option<&ConditionsSink>) -> Conditions {
        let rms = undisturbed.map_or(0.0, |u| {
            let (mut ss, mut n) = (0.0, 0u64);
            for (k, p) in &self.positions {
                if let Some(q) = u.positions.get(k) {
                    for (a, b) in p.iter().zip(q) {
                        ss += (a.0 - b.0) * (a.0 - b.0) + (a.1 - b.1) * (a.1 - b.1);
                        n += 1;
                    }
                }
            }
            if n > 0 {
                libm::sqrt(ss / n as f64)
            } else {
                0.0
            }
        });
        let d = self.decisions.max(1) as f64;
        Conditions {
            belief_age_mean_s: stats::mean(&self.ages_s).unwrap_or(0.0),
            belief_age_p50_s: stats::quantile(&self.ages_s, 0.5).unwrap_or(0.0),
            belief_age_p95_s: stats::quantile(&self.ages_s, 0.95).unwrap_or(0.0),
            packets_emitted: self.emitted,
            packets_decoded: self.decoded,
            packets_lost: self.lost.clone(),
            delta_mean_s: self.delta_sum_s / d,
            delta_mean_slots: self.delta_slots_sum / d,
            rms_displacement_m: rms,
        }
    }
}

impl Sink for ConditionsSink {
    type Error = std::convert::Infallible;
    fn record(&mut self, _t: u64, rec: &Message) -> Result<(), Self::Error> {
        match rec {
            Message::SimStep(s) => {
                for b in s
                    .beliefs
                    .iter()
                    .filter(|b| (b.observer as usize) < self.num_uuvs)
                {
                    self.ages_s.push(b.age_ns as f64 / 1e9);
                }
                self.delta_sum_s += s.delta_paper_s;
                self.delta_slots_sum += libm::floor(s.delta_paper_s / self.slot_s);
                self.decisions += 1;
                let p = s
                    .vehicles
                    .iter()
                    .take(self.num_uuvs)
                    .map(|v| (v.x_m, v.y_m))
                    .collect();
                self.positions.insert((s.episode, s.slot), p);
            }
            Message::Packet(p) => match p.event {
                crate::msg::PacketEvent::Emit => self.emitted += 1,
                crate::msg::PacketEvent::Decode => self.decoded += 1,
                crate::msg::PacketEvent::Loss => {
                    *self
                        .lost
                        .entry(p.reason.clone().unwrap_or_else(|| "unknown".into()))
                        .or_insert(0) += 1;
                }
            },
            Message::EpisodeEnd(e) => self.ends.push(e.clone()),
            _ => {}
        }
        Ok(())
    }
}

/// One training run of one cell with one seed, and its references.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct UnitResult {
    pub cell: String,
    /// "none" or "acoustic".
    pub delay: String,
    pub tau_max_n: f64,
    /// "modified" (delay-aware) or "baseline".
    pub variant: String,
    pub seed: u64,
    pub model_hash: String,
    pub training: CurveSummary,
    /// The same run with no gradient step (`dqn.steps_per_slot = 0`): the curve of a team that
    /// never learns, exploring as the trained one did.
    pub no_learning: CurveSummary,
    /// Greedy evaluation of the trained network and of the untrained one.
    pub eval: OutcomeStats,
    pub untrained: OutcomeStats,
    /// With a learning target (`policy.target = "dqn"`): the pursuit team against this run's
    /// trained target, on the same evaluation episodes.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pursuit_vs_target: Option<OutcomeStats>,
}

/// The (delay, level, variant) groups of `units`, in report order: delay none first, levels
/// ascending, the modified DQN before the baseline.
fn run_groups<'a>(units: impl Iterator<Item = &'a UnitResult>) -> Vec<(String, f64, String)> {
    let mut keys: Vec<(String, f64, String)> = units
        .map(|u| (u.delay.clone(), u.tau_max_n, u.variant.clone()))
        .collect();
    keys.sort_by(|a, b| {
        delay_rank(&a.0)
            .cmp(&delay_rank(&b.0))
            .then(a.1.total_cmp(&b.1))
            .then(a.2.cmp(&b.2).reverse())
    });
    keys.dedup();
    keys
}

/// The reference teams of one condition (delay model, disturbance level) and seed.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ReferenceResult {
    pub delay: String,
    pub tau_max_n: f64,
    pub seed: u64,
    pub pursuit: OutcomeStats,
    /// Uniformly random commands (accelerations and turns).
    pub random: OutcomeStats,
    /// Measured from the pursuit team's episodes.
    pub conditions: Conditions,
}

mod claims;
pub mod plots;
mod report;
mod tables;

pub use claims::*;
pub use report::*;
pub use tables::*;

#[cfg(test)]
mod tests;
