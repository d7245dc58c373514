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
    fn record(&mut self, _t: u64, rec: Message) -> Result<(), Self::Error> {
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
                        .entry(p.reason.unwrap_or_else(|| "unknown".into()))
                        .or_insert(0) += 1;
                }
            },
            Message::EpisodeEnd(e) => self.ends.push(e),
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

/// Issue 11's reliability target: greedy capture rate at least this ...
pub const TARGET_CAPTURE_RATE: f64 = 0.9;
/// ... with at most this fraction of the evaluation episodes ending in a collision ...
pub const TARGET_COLLISION_RATE: f64 = 0.05;
/// ... and a mean capture time at most this many times pursuit's on the same episodes.
pub const TARGET_CAPTURE_TIME_RATIO: f64 = 1.3;

/// The DQN teams against pursuit, seed by seed (issue 11's reliability target): per cell and
/// variant, how many seeds reach a greedy capture rate of at least [`TARGET_CAPTURE_RATE`] with
/// at most [`TARGET_COLLISION_RATE`] collisions, the collision and escape rates, and the mean
/// capture time over pursuit's on the same evaluation episodes (paired by seed; against the
/// scripted target the pursuit team of the condition's references, against a learning target
/// the pursuit team facing the run's trained target). Empty without reference teams.
pub fn pursuit_section(units: &[UnitResult], refs: &[ReferenceResult]) -> String {
    let keys = run_groups(units.iter());
    let mut body = String::new();
    let f = fmt_interval;
    for (d, t, v) in keys {
        let g: Vec<&UnitResult> = units
            .iter()
            .filter(|u| u.delay == d && u.tau_max_n == t && u.variant == v)
            .collect();
        let pursuit = |u: &UnitResult| -> Option<OutcomeStats> {
            u.pursuit_vs_target.clone().or_else(|| {
                refs.iter()
                    .find(|r| r.delay == u.delay && r.tau_max_n == u.tau_max_n && r.seed == u.seed)
                    .map(|r| r.pursuit.clone())
            })
        };
        let rate = |e: &OutcomeStats, k: u32| f64::from(k) / f64::from(e.episodes.max(1));
        let ok = g
            .iter()
            .filter(|u| {
                u.eval.capture_rate >= TARGET_CAPTURE_RATE
                    && rate(&u.eval, u.eval.collisions) <= TARGET_COLLISION_RATE
            })
            .count();
        let ratios: Vec<f64> = g
            .iter()
            .filter_map(|u| Some(u.eval.mean_capture_slots? / pursuit(u)?.mean_capture_slots?))
            .collect();
        let within = ratios
            .iter()
            .filter(|r| **r <= TARGET_CAPTURE_TIME_RATIO)
            .count();
        let per_seed: Vec<String> = g
            .iter()
            .map(|u| {
                format!(
                    "s{} {:.2}/{:.2}",
                    u.seed,
                    u.eval.capture_rate,
                    rate(&u.eval, u.eval.collisions)
                )
            })
            .collect();
        body.push_str(&format!(
            "| {d} | {t} | {v} | {} | {ok}/{} | {} | {} | {} | {} | {within}/{} | {} |\n",
            g.len(),
            g.len(),
            f(interval(g.iter().map(|u| u.eval.capture_rate)).as_ref(), 3),
            f(
                interval(g.iter().map(|u| rate(&u.eval, u.eval.collisions))).as_ref(),
                3
            ),
            f(
                interval(g.iter().map(|u| rate(&u.eval, u.eval.escapes))).as_ref(),
                3
            ),
            f(stats::t_interval(&ratios, LEVEL).as_ref(), 2),
            ratios.len(),
            per_seed.join(", "),
        ));
    }
    if body.is_empty() || (refs.is_empty() && units.iter().all(|u| u.pursuit_vs_target.is_none())) {
        return String::new();
    }
    format!(
        "\n## The DQN against pursuit, seed by seed\n\nIssue 11's reliability target: a greedy capture rate of at least {TARGET_CAPTURE_RATE} with at most {} % of the evaluation episodes ending in a collision, on each seed, and a mean capture time within {TARGET_CAPTURE_TIME_RATIO}x pursuit's on the same evaluation episodes (the ratio is per seed, paired). Rates: mean over seeds [95 % t interval]; per seed: capture rate / collision rate.\n\n| delay | tau_max (N) | DQN | seeds | seeds meeting capture and collisions | capture rate | collision rate | escape rate | capture time / pursuit's | seeds within {TARGET_CAPTURE_TIME_RATIO}x | per seed |\n|---|---|---|---|---|---|---|---|---|---|---|\n{body}",
        TARGET_COLLISION_RATE * 100.0
    )
}

