//! Experiments from files (issue 24): `uwhunt sweep` against `uwhunt paper`, the
//! pre-registration rule, the manipulation checks on the real simulation, refused files.

use std::path::Path;
use std::process::Output;

use crate::cli::uwhunt;
use crate::{repo, scratch, text};

fn ok(o: &Output) -> String {
    assert!(
        o.status.success(),
        "exit {:?}\n{}",
        o.status.code(),
        text(o)
    );
    String::from_utf8_lossy(&o.stdout).into_owned()
}

fn json(path: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(path).expect("report.json")).expect("json")
}

/// The small network of the other grid tests, as an experiment file's `[base]`.
const SMALL_BASE: &str = "\n[base.dqn]\npreset = \"paper\"\nbatch = 16\nmemory = 64\nhidden = [16, 16]\ntarget_update_steps = 10\n\n[base.scenario]\nmax_slots = 60\n";

#[test]
fn fig3_through_sweep_gives_the_numbers_of_paper() {
    let dir = scratch("sweep-fig3");
    let fig3 = std::fs::read_to_string(repo().join("experiments/fig3.toml")).expect("fig3.toml");
    assert!(fig3.contains("levels = [0, 5, 10, 20]"));
    let small = fig3.replace("levels = [0, 5, 10, 20]", "levels = [0, 20]") + SMALL_BASE;
    std::fs::write(dir.join("fig3.toml"), small).expect("write");
    let common = [
        "--seeds",
        "1,2",
        "--episodes",
        "3",
        "--eval-episodes",
        "3",
        "--jobs",
        "2",
    ];
    let mut paper = vec!["paper", "--levels", "0,20", "--out", "p"];
    paper.extend(common);
    let paper = crate::with_sets(paper, crate::SMALL_NET_SETS);
    ok(&uwhunt(&paper, &dir));
    let mut sweep = vec!["sweep", "fig3.toml", "--out", "s"];
    sweep.extend(common);
    let out = ok(&uwhunt(&sweep, &dir));
    assert!(out.contains("## 1. Manipulation checks"), "{out}");
    let (p, s) = (
        json(&dir.join("p/report.json")),
        json(&dir.join("s/report.json")),
    );
    // The shared parts: every training unit's result and every reference set, matched by what
    // they are (the cell names differ: none-tau0-modified against none-0-modified).
    let key = |u: &serde_json::Value| {
        format!(
            "{} {} {} {}",
            u["delay"], u["tau_max_n"], u["variant"], u["seed"]
        )
    };
    let strip = |u: &serde_json::Value| {
        let mut u = u.clone();
        u.as_object_mut().expect("an object").remove("cell");
        u
    };
    for part in ["runs", "references"] {
        let (pa, sa) = (
            p[part].as_array().expect(part),
            s[part].as_array().expect(part),
        );
        assert_eq!(pa.len(), sa.len(), "{part}");
        assert_eq!(pa.len(), if part == "runs" { 16 } else { 8 }, "{part}");
        for u in pa {
            let twin = sa
                .iter()
                .find(|v| key(v) == key(u))
                .unwrap_or_else(|| panic!("{part}: no {}", key(u)));
            assert_eq!(strip(u), strip(twin), "{part}: {}", key(u));
        }
    }
    // Both ran the same units' configs: the paper's model hashes are the sweep's.
    assert!(p["runs"][0]["model_hash"].is_string());
}

/// A pursuit-only experiment (no training: cheap) with a delay ladder of two levels and a
/// planted factor the world does not read under TDMA with fixed delays (the ALOHA period).
fn pursuit_file(expect: &str, seeds: &str) -> String {
    format!(
        r#"
[experiment]
name = "checks"
eval_episodes = 10
seeds = "{seeds}"

[base.delay]
model = "fixed"

[[factor]]
name = "delay"
key = "delay.fixed_slots"
levels = [0, 30]

[[factor]]
name = "planted"
key = "acoustics.aloha_period_s"
levels = [10.0, 12.0]

[[treatment]]
name = "pursuit"
kind = "pursuit"

[[treatment]]
name = "random"
kind = "random"

[[hypothesis]]
name = "delay-collides"
test = "trend"
treatment = "pursuit"
response = "collision_rate"
factor = "delay"
expect = "{expect}"

[[hypothesis]]
name = "planted-captures"
test = "contrast"
treatment = "pursuit"
response = "capture_rate"
factor = "planted"
between = [12.0, 10.0]
expect = "increase"
"#
    )
}

/// Runs experiment `text` (as DIR/e.toml) into DIR/d at two jobs; its standard output.
fn sweep_file(dir: &std::path::Path, text: &str) -> String {
    std::fs::write(dir.join("e.toml"), text).expect("write");
    ok(&uwhunt(
        &["sweep", "e.toml", "--out", "d", "--jobs", "2"],
        dir,
    ))
}

