//! The binary: exit codes, error lines, info on damaged and foreign files, crash safety.

use std::path::Path;
use std::process::{Command, Output};

use crate::{scratch, shared_data};

/// Runs the binary in `dir`.
pub fn uwhunt(args: &[&str], dir: &Path) -> Output {
    Command::new(env!("CARGO_BIN_EXE_uwhunt"))
        .args(args)
        .current_dir(dir)
        .output()
        .expect("the binary runs")
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn stdout(o: &Output) -> String {
    String::from_utf8_lossy(&o.stdout).into_owned()
}

#[test]
fn bad_configs_exit_2_with_one_line_naming_the_key() {
    let dir = scratch("cli-bad-config");
    let cases: &[(&str, &str)] = &[
        ("[scenario]\nnum_uuvs = 0\n", "scenario.num_uuvs"),
        ("[scenario]\nnum_uuvs = 1\n", "scenario.num_uuvs"),
        (
            "[scenario]\nsafe_radius_m = -5.0\n",
            "scenario.safe_radius_m",
        ),
        (
            "[scenario]\nsensing_radius_m = -80.0\n",
            "scenario.sensing_radius_m",
        ),
        (
            "[scenario]\nattack_radius_m = 90.0\n",
            "scenario.attack_radius_m",
        ),
        ("[uuv]\nmax_speed_kn = nan\n", "uuv.max_speed_kn"),
        ("[disturbance]\ntau_max_n = inf\n", "disturbance.tau_max_n"),
        ("[acoustics]\nbitrate_bps = 0.0\n", "acoustics.bitrate_bps"),
        ("[time]\nsubstep_s = 0.3\n", "time.substep_s"),
        ("[acoustics]\nbitrat_bps = 5.0\n", "acoustics.bitrat_bps"),
        ("[scenaro]\nnum_uuvs = 3\n", "scenaro"),
        ("[delay]\nmodel = \"sometimes\"\n", "delay.model"),
    ];
    for (i, (text, key)) in cases.iter().enumerate() {
        let f = dir.join(format!("bad{i}.toml"));
        std::fs::write(&f, text).unwrap();
        let o = uwhunt(
            &["record", "--config", f.to_str().unwrap(), "-o", "x.mcap"],
            &dir,
        );
        let err = stderr(&o);
        assert_eq!(o.status.code(), Some(2), "{text}: {err}");
        assert_eq!(
            err.trim_end().lines().count(),
            1,
            "{text}: one line expected: {err}"
        );
        assert!(err.contains(key), "{text}: {err}");
        assert!(!dir.join("x.mcap").exists());
    }
    // The same through --set.
    for (set, key) in [
        ("scenario.num_uuvs=0", "scenario.num_uuvs"),
        ("acoustics.bitrate_bps=0", "acoustics.bitrate_bps"),
    ] {
        let o = uwhunt(&["record", "--set", set, "-o", "x.mcap"], &dir);
        assert_eq!(o.status.code(), Some(2));
        assert!(
            stderr(&o).contains(key) && stderr(&o).contains("allowed"),
            "{}",
            stderr(&o)
        );
    }
    let o = uwhunt(&["record", "--bogus-flag"], &dir);
    assert_eq!(o.status.code(), Some(2), "usage errors exit 2");
}

#[test]
fn print_default_is_a_loadable_config() {
    let dir = scratch("cli-default");
    let o = uwhunt(&["config", "--print-default"], &dir);
    assert_eq!(o.status.code(), Some(0));
    std::fs::write(dir.join("s.toml"), &o.stdout).unwrap();
    let o = uwhunt(
        &[
            "record",
            "--config",
            "s.toml",
            "--episodes",
            "1",
            "-o",
            "r.mcap",
            "--json",
        ],
        &dir,
    );
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).expect("--json prints JSON");
    assert_eq!(v["episodes"], 1);
    assert!(dir.join("r.mcap").exists());
}

#[test]
fn record_without_output_writes_the_default_path_and_says_so() {
    let dir = scratch("cli-default-path");
    let o = uwhunt(&["record", "--episodes", "1"], &dir);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    assert!(dir.join("out/run.mcap").is_file());
    assert!(stdout(&o).contains("wrote out/run.mcap"), "{}", stdout(&o));
}

#[test]
fn info_json_matches_the_recording() {
    let dir = scratch("cli-info");
    let o = uwhunt(&["record", "--episodes", "2", "-o", "r.mcap"], &dir);
    assert_eq!(o.status.code(), Some(0));
    let o = uwhunt(&["info", "r.mcap", "--json"], &dir);
    assert_eq!(o.status.code(), Some(0));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["uwhunt"], true);
    assert_eq!(v["intact"], true);
    assert_eq!(v["run"]["episodes_complete"], 2);
    assert_eq!(v["run"]["seed"], 1);
    let steps = v["channels"]
        .as_array()
        .unwrap()
        .iter()
        .find(|c| c["topic"] == "/sim/step")
        .unwrap();
    assert!(steps["messages"].as_u64().unwrap() > 10);
}