/// The learning target's section of the report (empty when every target was scripted): per
/// cell and DQN variant, over seeds, the end of training for both sides and how the trained
/// target holds against the trained hunters and against pursuit.
pub fn target_section(units: &[UnitResult]) -> String {
    let with: Vec<&UnitResult> = units
        .iter()
        .filter(|u| u.training.final_target_reward_smoothed.is_some())
        .collect();
    if with.is_empty() {
        return String::new();
    }
    let mut s = String::from(
        "\n## The learning target (policy.target = \"dqn\")\n\nThe target trained its own Q-network in the same run as the hunters (simultaneous training, its reward the negative of theirs). Training columns: the end of training (moving average of 100 episodes; capture rate over the last 500, exploring). Eval columns: greedy trained hunters against the greedy trained target, and the pursuit team against the same target, on the same evaluation episodes. Mean over seeds [95 % t interval]. The curves (hunter reward, target reward, capture rate) are in the plots below and in paper.rrd.\n\n| delay | tau_max (N) | DQN | seeds | hunter reward (smoothed) | target reward (smoothed) | training capture rate | eval capture rate | eval capture time (slots) | pursuit vs the target: capture rate | capture time (slots) |\n|---|---|---|---|---|---|---|---|---|---|---|\n",
    );
    let keys = run_groups(with.iter().copied());
    let f = fmt_interval;
    for (d, t, v) in keys {
        let g: Vec<&&UnitResult> = with
            .iter()
            .filter(|u| u.delay == d && u.tau_max_n == t && u.variant == v)
            .collect();
        let p: Vec<&OutcomeStats> = g
            .iter()
            .filter_map(|u| u.pursuit_vs_target.as_ref())
            .collect();
        s.push_str(&format!(
            "| {d} | {t} | {v} | {} | {} | {} | {} | {} | {} | {} | {} |\n",
            g.len(),
            f(
                interval(g.iter().map(|u| u.training.final_reward_smoothed)).as_ref(),
                2
            ),
            f(
                interval(
                    g.iter()
                        .filter_map(|u| u.training.final_target_reward_smoothed)
                )
                .as_ref(),
                2
            ),
            f(
                interval(g.iter().map(|u| u.training.tail_capture_rate)).as_ref(),
                3
            ),
            f(interval(g.iter().map(|u| u.eval.capture_rate)).as_ref(), 3),
            f(
                interval(g.iter().filter_map(|u| u.eval.mean_capture_slots)).as_ref(),
                1
            ),
            f(interval(p.iter().map(|e| e.capture_rate)).as_ref(), 3),
            f(
                interval(p.iter().filter_map(|e| e.mean_capture_slots)).as_ref(),
                1
            ),
        ));
    }
    s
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

/// A claim's verdict.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Verdict {
    Supported,
    Contradicted,
    Inconclusive,
}

impl Verdict {
    pub fn as_str(self) -> &'static str {
        match self {
            Verdict::Supported => "supported",
            Verdict::Contradicted => "contradicted",
            Verdict::Inconclusive => "inconclusive",
        }
    }
}

