//! The environment stepped from outside (`experiment::env`) is the world `record` runs: the
//! same seeds, the same observations the DQN hunters see, the same episodes.

use std::sync::Arc;

use uwhunt::core::world::NullSink;
use uwhunt::experiment::env::Env;
use uwhunt::learn::dqn::{Model, argmax, initial_network};
use uwhunt::learn::nn::Trace;
use uwhunt::policies::World;

use crate::config;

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
            let mut obs = env.reset((e == 0).then_some(31));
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
