//! The judgement of a sweep, pure: per-seed values in, manipulation checks, hypotheses'
//! verdicts and rliable's aggregate views out. The rules are [`super::file::RULES`], fixed
//! before any result and part of the pre-registration digest:
//!
//! - **Manipulation checks** come first. For every factor, the reference team's responses
//!   (`experiment.checks`), per seed averaged over the other factors' levels, are tested across
//!   the factor's levels: over a numeric factor by the trend test (per-seed least-squares slope,
//!   exact sign-flip test), otherwise every level against the first (paired sign-flip tests).
//!   Holm within the factor at alpha: the factor *acts* when any test is significant, and
//!   otherwise "did not act here".
//! - **Hypotheses**: one value per seed (a contrast's mean difference over the selected cells,
//!   or a trend's slope), the exact sign-flip test, Holm over the file's testable hypotheses at
//!   alpha. Supported: significant in the expected direction; contradicted: significant against
//!   it; inconclusive otherwise (always under three seeds). A hypothesis resting on a factor
//!   that did not act is "not testable here" and takes no part in Holm's family.
//! - Intervals: the 95 % percentile bootstrap over seeds (10 000 resamples from the stream
//!   `stats-bootstrap`), which stays inside the quantity's range.

use std::collections::BTreeMap;

use serde::Serialize;

use super::Response;
use super::file::{Expect, Experiment, Hypothesis, TestKind};
use crate::core::rng::Stream;
use crate::learn::aggregate::{self, Estimate};
use crate::learn::stats;

/// Values `[treatment][condition][seed]` per response, and the reference team's
/// `[condition][seed]`.
#[derive(Debug, Clone, Default)]
pub struct Data {
    pub values: BTreeMap<Response, Vec<Vec<Vec<Option<f64>>>>>,
    pub reference: BTreeMap<Response, Vec<Vec<Option<f64>>>>,
}

impl Data {
    pub fn get(&self, r: Response, t: usize, c: usize, s: usize) -> Option<f64> {
        self.values
            .get(&r)?
            .get(t)?
            .get(c)?
            .get(s)
            .copied()
            .flatten()
    }
    fn reference(&self, r: Response, c: usize, s: usize) -> Option<f64> {
        self.reference.get(&r)?.get(c)?.get(s).copied().flatten()
    }
}

/// The family-wise and interval levels.
pub const LEVEL: f64 = 0.95;

/// What a bootstrap or permutation stream serves.
#[derive(Debug, Clone, Copy)]
pub enum Scope {
    /// A manipulation check's test (a, b: factor, level or 0xFFFF for the effect).
    Check,
    /// A hypothesis (a: its index).
    Hypothesis,
    /// A cell's mean (a: treatment, b: condition).
    Cell,
    /// An aggregate view (a: treatment).
    Aggregate,
}

/// The scope of a stream: fixed by what it serves (the response by its place in
/// [`Response::ALL`], not among the responses present), so adding a treatment or a response
/// moves no other interval.
pub fn scope(what: Scope, r: Response, a: usize, b: usize) -> u64 {
    let ri = Response::ALL.iter().position(|x| *x == r).unwrap_or(63) as u64;
    let kind = what as u64;
    (kind << 60) | (ri << 52) | (((a as u64) & 0x3_ffff) << 26) | ((b as u64) & 0x3ff_ffff)
}

fn bootstrap(x: &[f64], scope: u64) -> Option<Estimate> {
    aggregate::bootstrap_mean(x, LEVEL, &mut Stream::new(0, scope, "stats-bootstrap"))
}

fn sign_flip(x: &[f64], scope: u64) -> f64 {
    stats::sign_flip_p(x, &mut Stream::new(0, scope, "stats-permutation"))
}