#[test]
fn a_planted_factor_did_not_act_and_its_hypotheses_are_not_testable() {
    let dir = scratch("sweep-checks");
    let out = sweep_file(&dir, &pursuit_file("increase", "1..=10"));
    assert!(out.contains("**Factor `delay`: acts.**"), "{out}");
    assert!(
        out.contains("**Factor `planted`: did not act here.**"),
        "{out}"
    );
    let r = json(&dir.join("d/report.json"));
    assert_eq!(r["checks"][0]["acted"], "acts");
    assert_eq!(r["checks"][1]["acted"], "did_not_act");
    assert_eq!(
        r["hypotheses"][0]["verdict"], "supported",
        "{}",
        r["hypotheses"][0]
    );
    assert_eq!(r["hypotheses"][1]["verdict"], "not_testable_here");
    assert!(out.contains("**not testable here**"), "{out}");
    // The planted levels differ in their config, so they are units of their own, and the
    // world gives them exactly the same numbers.
    let cells = r["cells"].as_array().expect("cells");
    let at = |c: &str| {
        cells
            .iter()
            .find(|x| {
                x["condition"] == c
                    && x["treatment"] == "pursuit"
                    && x["response"] == "capture_rate"
            })
            .map(|x| x["values"].clone())
            .expect("a cell")
    };
    assert_eq!(at("30-10.0"), at("30-12.0"));
    assert_ne!(at("0-10.0"), at("30-10.0"));
    // A dose-response figure per numeric factor, its rate axis on [0, 1].
    let svg = std::fs::read_to_string(dir.join("d/dose-delay-collision_rate.svg")).expect("svg");
    assert!(svg.contains("<svg") && svg.contains("pursuit"));
    // With the Rerun exporter, the same series in sweep.rrd (check_rrd.py --sweep reads it).
    assert_eq!(dir.join("d/sweep.rrd").is_file(), cfg!(feature = "rerun"));
}

/// A file without a factor is one condition: its report says there is nothing to check and
/// judges its contrasts (here the slow-modem scenario's pursuit against random turns).
#[test]
fn an_experiment_without_a_factor_says_so_and_judges_its_contrasts() {
    let dir = scratch("sweep-no-factor");
    let file = r#"
[experiment]
name = "no-factor"
description = "Pursuit against random turns at the slow modem."
eval_episodes = 10
seeds = "1..=6"
tuning_seeds = "1000..=1001"

[base.acoustics]
modem = "whoi_fhfsk"
fading = "rayleigh"
source_level_db = 115.0

[[treatment]]
name = "pursuit"
kind = "pursuit"

[[treatment]]
name = "random"
kind = "random"

[[hypothesis]]
name = "pursuit-captures-more"
test = "contrast"
treatment = "pursuit"
versus = "random"
response = "capture_rate"
expect = "increase"
"#;
    let out = sweep_file(&dir, file);
    assert!(out.contains("This experiment has no factor"), "{out}");
    assert!(
        out.contains("- none: one condition, the base config."),
        "{out}"
    );
    let r = json(&dir.join("d/report.json"));
    assert_eq!(
        r["hypotheses"][0]["verdict"], "supported",
        "{}",
        r["hypotheses"][0]
    );
}

#[test]
fn a_hypothesis_changed_after_results_exist_is_refused_unless_replanned_as_exploratory() {
    let dir = scratch("sweep-prereg");
    std::fs::write(dir.join("e.toml"), pursuit_file("increase", "1..=3")).expect("write");
    std::fs::write(dir.join("changed.toml"), pursuit_file("decrease", "1..=3")).expect("write");
    // Before any result, a plan may be replaced freely.
    ok(&uwhunt(
        &["sweep", "plan", "changed.toml", "--out", "d"],
        &dir,
    ));
    ok(&uwhunt(&["sweep", "plan", "e.toml", "--out", "d"], &dir));
    ok(&uwhunt(
        &["sweep", "run", "--out", "d", "--index", "0"],
        &dir,
    ));
    let o = uwhunt(&["sweep", "plan", "changed.toml", "--out", "d"], &dir);
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    assert!(
        text(&o).contains("registered after results existed"),
        "{}",
        text(&o)
    );
    // Nor does a deleted plan.json, or the paper's grid, replace the registration.
    std::fs::rename(dir.join("d/plan.json"), dir.join("plan.json.away")).expect("move");
    let o = uwhunt(&["sweep", "plan", "changed.toml", "--out", "d"], &dir);
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    assert!(text(&o).contains("has no readable plan"), "{}", text(&o));
    std::fs::rename(dir.join("plan.json.away"), dir.join("d/plan.json")).expect("move back");
    let paper = crate::with_sets(
        vec!["paper", "plan", "--out", "d", "--episodes", "3"],
        crate::SMALL_NET_SETS,
    );
    let o = uwhunt(&paper, &dir);
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    assert!(text(&o).contains("holds a sweep's plan"), "{}", text(&o));
    // The same hypotheses with more seeds are the same registration.
    std::fs::write(dir.join("more.toml"), pursuit_file("increase", "1..=4")).expect("write");
    ok(&uwhunt(&["sweep", "plan", "more.toml", "--out", "d"], &dir));
    let out = ok(&uwhunt(&["sweep", "more.toml", "--out", "d"], &dir));
    assert!(!out.contains("Exploratory"), "{out}");
    // --new-plan makes an exploratory plan, and its report says so at the top.
    let out = ok(&uwhunt(
        &["sweep", "changed.toml", "--out", "d", "--new-plan"],
        &dir,
    ));
    let head: Vec<&str> = out.lines().take(4).collect();
    assert!(head.iter().any(|l| l.starts_with("**Exploratory")), "{out}");
    let r = json(&dir.join("d/report.json"));
    assert_eq!(r["exploratory"], true);
    // Planned again with the same (changed) hypotheses, it stays exploratory.
    ok(&uwhunt(
        &["sweep", "plan", "changed.toml", "--out", "d"],
        &dir,
    ));
    let out = ok(&uwhunt(&["sweep", "report", "--out", "d"], &dir));
    assert!(out.contains("**Exploratory"), "{out}");
}

