//! The report of a sweep: every unit verified and read (as `paper report` does), the per-seed
//! responses of every treatment and condition gathered, the manipulation checks, the
//! hypotheses' verdicts and rliable's views ([`super::analysis`]), written as report.md,
//! report.json and the dose-response figures.

use std::collections::BTreeMap;
use std::path::Path;

use serde::Serialize;

use super::analysis::{self, Aggregate, Check, Data, Judged};
use super::{Response, Sweep, TreatmentKind};
use crate::experiment::paper::{EVAL_SEED_OFFSET, Grid, PaperError, Report, add, read_units};
use crate::learn::aggregate::{self, Estimate};
use crate::learn::paper::{CurveSummary, OutcomeStats, ReferenceResult, UnitResult};
use crate::record::grid::UnitKind;

/// What `sweep --json` prints and report.json holds.
#[derive(Debug, Serialize)]
struct SweepOutput<'a> {
    experiment: &'a str,
    hypotheses_digest: &'a str,
    plan_digest: &'a str,
    exploratory: bool,
    seeds: &'a [u64],
    tuning_seeds: &'a [u64],
    episodes: u32,
    eval_episodes: u32,
    alpha: f64,
    config_digest: String,
    conditions: Vec<String>,
    treatments: Vec<String>,
    checks: &'a [Check],
    hypotheses: &'a [Judged],
    cells: Vec<CellRow>,
    aggregates: &'a [Aggregate],
    runs: &'a [UnitResult],
    references: &'a [ReferenceResult],
}

/// One response of one treatment in one condition, over the seeds.
#[derive(Debug, Serialize)]
struct CellRow {
    response: String,
    treatment: String,
    condition: String,
    /// Per seed (None: not defined for that seed, e.g. a capture time without a capture).
    values: Vec<Option<f64>>,
    mean: Option<Estimate>,
}

fn outcome(r: Response, o: &OutcomeStats) -> Option<f64> {
    let n = f64::from(o.episodes.max(1));
    match r {
        Response::CaptureRate => Some(o.capture_rate),
        Response::CaptureTime => o.mean_capture_slots,
        Response::CollisionRate => Some(f64::from(o.collisions) / n),
        Response::EscapeRate => Some(f64::from(o.escapes) / n),
        Response::BeliefAge => Some(o.mean_belief_age_s),
        _ => None,
    }
}

fn curve(r: Response, c: &CurveSummary) -> Option<f64> {
    match r {
        Response::FinalKappa => c.final_kappa_window_a,
        Response::FinalReward => Some(c.final_reward_smoothed),
        // A run that does not converge counts as converging at its end (as the paper's claims).
        Response::ConvergenceEpisode => {
            Some(f64::from(c.convergence_episode.unwrap_or(c.episodes)))
        }
        _ => None,
    }
}

/// A response of a reference unit's team (pursuit, whose episodes also measure the packets,
/// or random turns).
fn reference_value(r: Response, p: &ReferenceResult, team: TreatmentKind) -> Option<f64> {
    match (team, r) {
        (TreatmentKind::Pursuit, Response::PacketsLost) => {
            // A loss is counted per reception (each receiver of a packet), as a decode is.
            let lost: u64 = p.conditions.packets_lost.values().sum();
            let receptions = lost + p.conditions.packets_decoded;
            (receptions > 0).then(|| lost as f64 / receptions as f64)
        }
        (TreatmentKind::Pursuit, _) => outcome(r, &p.pursuit),
        _ => outcome(r, &p.random),
    }
}

/// The units' results by (kind, config digest).
struct Results<'a> {
    runs: BTreeMap<String, &'a UnitResult>,
    refs: BTreeMap<String, &'a ReferenceResult>,
}

impl Results<'_> {
    fn value(
        &self,
        g: &Grid,
        s: &Sweep,
        r: Response,
        t: usize,
        c: usize,
        seed: u64,
    ) -> Option<f64> {
        let digest = |cell: usize| {
            let mut cfg = g.cells[cell].cfg.clone();
            cfg.run.seed = seed;
            cfg.digest()
        };
        let tr = &s.exp.treatments[t];
        let run =
            |of: usize| s.run_cell[c][of].and_then(|cell| self.runs.get(&digest(cell)).copied());
        let reference = || self.refs.get(&digest(s.ref_cell[c])).copied();
        let base = match tr.kind {
            TreatmentKind::Dqn => {
                let u = run(t)?;
                outcome(r, &u.eval).or_else(|| curve(r, &u.training))
            }
            TreatmentKind::Untrained => outcome(r, &run(tr.of?)?.untrained),
            TreatmentKind::NeverLearns => curve(r, &run(tr.of?)?.no_learning),
            TreatmentKind::Pursuit => reference_value(r, reference()?, TreatmentKind::Pursuit),
            TreatmentKind::Random => reference_value(r, reference()?, TreatmentKind::Random),
        };
        if r == Response::CaptureTimeVsPursuit {
            let own = self.value(g, s, Response::CaptureTime, t, c, seed)?;
            let pursuit = reference()?.pursuit.mean_capture_slots?;
            return (pursuit > 0.0).then(|| own / pursuit);
        }
        base
    }
}

