//! The manipulation checks: what each factor did to the reference team.

use super::*;

/// One test of a manipulation check.
#[derive(Debug, Clone, Serialize)]
pub struct CheckTest {
    pub response: String,
    /// "trend over LEVELS" or "LEVEL vs FIRST".
    pub comparison: String,
    /// The reference team's mean at each level (over seeds, with its interval).
    pub levels: Vec<Option<Estimate>>,
    /// The per-seed slope or difference.
    pub effect: Option<Estimate>,
    pub p: f64,
    pub p_holm: f64,
}

/// What a factor's manipulation check found.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Acted {
    /// A test of the check is significant after Holm.
    Acts,
    /// None is, with seeds enough that one could have been.
    DidNotAct,
    /// Too few seeds for any of its tests to reach alpha after Holm (the smallest p of the
    /// exact sign-flip test is 2 / 2^n): the check cannot tell, and every hypothesis resting on
    /// the factor is inconclusive (it takes no part in Holm's family).
    TooFewSeeds,
}

impl Acted {
    pub fn as_str(self) -> &'static str {
        match self {
            Acted::Acts => "acts",
            Acted::DidNotAct => "did not act here",
            Acted::TooFewSeeds => "too few seeds to check",
        }
    }
}

/// A factor's manipulation check.
#[derive(Debug, Clone, Serialize)]
pub struct Check {
    pub factor: String,
    pub team: String,
    pub acted: Acted,
    pub tests: Vec<CheckTest>,
}

/// The manipulation check of every factor (see the module's rules).
pub fn manipulation_checks(exp: &Experiment, conditions: &[Vec<usize>], d: &Data) -> Vec<Check> {
    let n = exp.seeds.len();
    let all: Vec<Option<Vec<usize>>> = vec![None; exp.factors.len()];
    let mut out = Vec::new();
    for (fi, f) in exp.factors.iter().enumerate() {
        let levels: Vec<usize> = (0..f.levels.len()).collect();
        let mut tests = Vec::new();
        for &r in &exp.checks {
            let y = marginal(conditions, fi, &levels, &all, n, &|c, s| {
                d.reference(r, c, s)
            });
            let per_level: Vec<Option<Estimate>> = (0..levels.len())
                .map(|k| {
                    let v: Vec<f64> = y.iter().filter_map(|row| row[k]).collect();
                    bootstrap(&v, scope(Scope::Check, r, fi, k))
                })
                .collect();
            // Only seeds with the response at every level take part.
            let y: Vec<Vec<Option<f64>>> = y
                .into_iter()
                .filter(|row| row.iter().all(Option::is_some))
                .collect();
            let scope = scope(Scope::Check, r, fi, 0xFFFF);
            if let Some(values) = f.values() {
                let (slopes, p) = aggregate::trend_test(
                    &values,
                    &y,
                    &mut Stream::new(0, scope, "stats-permutation"),
                );
                tests.push(CheckTest {
                    response: r.name().into(),
                    comparison: format!("trend over {}", labels(f)),
                    levels: per_level,
                    effect: bootstrap(&slopes, scope),
                    p,
                    p_holm: 1.0,
                });
            } else {
                for k in 1..levels.len() {
                    let diffs: Vec<f64> =
                        y.iter().filter_map(|row| Some(row[k]? - row[0]?)).collect();
                    tests.push(CheckTest {
                        response: r.name().into(),
                        comparison: format!("{} vs {}", f.levels[k].label, f.levels[0].label),
                        levels: per_level.clone(),
                        effect: bootstrap(&diffs, scope + k as u64),
                        p: sign_flip(&diffs, scope + k as u64),
                        p_holm: 1.0,
                    });
                }
            }
        }
        let adj = stats::holm(&tests.iter().map(|t| t.p).collect::<Vec<_>>());
        for (t, a) in tests.iter_mut().zip(adj) {
            t.p_holm = a;
        }
        out.push(Check {
            factor: f.name.clone(),
            team: format!("{:?}", exp.reference).to_lowercase(),
            acted: if tests.iter().any(|t| t.p_holm < exp.alpha) {
                Acted::Acts
            } else if tests.len() as f64 * 2.0 / 2f64.powi(n.min(60) as i32) >= exp.alpha {
                Acted::TooFewSeeds
            } else {
                Acted::DidNotAct
            },
            tests,
        });
    }
    out
}

fn labels(f: &crate::experiment::sweep::file::Factor) -> String {
    f.levels
        .iter()
        .map(|l| l.label.as_str())
        .collect::<Vec<_>>()
        .join(", ")
}
