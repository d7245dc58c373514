//! `uwhunt replay`: recordings prove themselves by re-simulation; a changed byte is named.

use crate::cli::uwhunt;

use uwhunt::msg::{Channel, Packet, RunStart, SimStep};
use uwhunt::record::{RawMessage, read_messages, write_raw_recording};

use crate::{config, record, repo, scratch, shared_data, text};

#[test]
fn replay_passes_on_goldens_and_every_delay_model() {
    let dir = scratch("replay-ok");
    for golden in ["none", "acoustic-disturbed", "game"] {
        let p = repo().join("recordings").join(format!("{golden}.mcap"));
        let o = uwhunt(&["replay", p.to_str().unwrap()], &dir);
        assert_eq!(o.status.code(), Some(0), "{golden}: {}", text(&o));
        assert!(text(&o).contains("messages identical"));
    }
    for (i, sets) in [
        vec!["run.episodes=2", "delay.model=none"],
        vec!["run.episodes=2", "delay.model=fixed", "delay.fixed_slots=2"],
        vec![
            "run.episodes=2",
            "delay.model=acoustic",
            "acoustics.mac=aloha",
        ],
        vec![
            "run.episodes=2",
            "disturbance.tau_max_n=20",
            "disturbance.current=true",
        ],
        vec![
            "run.episodes=1",
            "uuv.model=kinematic",
            "policy.target=random",
        ],
    ]
    .into_iter()
    .enumerate()
    {
        let f = dir.join(format!("r{i}.mcap"));
        std::fs::write(&f, record(&config(&sets), i == 0)).unwrap();
        let o = uwhunt(&["replay", f.to_str().unwrap()], &dir);
        assert_eq!(o.status.code(), Some(0), "{sets:?}: {}", text(&o));
    }
}

fn tampered(bytes: &[u8], pick: impl Fn(&RawMessage) -> Option<Vec<u8>>) -> (Vec<u8>, usize) {
    let (_, mut msgs) = read_messages(bytes).unwrap();
    let i = msgs
        .iter()
        .position(|m| pick(m).is_some())
        .expect("a message to change");
    msgs[i].data = pick(&msgs[i]).unwrap();
    (write_raw_recording(&msgs).unwrap(), i)
}

#[test]
fn a_changed_float_in_a_step_fails_replay_naming_it() {
    let dir = scratch("replay-tampered-step");
    let bytes = record(&config(&["run.episodes=2"]), false);
    let (bad, index) = tampered(&bytes, |m| {
        let mut s: SimStep = rmp_serde::from_slice(&m.data).ok()?;
        (m.channel == Channel::SimStep && s.episode == 1 && s.slot == 7).then(|| {
            s.vehicles[2].x_m += 1e-9;
            uwhunt::msg::wire::Wire::to_wire(&s)
        })
    });
    std::fs::write(dir.join("bad.mcap"), &bad).unwrap();
    let o = uwhunt(&["replay", "bad.mcap"], &dir);
    let t = text(&o);
    assert_eq!(o.status.code(), Some(1), "{t}");
    assert!(
        t.contains(&format!("message #{index} on /sim/step, episode 1, slot 7")),
        "{t}"
    );
    assert!(t.contains("vehicles[2].x_m"), "{t}");
}

#[test]
fn a_changed_packet_record_fails_replay_naming_it() {
    let dir = scratch("replay-tampered-packet");
    let bytes = record(&config(&["run.episodes=1"]), false);
    let (bad, index) = tampered(&bytes, |m| {
        let mut p: Packet = rmp_serde::from_slice(&m.data).ok()?;
        (m.channel == Channel::Packet && p.packet_id == 5 && p.receiver.is_some()).then(|| {
            p.delay_s = p.delay_s.map(|d| d * 2.0);
            rmp_serde::to_vec_named(&p).unwrap()
        })
    });
    std::fs::write(dir.join("bad.mcap"), &bad).unwrap();
    let o = uwhunt(&["replay", "bad.mcap"], &dir);
    let t = text(&o);
    assert_eq!(o.status.code(), Some(1), "{t}");
    assert!(
        t.contains(&format!("message #{index} on /acoustic/packet, episode 0")),
        "{t}"
    );
    assert!(t.contains("field delay_s"), "{t}");
}

#[test]
fn other_versions_and_foreign_files_are_refused_with_exit_2() {
    let dir = scratch("replay-refused");
    let bytes = record(&config(&["run.episodes=1", "scenario.max_slots=10"]), false);
    for (field, value) in [
        ("program_version", "0.0.0-other"),
        ("stream_derivation_version", "99"),
    ] {
        let (bad, _) = tampered(&bytes, |m| {
            let mut rs: RunStart = rmp_serde::from_slice(&m.data).ok()?;
            (m.channel == Channel::RunStart).then(|| {
                match field {
                    "program_version" => rs.program_version = value.into(),
                    _ => rs.stream_derivation_version = value.parse().unwrap(),
                }
                rmp_serde::to_vec_named(&rs).unwrap()
            })
        });
        std::fs::write(dir.join("old.mcap"), &bad).unwrap();
        let o = uwhunt(&["replay", "old.mcap"], &dir);
        assert_eq!(o.status.code(), Some(2), "{field}: {}", text(&o));
        assert!(text(&o).contains("cannot replay"), "{}", text(&o));
    }
    for entry in std::fs::read_dir(shared_data().join("foreign-mcap")).unwrap() {
        let p = entry.unwrap().path();
        if p.extension().is_none_or(|x| x != "mcap") {
            continue;
        }
        let o = uwhunt(&["replay", p.to_str().unwrap()], &dir);
        assert_eq!(o.status.code(), Some(2), "{}: {}", p.display(), text(&o));
        assert!(
            text(&o).contains("not a uwhunt recording"),
            "{}: {}",
            p.display(),
            text(&o)
        );
    }
}

