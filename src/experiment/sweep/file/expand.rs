//! An experiment file read and checked: names, levels, treatments, hypotheses, seeds, and
//! every cell's config.

use super::hypothesis::hypothesis;
use super::*;

impl Experiment {
    /// Parses and checks an experiment file, with the flags' overrides.
    pub fn parse(text: &str, over: &FileOverrides) -> Result<Experiment, PaperError> {
        let de = toml::Deserializer::parse(text)
            .map_err(|e| PaperError::Invalid(format!("experiment file is not valid TOML: {e}")))?;
        let raw: RawFile = serde_path_to_error::deserialize(de).map_err(|e| {
            let path = e.path().to_string();
            bad(path, e.into_inner().message())
        })?;
        let h = &raw.experiment;
        let (seeds, tuning_seeds, eval_episodes) = header(h, over)?;
        let base_toml = toml::to_string(&raw.base).map_err(|e| bad("base", e))?;
        let mut base_sets = Vec::new();
        if let Some(e) = over.episodes.or(h.episodes) {
            base_sets.push(format!("dqn.episodes={e}"));
        }
        let base =
            Config::from_toml_with_overrides(&base_toml, &base_sets).map_err(|e| bad("base", e))?;
        let factors = factors(&raw.factor)?;
        let treatments = treatments(&raw.treatment)?;
        let hypotheses = raw
            .hypothesis
            .iter()
            .enumerate()
            .map(|(i, r)| hypothesis(i, r, &factors, &treatments, &raw.hypothesis[..i]))
            .collect::<Result<Vec<_>, _>>()?;
        // The default checks are outcomes of the reference team: what the factor did to it,
        // not the manipulation itself (a delay always raises belief ages; `belief_age` may be
        // asked for).
        let checks = h.checks.clone().unwrap_or_else(|| {
            vec![
                Response::CaptureRate,
                Response::CaptureTime,
                Response::CollisionRate,
                Response::EscapeRate,
            ]
        });
        if checks.is_empty() {
            return Err(bad("experiment.checks", "at least one response"));
        }
        if let Some(r) = checks
            .iter()
            .find(|r| !r.measured_for(h.reference) || **r == Response::CaptureTimeVsPursuit)
        {
            return Err(bad(
                "experiment.checks",
                format!("{} is not measured for the reference team", r.name()),
            ));
        }
        let hypotheses_digest_v1 = registration_digest(h.alpha, &raw.hypothesis);
        let hypotheses_digest = design_digest(&raw, &checks);
        let exp = Experiment {
            name: h.name.clone(),
            description: h.description.clone(),
            episodes: base.dqn.episodes,
            eval_episodes,
            seeds,
            tuning_seeds,
            alpha: h.alpha,
            reference: h.reference,
            checks,
            factors,
            treatments,
            hypotheses,
            base_toml,
            base,
            hypotheses_digest,
            hypotheses_digest_v1,
        };
        exp.check_tuned_seeds()?;
        Ok(exp)
    }

    /// The tuned preset's values were chosen on [`crate::config::TUNING_SEEDS`]: a DQN
    /// treatment under it may not report on them.
    fn check_tuned_seeds(&self) -> Result<(), PaperError> {
        let tuned = self.base.dqn.preset == crate::config::DqnPreset::Tuned;
        let learns = self.treatments.iter().any(|t| t.kind == TreatmentKind::Dqn);
        if let Some(s) = self
            .seeds
            .iter()
            .find(|s| tuned && learns && crate::config::TUNING_SEEDS.contains(*s))
        {
            return Err(bad(
                "experiment.seeds",
                format!(
                    "seed {s} is one of the tuned preset's tuning seeds ({}-{}): report seeds \
                     must be other seeds",
                    crate::config::TUNING_SEEDS.start(),
                    crate::config::TUNING_SEEDS.end()
                ),
            ));
        }
        Ok(())
    }
}

/// The pre-registration's digest of scheme 1: the hypotheses as written, the rules and alpha.
fn registration_digest(alpha: f64, hypotheses: &[RawHypothesis]) -> String {
    let prereg = serde_json::json!({
        "rules": RULES,
        "alpha": alpha,
        "hypotheses": hypotheses,
    });
    format!(
        "{:016x}",
        crate::hash::fnv1a64(prereg.to_string().as_bytes())
    )
}