#[test]
fn truncated_recordings_report_their_intact_prefix() {
    let dir = scratch("cli-truncated");
    let o = uwhunt(&["record", "--episodes", "3", "-o", "r.mcap"], &dir);
    assert_eq!(o.status.code(), Some(0));
    let full = std::fs::read(dir.join("r.mcap")).unwrap();
    let step = (full.len() / 40).max(1);
    let mut last_intact = 0u64;
    for cut in (0..full.len())
        .step_by(step)
        .chain([full.len() - 1, 9, 8, 7])
    {
        std::fs::write(dir.join("t.mcap"), &full[..cut]).unwrap();
        let o = uwhunt(&["info", "t.mcap", "--json"], &dir);
        let code = o.status.code();
        assert!(
            code == Some(0) || code == Some(2),
            "cut {cut}: {code:?} {}",
            stderr(&o)
        );
        if code == Some(2) {
            assert!(
                stderr(&o).contains("not an MCAP file") || stderr(&o).contains("empty"),
                "cut {cut}: {}",
                stderr(&o)
            );
            continue;
        }
        let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
        assert_eq!(v["intact"], false, "cut {cut}");
        assert!(v["damage"].is_string());
        let n = v["messages_intact"].as_u64().unwrap();
        assert!(
            n >= last_intact || cut < 10,
            "cut {cut}: intact count went down"
        );
        last_intact = last_intact.max(n);
    }
    assert!(last_intact > 0);
}

#[test]
fn foreign_mcap_files_are_described_without_a_panic() {
    let dir = shared_data().join("foreign-mcap");
    let mut seen = 0;
    for entry in std::fs::read_dir(&dir).unwrap() {
        let p = entry.unwrap().path();
        if p.extension().is_none_or(|x| x != "mcap") {
            continue;
        }
        seen += 1;
        let o = uwhunt(&["info", p.to_str().unwrap()], &dir);
        assert_eq!(o.status.code(), Some(0), "{}: {}", p.display(), stderr(&o));
        assert!(
            stdout(&o).contains("not a uwhunt recording"),
            "{}: {}",
            p.display(),
            stdout(&o)
        );
        let o = uwhunt(&["info", p.to_str().unwrap(), "--json"], &dir);
        let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
        assert_eq!(v["uwhunt"], false);
    }
    assert!(seen >= 10, "expected the foreign-mcap files, saw {seen}");
}

#[test]
fn not_mcap_files_exit_2() {
    let dir = scratch("cli-not-mcap");
    std::fs::write(dir.join("empty.mcap"), b"").unwrap();
    std::fs::write(dir.join("text.mcap"), b"hello world, not mcap").unwrap();
    for f in ["empty.mcap", "text.mcap", "missing.mcap"] {
        let o = uwhunt(&["info", f], &dir);
        assert_eq!(o.status.code(), Some(2), "{f}");
        assert!(
            stderr(&o).contains(f),
            "{f}: the message names the file: {}",
            stderr(&o)
        );
    }
}

#[test]
fn an_interrupted_recording_never_leaves_the_final_name() {
    let dir = scratch("cli-kill");
    let mut child = Command::new(env!("CARGO_BIN_EXE_uwhunt"))
        .args(["record", "--episodes", "100000", "-o", "big.mcap"])
        .current_dir(&dir)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    // Wait until the temporary file exists and has grown, then kill.
    let tmp_exists = || {
        std::fs::read_dir(&dir).unwrap().any(|e| {
            let e = e.unwrap();
            e.file_name().to_string_lossy().ends_with(".tmp") && e.metadata().unwrap().len() > 0
        })
    };
    for _ in 0..200 {
        if tmp_exists() {
            break;
        }
        std::thread::sleep(std::time::Duration::from_millis(25));
    }
    assert!(
        tmp_exists(),
        "the recording is written under a temporary name"
    );
    child.kill().unwrap();
    child.wait().unwrap();
    assert!(
        !dir.join("big.mcap").exists(),
        "a killed recording left a file under its final name"
    );
}

#[test]
fn a_failed_recording_leaves_nothing() {
    let dir = scratch("cli-fail");
    std::fs::write(dir.join("afile"), b"x").unwrap();
    let o = uwhunt(&["record", "--episodes", "1", "-o", "afile/run.mcap"], &dir);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("afile"), "{}", stderr(&o));
}

