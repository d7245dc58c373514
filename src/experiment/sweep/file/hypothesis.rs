//! A hypothesis of an experiment file read and checked against its factors and treatments.

use super::*;

/// The levels of `f` that `v` names (labels, or values of a numeric factor).
fn levels_named(key: &str, f: &Factor, v: &toml::Value) -> Result<Vec<usize>, PaperError> {
    let items: Vec<&toml::Value> = match v {
        toml::Value::Array(a) => a.iter().collect(),
        one => vec![one],
    };
    items
        .iter()
        .map(|x| {
            let label = match x {
                toml::Value::String(s) => s.clone(),
                other => other.to_string(),
            };
            f.levels
                .iter()
                .position(|l| l.label == label || matches!(x, toml::Value::Integer(_) | toml::Value::Float(_) if l.value == label.parse::<f64>().ok()))
                .ok_or_else(|| bad(key, format!("{label} is not a level of factor {:?}", f.name)))
        })
        .collect()
}

pub(super) fn hypothesis(
    i: usize,
    r: &RawHypothesis,
    factors: &[Factor],
    treatments: &[Treatment],
    before: &[RawHypothesis],
) -> Result<Hypothesis, PaperError> {
    let key = |k: &str| format!("hypothesis[{i}].{k}");
    check_label(&key("name"), &r.name)?;
    if before.iter().any(|b| b.name == r.name) {
        return Err(bad(
            key("name"),
            format!("{:?} is given twice (every name once)", r.name),
        ));
    }
    let (treatment, versus) = teams(&key, r, treatments)?;
    let factor_ix = |n: &str, k: &str| {
        factors
            .iter()
            .position(|f| f.name == n)
            .ok_or_else(|| bad(key(k), format!("{n:?} is not a factor")))
    };
    let factor = r
        .factor
        .as_deref()
        .map(|f| factor_ix(f, "factor"))
        .transpose()?;
    let between = between_of(&key, r, factor, factors)?;
    check_test(&key, r, factor, versus, between, factors)?;
    if versus == Some(treatment) {
        return Err(bad(key("versus"), "a treatment against itself"));
    }
    let mut at = vec![None; factors.len()];
    for (name, v) in &r.at {
        let k = key(&format!("at.{name}"));
        let f = factor_ix(name, &format!("at.{name}"))?;
        let mut l = levels_named(&k, &factors[f], v)?;
        let n = l.len();
        l.sort_unstable();
        l.dedup();
        if l.len() != n || l.is_empty() {
            return Err(bad(k, "one level or more, each once"));
        }
        if between.is_some() && factor == Some(f) {
            return Err(bad(k, "`between` already names this factor's levels"));
        }
        if r.test == TestKind::Trend && factor == Some(f) && l.len() < 2 {
            return Err(bad(k, "a trend needs two levels or more of its factor"));
        }
        at[f] = Some(l);
    }
    let mut rests_on: Vec<usize> = match &r.rests_on {
        Some(names) => names
            .iter()
            .map(|n| factor_ix(n, "rests_on"))
            .collect::<Result<_, _>>()?,
        None => factor
            .into_iter()
            .chain((0..factors.len()).filter(|&f| at[f].is_some()))
            .collect(),
    };
    rests_on.sort_unstable();
    rests_on.dedup();
    Ok(Hypothesis {
        name: r.name.clone(),
        text: r.text.clone(),
        test: r.test,
        response: r.response,
        treatment,
        versus,
        factor,
        between,
        at,
        expect: r.expect,
        rests_on,
        effect: r.effect,
        seed_sd: r.seed_sd.filter(|s| *s > 0.0),
    })
}

/// A hypothesis's treatment and `versus`, each measuring its response.
fn teams(
    key: &dyn Fn(&str) -> String,
    r: &RawHypothesis,
    treatments: &[Treatment],
) -> Result<(usize, Option<usize>), PaperError> {
    let team = |k: &str, n: &str| {
        treatments
            .iter()
            .position(|t| t.name == n)
            .ok_or_else(|| bad(key(k), format!("{n:?} is not a treatment")))
    };
    let treatment = team("treatment", &r.treatment)?;
    let versus = r.versus.as_deref().map(|v| team("versus", v)).transpose()?;
    for t in std::iter::once(treatment).chain(versus) {
        if !r.response.measured_for(treatments[t].kind) {
            return Err(bad(
                key("response"),
                format!(
                    "{} is not measured for treatment {:?}",
                    r.response.name(),
                    treatments[t].name
                ),
            ));
        }
    }
    Ok((treatment, versus))
}

/// A contrast's `between`: two different levels of its factor.
fn between_of(
    key: &dyn Fn(&str) -> String,
    r: &RawHypothesis,
    factor: Option<usize>,
    factors: &[Factor],
) -> Result<Option<(usize, usize)>, PaperError> {
    match (&r.between, factor) {
        (None, _) => Ok(None),
        (Some(b), Some(f)) if b.len() == 2 => {
            let l = levels_named(&key("between"), &factors[f], &toml::Value::Array(b.clone()))?;
            if l[0] == l[1] {
                return Err(bad(key("between"), "two different levels"));
            }
            Ok(Some((l[0], l[1])))
        }
        (Some(_), Some(_)) => Err(bad(
            key("between"),
            "two levels of the factor: [A, B] for A minus B",
        )),
        (Some(_), None) => Err(bad(key("factor"), "`between` names levels of a `factor`")),
    }
}

/// What each test needs: a contrast a `versus` or a `between`; a trend a numeric factor.
fn check_test(
    key: &dyn Fn(&str) -> String,
    r: &RawHypothesis,
    factor: Option<usize>,
    versus: Option<usize>,
    between: Option<(usize, usize)>,
    factors: &[Factor],
) -> Result<(), PaperError> {
    if r.test == TestKind::Trend && between.is_some() {
        return Err(bad(key("between"), "only for a contrast"));
    }
    match (r.test, factor, versus) {
        (TestKind::Contrast, _, None) if between.is_none() => Err(bad(
            key("versus"),
            "a contrast names the treatment it is against (`versus`), or two levels of a factor (`factor`, `between`)",
        )),
        (TestKind::Trend, None, _) => Err(bad(key("factor"), "a trend names its numeric factor")),
        (TestKind::Trend, Some(f), _) if factors[f].values().is_none() => Err(bad(
            key("factor"),
            format!(
                "factor {:?} is not numeric: give every level a value",
                factors[f].name
            ),
        )),
        _ => Ok(()),
    }
}
