//! The report's tables: rows of the cells and reference teams with their intervals, and the
//! conditions each cell ran under.

use super::*;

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

pub(super) fn interval(v: impl Iterator<Item = f64>) -> Option<Interval> {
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

pub(super) fn curve_row(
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

pub(super) fn eval_row(delay: &str, tau: f64, team: &str, evals: &[&OutcomeStats]) -> Row {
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

pub(super) fn delay_rank(d: &str) -> u8 {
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
