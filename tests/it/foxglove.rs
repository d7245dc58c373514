//! `uwhunt export --format foxglove` (issue 15): json messages with Foxglove's schemas, the same
//! bytes from the same recording. Every message is validated against Foxglove's pinned schema
//! files independently, in tools/check_foxglove.py (check-external).

use std::collections::BTreeMap;

use crate::cli::uwhunt;
use crate::{repo, scratch, shared_data, text};

/// Every message of a Foxglove export as (topic, schema name, json value), in file order.
fn messages(bytes: &[u8]) -> Vec<(String, String, serde_json::Value)> {
    mcap::MessageStream::new(bytes)
        .expect("an MCAP file")
        .map(|m| {
            let m = m.expect("an intact message");
            assert_eq!(m.channel.message_encoding, "json", "{}", m.channel.topic);
            let schema = m.channel.schema.as_ref().expect("a schema");
            assert_eq!(schema.encoding, "jsonschema");
            let v = serde_json::from_slice(&m.data).expect("json");
            (m.channel.topic.clone(), schema.name.clone(), v)
        })
        .collect()
}

#[test]
fn a_foxglove_export_is_json_with_foxglove_schemas_and_the_same_bytes() {
    let dir = scratch("foxglove");
    let golden = repo().join("recordings/acoustic-disturbed.mcap");
    let g = golden.to_str().unwrap();
    let o = uwhunt(&["export", "--format", "foxglove", g, "-o", "a.mcap"], &dir);
    assert_eq!(o.status.code(), Some(0), "{}", text(&o));
    let o = uwhunt(&["export", "--format", "foxglove", g, "-o", "b.mcap"], &dir);
    assert_eq!(o.status.code(), Some(0), "{}", text(&o));
    let a = std::fs::read(dir.join("a.mcap")).unwrap();
    assert_eq!(
        a,
        std::fs::read(dir.join("b.mcap")).unwrap(),
        "the same bytes"
    );
    let msgs = messages(&a);
    let mut schemas: BTreeMap<String, String> = BTreeMap::new();
    for (topic, schema, _) in &msgs {
        schemas.insert(topic.clone(), schema.clone());
    }
    assert_eq!(schemas["/tf"], "foxglove.FrameTransforms");
    assert_eq!(schemas["/scene"], "foxglove.SceneUpdate");
    assert_eq!(schemas["/scene/packets"], "foxglove.SceneUpdate");
    assert_eq!(schemas["/log"], "foxglove.Log");
    // Every episode's first scene deletes the last one's; a packet line has a lifetime.
    let scenes: Vec<&serde_json::Value> = msgs
        .iter()
        .filter(|(t, _, _)| t == "/scene")
        .map(|(_, _, v)| v)
        .collect();
    assert_eq!(scenes[0]["deletions"][0]["type"], 1);
    // The circles: once an episode on a topic of their own, their points offsets in the
    // target's frame, locked to it; never in a slot's scene.
    let circles: Vec<&serde_json::Value> = msgs
        .iter()
        .filter(|(t, _, _)| t == "/scene/circles")
        .map(|(_, _, v)| v)
        .collect();
    let episodes = msgs.iter().filter(|(t, _, _)| t == "/plots/episode");
    assert_eq!(
        circles.len(),
        episodes.count(),
        "one circles message an episode"
    );
    let r1 = &circles[0]["entities"][0];
    assert_eq!(r1["id"], "circle/r1");
    assert_eq!(
        (&r1["frame_id"], &r1["frame_locked"]),
        (&"target".into(), &true.into())
    );
    assert_eq!(r1["lines"][0]["type"], 1, "a closed loop (LINE_LOOP)");
    let first = &r1["lines"][0]["points"][0];
    let radius = first["x"]
        .as_f64()
        .unwrap()
        .hypot(first["y"].as_f64().unwrap());
    assert!(
        (radius - 80.0).abs() < 1e-9,
        "R1 (80 m) about the frame's origin: {radius}"
    );
    assert!(
        scenes.iter().all(|s| !s.to_string().contains("circle/")),
        "no circle in /scene"
    );
    let packet = msgs
        .iter()
        .find(|(t, _, _)| t == "/scene/packets")
        .expect("packet lines");
    assert_eq!(packet.2["entities"][0]["lifetime"]["sec"], 1, "one slot");
    // The path so far grows slot by slot: its first segment's points in successive scenes.
    let path_len = |v: &serde_json::Value| {
        v["entities"]
            .as_array()
            .unwrap()
            .iter()
            .find(|e| e["id"] == "path/uuv0/0")
            .map(|e| e["lines"][0]["points"].as_array().unwrap().len())
    };
    assert_eq!(
        (path_len(scenes[0]), path_len(scenes[1])),
        (Some(1), Some(2))
    );
    // A range narrows it; the input as output and a foreign file are refused.
    let o = uwhunt(
        &[
            "export",
            "--format",
            "foxglove",
            g,
            "-o",
            "one.mcap",
            "--episodes",
            "1",
        ],
        &dir,
    );
    assert!(text(&o).contains("exported 1 episodes"), "{}", text(&o));
    std::fs::copy(&golden, dir.join("g.mcap")).unwrap();
    let o = uwhunt(
        &["export", "--format", "foxglove", "g.mcap", "-o", "g.mcap"],
        &dir,
    );
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    let foreign = std::fs::read_dir(shared_data().join("foreign-mcap"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .find(|p| p.extension().is_some_and(|x| x == "mcap"))
        .expect("a foreign MCAP file");
    let o = uwhunt(
        &[
            "export",
            "--format",
            "foxglove",
            foreign.to_str().unwrap(),
            "-o",
            "f.mcap",
        ],
        &dir,
    );
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    assert!(
        !dir.join("f.mcap").exists(),
        "a refused export leaves no file"
    );
}

#[test]
fn a_training_recording_exports_its_curves_to_foxglove() {
    let dir = scratch("foxglove-train");
    let sets = [
        "dqn.episodes=4",
        "dqn.record_every=2",
        "scenario.max_slots=40",
    ];
    let args = crate::with_sets(
        crate::with_sets(vec!["train", "-o", "m.uwm"], crate::TINY_NET_SETS),
        &sets,
    );
    let o = uwhunt(&args, &dir);
    assert_eq!(o.status.code(), Some(0), "{}", text(&o));
    let o = uwhunt(&["export", "--format", "foxglove", "m.train.mcap"], &dir);
    assert_eq!(o.status.code(), Some(0), "{}", text(&o));
    let msgs = messages(&std::fs::read(dir.join("m.train.foxglove.mcap")).unwrap());
    let train: Vec<&serde_json::Value> = msgs
        .iter()
        .filter(|(t, _, _)| t == "/plots/train")
        .map(|(_, _, v)| v)
        .collect();
    assert_eq!(train.len(), 4);
    assert_eq!(train[3]["episode"], 3);
    assert!(train[3]["capture_rate"].is_number());
    // A range's capture rate is the whole training's (its window holds the earlier episodes):
    // with episode 0 made a capture, episode 3's rate is 1/4 in the whole and in a range.
    let (_, mut msgs) =
        uwhunt::record::read_messages(&std::fs::read(dir.join("m.train.mcap")).unwrap()).unwrap();
    let first = msgs
        .iter_mut()
        .find(|m| m.channel == uwhunt::msg::Channel::TrainEpisode)
        .unwrap();
    let mut e: uwhunt::msg::TrainEpisode = rmp_serde::from_slice(&first.data).unwrap();
    e.outcome = uwhunt::msg::Outcome::Capture;
    first.data = rmp_serde::to_vec_named(&e).unwrap();
    std::fs::write(
        dir.join("c.train.mcap"),
        uwhunt::record::write_raw_recording(&msgs).unwrap(),
    )
    .unwrap();
    let rate_at_3 = |args: &[&str]| {
        let mut all = vec![
            "export",
            "--format",
            "foxglove",
            "c.train.mcap",
            "-o",
            "c.mcap",
        ];
        all.extend(args);
        let o = uwhunt(&all, &dir);
        assert_eq!(o.status.code(), Some(0), "{}", text(&o));
        let msgs = messages(&std::fs::read(dir.join("c.mcap")).unwrap());
        msgs.iter()
            .find(|(t, _, v)| t == "/plots/train" && v["episode"] == 3)
            .map(|(_, _, v)| v["capture_rate"].clone())
            .expect("episode 3")
    };
    assert_eq!(rate_at_3(&[]), serde_json::json!(0.25));
    assert_eq!(rate_at_3(&["--episodes", "3"]), serde_json::json!(0.25));
}

/// A step whose vehicles are not the run's (an edited file) is refused, not a panic.
#[test]
fn a_step_with_the_wrong_vehicles_is_refused() {
    use uwhunt::msg::{Channel, SimStep};
    let dir = scratch("foxglove-vehicles");
    let golden = std::fs::read(repo().join("recordings/none.mcap")).unwrap();
    let (_, mut msgs) = uwhunt::record::read_messages(&golden).unwrap();
    let k = msgs
        .iter()
        .position(|m| m.channel == Channel::SimStep)
        .unwrap();
    let mut step: SimStep = rmp_serde::from_slice(&msgs[k].data).unwrap();
    step.vehicles.pop();
    msgs[k].data = rmp_serde::to_vec_named(&step).unwrap();
    std::fs::write(
        dir.join("v.mcap"),
        uwhunt::record::write_raw_recording(&msgs).unwrap(),
    )
    .unwrap();
    let mut formats = vec!["foxglove"];
    if cfg!(feature = "rerun") {
        formats.push("rrd");
    }
    for format in formats {
        let o = uwhunt(
            &["export", "--format", format, "v.mcap", "-o", "v.out"],
            &dir,
        );
        assert_eq!(o.status.code(), Some(2), "{format}: {}", text(&o));
        assert!(
            text(&o).contains("holds 3 vehicles, the run has 4"),
            "{}",
            text(&o)
        );
        assert!(!dir.join("v.out").exists());
    }
}
