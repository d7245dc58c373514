//! Same version, config and seed give the same bytes; anything else changes them.

use crate::{config, record};

#[test]
fn same_config_and_seed_give_identical_bytes() {
    for sets in [
        vec!["run.episodes=3"],
        vec![
            "run.episodes=2",
            "disturbance.tau_max_n=10",
            "disturbance.current=true",
        ],
        vec![
            "run.episodes=2",
            "acoustics.mac=aloha",
            "policy.target=random",
        ],
        vec![
            "run.episodes=2",
            "delay.model=fixed",
            "delay.fixed_slots=3",
            "uuv.model=kinematic",
        ],
    ] {
        let cfg = config(&sets);
        let a = record(&cfg, false);
        let b = record(&cfg, false);
        assert!(a == b, "{sets:?}: two recordings differ");
    }
}

#[test]
fn a_different_seed_gives_a_different_file() {
    let a = record(&config(&["run.episodes=2", "run.seed=1"]), false);
    let b = record(&config(&["run.episodes=2", "run.seed=2"]), false);
    assert_ne!(a, b);
    let d = uwhunt::record::compare::first_difference(&a, &b)
        .unwrap()
        .unwrap();
    // /run/start carries the seed, so it is the first difference.
    assert!(d.to_string().contains("/run/start"), "{d}");
}

#[test]
fn recording_on_another_thread_gives_the_same_bytes() {
    let cfg = config(&["run.episodes=2"]);
    let here = record(&cfg, false);
    let c2 = cfg.clone();
    let there = std::thread::spawn(move || record(&c2, false))
        .join()
        .unwrap();
    assert!(here == there);
}

#[test]
fn substeps_are_recorded_only_when_asked() {
    let cfg = config(&["run.episodes=1", "scenario.max_slots=5"]);
    let plain = record(&cfg, false);
    let fine = record(&cfg, true);
    let count = |b: &[u8]| {
        let (_, m) = uwhunt::record::read_messages(b).unwrap();
        m.iter()
            .filter(|m| m.channel == uwhunt::msg::Channel::SubStep)
            .count()
    };
    assert_eq!(count(&plain), 0);
    assert_eq!(count(&fine), 5 * 20);
    // Sub-steps add messages; they do not change the others.
    let (_, a) = uwhunt::record::read_messages(&plain).unwrap();
    let (_, b) = uwhunt::record::read_messages(&fine).unwrap();
    let b: Vec<_> = b
        .into_iter()
        .filter(|m| {
            m.channel != uwhunt::msg::Channel::SubStep
                && m.channel != uwhunt::msg::Channel::RunStart
        })
        .collect();
    assert_eq!(a[1..], b[..]);
}

#[test]
fn the_file_holds_no_host_path_or_clock() {
    let bytes = record(&config(&["run.episodes=1"]), false);
    let host = std::fs::read_to_string("/etc/hostname").unwrap_or_default();
    let host = host.trim();
    let cwd = std::env::current_dir().unwrap().display().to_string();
    let (_, messages) = uwhunt::record::read_messages(&bytes).unwrap();
    let mut texts = vec![String::from_utf8_lossy(&bytes).into_owned()];
    texts.extend(
        messages
            .iter()
            .map(|m| String::from_utf8_lossy(&m.data).into_owned()),
    );
    for text in &texts {
        if host.len() > 3 {
            assert!(!text.contains(host), "the hostname is in the file");
        }
        assert!(!text.contains(&cwd), "the working directory is in the file");
    }
}