/// One of SPEC 12's claims, judged.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Claim {
    pub number: u32,
    pub text: String,
    /// What one seed contributes.
    pub per_seed: String,
    pub test: String,
    /// The per-seed values, in seed order.
    pub values: Vec<f64>,
    pub effect: Option<Interval>,
    /// Mean over sd of the per-seed values.
    pub standardized_effect: Option<f64>,
    pub p: f64,
    pub p_holm: f64,
    pub verdict: Verdict,
    /// Seeds an exact test at the Holm-corrected level needs for 80 % power at the observed
    /// standardized effect (normal approximation), when that effect is not 0.
    pub seeds_for_80_power: Option<u32>,
    /// The effect the paper reports, in the per-seed value's units, where it gives one (claim
    /// 1: 2300 - 1800 = 500 episodes of 5000, scaled to the run length).
    pub paper_effect: Option<f64>,
    /// Seeds for 80 % power at the paper's effect and the observed seed-to-seed SD.
    pub seeds_for_80_power_at_paper_effect: Option<u32>,
    pub note: String,
}

/// What the claims read of one modified-DQN run.
#[derive(Debug, Clone, PartialEq)]
pub struct SeedMetrics {
    pub delay: String,
    pub tau_max_n: f64,
    pub seed: u64,
    pub episodes: u32,
    pub convergence_episode: Option<u32>,
    pub final_kappa_window: Option<f64>,
    pub final_reward: f64,
}

impl SeedMetrics {
    pub fn of(u: &UnitResult) -> SeedMetrics {
        SeedMetrics {
            delay: u.delay.clone(),
            tau_max_n: u.tau_max_n,
            seed: u.seed,
            episodes: u.training.episodes,
            convergence_episode: u.training.convergence_episode,
            final_kappa_window: u.training.final_kappa_window_a,
            final_reward: u.training.final_reward_smoothed,
        }
    }
}

/// The four claims' per-seed values (seed order), from the modified-DQN runs.
pub fn claim_values(runs: &[SeedMetrics]) -> [Vec<f64>; 4] {
    let seeds: Vec<u64> = {
        let mut s: Vec<u64> = runs.iter().map(|r| r.seed).collect();
        s.sort_unstable();
        s.dedup();
        s
    };
    let mut levels: Vec<f64> = runs.iter().map(|r| r.tau_max_n).collect();
    levels.sort_by(f64::total_cmp);
    levels.dedup();
    let get = |seed: u64, delay: &str, tau: f64| {
        runs.iter()
            .find(|r| r.seed == seed && r.delay == delay && r.tau_max_n == tau)
    };
    let mut out: [Vec<f64>; 4] = Default::default();
    for &s in &seeds {
        let pairs: Vec<(&SeedMetrics, &SeedMetrics)> = levels
            .iter()
            .filter_map(|&t| Some((get(s, "none", t)?, get(s, "acoustic", t)?)))
            .collect();
        if pairs.is_empty() {
            continue;
        }
        let conv = |r: &SeedMetrics| f64::from(r.convergence_episode.unwrap_or(r.episodes));
        let d1: Vec<f64> = pairs.iter().map(|(a, b)| conv(b) - conv(a)).collect();
        out[0].extend(stats::mean(&d1));
        let d2: Vec<f64> = pairs
            .iter()
            .filter_map(|(a, b)| Some(b.final_kappa_window? - a.final_kappa_window?))
            .collect();
        out[1].extend(stats::mean(&d2));
        if pairs.len() >= 2 {
            let taus: Vec<f64> = pairs.iter().map(|(a, _)| a.tau_max_n).collect();
            let kappa: Option<Vec<f64>> = pairs
                .iter()
                .map(|(a, b)| Some(0.5 * (a.final_kappa_window? + b.final_kappa_window?)))
                .collect();
            if let Some(k) = kappa {
                out[2].extend(stats::slope(&taus, &k));
            }
            let rn: Vec<f64> = pairs.iter().map(|(a, _)| a.final_reward).collect();
            let ra: Vec<f64> = pairs.iter().map(|(_, b)| b.final_reward).collect();
            if let (Some(sn), Some(sa)) = (stats::slope(&taus, &rn), stats::slope(&taus, &ra)) {
                out[3].push(sa.abs() - sn.abs());
            }
        }
    }
    out
}