/// Per seed, the mean of `f(condition, seed)` over the selected conditions at each selected
/// level of factor `fi` (`[seed][k]`, k over `levels`); None at a level where the seed lacks
/// the response in one of them.
fn marginal(
    conditions: &[Vec<usize>],
    fi: usize,
    levels: &[usize],
    selected: &[Option<Vec<usize>>],
    seeds: usize,
    f: &dyn Fn(usize, usize) -> Option<f64>,
) -> Vec<Vec<Option<f64>>> {
    (0..seeds)
        .map(|s| {
            levels
                .iter()
                .map(|&k| {
                    // Every selected condition at this level, or none: a seed that lacks one
                    // would average other cells than the other seeds.
                    let v: Option<Vec<f64>> = conditions
                        .iter()
                        .enumerate()
                        .filter(|(_, c)| c[fi] == k && in_selection(c, selected, Some(fi)))
                        .map(|(ci, _)| f(ci, s))
                        .collect();
                    stats::mean(&v?)
                })
                .collect()
        })
        .collect()
}

/// Whether condition `c` is in the selection (ignoring factor `except`).
fn in_selection(c: &[usize], selected: &[Option<Vec<usize>>], except: Option<usize>) -> bool {
    c.iter().enumerate().all(|(f, k)| {
        Some(f) == except
            || selected
                .get(f)
                .and_then(|s| s.as_ref())
                .is_none_or(|s| s.contains(k))
    })
}

mod checks;

pub use checks::*;

/// A hypothesis's verdict.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Verdict {
    Supported,
    Contradicted,
    Inconclusive,
    /// A factor it rests on did not act on the reference team.
    NotTestableHere,
}

impl Verdict {
    pub fn as_str(self) -> &'static str {
        match self {
            Verdict::Supported => "supported",
            Verdict::Contradicted => "contradicted",
            Verdict::Inconclusive => "inconclusive",
            Verdict::NotTestableHere => "not testable here",
        }
    }
}

/// A judged hypothesis.
#[derive(Debug, Clone, Serialize)]
pub struct Judged {
    pub name: String,
    pub text: String,
    pub test: TestKind,
    pub response: String,
    pub treatment: String,
    pub versus: Option<String>,
    pub factor: Option<String>,
    /// A contrast between two levels of `factor`: their labels.
    pub between: Option<(String, String)>,
    /// The levels it reads, of each factor it restricts (`delay = 10, 20`).
    pub at: Vec<String>,
    pub expect: Expect,
    pub rests_on: Vec<String>,
    /// The per-seed values (slopes or differences), in seed order (seeds without one left out).
    pub values: Vec<f64>,
    pub effect: Option<Estimate>,
    pub p: Option<f64>,
    pub p_holm: Option<f64>,
    pub verdict: Verdict,
    /// rliable's probability that the treatment beats `versus` (contrasts; the selected
    /// conditions are the tasks, the seeds the runs).
    pub probability_of_improvement: Option<f64>,
    /// Seeds for 80 % power at the file's expected effect and seed SD (when it gives both).
    pub seeds_for_80_power: Option<u32>,
    pub note: String,
}

/// The per-seed values of a hypothesis.
fn hypothesis_values(
    h: &Hypothesis,
    exp: &Experiment,
    conditions: &[Vec<usize>],
    d: &Data,
) -> Vec<f64> {
    let n = exp.seeds.len();
    let value = |c: usize, s: usize| -> Option<f64> {
        let a = d.get(h.response, h.treatment, c, s)?;
        match h.versus {
            Some(v) => Some(a - d.get(h.response, v, c, s)?),
            None => Some(a),
        }
    };
    match (h.test, h.factor) {
        (TestKind::Trend, Some(fi)) => {
            let f = &exp.factors[fi];
            let levels: Vec<usize> = h.at[fi]
                .clone()
                .unwrap_or_else(|| (0..f.levels.len()).collect());
            let x: Vec<f64> = levels.iter().filter_map(|&k| f.levels[k].value).collect();
            marginal(conditions, fi, &levels, &h.at, n, &value)
                .iter()
                .filter(|y| y.iter().all(Option::is_some))
                .filter_map(|y| aggregate::seed_slope(&x, y))
                .collect()
        }
        (TestKind::Contrast, Some(fi)) if h.between.is_some() => {
            let (a, b) = h.between.unwrap_or((0, 0));
            marginal(conditions, fi, &[a, b], &h.at, n, &value)
                .iter()
                .filter_map(|y| Some(y[0]? - y[1]?))
                .collect()
        }
        _ => (0..n)
            .filter_map(|s| {
                let v: Option<Vec<f64>> = conditions
                    .iter()
                    .enumerate()
                    .filter(|(_, c)| in_selection(c, &h.at, None))
                    .map(|(ci, _)| value(ci, s))
                    .collect();
                stats::mean(&v?)
            })
            .collect(),
    }
}

