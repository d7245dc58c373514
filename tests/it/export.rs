//! `uwhunt export` and `record --rrd` (feature `rerun`). The `.rrd` content itself is checked
//! by the Rerun CLI in tools/check-external.sh.
#![cfg(feature = "rerun")]

use crate::cli::uwhunt;
use crate::{config, record, scratch, shared_data};

#[test]
fn export_writes_an_rrd_and_refuses_foreign_files() {
    let dir = scratch("export");
    std::fs::write(
        dir.join("r.mcap"),
        record(&config(&["run.episodes=2"]), false),
    )
    .unwrap();
    let o = uwhunt(&["export", "r.mcap"], &dir);
    assert_eq!(
        o.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let rrd = std::fs::read(dir.join("r.rrd")).unwrap();
    assert!(
        rrd.starts_with(b"RRF2") || rrd.starts_with(b"RRF"),
        "an .rrd starts with its magic"
    );
    let out = String::from_utf8_lossy(&o.stdout).into_owned();
    assert!(out.contains("exported 2 episodes"), "{out}");
    // The recording id is the content hash: the same for the same file.
    let again = uwhunt(
        &["export", "r.mcap", "-o", "again.rrd", "--episodes", "1"],
        &dir,
    );
    assert_eq!(again.status.code(), Some(0));
    let id = |s: &str| s.split("recording id ").nth(1).map(str::to_string);
    assert_eq!(id(&out), id(&String::from_utf8_lossy(&again.stdout)));
    assert!(String::from_utf8_lossy(&again.stdout).contains("exported 1 episodes"));
    for entry in std::fs::read_dir(shared_data().join("foreign-mcap")).unwrap() {
        let p = entry.unwrap().path();
        if p.extension().is_none_or(|x| x != "mcap") {
            continue;
        }
        let o = uwhunt(&["export", p.to_str().unwrap(), "-o", "f.rrd"], &dir);
        assert_eq!(o.status.code(), Some(2), "{}", p.display());
        assert!(String::from_utf8_lossy(&o.stderr).contains("not a uwhunt recording"));
        assert!(
            !dir.join("f.rrd").exists(),
            "a refused export leaves no file"
        );
    }
}

#[test]
fn record_with_rrd_does_both() {
    let dir = scratch("export-record");
    let o = uwhunt(
        &[
            "record",
            "--episodes",
            "1",
            "-o",
            "r.mcap",
            "--rrd",
            "r.rrd",
        ],
        &dir,
    );
    assert_eq!(
        o.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(dir.join("r.mcap").is_file() && dir.join("r.rrd").is_file());
}

/// A training recording exports its curves beside the recorded episodes' maps (their entities
/// are checked by the Rerun CLI in tools/check_rrd.py).
#[test]
fn a_training_recording_exports_its_curves() {
    let dir = scratch("export-train");
    let sets = [
        "dqn.episodes=6",
        "dqn.record_every=3",
        "scenario.max_slots=40",
    ];
    let args = crate::with_sets(
        crate::with_sets(vec!["train", "-o", "m.uwm"], crate::TINY_NET_SETS),
        &sets,
    );
    let o = uwhunt(&args, &dir);
    assert_eq!(
        o.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let o = uwhunt(&["export", "m.train.mcap", "-o", "m.rrd"], &dir);
    let out = String::from_utf8_lossy(&o.stdout).into_owned();
    assert_eq!(
        o.status.code(),
        Some(0),
        "{out}{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(
        out.contains("exported 2 episodes") && out.contains("the curves of 6 trained episodes"),
        "{out}"
    );
    let o = uwhunt(
        &[
            "export",
            "m.train.mcap",
            "-o",
            "late.rrd",
            "--episodes",
            "3..6",
        ],
        &dir,
    );
    let out = String::from_utf8_lossy(&o.stdout).into_owned();
    assert!(
        out.contains("exported 1 episodes") && out.contains("the curves of 3 trained episodes"),
        "{out}"
    );
}
