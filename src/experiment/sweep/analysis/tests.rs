use super::*;
use crate::experiment::sweep::file::{FileOverrides, conditions};

/// Two factors (a numeric delay ladder and a planted two-level factor), two DQN treatments and
/// pursuit, 10 seeds; hypotheses on each factor.
const FILE: &str = r#"
[experiment]
name = "t"
episodes = 10
eval_episodes = 5
seeds = "1..=10"

[[factor]]
name = "delay"
key = "delay.fixed_slots"
levels = [0, 10, 30]

[[factor]]
name = "planted"
key = "acoustics.aloha_period_s"
levels = [10.0, 12.0]

[[treatment]]
name = "a"
kind = "dqn"

[[treatment]]
name = "b"
kind = "dqn"
set = { "dqn.observation" = "baseline" }

[[treatment]]
name = "pursuit"
kind = "pursuit"

[[hypothesis]]
name = "a-beats-b"
test = "contrast"
treatment = "a"
versus = "b"
response = "capture_rate"
at = { delay = [10, 30] }
expect = "increase"

[[hypothesis]]
name = "planted-moves"
test = "contrast"
treatment = "a"
response = "capture_rate"
factor = "planted"
between = [12.0, 10.0]
expect = "increase"

[[hypothesis]]
name = "pursuit-collides"
test = "trend"
treatment = "pursuit"
response = "collision_rate"
factor = "delay"
expect = "increase"

[[hypothesis]]
name = "gap-falls"
test = "trend"
treatment = "a"
versus = "b"
response = "capture_rate"
factor = "delay"
expect = "decrease"
"#;

fn experiment(seeds: Option<&str>) -> Experiment {
    let over = FileOverrides {
        seeds: seeds.map(str::to_string),
        ..FileOverrides::default()
    };
    Experiment::parse(FILE, &over).expect("the test file is valid")
}

/// Synthetic responses: `f(treatment, delay level, planted level, seed)` for every response;
/// the reference team is treatment 2 (pursuit).
fn data(e: &Experiment, f: &dyn Fn(usize, usize, usize, usize) -> f64) -> Data {
    let conds = conditions(&e.factors);
    let n = e.seeds.len();
    let cube = |t: usize| -> Vec<Vec<Option<f64>>> {
        conds
            .iter()
            .map(|c| (0..n).map(|s| Some(f(t, c[0], c[1], s))).collect())
            .collect()
    };
    let mut d = Data::default();
    for r in [Response::CaptureRate, Response::CollisionRate] {
        d.values.insert(r, (0..3).map(cube).collect());
    }
    for &r in &e.checks {
        d.reference.insert(r, cube(2));
    }
    d
}

/// A small seed-to-seed wobble in [0, 0.05).
fn wobble(s: usize) -> f64 {
    (s as f64 * 0.618).fract() * 0.05
}

#[test]
fn a_factor_that_changes_nothing_did_not_act_and_its_hypotheses_are_not_testable() {
    let e = experiment(None);
    let conds = conditions(&e.factors);
    // Delay acts on every team; the planted factor on none; a beats b by 0.2 at delay.
    let d = data(&e, &|t, k, _, s| {
        let delay = [0.0, 10.0, 30.0][k];
        match t {
            0 => 0.9 - 0.01 * delay + wobble(s),
            1 => 0.9 - 0.02 * delay + wobble(s),
            _ => 0.01 * delay + wobble(s),
        }
    });
    let checks = manipulation_checks(&e, &conds, &d);
    assert_eq!(checks[0].acted, Acted::Acts, "{:?}", checks[0]);
    assert_eq!(checks[1].acted, Acted::DidNotAct, "{:?}", checks[1]);
    let j = judge(&e, &conds, &d, &checks);
    assert_eq!(j[0].verdict, Verdict::Supported, "{:?}", j[0]);
    assert!((j[0].effect.as_ref().expect("effect").value - 0.2).abs() < 1e-9);
    assert_eq!(j[0].probability_of_improvement, Some(1.0));
    assert_eq!(j[1].verdict, Verdict::NotTestableHere);
    assert!(j[1].p.is_none() && j[1].note.contains("planted"));
    assert_eq!(j[2].verdict, Verdict::Supported);
    // The gap a - b grows with delay: "decrease" was expected, so it is contradicted.
    assert_eq!(j[3].verdict, Verdict::Contradicted, "{:?}", j[3]);
    // Holm's family is the three testable hypotheses.
    assert!(j[0].p_holm.expect("holm") >= j[0].p.expect("p"));
}

#[test]
fn equal_teams_are_inconclusive_and_three_seeds_cannot_check_a_factor() {
    let e = experiment(None);
    let conds = conditions(&e.factors);
    let d = data(&e, &|t, k, _, s| {
        if t == 2 {
            k as f64
        } else {
            wobble(s) + 0.1 * (s % 2) as f64
        }
    });
    let checks = manipulation_checks(&e, &conds, &d);
    let j = judge(&e, &conds, &d, &checks);
    assert_eq!(j[0].verdict, Verdict::Inconclusive);
    assert_eq!(j[0].probability_of_improvement, Some(0.5));
    let few = experiment(Some("1..=3"));
    let d3 = data(&few, &|t, k, _, s| {
        if t == 2 { k as f64 + wobble(s) } else { 0.0 }
    });
    let c3 = manipulation_checks(&few, &conds, &d3);
    assert_eq!(c3[0].acted, Acted::TooFewSeeds);
    assert_eq!(c3[1].acted, Acted::TooFewSeeds);
    let j3 = judge(&few, &conds, &d3, &c3);
    assert!(
        j3.iter().all(|h| h.verdict == Verdict::Inconclusive),
        "{j3:?}"
    );
}

#[test]
fn intervals_of_rates_stay_in_zero_one_and_cells_pair_by_seed() {
    let e = experiment(None);
    let conds = conditions(&e.factors);
    // Rare collisions: a t interval would reach below 0.
    let d = data(&e, &|_, _, _, s| if s == 3 { 0.05 } else { 0.0 });
    let a = aggregates(&e, &d);
    for x in &a {
        let iqm = x.iqm.as_ref().expect("iqm");
        assert!(
            iqm.lo.expect("lo") >= 0.0 && iqm.hi.expect("hi") <= 1.0,
            "{x:?}"
        );
    }
    let checks = manipulation_checks(&e, &conds, &d);
    for t in checks.iter().flat_map(|c| &c.tests) {
        for l in t.levels.iter().flatten() {
            assert!(
                l.lo.expect("lo") >= 0.0 && l.hi.expect("hi") <= 0.05,
                "{l:?}"
            );
        }
    }
}