/// The per-seed responses of every treatment and condition, and of the reference team.
fn gather(g: &Grid, s: &Sweep, res: &Results) -> Data {
    let mut d = Data::default();
    let seeds = &s.exp.seeds;
    for r in Response::ALL {
        let by_t: Vec<Vec<Vec<Option<f64>>>> = (0..s.exp.treatments.len())
            .map(|t| {
                (0..s.conditions.len())
                    .map(|c| {
                        seeds
                            .iter()
                            .map(|&seed| res.value(g, s, r, t, c, seed))
                            .collect()
                    })
                    .collect()
            })
            .collect();
        if by_t.iter().flatten().flatten().any(Option::is_some) {
            d.values.insert(r, by_t);
        }
    }
    for &r in &s.exp.checks {
        let rows: Vec<Vec<Option<f64>>> = (0..s.conditions.len())
            .map(|c| {
                seeds
                    .iter()
                    .map(|&seed| {
                        let p = res.refs.get(&{
                            let mut cfg = g.cells[s.ref_cell[c]].cfg.clone();
                            cfg.run.seed = seed;
                            cfg.digest()
                        })?;
                        reference_value(r, p, s.exp.reference)
                    })
                    .collect()
            })
            .collect();
        d.reference.insert(r, rows);
    }
    d
}

/// Reads every unit of a sweep's plan and writes its report (see the module).
pub fn report(dir: &Path, g: &Grid) -> Result<Report, PaperError> {
    let s = g
        .sweep
        .as_deref()
        .ok_or_else(|| PaperError::Invalid("not a sweep's plan".into()))?;
    let (units, _curves, refs) = read_units(dir, g)?;
    let res = by_digest(g, &units, &refs);
    let data = gather(g, s, &res);
    let checks = analysis::manipulation_checks(&s.exp, &s.conditions, &data);
    let judged = analysis::judge(&s.exp, &s.conditions, &data, &checks);
    let aggs = analysis::aggregates(&s.exp, &data);
    let cells = cell_rows(s, &data);
    // The figures, report.json and report.md appear together, report.md last, after sweep.rrd.
    let mut files = crate::record::FileSet::default();
    let figures = super::plots::write_figures((dir, &mut files), s, &data)?;
    let rrd = super::plots::write_rrd(dir, s, &data, &g.plan.plan_digest)?;
    let md = markdown(g, s, &checks, &judged, &cells, &aggs, &figures);
    let out = SweepOutput {
        experiment: &s.exp.name,
        hypotheses_digest: g
            .plan
            .experiment
            .as_ref()
            .map_or(&s.exp.hypotheses_digest, |e| &e.hypotheses_digest),
        plan_digest: &g.plan.plan_digest,
        exploratory: s.exploratory,
        seeds: &s.exp.seeds,
        tuning_seeds: &s.exp.tuning_seeds,
        episodes: s.exp.episodes,
        eval_episodes: s.exp.eval_episodes,
        alpha: s.exp.alpha,
        config_digest: g.base.digest(),
        conditions: s
            .conditions
            .iter()
            .map(|c| s.exp.condition_name(c))
            .collect(),
        treatments: s.exp.treatments.iter().map(|t| t.name.clone()).collect(),
        checks: &checks,
        hypotheses: &judged,
        cells,
        aggregates: &aggs,
        runs: &units,
        references: &refs,
    };
    let json = serde_json::to_string_pretty(&out).map_err(|e| PaperError::Step {
        what: "cannot encode the results".into(),
        source: Box::new(e),
    })?;
    add(&mut files, &dir.join("report.json"), json.as_bytes())?;
    add(&mut files, &dir.join("report.md"), md.as_bytes())?;
    files.commit().map_err(|e| PaperError::Step {
        what: format!("cannot write the report in {}", dir.display()),
        source: Box::new(e),
    })?;
    Ok(Report {
        md,
        json,
        dir: dir.to_path_buf(),
        rrd,
        runs: g.runs(),
        cells: g.cells.len() - s.conditions.len(),
        seeds: s.exp.seeds.len(),
        episodes: s.exp.episodes,
        sweep: true,
    })
}

/// Every unit's result by its config digest, in the plan's order.
fn by_digest<'a>(g: &Grid, units: &'a [UnitResult], refs: &'a [ReferenceResult]) -> Results<'a> {
    let mut res = Results {
        runs: BTreeMap::new(),
        refs: BTreeMap::new(),
    };
    let mut run_ix = units.iter();
    let mut ref_ix = refs.iter();
    for u in &g.plan.units {
        match u.kind {
            UnitKind::Run => {
                if let Some(r) = run_ix.next() {
                    res.runs.insert(u.config_digest.clone(), r);
                }
            }
            UnitKind::Reference => {
                if let Some(r) = ref_ix.next() {
                    res.refs.insert(u.config_digest.clone(), r);
                }
            }
        }
    }
    res
}

fn cell_rows(s: &Sweep, d: &Data) -> Vec<CellRow> {
    let mut out = Vec::new();
    for (&r, by_t) in &d.values {
        for (t, by_c) in by_t.iter().enumerate() {
            for (c, v) in by_c.iter().enumerate() {
                if v.iter().all(Option::is_none) {
                    continue;
                }
                let present: Vec<f64> = v.iter().flatten().copied().collect();
                let mut rng = crate::core::rng::Stream::new(
                    0,
                    analysis::scope(analysis::Scope::Cell, r, t, c),
                    "stats-bootstrap",
                );
                out.push(CellRow {
                    response: r.name().into(),
                    treatment: s.exp.treatments[t].name.clone(),
                    condition: s.exp.condition_name(&s.conditions[c]),
                    values: v.clone(),
                    mean: aggregate::bootstrap_mean(&present, analysis::LEVEL, &mut rng),
                });
            }
        }
    }
    out
}

fn p_show(p: Option<f64>) -> String {
    p.map_or("-".into(), |p| {
        if p < 0.001 {
            format!("{p:.1e}")
        } else {
            format!("{p:.3}")
        }
    })
}

fn est(e: &Option<Estimate>) -> String {
    e.as_ref().map_or("-".into(), |e| e.show(3))
}

mod text;

use text::markdown;