/// The claims' texts, what one seed contributes, and the sign the paper predicts.
const CLAIMS: [(&str, &str, f64); 4] = [
    (
        "consistency converges later with delay (the paper: about episode 1800 with delta = 0, 2300 with delay, of 5000)",
        "convergence episode with acoustic delay minus without, mean over the disturbance levels (no convergence counts as the run's last episode)",
        1.0,
    ),
    (
        "kappa is larger with delay than without",
        "final windowed kappa (tau-a) with acoustic delay minus without, mean over the levels",
        1.0,
    ),
    (
        "smaller disturbances give better consistency",
        "least-squares slope of the final windowed kappa (mean of both delay models) on tau_max, per N",
        -1.0,
    ),
    (
        "disturbances have a larger effect on rewards when there is delay",
        "|slope of the final smoothed reward on tau_max| with acoustic delay minus without, per N",
        1.0,
    ),
];

/// Seeds for 80 % power of a two-sided test at level `alpha` for standardized effect `d`:
/// the normal approximation plus one seed for the t distribution's tails, and never fewer than
/// the exact sign-flip test needs to reach `alpha` at all (2 / 2^n <= alpha).
fn seeds_for_power(d: f64, alpha: f64) -> Option<u32> {
    if !(d.is_finite() && d != 0.0) {
        return None;
    }
    // Normal quantiles from the t quantile at a huge df.
    let z_a = stats::student_t_quantile(1.0 - alpha / 2.0, 1e9);
    let z_b = stats::student_t_quantile(0.8, 1e9);
    let n = ((z_a + z_b) / d.abs()).powi(2) + 1.0;
    let exact_min = (1..64).find(|&k| 2.0 / 2f64.powi(k) <= alpha).unwrap_or(64);
    Some((libm::ceil(n).clamp(2.0, 1e6) as u32).max(exact_min as u32))
}

/// Judges SPEC 12's four claims on the modified-DQN runs (see the module's rules).
pub fn judge(runs: &[SeedMetrics]) -> Vec<Claim> {
    let values = claim_values(runs);
    let episodes = runs.iter().map(|r| r.episodes).max().unwrap_or(5000);
    let mut rng = Stream::new(0, RUN_SCOPE, "paper-sign-flip");
    let p: Vec<f64> = values
        .iter()
        .map(|v| stats::sign_flip_p(v, &mut rng))
        .collect();
    let p_holm = stats::holm(&p);
    let mut out = Vec::new();
    for (i, ((text, per_seed, sign), v)) in CLAIMS.iter().zip(values).enumerate() {
        let effect = stats::t_interval(&v, LEVEL);
        let mean = effect.map_or(0.0, |e| e.mean);
        let d = effect.and_then(|e| e.sd.filter(|s| *s > 0.0).map(|s| e.mean / s));
        let verdict = if p_holm[i] < ALPHA && mean * sign > 0.0 {
            Verdict::Supported
        } else if p_holm[i] < ALPHA && mean * sign < 0.0 {
            Verdict::Contradicted
        } else {
            Verdict::Inconclusive
        };
        let note = match v.len() {
            0 => "no seed has the cells this claim compares".to_string(),
            1 => "one seed: no test can decide, so the verdict is inconclusive".to_string(),
            n if 2.0 / f64::from(1u32 << n.min(20)) >= ALPHA / 4.0 => format!(
                "{n} seeds: even the most extreme outcome has p >= {:.4}, so no verdict can pass the Holm level",
                2.0 / f64::from(1u32 << n.min(20))
            ),
            _ => String::new(),
        };
        out.push(Claim {
            number: i as u32 + 1,
            text: text.to_string(),
            per_seed: per_seed.to_string(),
            test:
                "exact sign-flip test of mean 0 over seeds (two-sided), Holm across the four claims"
                    .into(),
            effect,
            standardized_effect: d,
            p: p[i],
            p_holm: p_holm[i],
            verdict,
            seeds_for_80_power: d.and_then(|d| seeds_for_power(d, ALPHA / 4.0)),
            paper_effect: (i == 0).then_some(500.0 * f64::from(episodes) / 5000.0),
            seeds_for_80_power_at_paper_effect: (i == 0)
                .then(|| {
                    let sd = effect.and_then(|e| e.sd).filter(|s| *s > 0.0)?;
                    seeds_for_power(500.0 * f64::from(episodes) / 5000.0 / sd, ALPHA / 4.0)
                })
                .flatten(),
            note,
            values: v,
        });
    }
    out
}