/// rliable's probability of improvement of a contrast's treatment over `versus` (a plain
/// contrast of two treatments only: it says nothing of a trend or of two levels).
fn poi(h: &Hypothesis, exp: &Experiment, conditions: &[Vec<usize>], d: &Data) -> Option<f64> {
    if h.test != TestKind::Contrast || h.between.is_some() {
        return None;
    }
    let v = h.versus?;
    let tasks = |t: usize| -> Vec<Vec<f64>> {
        conditions
            .iter()
            .enumerate()
            .filter(|(_, c)| in_selection(c, &h.at, None))
            .map(|(ci, _)| {
                (0..exp.seeds.len())
                    .filter_map(|s| d.get(h.response, t, ci, s))
                    .collect()
            })
            .collect()
    };
    aggregate::probability_of_improvement(&tasks(h.treatment), &tasks(v))
}

/// Judges the file's hypotheses after the manipulation checks (see the module's rules).
pub fn judge(
    exp: &Experiment,
    conditions: &[Vec<usize>],
    d: &Data,
    checks: &[Check],
) -> Vec<Judged> {
    let mut out: Vec<Judged> = exp
        .hypotheses
        .iter()
        .enumerate()
        .map(|(i, h)| judge_one(i, h, exp, conditions, d, checks))
        .collect();
    let family: Vec<usize> = (0..out.len()).filter(|&i| out[i].p.is_some()).collect();
    let adj = stats::holm(
        &family
            .iter()
            .map(|&i| out[i].p.unwrap_or(1.0))
            .collect::<Vec<_>>(),
    );
    for (&i, a) in family.iter().zip(adj) {
        let j = &mut out[i];
        j.p_holm = Some(a);
        let mean = j.effect.as_ref().map_or(0.0, |e| e.value);
        let want = match j.expect {
            Expect::Increase => mean > 0.0,
            Expect::Decrease => mean < 0.0,
        };
        j.verdict = if j.values.len() < aggregate::MIN_SEEDS_FOR_INTERVAL
            || a >= exp.alpha
            || mean == 0.0
        {
            Verdict::Inconclusive
        } else if want {
            Verdict::Supported
        } else {
            Verdict::Contradicted
        };
    }
    out
}

/// Why a hypothesis is not judged as usual, and the seeds it left out.
fn judged_note(dead: &[&str], thin: &[&str], n: usize, seeds: usize) -> String {
    let mut note = if !dead.is_empty() {
        format!("rests on {}, which did not act here", dead.join(", "))
    } else if !thin.is_empty() {
        format!(
            "inconclusive whatever its test says: the manipulation check of {} had too few seeds \
             to show the factor acts",
            thin.join(", ")
        )
    } else {
        String::new()
    };
    if n < seeds {
        note.push_str(&format!(
            "{}{} of {seeds} seeds left out: they lack the response in a cell the test reads",
            if note.is_empty() { "" } else { "; " },
            seeds - n,
        ));
    }
    note
}

