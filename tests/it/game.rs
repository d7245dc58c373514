//! The game policies and `uwhunt eval`.

use uwhunt::cli::eval::{run_episodes, stats};
use uwhunt::core::world::Sim;
use uwhunt::msg::{Channel, GameDecision};

use crate::cli::uwhunt;
use crate::{config, record, scratch};

#[test]
fn eval_is_the_same_on_one_and_two_threads() {
    for (h, t) in [("game", "game"), ("pursuit", "flee"), ("game", "random")] {
        let sim = Sim::new(&config(&[
            "run.episodes=7",
            &format!("policy.hunters={h}"),
            &format!("policy.target={t}"),
        ]));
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