/// A metric's mean [interval] for the report.
pub fn fmt_interval(i: Option<&Interval>, digits: usize) -> String {
    match i {
        None => "-".into(),
        Some(i) => match (i.lo, i.hi) {
            (Some(lo), Some(hi)) => format!("{:.digits$} [{lo:.digits$}, {hi:.digits$}]", i.mean),
            _ => format!("{:.digits$}", i.mean),
        },
    }
}

fn interval(v: impl Iterator<Item = f64>) -> Option<Interval> {
    let v: Vec<f64> = v.filter(|x| x.is_finite()).collect();
    stats::t_interval(&v, LEVEL)
}

/// One row of a cell table: a team's metrics over the seeds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Row {
    pub delay: String,
    pub tau_max_n: f64,
    /// "modified", "baseline", or a reference team.
    pub team: String,
    pub seeds: usize,
    /// Runs whose convergence test fired, of `seeds` (training teams only).
    pub converged: Option<usize>,
    pub convergence_episode: Option<Interval>,
    pub final_kappa_window: Option<Interval>,
    pub final_kappa: Option<Interval>,
    pub final_reward: Option<Interval>,
    pub eval_capture_rate: Option<Interval>,
    pub eval_capture_slots: Option<Interval>,
    pub eval_kappa: Option<Interval>,
    pub eval_reward: Option<Interval>,
}

fn curve_row(
    delay: &str,
    tau: f64,
    team: &str,
    runs: &[&CurveSummary],
    evals: &[&OutcomeStats],
) -> Row {
    let conv: Vec<f64> = runs
        .iter()
        .filter_map(|c| c.convergence_episode.map(f64::from))
        .collect();
    let mut r = eval_row(delay, tau, team, evals);
    r.converged = (!runs.is_empty()).then_some(conv.len());
    r.convergence_episode = stats::t_interval(&conv, LEVEL);
    r.final_kappa_window = interval(runs.iter().filter_map(|c| c.final_kappa_window_a));
    r.final_kappa = interval(runs.iter().filter_map(|c| c.final_kappa_a));
    r.final_reward = interval(runs.iter().map(|c| c.final_reward_smoothed));
    r.seeds = r.seeds.max(runs.len());
    r
}

fn eval_row(delay: &str, tau: f64, team: &str, evals: &[&OutcomeStats]) -> Row {
    Row {
        delay: delay.into(),
        tau_max_n: tau,
        team: team.into(),
        seeds: evals.len(),
        converged: None,
        convergence_episode: None,
        final_kappa_window: None,
        final_kappa: None,
        final_reward: None,
        eval_capture_rate: interval(evals.iter().map(|e| e.capture_rate)),
        eval_capture_slots: interval(evals.iter().filter_map(|e| e.mean_capture_slots)),
        eval_kappa: interval(evals.iter().filter_map(|e| e.kappa_a)),
        eval_reward: interval(evals.iter().map(|e| e.mean_reward)),
    }
}

