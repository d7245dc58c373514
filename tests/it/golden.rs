//! Golden recordings: every `recordings/NAME.toml` is re-recorded and compared byte for byte
//! with `recordings/NAME.mcap`. `UWHUNT_BLESS=1 cargo test` rewrites them (commit that on its
//! own, saying why).

use uwhunt::config::Config;
use uwhunt::record::compare::first_difference;

use crate::repo;

fn goldens() -> Vec<(String, std::path::PathBuf)> {
    let dir = repo().join("recordings");
    let mut out: Vec<_> = std::fs::read_dir(&dir)
        .expect("recordings/ exists")
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "toml"))
        .map(|p| (p.file_stem().unwrap().to_string_lossy().into_owned(), p))
        .collect();
    out.sort();
    out
}

#[test]
fn golden_recordings_re_record_identically() {
    let bless = std::env::var("UWHUNT_BLESS").is_ok_and(|v| v == "1");
    let list = goldens();
    assert!(
        list.len() >= 2,
        "at least two golden recordings are expected"
    );
    let mut failures = Vec::new();
    for (name, toml_path) in list {
        let text = std::fs::read_to_string(&toml_path).unwrap();
        let cfg = Config::from_toml(&text).unwrap_or_else(|e| panic!("{name}: {e}"));
        let fresh = crate::record(&cfg, false);
        let mcap_path = toml_path.with_extension("mcap");
        assert!(
            fresh.len() < 2_000_000,
            "{name}: golden recordings stay under 2 MB"
        );
        if bless {
            std::fs::write(&mcap_path, &fresh).unwrap();
            continue;
        }
        let golden = std::fs::read(&mcap_path).unwrap_or_else(|e| {
            panic!(
                "{name}: cannot read {} ({e}); bless with UWHUNT_BLESS=1",
                mcap_path.display()
            )
        });
        if let Some(d) = first_difference(&golden, &fresh).unwrap() {
            failures.push(format!("{name}: {d}"));
        }
    }
    assert!(
        failures.is_empty(),
        "golden mismatch:\n{}",
        failures.join("\n")
    );
}

#[test]
fn a_changed_message_is_named_by_channel_episode_and_slot() {
    // The comparer that reports golden mismatches names the message that differs.
    let cfg = crate::config(&["run.episodes=2", "scenario.max_slots=30"]);
    let a = crate::record(&cfg, false);
    let other = crate::config(&[
        "run.episodes=2",
        "scenario.max_slots=30",
        "disturbance.tau_max_n=5",
    ]);
    let b = crate::record(&other, false);
    let d = first_difference(&a, &b).unwrap().unwrap().to_string();
    assert!(d.contains("/run/start"), "{d}");
    // Same run start, a difference later: compare the tails without the first message.
    let (_, ma) = uwhunt::record::read_messages(&a).unwrap();
    let (_, mb) = uwhunt::record::read_messages(&b).unwrap();
    let i = ma
        .iter()
        .zip(&mb)
        .skip(1)
        .position(|(x, y)| x != y)
        .unwrap()
        + 1;
    let loc = uwhunt::record::compare::locate(i as u64, &ma[i]).to_string();
    assert!(
        loc.contains("/sim/step") && loc.contains("episode 0") && loc.contains("slot 0"),
        "{loc}"
    );
}
