//! The game policies and `uwhunt eval`.

use uwhunt::experiment::eval::{run_episodes, stats};
use uwhunt::msg::{Channel, GameDecision};
use uwhunt::policies::World;

use crate::cli::uwhunt;
use crate::{config, record, scratch};

#[test]
fn eval_is_the_same_on_one_and_two_threads() {
    for (h, t) in [("game", "game"), ("pursuit", "flee"), ("game", "random")] {
        let sim = World::new(
            &config(&[
                "run.episodes=7",
                &format!("policy.hunters={h}"),
                &format!("policy.target={t}"),
            ]),
            None,
        )
        .expect("scripted policies");
        let one = run_episodes(&sim, 1);
        let two = run_episodes(&sim, 2);
        assert_eq!(one, two, "{h} vs {t}");
        assert_eq!(stats(&sim, &one), stats(&sim, &two));
    }
}

#[test]
fn eval_recording_replays_and_agrees_with_the_parallel_run() {
    let dir = scratch("eval");
    let args = [
        "eval",
        "--hunters",
        "game",
        "--target",
        "game",
        "--episodes",
        "4",
        "--json",
    ];
    let par = uwhunt(&[&args[..], &["--threads", "2"]].concat(), &dir);
    assert_eq!(
        par.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&par.stderr)
    );
    let rec = uwhunt(&[&args[..], &["-o", "e.mcap"]].concat(), &dir);
    assert_eq!(rec.status.code(), Some(0));
    assert_eq!(
        par.stdout, rec.stdout,
        "the recorded run gives the same statistics"
    );
    let o = uwhunt(&["replay", "e.mcap"], &dir);
    assert_eq!(
        o.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&o.stdout)
    );
}

/// `eval --vs pursuit` runs the reference on the same seed and episodes: its numbers are those of
/// `eval --hunters pursuit` alone, and the comparison is computed from both.
#[test]
fn eval_vs_runs_the_reference_on_the_same_episodes() {
    let dir = scratch("eval-vs");
    let base = ["eval", "--episodes", "6", "--seed", "3", "--json"];
    let run = |extra: &[&str]| -> serde_json::Value {
        let o = uwhunt(&[&base[..], extra].concat(), &dir);
        assert_eq!(
            o.status.code(),
            Some(0),
            "{}",
            String::from_utf8_lossy(&o.stderr)
        );
        serde_json::from_slice(&o.stdout).expect("json")
    };
    let both = run(&["--hunters", "random", "--vs", "pursuit"]);
    let random = run(&["--hunters", "random"]);
    let pursuit = run(&["--hunters", "pursuit"]);
    let vs = both["vs"].clone();
    let mut first = both.clone();
    first.as_object_mut().expect("object").remove("vs");
    assert_eq!(first, random, "the evaluated team is unchanged by --vs");
    let mut reference = vs.clone();
    let obj = reference.as_object_mut().expect("object");
    obj.remove("capture_time_ratio");
    let diff = obj.remove("capture_rate_difference").expect("difference");
    assert_eq!(
        reference, pursuit,
        "the reference is pursuit on the same episodes"
    );
    let expected = random["capture_rate"].as_f64().expect("rate")
        - pursuit["capture_rate"].as_f64().expect("rate");
    assert_eq!(diff.as_f64(), Some(expected));
    assert!(random.get("vs").is_none(), "no reference without --vs");
    // A learning team is no reference.
    let o = uwhunt(&["eval", "--episodes", "2", "--vs", "dqn"], &dir);
    assert_eq!(
        o.status.code(),
        Some(2),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
}

#[test]
fn game_decisions_are_recorded_every_slot() {
    let bytes = record(
        &config(&[
            "run.episodes=1",
            "policy.hunters=game",
            "policy.target=game",
            "scenario.max_slots=20",
        ]),
        false,
    );
    let (_, msgs) = uwhunt::record::read_messages(&bytes).unwrap();
    let decisions: Vec<GameDecision> = msgs
        .iter()
        .filter(|m| m.channel == Channel::GameDecision)
        .map(|m| rmp_serde::from_slice(&m.data).unwrap())
        .collect();
    let slots = msgs
        .iter()
        .filter(|m| m.channel == Channel::SimStep)
        .count();
    // Four nodes decide at every slot that is played.
    assert_eq!(decisions.len(), 4 * slots);
    for d in &decisions {
        assert!(
            d.horizon_s > 0.0 && d.horizon_s <= 30.0 && d.gain_norm.is_finite() && d.value >= 0.0,
            "{d:?}"
        );
        assert_eq!(d.fallback, d.conjugate_tau_s.is_some());
    }
    // With w_T = 1 the target is cheap: the game has a conjugate point and falls back.
    let bytes = record(
        &config(&[
            "run.episodes=1",
            "policy.hunters=game",
            "game.w_t=1",
            "scenario.max_slots=5",
        ]),
        false,
    );
    let (_, msgs) = uwhunt::record::read_messages(&bytes).unwrap();
    let fell_back = msgs
        .iter()
        .filter(|m| m.channel == Channel::GameDecision)
        .map(|m| rmp_serde::from_slice::<GameDecision>(&m.data).unwrap())
        .all(|d| d.fallback && d.horizon_s < 30.0);
    assert!(fell_back);
}
