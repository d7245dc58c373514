//! Whole-run checks that would catch a wrong model.

use uwhunt::core::world::NullSink;
use uwhunt::msg::{Channel, SimStep};

use crate::config;

/// Every `/sim/step` of a recording, decoded.
fn steps(bytes: &[u8]) -> Vec<SimStep> {
    let (_, msgs) = uwhunt::record::read_messages(bytes).unwrap();
    msgs.iter()
        .filter(|m| m.channel == Channel::SimStep)
        .map(|m| rmp_serde::from_slice(&m.data).unwrap())
        .collect()
}

fn run(sets: &[&str]) -> uwhunt::msg::RunEnd {
    uwhunt::policies::World::new(&config(sets), None)
        .expect("scripted policies")
        .run(&mut NullSink, |_| {})
        .expect("NullSink never fails")
}

#[test]
fn tdma_has_no_collisions_at_the_default_geometry() {
    let end = run(&["run.episodes=20"]);
    assert!(end.packets_emitted > 1000, "{end:?}");
    assert_eq!(end.packets_collided, 0, "{end:?}");
    assert_eq!(end.packets_lost, 0, "{end:?}");
}

#[test]
fn aloha_with_many_nodes_has_collisions() {
    let end = run(&[
        "run.episodes=3",
        "acoustics.mac=aloha",
        "scenario.num_uuvs=5",
        "acoustics.aloha_period_s=8",
    ]);
    assert!(end.packets_collided > 0, "{end:?}");
    assert!(end.packets_decoded > 0, "{end:?}");
}

#[test]
fn drop_probability_one_loses_everything() {
    let end = run(&[
        "run.episodes=1",
        "acoustics.drop_probability=1",
        "scenario.max_slots=50",
    ]);
    assert_eq!(end.packets_decoded, 0, "{end:?}");
    assert!(end.packets_lost > 0);
}

#[test]
fn pursuit_captures_a_fleeing_target_within_the_slot_limit() {
    for delay in ["acoustic", "none"] {
        let end = run(&["run.episodes=20", &format!("delay.model={delay}")]);
        assert_eq!(end.captures, end.episodes, "{delay}: {end:?}");
        let mean = end.mean_capture_slots.unwrap();
        assert!(mean < 1000.0, "{delay}: {mean}");
    }
}

#[test]
fn delta_paper_is_distance_over_sound_speed_and_beliefs_age() {
    let steps = steps(&crate::record(&config(&["run.episodes=1"]), false));
    assert!(!steps.is_empty());
    let c = 1492.05;
    let mut max_age_ns = 0;
    for (k, s) in steps.iter().enumerate().skip(1) {
        // delta at slot k's decision uses slot k-1's end positions.
        let e = &steps[k - 1].target_distance_m;
        let lo = e.iter().cloned().fold(f64::INFINITY, f64::min) / (c + 5.0);
        let hi = e.iter().cloned().fold(0.0, f64::max) / (c - 5.0);
        assert!(
            s.delta_paper_s >= lo && s.delta_paper_s <= hi,
            "slot {k}: {} not in [{lo}, {hi}]",
            s.delta_paper_s
        );
        for b in &s.beliefs {
            max_age_ns = max_age_ns.max(b.age_ns);
        }
    }
    // Under TDMA a belief is refreshed every frame (2.8 s) plus tx time and propagation.
    assert!(max_age_ns > 640_000_000, "{max_age_ns}");
    assert!(
        max_age_ns < 2_800_000_000 + 700_000_000 + 1_000_000_000,
        "{max_age_ns}"
    );
}

#[test]
fn without_delay_beliefs_are_the_truth() {
    let bytes = crate::record(
        &config(&[
            "run.episodes=1",
            "delay.model=none",
            "scenario.max_slots=20",
        ]),
        false,
    );
    let (_, msgs) = uwhunt::record::read_messages(&bytes).unwrap();
    let mut prev: Option<SimStep> = None;
    for m in msgs.iter().filter(|m| m.channel == Channel::SimStep) {
        let s: SimStep = rmp_serde::from_slice(&m.data).unwrap();
        if let Some(p) = &prev {
            for b in &s.beliefs {
                assert_eq!(b.age_ns, 0);
                let v = &p.vehicles[b.subject as usize];
                assert_eq!((b.x_m, b.y_m), (v.x_m, v.y_m));
            }
        }
        prev = Some(s);
    }
    assert!(prev.is_some());
}

#[test]
fn fixed_delay_sees_the_state_n_slots_ago() {
    let bytes = crate::record(
        &config(&[
            "run.episodes=1",
            "delay.model=fixed",
            "delay.fixed_slots=3",
            "scenario.max_slots=20",
        ]),
        false,
    );
    let steps = steps(&bytes);
    for k in 4..steps.len() {
        for b in &steps[k].beliefs {
            assert_eq!(b.age_ns, 3_000_000_000);
            // Slot k decides at t_k from the state at t_{k-3}, the end of slot k-4.
            let v = &steps[k - 4].vehicles[b.subject as usize];
            assert_eq!((b.x_m, b.y_m), (v.x_m, v.y_m));
        }
    }
}

#[test]
fn kinematic_and_current_runs_complete() {
    let end = run(&[
        "run.episodes=3",
        "uuv.model=kinematic",
        "target.model=kinematic",
        "disturbance.current=true",
        "disturbance.tau_max_n=20",
    ]);
    assert_eq!(end.episodes, 3);
    assert!(end.total_slots > 0);
}

#[test]
#[allow(clippy::needless_range_loop)] // three parallel arrays, indexed by UUV
fn payoff_totals_add_up() {
    let bytes = crate::record(&config(&["run.episodes=2"]), false);
    let (_, msgs) = uwhunt::record::read_messages(&bytes).unwrap();
    let mut running = vec![0.0f64; 3];
    for m in &msgs {
        match m.channel {
            Channel::SimStep => {
                let s: SimStep = rmp_serde::from_slice(&m.data).unwrap();
                for i in 0..3 {
                    running[i] += s.running_uuv[i];
                }
            }
            Channel::EpisodeEnd => {
                let e: uwhunt::msg::EpisodeEnd = rmp_serde::from_slice(&m.data).unwrap();
                for i in 0..3 {
                    let want = running[i] + e.terminal_uuv[i];
                    assert!(
                        (e.payoff_uuv[i] - want).abs() <= 1e-9 * want.abs().max(1.0),
                        "{i}"
                    );
                }
                running = vec![0.0; 3];
            }
            _ => {}
        }
    }
}