/// Every table row: per condition, the DQN variants, then the untrained network, the team that
/// never learns, pursuit and random turns.
pub fn rows(units: &[UnitResult], refs: &[ReferenceResult]) -> Vec<Row> {
    let mut conds: Vec<(String, f64)> = units
        .iter()
        .map(|u| (u.delay.clone(), u.tau_max_n))
        .collect();
    conds.sort_by(|a, b| {
        delay_rank(&a.0)
            .cmp(&delay_rank(&b.0))
            .then(a.1.total_cmp(&b.1))
    });
    conds.dedup();
    let mut out = Vec::new();
    for (d, t) in conds {
        let here: Vec<&UnitResult> = units
            .iter()
            .filter(|u| u.delay == d && u.tau_max_n == t)
            .collect();
        for variant in ["modified", "baseline"] {
            let v: Vec<&UnitResult> = here
                .iter()
                .copied()
                .filter(|u| u.variant == variant)
                .collect();
            if v.is_empty() {
                continue;
            }
            let runs: Vec<&CurveSummary> = v.iter().map(|u| &u.training).collect();
            let evals: Vec<&OutcomeStats> = v.iter().map(|u| &u.eval).collect();
            out.push(curve_row(&d, t, variant, &runs, &evals));
        }
        let m: Vec<&UnitResult> = here
            .iter()
            .copied()
            .filter(|u| u.variant == "modified")
            .collect();
        let base = if m.is_empty() { here.clone() } else { m };
        let untrained: Vec<&OutcomeStats> = base.iter().map(|u| &u.untrained).collect();
        out.push(eval_row(&d, t, "untrained network", &untrained));
        let nl: Vec<&CurveSummary> = base.iter().map(|u| &u.no_learning).collect();
        out.push(curve_row(&d, t, "never learns (training curve)", &nl, &[]));
        let r: Vec<&ReferenceResult> = refs
            .iter()
            .filter(|r| r.delay == d && r.tau_max_n == t)
            .collect();
        if !r.is_empty() {
            let p: Vec<&OutcomeStats> = r.iter().map(|r| &r.pursuit).collect();
            out.push(eval_row(&d, t, "pursuit", &p));
            let q: Vec<&OutcomeStats> = r.iter().map(|r| &r.random).collect();
            out.push(eval_row(&d, t, "random turns", &q));
        }
    }
    out
}

fn delay_rank(d: &str) -> u8 {
    match d {
        "none" => 0,
        "acoustic" => 1,
        _ => 2,
    }
}

/// The conditions of one (delay, level), over its seeds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ConditionRow {
    pub delay: String,
    pub tau_max_n: f64,
    pub seeds: usize,
    pub belief_age_mean_s: Option<Interval>,
    pub belief_age_p50_s: Option<Interval>,
    pub belief_age_p95_s: Option<Interval>,
    pub packets_emitted: u64,
    pub packets_decoded: u64,
    pub packets_lost: BTreeMap<String, u64>,
    pub delta_mean_s: Option<Interval>,
    pub delta_mean_slots: Option<Interval>,
    pub rms_displacement_m: Option<Interval>,
}

