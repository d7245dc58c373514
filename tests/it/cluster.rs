//! The grid split into units (issue 12): `paper plan`, `paper run --index K` (or the index
//! from Slurm's or Kubernetes' environment), `paper report`, and the Kubernetes manifest. The
//! Slurm path itself runs in CI on a local cluster (tools/slurm/test-cluster.sh).

use std::path::Path;
use std::process::{Command, Output};

use crate::cli::uwhunt;
use crate::{repo, scratch};

/// A tiny grid: 2 delay models x 1 level x 2 variants = 4 runs and 2 reference sets per seed.
fn grid() -> Vec<&'static str> {
    crate::with_sets(
        vec![
            "--seeds",
            "2",
            "--episodes",
            "3",
            "--levels",
            "0",
            "--eval-episodes",
            "3",
        ],
        crate::SMALL_NET_SETS,
    )
}

fn with(head: &[&'static str], out: &'static str) -> Vec<&'static str> {
    let mut v = head.to_vec();
    v.extend(grid());
    v.extend(["--out", out]);
    v
}

fn ok(o: &Output) -> String {
    assert!(
        o.status.success(),
        "exit {:?}\nstdout: {}\nstderr: {}",
        o.status.code(),
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    String::from_utf8_lossy(&o.stdout).into_owned()
}

/// `paper run` with the index from an environment variable.
fn run_env(dir: &Path, out: &str, var: &str, k: usize) -> Output {
    Command::new(env!("CARGO_BIN_EXE_uwhunt"))
        .args(["paper", "run", "--out", out])
        .env_remove("SLURM_ARRAY_TASK_ID")
        .env_remove("JOB_COMPLETION_INDEX")
        .env(var, k.to_string())
        .current_dir(dir)
        .output()
        .expect("the binary runs")
}

fn plan_units(dir: &Path) -> Vec<serde_json::Value> {
    let text = std::fs::read_to_string(dir.join("plan.json")).expect("plan.json");
    let v: serde_json::Value = serde_json::from_str(&text).expect("JSON");
    v["units"].as_array().expect("units").clone()
}

/// plan + run every index (from --index, SLURM_ARRAY_TASK_ID and JOB_COMPLETION_INDEX, in
/// any order) + report gives the plain `paper`'s report, byte for byte; a complete unit is not
/// run again and says so; bad indices are refused.
#[test]
fn units_run_anywhere_merge_into_the_same_report() {
    let dir = scratch("cluster-units");
    ok(&uwhunt(&with(&["paper", "--jobs", "2"], "one"), &dir));
    let out = ok(&uwhunt(&with(&["paper", "plan"], "grid"), &dir));
    assert_eq!(out.trim(), "12", "paper plan prints the number of units");
    let units = plan_units(&dir.join("grid"));
    assert_eq!(units.len(), 12);
    for (k, u) in units.iter().enumerate() {
        assert_eq!(u["index"], k);
    }
    // Before any unit: the report names every one of them and exits 2.
    let o = uwhunt(&["paper", "report", "--out", "grid"], &dir);
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("unit 11 (") && err.contains("12 of 12 units"),
        "{err}"
    );
    // Backwards, each index from another source.
    for k in (0..units.len()).rev() {
        let o = match k % 3 {
            0 => uwhunt(
                &["paper", "run", "--out", "grid", "--index", &k.to_string()],
                &dir,
            ),
            1 => run_env(&dir, "grid", "SLURM_ARRAY_TASK_ID", k),
            _ => run_env(&dir, "grid", "JOB_COMPLETION_INDEX", k),
        };
        let s = ok(&o);
        assert!(
            s.starts_with(&format!("unit {k} (")) && s.contains("done"),
            "{s}"
        );
    }
    let again = ok(&uwhunt(
        &["paper", "run", "--out", "grid", "--index", "3"],
        &dir,
    ));
    assert!(
        again.contains("already complete") && again.contains("nothing to do"),
        "{again}"
    );
    ok(&uwhunt(&["paper", "report", "--out", "grid"], &dir));
    for f in [
        "report.json",
        "report.md",
        "fig3-reward-none.svg",
        "fig3-kappa-acoustic.svg",
    ] {
        let a = std::fs::read(dir.join("one").join(f)).expect("one-process");
        let b = std::fs::read(dir.join("grid").join(f)).expect("from units");
        assert_eq!(a, b, "{f}: units run one by one and the one-process paper");
    }
    let status = ok(&uwhunt(
        &["paper", "status", "--out", "grid", "--pending"],
        &dir,
    ));
    assert_eq!(status.trim(), "", "nothing pending");
    for bad in ["12", "x"] {
        let o = uwhunt(&["paper", "run", "--out", "grid", "--index", bad], &dir);
        assert_eq!(o.status.code(), Some(2), "--index {bad}");
    }
    let o = run_env(&dir, "grid", "SLURM_ARRAY_TASK_ID", 99);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("has 12 units"));
    let o = Command::new(env!("CARGO_BIN_EXE_uwhunt"))
        .args(["paper", "run", "--out", "grid"])
        .env_remove("SLURM_ARRAY_TASK_ID")
        .env_remove("JOB_COMPLETION_INDEX")
        .current_dir(&dir)
        .output()
        .expect("runs");
    assert_eq!(o.status.code(), Some(2), "no index anywhere");
    // A task submitted for another plan (the plan replaced after submission) is refused.
    let o = uwhunt(
        &[
            "paper",
            "run",
            "--out",
            "grid",
            "--index",
            "0",
            "--plan-digest",
            "0123",
        ],
        &dir,
    );
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("the plan was replaced"));
    // Duplicate levels would be two units of one name.
    let o = uwhunt(&["paper", "plan", "--out", "dup", "--levels", "0,-0"], &dir);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("given twice"));
    // A plan edited by hand is refused.
    let plan = std::fs::read_to_string(dir.join("grid/plan.json")).expect("plan");
    std::fs::write(
        dir.join("grid/plan.json"),
        plan.replace("\"seed\": 2", "\"seed\": 3"),
    )
    .expect("edit");
    let o = uwhunt(&["paper", "report", "--out", "grid"], &dir);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("changed after"));
}