#[test]
fn partial_replay_checks_the_asked_episodes() {
    let dir = scratch("replay-partial");
    std::fs::write(
        dir.join("r.mcap"),
        record(&config(&["run.episodes=4"]), false),
    )
    .unwrap();
    let o = uwhunt(&["replay", "r.mcap", "--episodes", "2..4", "--json"], &dir);
    assert_eq!(o.status.code(), Some(0), "{}", text(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["partial"], true);
    assert_eq!(v["episodes"], serde_json::json!([2, 4]));
    let o = uwhunt(&["replay", "r.mcap", "--episodes", "3..9"], &dir);
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    let o = uwhunt(&["replay", "r.mcap", "--episodes", "x"], &dir);
    assert_eq!(o.status.code(), Some(2));
}

#[test]
fn diff_names_seeds_configs_and_self() {
    let dir = scratch("diff");
    let a = record(&config(&["run.episodes=2"]), false);
    std::fs::write(dir.join("a.mcap"), &a).unwrap();
    std::fs::write(
        dir.join("seed2.mcap"),
        record(&config(&["run.episodes=2", "run.seed=2"]), false),
    )
    .unwrap();
    std::fs::write(
        dir.join("tau.mcap"),
        record(
            &config(&["run.episodes=2", "disturbance.tau_max_n=5"]),
            false,
        ),
    )
    .unwrap();
    let o = uwhunt(&["diff", "a.mcap", "a.mcap"], &dir);
    assert_eq!(o.status.code(), Some(0), "{}", text(&o));
    let o = uwhunt(&["diff", "a.mcap", "seed2.mcap"], &dir);
    assert_eq!(o.status.code(), Some(1), "{}", text(&o));
    assert!(
        text(&o).contains("/sim/step")
            && text(&o).contains("first divergence at episode 0, slot 0"),
        "{}",
        text(&o)
    );
    let o = uwhunt(&["diff", "a.mcap", "tau.mcap", "--json"], &dir);
    assert_eq!(o.status.code(), Some(1));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["config"][0]["key"], "disturbance.tau_max_n", "{v}");
    assert_eq!(v["config"].as_array().unwrap().len(), 1);
    let text_out = text(&uwhunt(&["diff", "a.mcap", "tau.mcap"], &dir));
    assert!(text_out.find("disturbance.tau_max_n").unwrap() < text_out.find("/run/start").unwrap());
    // A huge tolerance makes numbers equal; the config still differs.
    let o = uwhunt(
        &[
            "diff",
            "a.mcap",
            "seed2.mcap",
            "--tolerance",
            "1e12",
            "--channel",
            "/run/end",
        ],
        &dir,
    );
    assert_eq!(o.status.code(), Some(1), "config differs: {}", text(&o));
    let o = uwhunt(&["diff", "a.mcap", "a.mcap", "--channel", "/nope"], &dir);
    assert_eq!(o.status.code(), Some(2));
}

#[test]
fn diff_of_different_lengths_reports_extras() {
    let dir = scratch("diff-lengths");
    std::fs::write(
        dir.join("a.mcap"),
        record(&config(&["run.episodes=1"]), false),
    )
    .unwrap();
    std::fs::write(
        dir.join("b.mcap"),
        record(&config(&["run.episodes=3"]), false),
    )
    .unwrap();
    let o = uwhunt(&["diff", "a.mcap", "b.mcap", "--json"], &dir);
    assert_eq!(o.status.code(), Some(1));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let steps = v["channels"]
        .as_array()
        .unwrap()
        .iter()
        .find(|c| c["topic"] == "/sim/step")
        .unwrap();
    assert!(steps["only_in_b"].as_u64().unwrap() > 0, "{steps}");
    assert_eq!(steps["differing"], 0, "episode 0 is the same run: {steps}");
}

#[test]
fn every_command_survives_every_truncation_and_damage() {
    let dir = scratch("replay-truncation");
    let full = record(&config(&["run.episodes=1", "scenario.max_slots=20"]), false);
    std::fs::write(dir.join("good.mcap"), &full).unwrap();
    let mut cases: Vec<(String, Vec<u8>)> = Vec::new();
    let step = (full.len() / 30).max(1);
    for cut in (0..full.len()).step_by(step) {
        cases.push((format!("cut {cut}"), full[..cut].to_vec()));
    }
    for at in (0..full.len()).step_by(step) {
        let mut b = full.clone();
        b[at] ^= 0x21;
        cases.push((format!("flip {at}"), b));
    }
    cases.push(("empty".into(), Vec::new()));
    for (what, bytes) in cases {
        std::fs::write(dir.join("t.mcap"), &bytes).unwrap();
        for args in [
            &["replay", "t.mcap"][..],
            &["diff", "t.mcap", "good.mcap"],
            &["info", "t.mcap"],
        ] {
            let o = uwhunt(args, &dir);
            let code = o.status.code();
            assert!(
                matches!(code, Some(0..=2)),
                "{what} {args:?}: {code:?} {}",
                text(&o)
            );
        }
    }
}