pub fn condition_rows(refs: &[ReferenceResult]) -> Vec<ConditionRow> {
    let mut conds: Vec<(String, f64)> = refs
        .iter()
        .map(|r| (r.delay.clone(), r.tau_max_n))
        .collect();
    conds.sort_by(|a, b| {
        delay_rank(&a.0)
            .cmp(&delay_rank(&b.0))
            .then(a.1.total_cmp(&b.1))
    });
    conds.dedup();
    conds
        .into_iter()
        .map(|(d, t)| {
            let r: Vec<&Conditions> = refs
                .iter()
                .filter(|r| r.delay == d && r.tau_max_n == t)
                .map(|r| &r.conditions)
                .collect();
            let mut lost = BTreeMap::new();
            for c in &r {
                for (k, v) in &c.packets_lost {
                    *lost.entry(k.clone()).or_insert(0) += v;
                }
            }
            ConditionRow {
                delay: d,
                tau_max_n: t,
                seeds: r.len(),
                belief_age_mean_s: interval(r.iter().map(|c| c.belief_age_mean_s)),
                belief_age_p50_s: interval(r.iter().map(|c| c.belief_age_p50_s)),
                belief_age_p95_s: interval(r.iter().map(|c| c.belief_age_p95_s)),
                packets_emitted: r.iter().map(|c| c.packets_emitted).sum(),
                packets_decoded: r.iter().map(|c| c.packets_decoded).sum(),
                packets_lost: lost,
                delta_mean_s: interval(r.iter().map(|c| c.delta_mean_s)),
                delta_mean_slots: interval(r.iter().map(|c| c.delta_mean_slots)),
                rms_displacement_m: interval(r.iter().map(|c| c.rms_displacement_m)),
            }
        })
        .collect()
}