/// A unit's output truncated or bit-flipped is refused by `paper report`, which names the
/// unit's index and the file; `paper run` runs it again, and the report is as before.
#[test]
fn damaged_units_are_named_and_run_again() {
    let dir = scratch("cluster-damaged");
    ok(&uwhunt(&with(&["paper", "--jobs", "2"], "p"), &dir));
    let report = std::fs::read(dir.join("p/report.json")).expect("report");
    let units = plan_units(&dir.join("p"));
    let name = |k: usize| units[k]["name"].as_str().expect("name").to_string();
    // Unit 1: its training recording truncated; unit 4 (a reference set): a bit of its result
    // flipped; unit 7: a bit of its model file flipped; unit 8: its manifest flipped.
    let rec = dir.join(format!("p/units/{0}/{0}.train.mcap", name(1)));
    let len = std::fs::metadata(&rec).expect("recording").len();
    std::fs::OpenOptions::new()
        .write(true)
        .open(&rec)
        .and_then(|f| f.set_len(len / 2))
        .expect("truncate");
    let flip = |p: &Path, at: usize| {
        let mut b = std::fs::read(p).expect("read");
        let at = at.min(b.len() - 1);
        b[at] ^= 0x10;
        std::fs::write(p, b).expect("write");
    };
    assert_eq!(units[4]["kind"], "reference");
    let result = dir.join(format!("p/units/{}/result.msgpack", name(4)));
    flip(&result, 40);
    let model = dir.join(format!("p/units/{0}/{0}.uwm", name(7)));
    flip(&model, 1000);
    let manifest = dir.join(format!("p/units/{}/unit.json", name(8)));
    flip(&manifest, 30);
    let o = uwhunt(&["paper", "report", "--out", "p"], &dir);
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    for (k, file, why) in [
        (1, format!("{}.train.mcap", name(1)), "truncated"),
        (4, "result.msgpack".to_string(), "CRC-32"),
        (7, format!("{}.uwm", name(7)), "CRC-32"),
        (8, "unit.json".to_string(), ""),
    ] {
        let line = err
            .lines()
            .find(|l| l.starts_with(&format!("unit {k} (")))
            .unwrap_or_else(|| panic!("unit {k} not named in\n{err}"));
        assert!(line.contains(&file) && line.contains(why), "{line}");
    }
    assert_eq!(
        err.lines().filter(|l| l.starts_with("unit ")).count(),
        4,
        "{err}"
    );
    assert!(err.contains("4 of 12 units"), "{err}");
    let pending = ok(&uwhunt(
        &["paper", "status", "--out", "p", "--pending"],
        &dir,
    ));
    assert_eq!(pending.trim(), "1,4,7-8");
    for k in ["1", "4", "7", "8"] {
        let s = ok(&uwhunt(&["paper", "run", "--out", "p", "--index", k], &dir));
        assert!(s.contains("done"), "{s}");
    }
    ok(&uwhunt(&["paper", "report", "--out", "p"], &dir));
    assert_eq!(
        std::fs::read(dir.join("p/report.json")).expect("report"),
        report,
        "the same report after running the damaged units again"
    );
}

