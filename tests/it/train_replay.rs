//! Replay of a training recording (issue 15): trained again from its config and seed, every
//! `/train/episode` and recorded slot compared; a changed bit named by episode and field; a
//! range replay from a checkpoint agrees with the whole one.

use std::path::Path;

use uwhunt::msg::{Channel, TrainEpisode};
use uwhunt::record::{read_messages, write_raw_recording};

use crate::cli::uwhunt;
use crate::{scratch, text};

/// 40 episodes, slots of every 5th recorded, a checkpoint every 10.
const FORTY: &[&str] = &[
    "dqn.preset=paper",
    "dqn.episodes=40",
    "dqn.batch=16",
    "dqn.memory=64",
    "dqn.hidden=[16, 16]",
    "dqn.record_every=5",
    "dqn.checkpoint_every=10",
    "dqn.target_update_steps=10",
    "scenario.max_slots=40",
];

fn train(dir: &Path, extra: &[&str]) {
    let mut args = vec!["train", "-o", "m.uwm"];
    for s in FORTY {
        args.extend(["--set", s]);
    }
    args.extend(extra);
    let o = uwhunt(&args, dir);
    assert_eq!(o.status.code(), Some(0), "{}", text(&o));
}

fn replay_json(dir: &Path, args: &[&str]) -> (Option<i32>, serde_json::Value, String) {
    let mut all = vec!["replay"];
    all.extend(args);
    all.push("--json");
    let o = uwhunt(&all, dir);
    let v = serde_json::from_slice(&o.stdout).unwrap_or(serde_json::Value::Null);
    (o.status.code(), v, text(&o))
}

/// The training recording with one bit of `episode`'s `/train/episode` `mean_loss` flipped.
fn flipped(bytes: &[u8], episode: u32) -> Vec<u8> {
    let (_, mut msgs) = read_messages(bytes).expect("the training recording reads");
    let m = msgs
        .iter_mut()
        .find(|m| {
            m.channel == Channel::TrainEpisode
                && rmp_serde::from_slice::<TrainEpisode>(&m.data)
                    .is_ok_and(|e| e.episode == episode)
        })
        .expect("the episode's /train/episode");
    let mut e: TrainEpisode = rmp_serde::from_slice(&m.data).expect("decodes");
    let loss = e.mean_loss.expect("a loss by then");
    e.mean_loss = Some(f64::from_bits(loss.to_bits() ^ 1));
    m.data = rmp_serde::to_vec_named(&e).expect("encodes");
    write_raw_recording(&msgs).expect("rewritten")
}