/// The pre-registration's digest of scheme 2: the design and the hypotheses (everything but
/// the seeds, the episodes, the name and the description).
fn design_digest(raw: &RawFile, checks: &[Response]) -> String {
    let h = &raw.experiment;
    let prereg = serde_json::json!({
        "scheme": 2,
        "rules": RULES,
        "alpha": h.alpha,
        "reference": h.reference,
        "checks": checks,
        "tuning_seeds": h.tuning_seeds,
        "base": raw.base,
        "factors": raw.factor,
        "treatments": raw.treatment,
        "hypotheses": raw.hypothesis,
    });
    format!(
        "{:016x}",
        crate::hash::fnv1a64(prereg.to_string().as_bytes())
    )
}

/// The header's checks: name, alpha, the report and tuning seeds (apart), the evaluation
/// episodes, the reference team.
fn header(h: &RawHeader, over: &FileOverrides) -> Result<(Vec<u64>, Vec<u64>, u32), PaperError> {
    check_label("experiment.name", &h.name)?;
    if !(h.alpha > 0.0 && h.alpha < 0.5) {
        return Err(bad(
            "experiment.alpha",
            format!("{} is out of range (allowed: above 0, below 0.5)", h.alpha),
        ));
    }
    let seeds = match &over.seeds {
        Some(s) => parse_seeds(s, 1)?,
        None => seeds_of("experiment.seeds", &h.seeds)?,
    };
    let tuning_seeds = match &h.tuning_seeds {
        Some(v) => seeds_of("experiment.tuning_seeds", v)?,
        None => Vec::new(),
    };
    if let Some(s) = seeds.iter().find(|s| tuning_seeds.contains(s)) {
        let key = if over.seeds.is_some() {
            "--seeds"
        } else {
            "experiment.seeds"
        };
        return Err(bad(
            key,
            format!(
                "seed {s} is a tuning seed (experiment.tuning_seeds): report seeds must be other seeds"
            ),
        ));
    }
    let eval_episodes = over.eval_episodes.unwrap_or(h.eval_episodes);
    if eval_episodes == 0 {
        return Err(bad(
            "experiment.eval_episodes",
            "0 is out of range (allowed: 1 or more)",
        ));
    }
    if !matches!(h.reference, TreatmentKind::Pursuit | TreatmentKind::Random) {
        return Err(bad(
            "experiment.reference",
            "the manipulation checks' team: \"pursuit\" or \"random\"",
        ));
    }
    Ok((seeds, tuning_seeds, eval_episodes))
}

fn unique<'a>(key: &str, names: impl Iterator<Item = &'a str>) -> Result<(), PaperError> {
    let mut seen = std::collections::BTreeSet::new();
    for n in names {
        if !seen.insert(n) {
            return Err(bad(key, format!("{n:?} is given twice (every name once)")));
        }
    }
    Ok(())
}

fn level(key: &str, f: &RawFactor, v: &toml::Value) -> Result<Level, PaperError> {
    let number = |v: &toml::Value| match v {
        toml::Value::Integer(n) => Some(*n as f64),
        toml::Value::Float(x) if x.is_finite() => Some(*x),
        _ => None,
    };
    match v {
        toml::Value::Table(t) => {
            for k in t.keys() {
                if !["label", "value", "set"].contains(&k.as_str()) {
                    return Err(bad(
                        format!("{key}.{k}"),
                        "unknown key (allowed: label, value, set)",
                    ));
                }
            }
            let value = match t.get("value") {
                None => None,
                Some(x) => Some(number(x).ok_or_else(|| bad(format!("{key}.value"), "a number"))?),
            };
            let mut set = match t.get("set") {
                None => Vec::new(),
                Some(toml::Value::Table(s)) => sets(&format!("{key}.set"), s)?,
                Some(_) => return Err(bad(format!("{key}.set"), "a table of config keys")),
            };
            if let (Some(k), Some(x)) = (&f.key, t.get("value")) {
                set.insert(0, format!("{k}={x}"));
            }
            if set.is_empty() {
                return Err(bad(
                    key,
                    "a level sets something: `set = { ... }` (or a factor `key` and a `value`)",
                ));
            }
            let label = match t.get("label") {
                Some(toml::Value::String(s)) => s.clone(),
                Some(_) => return Err(bad(format!("{key}.label"), "a string")),
                None => value.map(|x| x.to_string()).ok_or_else(|| {
                    bad(
                        format!("{key}.label"),
                        "a level without a value needs a label",
                    )
                })?,
            };
            check_label(&format!("{key}.label"), &label)?;
            Ok(Level { label, value, set })
        }
        _ => {
            let Some(k) = &f.key else {
                return Err(bad(
                    key,
                    "a plain level needs the factor's `key` (or give a table with `set`)",
                ));
            };
            let label = match v {
                toml::Value::String(s) => s.clone(),
                other => other.to_string(),
            };
            check_label(key, &label)?;
            Ok(Level {
                label,
                value: number(v),
                set: vec![format!("{k}={v}")],
            })
        }
    }
}