/// The report's markdown: the tables with their reference rows, the conditions, the claims.
pub fn report_markdown(
    header: &str,
    rows: &[Row],
    conditions: &[ConditionRow],
    claims: &[Claim],
    plots: &[(String, String)],
    sections: &[String],
) -> String {
    let mut s = String::new();
    s.push_str("# uwhunt paper: Fig. 3 reproduced\n\n");
    s.push_str(header);
    s.push('\n');
    let f = fmt_interval;
    let mut delays: Vec<&str> = rows.iter().map(|r| r.delay.as_str()).collect();
    delays.dedup();
    for d in delays {
        s.push_str(&format!(
            "\n## delta: {}\n\nMean over seeds [95 % t interval]. Training columns are the end of each training run (epsilon-greedy); eval columns are the greedy evaluation episodes.\n\n| tau_max (N) | team | seeds | converged | convergence episode | final windowed kappa | final cumulative kappa | final reward (smoothed) | eval capture rate | eval capture time (slots) | eval kappa | eval reward |\n|---|---|---|---|---|---|---|---|---|---|---|---|\n",
            if d == "none" { "0 (delay model none)" } else { d }
        ));
        for r in rows.iter().filter(|r| r.delay == d) {
            s.push_str(&format!(
                "| {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} |\n",
                r.tau_max_n,
                r.team,
                r.seeds,
                r.converged
                    .map_or("-".into(), |c| format!("{c}/{}", r.seeds)),
                f(r.convergence_episode.as_ref(), 0),
                f(r.final_kappa_window.as_ref(), 4),
                f(r.final_kappa.as_ref(), 4),
                f(r.final_reward.as_ref(), 2),
                f(r.eval_capture_rate.as_ref(), 3),
                f(r.eval_capture_slots.as_ref(), 1),
                f(r.eval_kappa.as_ref(), 4),
                f(r.eval_reward.as_ref(), 2),
            ));
        }
    }
    let spread: Vec<&Row> = rows
        .iter()
        .filter(|r| (r.team == "modified" || r.team == "baseline") && r.seeds >= 2)
        .collect();
    if !spread.is_empty() {
        s.push_str("\n## Seed-to-seed spread\n\nThe standard deviation across seeds of each DQN metric (what a single-seed comparison is up against).\n\n| delay | tau_max (N) | DQN | seeds | convergence episode | final windowed kappa | final reward | eval capture rate | eval kappa | eval reward |\n|---|---|---|---|---|---|---|---|---|---|\n");
        let sd = |i: &Option<Interval>, digits: usize| {
            i.and_then(|i| i.sd)
                .map_or("-".to_string(), |v| format!("{v:.digits$}"))
        };
        for r in spread {
            s.push_str(&format!(
                "| {} | {} | {} | {} | {} | {} | {} | {} | {} | {} |\n",
                r.delay,
                r.tau_max_n,
                r.team,
                r.seeds,
                sd(&r.convergence_episode, 0),
                sd(&r.final_kappa_window, 4),
                sd(&r.final_reward, 2),
                sd(&r.eval_capture_rate, 3),
                sd(&r.eval_kappa, 4),
                sd(&r.eval_reward, 2),
            ));
        }
    }
    if !conditions.is_empty() {
        s.push_str("\n## Conditions (measured from the pursuit team's evaluation episodes)\n\nBelief ages: every UUV's beliefs of every other node at every decision. delta: the paper's average delay (Eq. 7) at the decisions, in s and in whole slots. RMS displacement: distance of the UUVs from where the same episodes (same seed and policy) put them without disturbance, over the slots both runs reach. Mean over seeds [95 % interval]; packet counts summed over seeds.\n\n| delay | tau_max (N) | seeds | belief age mean (s) | p50 (s) | p95 (s) | packets emitted | decoded | lost (by reason) | delta (s) | delta (slots) | RMS displacement (m) |\n|---|---|---|---|---|---|---|---|---|---|---|---|\n");
        for c in conditions {
            let lost = if c.packets_lost.is_empty() {
                "0".to_string()
            } else {
                c.packets_lost
                    .iter()
                    .map(|(k, v)| format!("{k} {v}"))
                    .collect::<Vec<_>>()
                    .join(", ")
            };
            s.push_str(&format!(
                "| {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} |\n",
                c.delay,
                c.tau_max_n,
                c.seeds,
                f(c.belief_age_mean_s.as_ref(), 3),
                f(c.belief_age_p50_s.as_ref(), 3),
                f(c.belief_age_p95_s.as_ref(), 3),
                c.packets_emitted,
                c.packets_decoded,
                lost,
                f(c.delta_mean_s.as_ref(), 4),
                f(c.delta_mean_slots.as_ref(), 3),
                f(c.rms_displacement_m.as_ref(), 2),
            ));
        }
    }
    for extra in sections {
        s.push_str(extra);
    }
    s.push_str("\n## The paper's claims (SPEC 12)\n\nEach claim: one value per seed from the modified-DQN runs of that seed (paired across cells), the exact sign-flip test of mean 0 (two-sided), Holm's correction across the four claims at a family-wise 5 %. Supported or contradicted only when the corrected p is under 0.05, by the sign of the mean; inconclusive otherwise. The rules were fixed, and calibrated on null data (at most 5 % false verdicts per claim; a planted effect of 1.5 seed-SDs found at least 80 % of the time with 10 seeds), before any result was seen.\n\n");
    for c in claims {
        s.push_str(&format!(
            "{}. **{}**: **{}**. Per seed: {}. {} seeds; mean {} (standardized {}); sign-flip p = {:.4}, Holm p = {:.4}.{}{}\n",
            c.number,
            c.text,
            c.verdict.as_str(),
            c.per_seed,
            c.values.len(),
            fmt_interval(c.effect.as_ref(), 4),
            c.standardized_effect.map_or("-".into(), |d| format!("{d:.2}")),
            c.p,
            c.p_holm,
            c.seeds_for_80_power.map_or(String::new(), |n| format!(
                " At this effect, about {n} seeds would give 80 % power (normal approximation, at least the exact test's minimum)."
            )) + &c.seeds_for_80_power_at_paper_effect.map_or(String::new(), |n| format!(
                " At the paper's effect ({:.0} episodes) and this spread, about {n} seeds.",
                c.paper_effect.unwrap_or(0.0)
            )),
            if c.note.is_empty() {
                String::new()
            } else {
                format!(" Note: {}.", c.note)
            },
        ));
    }
    if !plots.is_empty() {
        s.push_str("\n## Plots\n\n");
        for (title, file) in plots {
            s.push_str(&format!("![{title}]({file})\n\n"));
        }
    }
    s
}

pub mod plots;

#[cfg(test)]
mod tests;