#[test]
fn help_has_examples() {
    let dir = scratch("cli-help");
    for cmd in ["record", "info", "config", "bench"] {
        let o = uwhunt(&[cmd, "--help"], &dir);
        assert_eq!(o.status.code(), Some(0));
        assert!(stdout(&o).contains("Examples:"), "{cmd}");
    }
}

#[test]
fn flipped_bytes_never_panic_info() {
    let dir = scratch("cli-flipped");
    let o = uwhunt(
        &[
            "record",
            "--episodes",
            "1",
            "--set",
            "scenario.max_slots=30",
            "-o",
            "r.mcap",
        ],
        &dir,
    );
    assert_eq!(o.status.code(), Some(0));
    let full = std::fs::read(dir.join("r.mcap")).unwrap();
    let step = (full.len() / 60).max(1);
    for at in (0..full.len()).step_by(step) {
        let mut bad = full.clone();
        bad[at] ^= 0x5a;
        std::fs::write(dir.join("f.mcap"), &bad).unwrap();
        let o = uwhunt(&["info", "f.mcap", "--json"], &dir);
        let code = o.status.code();
        assert!(
            code == Some(0) || code == Some(2),
            "flip at {at}: {code:?} {}",
            stderr(&o)
        );
    }
}

/// A reader that has gone (`uwhunt diff a b | head -1`): the program ends quietly with exit 0,
/// as ripgrep does, instead of panicking on "failed printing to stdout". The pipe's read end is
/// closed before the program starts, so its first write fails with EPIPE.
#[test]
fn a_broken_pipe_ends_quietly() {
    let dir = crate::scratch("cli-pipe");
    let none = crate::repo().join("recordings/none.mcap");
    let game = crate::repo().join("recordings/game.mcap");
    let (none, game) = (none.to_string_lossy(), game.to_string_lossy());
    for args in [
        vec!["diff", &*none, &*game],
        vec!["config", "--print-default"],
        vec!["info", &*none],
    ] {
        let (reader, writer) = std::io::pipe().expect("a pipe");
        drop(reader);
        let o = Command::new(env!("CARGO_BIN_EXE_uwhunt"))
            .args(&args)
            .current_dir(&dir)
            .stdout(writer)
            .output()
            .expect("the binary runs");
        assert_eq!(o.status.code(), Some(0), "{args:?}: {}", stderr(&o));
        assert_eq!(stderr(&o), "", "{args:?}");
    }
}

/// `bench` with a learning team and no model is refused with a clear error (exit 2), not an
/// `expect` (exit 101).
#[test]
fn bench_refuses_a_dqn_team_without_a_model() {
    let dir = crate::scratch("cli-bench-dqn");
    let o = uwhunt(
        &["bench", "--set", "policy.hunters=dqn", "--episodes", "1"],
        &dir,
    );
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("needs a trained model"),
        "{}",
        stderr(&o)
    );
    assert!(!stderr(&o).contains("panicked"));
}

/// `bench --bare --json` gives the simulator's figure alone (what tools/bench_python.py
/// --vector pairs each vector case with), and the slots it counted are the episodes' own: as
/// many as a recording of the same episodes has `/sim/step` messages. (Not beside a whole
/// `bench`: its network figures take minutes in a debug build.) `--bare` with `--nn` is a
/// usage error.
#[test]
fn bench_bare_gives_only_the_simulators_figure() {
    let dir = crate::scratch("cli-bench-bare");
    let bench = [
        "bench",
        "--bare",
        "--episodes",
        "2",
        "--repeat",
        "1",
        "--json",
    ];
    let o = uwhunt(&bench, &dir);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let bare: serde_json::Value = serde_json::from_str(&stdout(&o)).unwrap();
    let keys: Vec<&String> = bare.as_object().unwrap().keys().collect();
    assert_eq!(
        keys,
        [
            "episodes",
            "slots",
            "slots_per_s_no_recording",
            "vehicle_lanes"
        ]
    );
    assert!(bare["slots_per_s_no_recording"].as_f64().unwrap() > 0.0);
    let o = uwhunt(&["record", "--episodes", "2", "-o", "r.mcap"], &dir);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let o = uwhunt(&["info", "r.mcap", "--json"], &dir);
    let info: serde_json::Value = serde_json::from_str(&stdout(&o)).unwrap();
    let steps = info["channels"]
        .as_array()
        .unwrap()
        .iter()
        .find(|c| c["topic"] == "/sim/step")
        .expect("a /sim/step channel")["messages"]
        .clone();
    assert_eq!(bare["slots"], steps);
    assert!(bare["slots"].as_u64().unwrap() > 0);
    let o = uwhunt(&["bench", "--bare", "--nn"], &dir);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
}