/// A unit killed half-way leaves nothing under its final name, and the next attempt removes
/// what it left and writes the same files as an uninterrupted run.
#[test]
fn a_unit_killed_half_way_leaves_nothing_under_its_final_name() {
    let dir = scratch("cluster-killed");
    // One long training unit (seconds, in a debug or a release build), of a small network.
    let mut long = vec![
        "paper",
        "plan",
        "--out",
        "k",
        "--seeds",
        "1",
        "--levels",
        "0",
        "--no-baseline",
    ];
    long.extend_from_slice(&grid()[6..]);
    long.extend(["--episodes", "400"]);
    ok(&uwhunt(&long, &dir));
    let units = plan_units(&dir.join("k"));
    assert_eq!(units[0]["kind"], "run");
    let name = units[0]["name"].as_str().expect("name").to_string();
    let unit_dir = dir.join("k/units").join(&name);
    let mut child = Command::new(env!("CARGO_BIN_EXE_uwhunt"))
        .args(["paper", "run", "--out", "k", "--index", "0"])
        .current_dir(&dir)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .expect("spawn");
    // Wait (bounded) until its training recording is being written in the partial directory.
    let partial = |d: &Path| -> Option<std::path::PathBuf> {
        std::fs::read_dir(d.join("k/units"))
            .ok()?
            .filter_map(|e| e.ok().map(|e| e.path()))
            .find(|p| {
                p.file_name().is_some_and(|n| {
                    n.to_string_lossy()
                        .starts_with(&format!(".partial-{name}."))
                })
            })
    };
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(120);
    let staging = loop {
        if let Some(p) = partial(&dir)
            && std::fs::read_dir(&p).map(|r| r.count()).unwrap_or(0) > 0
        {
            break p;
        }
        assert!(
            std::time::Instant::now() < deadline,
            "no partial directory appeared"
        );
        std::thread::sleep(std::time::Duration::from_millis(5));
    };
    child.kill().expect("kill");
    child.wait().expect("wait");
    assert!(
        !unit_dir.exists(),
        "the killed unit left {} (a 400-episode training finished before the kill?)",
        unit_dir.display()
    );
    assert!(
        staging.exists(),
        "the killed attempt's partial directory stays"
    );
    let o = uwhunt(&["paper", "status", "--out", "k"], &dir);
    assert!(ok(&o).contains("missing"));
    let s = ok(&uwhunt(
        &["paper", "run", "--out", "k", "--index", "0"],
        &dir,
    ));
    assert!(s.contains("done"), "{s}");
    assert!(!staging.exists(), "the next attempt removed the leftovers");
    assert!(partial(&dir).is_none());
    // The same bytes as an uninterrupted run in another directory.
    let mut fresh = long.to_vec();
    fresh[3] = "k2";
    ok(&uwhunt(&fresh, &dir));
    ok(&uwhunt(
        &["paper", "run", "--out", "k2", "--index", "0"],
        &dir,
    ));
    for f in [
        format!("{name}.uwm"),
        format!("{name}.train.mcap"),
        "result.msgpack".into(),
        "unit.json".into(),
    ] {
        let a = std::fs::read(unit_dir.join(&f)).expect("rerun");
        let b = std::fs::read(dir.join("k2/units").join(&name).join(&f)).expect("fresh");
        assert_eq!(a, b, "{f}");
    }
}

