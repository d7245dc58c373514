//! The integration test binary: one module per feature.

mod architecture;
mod channels;
mod cli;
mod cluster;
mod determinism;
mod divergence;
mod env;
mod export;
mod faults;
mod foxglove;
mod fuzz;
mod game;
mod golden;
mod learn;
mod model;
mod modems;
mod replay;
mod schema;
mod size;
mod snapshots;
mod sweep;
mod train_replay;

use std::path::PathBuf;

use uwhunt::config::Config;

/// The repository root.
pub fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// Every `.rs` file under `src/` as (its path relative to `src/`, with `/`, and its text),
/// sorted by path: what the layer and size checks read.
pub fn source_files() -> Vec<(String, String)> {
    fn walk(dir: &std::path::Path, root: &std::path::Path, out: &mut Vec<(String, String)>) {
        for e in std::fs::read_dir(dir).expect("src/ lists") {
            let p = e.expect("an entry").path();
            if p.is_dir() {
                walk(&p, root, out);
            } else if p.extension().is_some_and(|x| x == "rs") {
                let rel = p.strip_prefix(root).expect("under src/");
                let rel = rel.to_string_lossy().replace('\\', "/");
                out.push((rel, std::fs::read_to_string(&p).expect("source text")));
            }
        }
    }
    let root = repo().join("src");
    let mut files = Vec::new();
    walk(&root, &root, &mut files);
    files.sort();
    files
}

/// The shared data folder beside the checkout (`../shared/data`). It must exist: CI lays it
/// there, and a missing folder is a failure, not a skip.
pub fn shared_data() -> PathBuf {
    let p = repo().join("../shared/data");
    assert!(
        p.is_dir(),
        "{} is missing: the foreign-MCAP tests need it",
        p.display()
    );
    p
}

/// A validated config from `--set`-style overrides on the defaults.
pub fn config(sets: &[&str]) -> Config {
    let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
    Config::from_toml_with_overrides("", &sets).expect("test config is valid")
}

/// Records a run into memory.
pub fn record(cfg: &Config, substeps: bool) -> Vec<u8> {
    uwhunt::record::record_run_to_vec(cfg, substeps, |_| {})
        .expect("recording succeeds")
        .0
}

/// `--set`s of a tiny paper grid: the paper preset on a small network and short episodes
/// (the cluster, snapshot and paper tests share them).
pub const SMALL_NET_SETS: &[&str] = &[
    "dqn.preset=paper",
    "dqn.batch=16",
    "dqn.memory=64",
    "dqn.hidden=[16, 16]",
    "dqn.target_update_steps=10",
    "scenario.max_slots=60",
];

/// `--set`s of a tiny network that trains in a second (the export tests' trainings).
pub const TINY_NET_SETS: &[&str] = &["dqn.batch=16", "dqn.memory=64", "dqn.hidden=[16, 16]"];

/// `--set K=V` for each of `sets`, appended to `args`.
pub fn with_sets<'a>(mut args: Vec<&'a str>, sets: &[&'a str]) -> Vec<&'a str> {
    for s in sets {
        args.extend(["--set", s]);
    }
    args
}

/// A fresh scratch directory under the target dir.
pub fn scratch(name: &str) -> PathBuf {
    let p = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(name);
    let _ = std::fs::remove_dir_all(&p);
    std::fs::create_dir_all(&p).expect("scratch dir");
    p
}

/// A command's stdout and stderr, for assertion messages and searches.
pub fn text(o: &std::process::Output) -> String {
    format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}
