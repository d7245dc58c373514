//! Model selection (`dqn.select_every`, issue 26): a training run's model is the network that
//! played best on validation episodes, not the one it happens to end with (as Stable-Baselines3's
//! `EvalCallback` keeps its best model). A DQN's greedy results swing from one evaluation to the
//! next; selection keeps the best of the snapshots the run takes.
//!
//! Choices where SPEC and the issue are silent, each a doc comment below: the validation
//! episodes are episodes [`VALIDATION_EPISODE_BASE`] + j of the run's seed, the greedy network
//! plays them against the training's (scripted) target, the score is the capture rate minus the
//! collision rate, and a later network replaces the selected one on a tie.

use serde::{Deserialize, Serialize};

use super::dqn::DqnPolicy;
use super::nn::Mlp;
use crate::config::{Config, TargetPolicyKind};
use crate::core::world::{NullSink, Sim};
use crate::msg::{Outcome, TrainValidation};

/// The first validation episode's index. Episodes derive their randomness from (seed, index)
/// alone, so validation episodes 2^31 + j are episodes no training of fewer than 2^31 episodes
/// and no `eval` of fewer than 2^31 episodes plays: what chooses a network never overlaps what
/// evaluates it.
pub const VALIDATION_EPISODE_BASE: u32 = 1 << 31;

/// The network selected so far: part of a training run's state (and of its checkpoints).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Selection {
    pub net: Mlp<f32>,
    /// Episodes trained when it was taken.
    pub episode: u32,
    pub score: f64,
}

/// Whether a run of `cfg` validates after `episodes_trained` episodes: every
/// `dqn.select_every`, and after the last. Never in a run shorter than `select_every` (it would
/// have one network to choose from: its last), and never with a learning target
/// (`policy.target = "dqn"`): the opponent would change between validations, so their scores
/// would not compare; such a run's model is its last networks, as without selection. (So the
/// tuned preset, which selects, still trains a learning target and short test runs as before.)
pub fn due(cfg: &Config, episodes_trained: u32) -> bool {
    let k = cfg.dqn.select_every;
    k > 0
        && cfg.dqn.episodes >= k
        && cfg.policy.target != TargetPolicyKind::Dqn
        && (episodes_trained.is_multiple_of(k) || episodes_trained == cfg.dqn.episodes)
}