/// tools/k8s/paper-job.yaml is valid YAML and an Indexed Job that runs `uwhunt paper run` with
/// the index from JOB_COMPLETION_INDEX.
#[test]
fn the_kubernetes_manifest_is_an_indexed_job() {
    let text = std::fs::read_to_string(repo().join("tools/k8s/paper-job.yaml")).expect("manifest");
    let docs: Vec<serde_yaml_ng::Value> = serde_yaml_ng::Deserializer::from_str(&text)
        .map(|d| serde::Deserialize::deserialize(d).expect("valid YAML"))
        .collect();
    assert_eq!(docs.len(), 1, "one document");
    let job = &docs[0];
    assert_eq!(job["apiVersion"].as_str(), Some("batch/v1"));
    assert_eq!(job["kind"].as_str(), Some("Job"));
    assert!(
        job["metadata"]["name"]
            .as_str()
            .is_some_and(|n| !n.is_empty())
    );
    let spec = &job["spec"];
    assert_eq!(spec["completionMode"].as_str(), Some("Indexed"));
    let completions = spec["completions"]
        .as_u64()
        .expect("completions: an integer");
    assert!(completions >= 1);
    let parallelism = spec["parallelism"]
        .as_u64()
        .expect("parallelism: an integer");
    assert!((1..=completions).contains(&parallelism));
    // Retries per index need backoffLimitPerIndex (Kubernetes >= 1.29), whose pods must not
    // restart in place.
    assert!(spec["backoffLimitPerIndex"].as_u64().is_some());
    let pod = &spec["template"]["spec"];
    assert_eq!(pod["restartPolicy"].as_str(), Some("Never"));
    let containers = pod["containers"].as_sequence().expect("containers");
    assert_eq!(containers.len(), 1);
    let c = &containers[0];
    assert!(c["image"].as_str().is_some_and(|i| !i.is_empty()));
    let cmd: Vec<&str> = c["command"]
        .as_sequence()
        .expect("command: a list")
        .iter()
        .map(|s| s.as_str().expect("strings"))
        .collect();
    assert_eq!(&cmd[..3], ["uwhunt", "paper", "run"]);
    assert!(cmd.contains(&"--out"), "{cmd:?}");
    assert!(
        !cmd.contains(&"--index"),
        "the index comes from JOB_COMPLETION_INDEX, which the Indexed Job sets"
    );
    // The out directory is on a volume every pod mounts.
    let out = cmd[cmd.iter().position(|a| *a == "--out").expect("--out") + 1];
    let mounts = c["volumeMounts"].as_sequence().expect("volumeMounts");
    let mount = mounts
        .iter()
        .find(|m| m["mountPath"].as_str().is_some_and(|p| out.starts_with(p)))
        .expect("--out is on a mounted volume");
    let vol = mount["name"].as_str().expect("name");
    let vols = pod["volumes"].as_sequence().expect("volumes");
    assert!(
        vols.iter().any(|v| v["name"].as_str() == Some(vol)
            && v["persistentVolumeClaim"]["claimName"].as_str().is_some()),
        "the volume is a claim"
    );
}