fn factors(raw: &[RawFactor]) -> Result<Vec<Factor>, PaperError> {
    unique("factor.name", raw.iter().map(|f| f.name.as_str()))?;
    raw.iter()
        .enumerate()
        .map(|(i, f)| {
            check_label(&format!("factor[{i}].name"), &f.name)?;
            if f.levels.len() < 2 {
                return Err(bad(
                    format!("factor[{i}].levels"),
                    "a factor has two levels or more",
                ));
            }
            let levels = f
                .levels
                .iter()
                .enumerate()
                .map(|(k, v)| level(&format!("factor[{i}].levels[{k}]"), f, v))
                .collect::<Result<Vec<_>, _>>()?;
            unique(
                &format!("factor[{i}].levels"),
                levels.iter().map(|l| l.label.as_str()),
            )?;
            Ok(Factor {
                name: f.name.clone(),
                levels,
            })
        })
        .collect()
}

fn treatments(raw: &[RawTreatment]) -> Result<Vec<Treatment>, PaperError> {
    if raw.is_empty() {
        return Err(bad(
            "treatment",
            "an experiment has at least one [[treatment]]",
        ));
    }
    unique("treatment.name", raw.iter().map(|t| t.name.as_str()))?;
    raw.iter()
        .enumerate()
        .map(|(i, t)| {
            let key = |k: &str| format!("treatment[{i}].{k}");
            check_label(&key("name"), &t.name)?;
            let needs_of = matches!(
                t.kind,
                TreatmentKind::Untrained | TreatmentKind::NeverLearns
            );
            let of = match (&t.of, needs_of) {
                (Some(o), true) => Some(
                    raw.iter()
                        .position(|d| &d.name == o && d.kind == TreatmentKind::Dqn)
                        .ok_or_else(|| bad(key("of"), format!("{o:?} is not a dqn treatment")))?,
                ),
                (None, true) => {
                    return Err(bad(key("of"), "names the dqn treatment it belongs to"));
                }
                (Some(_), false) => {
                    return Err(bad(key("of"), "only for untrained and never_learns"));
                }
                (None, false) => None,
            };
            if !t.set.is_empty() && t.kind != TreatmentKind::Dqn {
                return Err(bad(
                    key("set"),
                    "only a dqn treatment sets config keys (its training)",
                ));
            }
            Ok(Treatment {
                name: t.name.clone(),
                kind: t.kind,
                set: sets(&key("set"), &t.set)?,
                of,
            })
        })
        .collect()
}

/// The conditions of an experiment: every combination of its factors' levels (the first
/// factor outermost), as level indices.
pub fn conditions(factors: &[Factor]) -> Vec<Vec<usize>> {
    let mut out = vec![Vec::new()];
    for f in factors {
        out = out
            .into_iter()
            .flat_map(|c| {
                (0..f.levels.len()).map(move |k| {
                    let mut c = c.clone();
                    c.push(k);
                    c
                })
            })
            .collect();
    }
    out
}

impl Experiment {
    /// A condition's name: its levels' labels joined by `-` (`base` without factors).
    pub fn condition_name(&self, c: &[usize]) -> String {
        if c.is_empty() {
            return "base".into();
        }
        c.iter()
            .zip(&self.factors)
            .map(|(&k, f)| f.levels[k].label.clone())
            .collect::<Vec<_>>()
            .join("-")
    }

    /// The config of a condition with a treatment's sets (None: the condition alone, as the
    /// reference teams run it): the base, the levels' sets in factor order, the treatment's,
    /// then the training length; the training config `paper` makes of it.
    pub fn cell_config(&self, c: &[usize], t: Option<usize>) -> Result<Config, PaperError> {
        let mut set: Vec<String> = c
            .iter()
            .zip(&self.factors)
            .flat_map(|(&k, f)| f.levels[k].set.clone())
            .collect();
        if let Some(t) = t {
            set.extend(self.treatments[t].set.iter().cloned());
        }
        set.push(format!("dqn.episodes={}", self.episodes));
        let mut cfg = Config::from_toml_with_overrides(&self.base_toml, &set).map_err(|e| {
            let who = t.map_or(String::new(), |t| {
                format!(" with treatment {:?}", self.treatments[t].name)
            });
            PaperError::Invalid(format!(
                "experiment condition {}{who}: {e}",
                self.condition_name(c)
            ))
        })?;
        cfg.dqn.checkpoint_every = 0;
        Ok(crate::learn::train::training_config(&cfg))
    }
}