/// Plays the greedy `net` on the validation episodes of `sim`'s config against its scripted
/// target and updates `selection` (a later network wins a tie: it has trained longer). Returns
/// the validation's record. The counts are integers, so the score does not depend on the order
/// the episodes are played in.
pub fn validate(
    sim: &Sim,
    net: &Mlp<f32>,
    episodes_trained: u32,
    selection: &mut Option<Selection>,
) -> TrainValidation {
    let cfg = &sim.cfg;
    let n = cfg.dqn.select_episodes;
    let mut hunters = DqnPolicy::of_network(cfg, net);
    let (mut captures, mut collisions, mut escapes) = (0u32, 0u32, 0u32);
    for j in 0..n {
        let mut target = super::train::scripted_target(cfg);
        let end = match sim.run_episode_with_target(
            VALIDATION_EPISODE_BASE + j,
            0,
            &mut NullSink,
            &mut hunters,
            target.as_mut(),
        ) {
            Ok(s) => s.end,
            Err(never) => match never {},
        };
        match end.outcome {
            Outcome::Capture => captures += 1,
            Outcome::Collision => collisions += 1,
            Outcome::Escape => escapes += 1,
            Outcome::Timeout => {}
        }
    }
    let score = (f64::from(captures) - f64::from(collisions)) / f64::from(n);
    if selection.as_ref().is_none_or(|s| score >= s.score) {
        *selection = Some(Selection {
            net: net.clone(),
            episode: episodes_trained,
            score,
        });
    }
    let best = selection.as_ref().expect("set above");
    TrainValidation {
        episodes: n,
        captures,
        collisions,
        escapes,
        score,
        best_episode: best.episode,
        best_score: best.score,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::learn::train::{TrainState, Trainer, training_config};
    use crate::msg::TrainEpisode;

    fn cfg(extra: &[&str]) -> Config {
        let sets: Vec<String> = [
            "dqn.preset=tuned",
            "dqn.shield_m=0",
            "dqn.episodes=6",
            "dqn.batch=8",
            "dqn.memory=4096",
            "dqn.learning_starts=16",
            "dqn.hidden=[8]",
            "scenario.max_slots=40",
        ]
        .iter()
        .chain(extra)
        .map(|s| s.to_string())
        .collect();
        training_config(&Config::from_toml_with_overrides("", &sets).expect("valid"))
    }

    fn run(t: &mut Trainer, episodes: u32) -> Vec<TrainEpisode> {
        (0..episodes)
            .map(|_| t.train_episode(&mut NullSink, false).expect("infallible"))
            .collect()
    }

    /// Selection validates after every `select_every`-th episode and the last, never disturbs
    /// the training itself, and the run's model is the network of the best validation (the
    /// later one on a tie), which scores what its record says.
    #[test]
    fn selection_keeps_the_best_validated_network_and_leaves_training_alone() {
        let on = cfg(&[
            "dqn.select_every=4",
            "dqn.select_episodes=5",
            "scenario.max_slots=300",
        ]);
        let off = cfg(&["scenario.max_slots=300"]);
        let mut t = Trainer::new(&on);
        let eps = run(&mut t, 6);
        let mut plain = Trainer::new(&off);
        let plain_eps = run(&mut plain, 6);
        let validated: Vec<u32> = eps
            .iter()
            .filter(|e| e.validation.is_some())
            .map(|e| e.episode + 1)
            .collect();
        assert_eq!(validated, [4, 6]);
        for (a, b) in eps.iter().zip(&plain_eps) {
            let a = TrainEpisode {
                validation: None,
                ..a.clone()
            };
            assert_eq!(&a, b, "validation changed the training");
        }
        assert_eq!(t.state().learner, plain.state().learner);
        // The best score and its episode, the later on a tie.
        let mut best = (0, f64::NEG_INFINITY);
        for e in &eps {
            if let Some(v) = &e.validation {
                let rate = |k: u32| f64::from(k) / f64::from(v.episodes);
                assert_eq!(v.score, rate(v.captures) - rate(v.collisions));
                assert_eq!(v.episodes, 5);
                if v.score >= best.1 {
                    best = (e.episode + 1, v.score);
                }
                assert_eq!((v.best_episode, v.best_score), best);
            }
        }
        let model = t.model();
        assert_eq!(model.episodes_trained, best.0);
        // At these settings the last network scores below the one after 4 episodes: the option
        // acts (the run's model is not its last network).
        assert_eq!(best.0, 4);
        assert_ne!(model.net, t.state().learner.net);
        // The model is the plain run's network after that many episodes.
        let mut again = Trainer::new(&off);
        run(&mut again, best.0);
        assert_eq!(model.net, again.state().learner.net);
        // Validated again it scores what was recorded.
        let mut none = None;
        let v = validate(&Sim::new(&on), &model.net, best.0, &mut none);
        assert_eq!(v.score, best.1);
        // Off, the model is the last network.
        assert_eq!(plain.model().net, plain.state().learner.net);
        assert_eq!(plain.model().episodes_trained, 6);
    }

    /// A later network replaces the selected one on a tie, a worse one does not.
    #[test]
    fn a_tie_goes_to_the_later_network_and_a_worse_score_keeps_the_best() {
        let c = cfg(&["dqn.select_every=1", "dqn.select_episodes=3"]);
        let sim = Sim::new(&c);
        let net = crate::learn::dqn::LearnerState::new(&c).net;
        let mut sel = Some(Selection {
            net: net.clone(),
            episode: 1,
            score: -1.0,
        });
        let v = validate(&sim, &net, 2, &mut sel);
        assert_eq!(sel.as_ref().map(|s| s.episode), Some(2), "{v:?}");
        let s = v.score;
        let v = validate(&sim, &net, 3, &mut sel);
        assert_eq!(
            (v.score, v.best_episode),
            (s, 3),
            "a tie goes to the later network"
        );
        sel.as_mut().expect("set").score = 2.0;
        let v = validate(&sim, &net, 4, &mut sel);
        assert_eq!((v.best_episode, v.best_score), (3, 2.0));
    }

    /// Training on from a mid-run checkpoint, between validations, gives the same records,
    /// state and model as never stopping.
    #[test]
    fn resuming_between_validations_is_seamless() {
        let c = cfg(&["dqn.select_every=2", "dqn.select_episodes=3"]);
        let mut whole = Trainer::new(&c);
        let whole_eps = run(&mut whole, 6);
        let mut first = Trainer::new(&c);
        let mut eps = run(&mut first, 3);
        let bytes = rmp_serde::to_vec_named(&first.state_view()).expect("encodes");
        assert_eq!(
            bytes,
            rmp_serde::to_vec_named(&first.state()).expect("encodes")
        );
        let state: TrainState = rmp_serde::from_slice(&bytes).expect("decodes");
        assert!(state.selection.is_some());
        let mut second = Trainer::resume(&c, state);
        eps.extend(run(&mut second, 3));
        assert_eq!(eps, whole_eps);
        assert_eq!(second.state(), whole.state());
        assert_eq!(second.model().to_bytes(), whole.model().to_bytes());
    }

    /// Off, the checkpoint has no selection in its bytes.
    #[test]
    fn without_selection_the_state_has_no_selection_key() {
        let mut t = Trainer::new(&cfg(&[]));
        run(&mut t, 1);
        let named = rmp_serde::to_vec_named(&t.state_view()).expect("encodes");
        assert!(!named.windows(9).any(|w| w == b"selection"));
    }

    /// Bad selection keys are refused with their path and range.
    #[test]
    fn bad_selection_keys_are_refused_with_their_path() {
        for (set, path, allowed) in [
            (
                "dqn.select_every=10000001",
                "dqn.select_every",
                "0 to 10000000",
            ),
            (
                "dqn.select_episodes=0",
                "dqn.select_episodes",
                "1 to 100000",
            ),
            ("dqn.shield_m=-1", "dqn.shield_m", "1000"),
            (
                "dqn.shield_horizon_s=0",
                "dqn.shield_horizon_s",
                "> 0 and <= 60",
            ),
        ] {
            let e = Config::from_toml_with_overrides("", &[set.into()]).expect_err(set);
            assert_eq!(e.path(), Some(path), "{e}");
            assert!(e.to_string().contains(allowed), "{e}");
        }
    }

    /// No validation in a run shorter than `select_every`, nor with a learning target; the
    /// model is then the last network.
    #[test]
    fn short_runs_and_learning_targets_do_not_select() {
        let short = cfg(&["dqn.select_every=7", "scenario.max_slots=300"]);
        assert!((1..=6).all(|n| !due(&short, n)));
        let learning = cfg(&["dqn.select_every=2", "policy.target=dqn"]);
        assert!((1..=6).all(|n| !due(&learning, n)));
        let mut t = Trainer::new(&learning);
        let eps = run(&mut t, 6);
        assert!(eps.iter().all(|e| e.validation.is_none()));
        assert_eq!(t.model().net, t.state().learner.net);
        assert!(t.model().target_net.is_some());
        let on = cfg(&["dqn.select_every=2"]);
        assert_eq!(
            (1..=6).filter(|&n| due(&on, n)).collect::<Vec<_>>(),
            [2, 4, 6]
        );
    }
}