#[test]
fn bad_experiment_files_exit_2_naming_the_key() {
    let dir = scratch("sweep-bad");
    let good = pursuit_file("increase", "1..=3");
    let cases: Vec<(String, &str)> = vec![
        (
            good.replace("eval_episodes = 10", "eval_episodes = 10\nbogus = 1"),
            "experiment",
        ),
        (
            good.replace("seeds = \"1..=3\"", "seeds = \"1..=3\"\ntuning_seeds = [2]"),
            "tuning seed",
        ),
        (
            good.replace(
                "response = \"collision_rate\"",
                "response = \"packets_lost\"\n",
            )
            .replace(
                "treatment = \"pursuit\"\nresponse = \"packets_lost\"",
                "treatment = \"random\"\nresponse = \"packets_lost\"",
            ),
            "hypothesis[0].response",
        ),
        (
            good.replace("response = \"collision_rate\"", "response = \"speed\""),
            "hypothesis[0].response",
        ),
        (
            good.replace("levels = [0, 30]", "levels = [0]"),
            "factor[0].levels",
        ),
        (
            good.replace("key = \"delay.fixed_slots\"", "key = \"delay.fixed_slotz\""),
            "delay.fixed_slotz",
        ),
        (
            good.replace("levels = [0, 30]", "levels = [0, -3]"),
            "delay.fixed_slots",
        ),
        (
            good.replace("between = [12.0, 10.0]", "between = [12.0, 11.0]"),
            "hypothesis[1].between",
        ),
        (
            good.replace("factor = \"delay\"", "factor = \"nope\""),
            "hypothesis[0].factor",
        ),
        (
            good.replace(
                "between = [12.0, 10.0]",
                "between = [12.0, 10.0]\nversus = \"pursuit\"",
            ),
            "hypothesis[1].versus",
        ),
        (
            good.replace(
                "expect = \"increase\"\n\n[[hypothesis]]",
                "expect = \"increase\"\nat = { delay = [30, 30] }\n\n[[hypothesis]]",
            ),
            "hypothesis[0].at.delay",
        ),
        (
            good.replace(
                "eval_episodes = 10",
                "eval_episodes = 10\nchecks = [\"capture_time_vs_pursuit\"]",
            ),
            "experiment.checks",
        ),
    ];
    for (k, (text_, want)) in cases.iter().enumerate() {
        let f = format!("bad{k}.toml");
        std::fs::write(dir.join(&f), text_).expect("write");
        let o = uwhunt(&["sweep", "plan", &f, "--out", "d"], &dir);
        assert_eq!(o.status.code(), Some(2), "case {k}: {}", text(&o));
        assert!(
            text(&o).contains(want),
            "case {k}: wants {want:?}: {}",
            text(&o)
        );
    }
    assert!(
        !dir.join("d/plan.json").exists(),
        "a refused file plans nothing"
    );
}

#[test]
fn the_readmes_example_and_the_shipped_experiments_plan() {
    use uwhunt::experiment::sweep::{self, Experiment, FileOverrides};
    let readme = std::fs::read_to_string(repo().join("README.md")).expect("README");
    let start = readme
        .find("<!-- experiment-example -->\n```toml\n")
        .expect("the example's marker");
    let body = &readme[start..];
    let body = &body[body.find("```toml\n").expect("fence") + 8..];
    let example = &body[..body.find("```").expect("the closing fence")];
    let mut files = vec![("README", example.to_string())];
    for f in [
        "fig3",
        "delay-dose",
        "mixers-slow-modem",
        "qmix-slow-modem",
        "tuned-slow-modem",
    ] {
        let path = repo().join(format!("experiments/{f}.toml"));
        files.push((f, std::fs::read_to_string(path).expect("experiment file")));
    }
    for (name, text) in files {
        let exp = Experiment::parse(&text, &FileOverrides::default())
            .unwrap_or_else(|e| panic!("{name}: {e}"));
        assert!(!exp.hypotheses.is_empty(), "{name}");
        // Every cell's config is valid (plan builds them all).
        let g = sweep::plan(exp, &text).unwrap_or_else(|e| panic!("{name}: {e}"));
        assert!(!g.plan.units.is_empty(), "{name}");
    }
}