/// One hypothesis's values, interval and p before Holm (or "not testable here").
fn judge_one(
    i: usize,
    h: &Hypothesis,
    exp: &Experiment,
    conditions: &[Vec<usize>],
    d: &Data,
    checks: &[Check],
) -> Judged {
    let values = hypothesis_values(h, exp, conditions, d);
    let names = |state: Acted| -> Vec<&str> {
        h.rests_on
            .iter()
            .filter(|&&f| checks[f].acted == state)
            .map(|&f| exp.factors[f].name.as_str())
            .collect()
    };
    let (dead, thin) = (names(Acted::DidNotAct), names(Acted::TooFewSeeds));
    let testable = dead.is_empty();
    let scope = scope(Scope::Hypothesis, h.response, i, 0);
    let note = judged_note(&dead, &thin, values.len(), exp.seeds.len());
    let name = |f: usize| exp.factors[f].name.clone();
    Judged {
        name: h.name.clone(),
        text: h.text.clone(),
        test: h.test,
        response: h.response.name().into(),
        treatment: exp.treatments[h.treatment].name.clone(),
        versus: h.versus.map(|v| exp.treatments[v].name.clone()),
        factor: h.factor.map(name),
        between: h.factor.zip(h.between).map(|(f, (a, b))| {
            let l = &exp.factors[f].levels;
            (l[a].label.clone(), l[b].label.clone())
        }),
        at: h
            .at
            .iter()
            .enumerate()
            .filter_map(|(f, l)| {
                let l = l.as_ref()?;
                let labels: Vec<&str> = l
                    .iter()
                    .map(|&k| exp.factors[f].levels[k].label.as_str())
                    .collect();
                Some(format!("{} = {}", name(f), labels.join(", ")))
            })
            .collect(),
        expect: h.expect,
        rests_on: h.rests_on.iter().map(|&f| name(f)).collect(),
        effect: bootstrap(&values, scope),
        p: (testable && thin.is_empty()).then(|| sign_flip(&values, scope)),
        p_holm: None,
        verdict: if testable {
            Verdict::Inconclusive
        } else {
            Verdict::NotTestableHere
        },
        probability_of_improvement: poi(h, exp, conditions, d),
        seeds_for_80_power: match (h.effect, h.seed_sd) {
            (Some(e), Some(sd)) => crate::learn::paper::seeds_for_power(e / sd, exp.alpha),
            _ => None,
        },
        note,
        values,
    }
}

/// rliable's aggregate views of one response for one treatment: the IQM over every seed of
/// every condition (the conditions are the tasks) with its stratified bootstrap interval, and
/// the performance profile at [`PROFILE_TAUS`] (rates only).
#[derive(Debug, Clone, Serialize)]
pub struct Aggregate {
    pub response: String,
    pub treatment: String,
    pub iqm: Option<Estimate>,
    pub profile: Option<Vec<f64>>,
}

/// The thresholds of the performance profiles of rates.
pub const PROFILE_TAUS: [f64; 5] = [0.0, 0.25, 0.5, 0.75, 0.9];

/// The aggregate views of every response each treatment has.
pub fn aggregates(exp: &Experiment, d: &Data) -> Vec<Aggregate> {
    let mut out = Vec::new();
    for (&r, by_t) in &d.values {
        for (t, by_c) in by_t.iter().enumerate() {
            let tasks: Vec<Vec<f64>> = by_c
                .iter()
                .map(|s| s.iter().flatten().copied().collect())
                .collect();
            if tasks.iter().all(Vec::is_empty) {
                continue;
            }
            let mut rng = Stream::new(0, scope(Scope::Aggregate, r, t, 0), "stats-bootstrap");
            out.push(Aggregate {
                response: r.name().into(),
                treatment: exp.treatments[t].name.clone(),
                iqm: aggregate::iqm_stratified(&tasks, aggregate::BOOTSTRAP_REPS, LEVEL, &mut rng),
                profile: r
                    .is_rate()
                    .then(|| aggregate::performance_profile(&tasks, &PROFILE_TAUS)),
            });
        }
    }
    out
}

#[cfg(test)]
mod tests;
