//! The environment stepped from outside (`experiment::env`) is the world `record` runs: the
//! same seeds, the same observations the DQN hunters see, the same episodes.

use std::sync::Arc;

use uwhunt::core::world::NullSink;
use uwhunt::experiment::env::Env;
use uwhunt::learn::dqn::{Model, argmax, initial_network};
use uwhunt::learn::nn::Trace;
use uwhunt::policies::World;

use crate::{config, text};

/// The greedy hunters of a network, run by the world, and the same network choosing the
/// environment's actions from the environment's observations give the same episodes, bit for
/// bit: the environment's observations are exactly what the policy sees, its steps the
/// world's slots, its seeds the run's.
#[test]
fn the_environment_is_the_world_a_dqn_team_plays() {
    for delay in ["acoustic", "fixed", "none"] {
        let d = format!("delay.model={delay}");
        let cfg = config(&[
            "policy.hunters=dqn",
            "run.episodes=3",
            "run.seed=31",
            "scenario.max_slots=120",
            "disturbance.tau_max_n=10",
            // The environment takes the actions it is given: a shielded model's runs override
            // some (dqn.shield_m, the tuned preset's), so the comparison is of the bare network.
            "dqn.shield_m=0",
            d.as_str(),
        ]);
        let net = initial_network(&cfg);
        let model = Arc::new(Model::from_training_with_target(&cfg, &net, None, 0));
        let world = World::new(&cfg, Some(model)).expect("the model fits");
        let mut env = Env::new(&cfg).expect("a scripted target");
        let mut trace = Trace::default();
        for e in 0..3 {
            let want = match world.run_episode(e, 0, &mut NullSink) {
                Ok(s) => s.end,
                Err(never) => match never {},
            };
            let mut obs = env.reset((e == 0).then_some(31)).expect("not recording");
            let got = loop {
                let actions: Vec<usize> = obs
                    .iter()
                    .map(|o| {
                        net.forward_into(o, 1, &mut trace);
                        argmax(&trace.output)
                    })
                    .collect();
                let s = env.step(&actions).expect("valid actions");
                if let Some(end) = s.end {
                    break end;
                }
                obs = s.observations;
            };
            assert_eq!(got, want, "{delay}, episode {e}");
        }
    }
}

/// A run driven from outside and recorded (`Env::create` with a path, as the Python
/// package's `record_to`) is an ordinary recording: `uwhunt replay` re-simulates it, taking
/// the hunters' commands back from its `/sim/step`, and finds every message identical, whole
/// and from episode 1 on; the file appears only when the run's last episode has ended.
#[test]
fn a_run_driven_from_outside_replays_bit_for_bit() {
    let dir = crate::scratch("env-record");
    let path = dir.join("driven.mcap");
    let cfg = config(&[
        "run.episodes=2",
        "scenario.max_slots=60",
        "disturbance.tau_max_n=10",
        "acoustics.drop_probability=0.1",
    ]);
    let mut env = Env::create(&cfg, Some(&path)).expect("the file can be created");
    for e in 0..2u32 {
        let mut k = 0usize;
        env.reset((e == 0).then_some(8)).expect("within the run");
        loop {
            let actions: Vec<usize> = (0..env.num_uuvs()).map(|i| (k * 5 + i * 7) % 15).collect();
            k += 1;
            if env.step(&actions).expect("valid actions").end.is_some() {
                break;
            }
        }
        assert_eq!(
            path.exists(),
            e == 1,
            "the file appears with the last episode's end"
        );
    }
    assert!(env.reset(None).is_err(), "the recorded run is complete");
    let o = crate::cli::uwhunt(&["replay", "driven.mcap"], &dir);
    let t = text(&o);
    assert_eq!(o.status.code(), Some(0), "{t}");
    assert!(t.contains("identical"), "{t}");
    let o = crate::cli::uwhunt(&["replay", "driven.mcap", "--episodes", "1..2"], &dir);
    assert_eq!(o.status.code(), Some(0), "{}", text(&o));
    // The hunters' commands come from the file: a changed one is caught.
    let bytes = std::fs::read(&path).expect("the recording");
    let (_, mut msgs) = uwhunt::record::read_messages(&bytes).expect("it reads");
    let i = msgs
        .iter()
        .position(|m| m.channel == uwhunt::msg::Channel::SimStep)
        .expect("a step");
    let mut s: uwhunt::msg::SimStep = rmp_serde::from_slice(&msgs[i].data).expect("decodes");
    s.commands[0].dpsi_rad = -s.commands[0].dpsi_rad + 0.01;
    msgs[i].data = uwhunt::msg::wire::Wire::to_wire(&s);
    std::fs::write(
        dir.join("bad.mcap"),
        uwhunt::record::write_raw_recording(&msgs).unwrap(),
    )
    .expect("write");
    let o = crate::cli::uwhunt(&["replay", "bad.mcap"], &dir);
    assert_eq!(o.status.code(), Some(1), "{}", text(&o));
}