#[test]
fn a_training_recording_replays_and_a_flipped_bit_is_named() {
    let dir = scratch("train-replay");
    train(&dir, &[]);
    let (code, whole, t) = replay_json(&dir, &["m.train.mcap"]);
    assert_eq!(code, Some(0), "{t}");
    assert_eq!(whole["identical"], true);
    assert_eq!(whole["episodes"], serde_json::json!([0, 40]));
    assert_eq!(whole["partial"], false);
    let info = uwhunt(&["info", "m.train.mcap", "--json"], &dir);
    let info: serde_json::Value = serde_json::from_slice(&info.stdout).expect("info JSON");
    assert_eq!(
        whole["messages"], info["messages_intact"],
        "every message compared"
    );

    // From the checkpoint before episode 20 (the latest at or before 25): episodes 20..40.
    let (code, range, t) = replay_json(
        &dir,
        &[
            "m.train.mcap",
            "--episodes",
            "25..40",
            "--checkpoints",
            "m.ckpt",
        ],
    );
    assert_eq!(code, Some(0), "{t}");
    assert_eq!(range["episodes"], serde_json::json!([20, 40]));
    assert_eq!(range["partial"], true);
    let (code, head, t) = replay_json(&dir, &["m.train.mcap", "--episodes", "0..20"]);
    assert_eq!(code, Some(0), "{t}");
    // The two ranges make up the whole: 0..20 compares /run/start, 20..40 (to the end) /run/end.
    let n = |v: &serde_json::Value| v["messages"].as_u64().expect("a count");
    assert_eq!(n(&head) + n(&range), n(&whole), "{head} {range} {whole}");
    assert_eq!(
        head["slots"].as_u64().unwrap() + range["slots"].as_u64().unwrap(),
        whole["slots"].as_u64().unwrap()
    );

    // One flipped bit in episode 33's /train/episode: exit 1 naming it, whole or from episode 30.
    let bytes = std::fs::read(dir.join("m.train.mcap")).expect("the recording");
    std::fs::write(dir.join("bad.train.mcap"), flipped(&bytes, 33)).expect("written");
    for args in [
        vec!["bad.train.mcap"],
        vec![
            "bad.train.mcap",
            "--episodes",
            "30..40",
            "--checkpoints",
            "m.ckpt",
        ],
    ] {
        let (code, v, t) = replay_json(&dir, &args);
        assert_eq!(code, Some(1), "{args:?}: {t}");
        assert_eq!(v["topic"], "/train/episode", "{v}");
        assert_eq!(v["episode"], 33, "{v}");
        assert_eq!(v["field"], "mean_loss", "{v}");
        let o = uwhunt(&["replay", args[0]], &dir);
        assert!(
            text(&o).contains("/train/episode, episode 33") && text(&o).contains("field mean_loss"),
            "{}",
            text(&o)
        );
    }
    // A changed /run/end is caught from a checkpoint too, when the range goes to the end.
    let (_, mut msgs) = read_messages(&bytes).expect("reads");
    let last = msgs.last_mut().expect("a /run/end");
    assert_eq!(last.channel, Channel::RunEnd);
    let mut end: uwhunt::msg::RunEnd = rmp_serde::from_slice(&last.data).expect("decodes");
    end.total_slots += 1;
    last.data = rmp_serde::to_vec_named(&end).expect("encodes");
    std::fs::write(
        dir.join("end.train.mcap"),
        write_raw_recording(&msgs).expect("rewritten"),
    )
    .expect("written");
    let (code, v, t) = replay_json(
        &dir,
        &[
            "end.train.mcap",
            "--episodes",
            "30..40",
            "--checkpoints",
            "m.ckpt",
        ],
    );
    assert_eq!(code, Some(1), "{t}");
    assert_eq!(
        (v["topic"].as_str(), v["field"].as_str()),
        (Some("/run/end"), Some("total_slots")),
        "{v}"
    );
    // A checkpoint of another training, and --checkpoints without a range: exit 2.
    let other = scratch("train-replay-other");
    train(&other, &["--seed", "9"]);
    let o = uwhunt(
        &[
            "replay",
            "m.train.mcap",
            "--episodes",
            "25..40",
            "--checkpoints",
            other.join("m.ckpt").to_str().unwrap(),
        ],
        &dir,
    );
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    assert!(text(&o).contains("another training"), "{}", text(&o));
    let o = uwhunt(&["replay", "m.train.mcap", "--checkpoints", "m.ckpt"], &dir);
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    assert!(text(&o).contains("needs --episodes"), "{}", text(&o));
}

#[test]
fn every_slot_recorded_and_a_learning_target_replay_too() {
    let dir = scratch("train-replay-target");
    let mut args = vec!["train", "-o", "t.uwm", "--record-slots"];
    let sets = [
        "dqn.preset=paper",
        "dqn.episodes=6",
        "dqn.batch=16",
        "dqn.memory=64",
        "dqn.hidden=[16, 16]",
        "scenario.max_slots=40",
        "policy.target=dqn",
    ];
    for s in &sets {
        args.extend(["--set", s]);
    }
    let o = uwhunt(&args, &dir);
    assert_eq!(o.status.code(), Some(0), "{}", text(&o));
    let (code, v, t) = replay_json(&dir, &["t.train.mcap"]);
    assert_eq!(code, Some(0), "{t}");
    assert_eq!(v["episodes"], serde_json::json!([0, 6]));
    // A slot's recorded reward changed: named down to the slot.
    let bytes = std::fs::read(dir.join("t.train.mcap")).expect("the recording");
    let (_, mut msgs) = read_messages(&bytes).expect("reads");
    let k = msgs
        .iter()
        .rposition(|m| m.channel == Channel::SimStep)
        .expect("slots recorded");
    let mut step: uwhunt::msg::SimStep = rmp_serde::from_slice(&msgs[k].data).expect("decodes");
    step.reward = f64::from_bits(step.reward.to_bits() ^ 1);
    msgs[k].data = rmp_serde::to_vec_named(&step).expect("encodes");
    std::fs::write(
        dir.join("bad.mcap"),
        write_raw_recording(&msgs).expect("rewritten"),
    )
    .expect("written");
    let (code, v, t) = replay_json(&dir, &["bad.mcap"]);
    assert_eq!(code, Some(1), "{t}");
    assert_eq!(
        (v["topic"].as_str(), v["field"].as_str()),
        (Some("/sim/step"), Some("reward")),
        "{v}"
    );
    assert_eq!(v["slot"], step.slot, "{v}");
}
