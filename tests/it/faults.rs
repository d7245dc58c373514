//! Faults (issue 27): every writer under injected IO errors (`UWHUNT_FAULT`, the IO layer's
//! seam), and signals: a full disk, a permission refused or an interrupted call leaves one
//! error line naming the file, nothing under a final name and earlier files untouched; SIGINT
//! and SIGTERM end a command cleanly, and a training stopped by SIGTERM goes on from its
//! checkpoint to the bytes of an uninterrupted run.

use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};

use crate::{SMALL_NET_SETS, scratch, text};

/// The bytes every final name holds before a faulted command runs.
const EARLIER: &[u8] = b"an earlier file under this name\n";

/// One writer: its command (run in a fresh directory holding `inputs`) and its final names.
struct Writer {
    name: &'static str,
    args: Vec<String>,
    finals: Vec<&'static str>,
    /// Whether two runs write the same bytes (the `.rrd` holds the SDK's row ids: not).
    deterministic: bool,
}

fn writers(inputs: &Path) -> Vec<Writer> {
    let input = inputs.join("in.mcap").to_string_lossy().into_owned();
    let s = |v: &[&str]| v.iter().map(|x| x.to_string()).collect::<Vec<String>>();
    let mut train = s(&["train", "--episodes", "4", "--checkpoint-every", "2"]);
    for set in SMALL_NET_SETS {
        train.extend(s(&["--set", set]));
    }
    train.extend(s(&["-o", "m.uwm"]));
    let mut all = vec![
        Writer {
            name: "record",
            args: s(&[
                "record",
                "--episodes",
                "3",
                "--set",
                "scenario.max_slots=40",
                "-o",
                "out.mcap",
            ]),
            finals: vec!["out.mcap"],
            deterministic: true,
        },
        Writer {
            name: "train (model, recording, checkpoints)",
            args: train,
            finals: vec!["m.uwm", "m.train.mcap"],
            deterministic: true,
        },
        Writer {
            name: "export --format foxglove",
            args: s(&["export", &input, "--format", "foxglove", "-o", "out.mcap"]),
            finals: vec!["out.mcap"],
            deterministic: true,
        },
    ];
    if cfg!(feature = "rerun") {
        all.push(Writer {
            name: "export (.rrd)",
            args: s(&["export", &input, "-o", "out.rrd"]),
            finals: vec!["out.rrd"],
            deterministic: false,
        });
        all.push(Writer {
            name: "diff --rrd",
            args: s(&["diff", &input, &input, "--rrd", "out.rrd"]),
            finals: vec!["out.rrd"],
            deterministic: false,
        });
    }
    all
}

fn run(args: &[String], dir: &Path, fault: Option<&str>) -> Output {
    let mut c = Command::new(env!("CARGO_BIN_EXE_uwhunt"));
    c.args(args).current_dir(dir).env_remove("UWHUNT_FAULT");
    if let Some(f) = fault {
        c.env("UWHUNT_FAULT", f);
    }
    c.output().expect("the binary runs")
}

/// The operation counts of a clean run (`UWHUNT_FAULT=count`).
fn counts(w: &Writer, dir: &Path) -> [u64; 4] {
    let o = run(&w.args, dir, Some("count"));
    assert!(o.status.success(), "{}: {}", w.name, text(&o));
    let err = String::from_utf8_lossy(&o.stderr);
    let line = err
        .lines()
        .find_map(|l| l.strip_prefix("uwhunt-fault: "))
        .unwrap_or_else(|| panic!("{}: no counts in {err}", w.name));
    let get = |k: &str| -> u64 {
        line.split(' ')
            .find_map(|kv| kv.strip_prefix(&format!("{k}=")))
            .and_then(|v| v.parse().ok())
            .unwrap_or_else(|| panic!("{}: no {k} in {line}", w.name))
    };
    [get("create"), get("write"), get("sync"), get("rename")]
}

/// Every file under `dir`, recursively, with its bytes.
fn files(dir: &Path) -> Vec<(PathBuf, Vec<u8>)> {
    let mut out = Vec::new();
    let mut todo = vec![dir.to_path_buf()];
    while let Some(d) = todo.pop() {
        for e in std::fs::read_dir(&d).expect("lists") {
            let p = e.expect("an entry").path();
            if p.is_dir() {
                todo.push(p);
            } else {
                let bytes = std::fs::read(&p).expect("reads");
                out.push((p.strip_prefix(dir).expect("under").to_path_buf(), bytes));
            }
        }
    }
    out.sort();
    out
}

/// One cell of the matrix: the fault, what the command must do, and the OS error it names.
struct Cell {
    column: &'static str,
    spec: String,
    /// `None`: the command succeeds (an interrupted write is retried).
    error: Option<&'static str>,
}

fn cells(c: [u64; 4]) -> Vec<Cell> {
    let [_, writes, syncs, renames] = c;
    let middle = (writes / 2).max(1);
    let nospace = Some("No space left on device");
    vec![
        Cell {
            column: "no space, first write",
            spec: "write:1:nospace".into(),
            error: nospace,
        },
        Cell {
            column: "no space, middle write",
            spec: format!("write:{middle}:nospace"),
            error: nospace,
        },
        Cell {
            column: "no space, the sync",
            spec: format!("sync:{syncs}:nospace"),
            error: nospace,
        },
        Cell {
            column: "no space, the rename",
            spec: format!("rename:{renames}:nospace"),
            error: nospace,
        },
        Cell {
            column: "permission denied",
            spec: "create:1:permission".into(),
            error: Some("Permission denied"),
        },
        Cell {
            column: "interrupted write",
            spec: format!("write:{middle}:interrupted"),
            error: None,
        },
        Cell {
            column: "interrupted sync",
            spec: format!("sync:{syncs}:interrupted"),
            error: Some("Interrupted system call"),
        },
    ]
}

/// Runs one writer through every cell; returns its row of the matrix.
fn writer_row(w: &Writer, root: &Path) -> Vec<String> {
    let clean_dir = root.join("clean");
    std::fs::create_dir_all(&clean_dir).expect("dir");
    let c = counts(w, &clean_dir);
    let clean = files(&clean_dir);
    let mut row = vec![format!("{} ({} writes, {} syncs)", w.name, c[1], c[2])];
    for (k, cell) in cells(c).iter().enumerate() {
        let dir = root.join(format!("cell{k}"));
        std::fs::create_dir_all(&dir).expect("dir");
        for f in &w.finals {
            std::fs::write(dir.join(f), EARLIER).expect("earlier file");
        }
        let o = run(&w.args, &dir, Some(&cell.spec));
        let what = format!("{} / {} ({}): {}", w.name, cell.column, cell.spec, text(&o));
        let after = files(&dir);
        assert!(
            !after.iter().any(|(p, _)| {
                let n = p.to_string_lossy();
                n.ends_with(".tmp") || n.contains(".partial-")
            }),
            "{what}: a temporary file is left: {:?}",
            after.iter().map(|(p, _)| p).collect::<Vec<_>>()
        );
        match cell.error {
            Some(error) => {
                assert_eq!(o.status.code(), Some(2), "{what}");
                let err = String::from_utf8_lossy(&o.stderr);
                let lines: Vec<&str> = err.lines().collect();
                assert_eq!(lines.len(), 1, "{what}: one line");
                assert!(lines[0].starts_with("error: "), "{what}");
                assert_eq!(
                    lines[0].matches(error).count(),
                    1,
                    "{what}: the OS error once"
                );
                for (p, bytes) in &after {
                    let is_final = w.finals.iter().any(|f| Path::new(f) == p);
                    // A training's two files are renamed one after the other, the model last:
                    // when that last rename fails, the recording before it is complete.
                    let complete_recording = w.name.starts_with("train")
                        && cell.column == "no space, the rename"
                        && p == Path::new("m.train.mcap");
                    if is_final && !complete_recording {
                        assert_eq!(bytes, EARLIER, "{what}: {} was touched", p.display());
                    } else if !is_final {
                        // Only complete files besides: a training's earlier checkpoints.
                        let same = clean.iter().any(|(q, b)| q == p && b == bytes);
                        assert!(same, "{what}: {} is not a complete file", p.display());
                    }
                }
                assert!(
                    w.finals.iter().any(|f| lines[0].contains(f)),
                    "{what}: the line names the file"
                );
                row.push(format!(
                    "exit 2, `{}`",
                    lines[0].trim_start_matches("error: ")
                ));
            }
            None => {
                assert_eq!(o.status.code(), Some(0), "{what}");
                if w.deterministic {
                    assert_eq!(after, clean, "{what}: the same files as a clean run");
                }
                row.push("exit 0: retried, the same files".into());
            }
        }
    }
    row
}

/// The matrix: every writer x every fault. Printed as a markdown table (`--nocapture`).
#[test]
fn every_writer_under_every_fault_leaves_nothing_half_written() {
    let root = scratch("faults-matrix");
    let o = run(
        &[
            "record",
            "--episodes",
            "2",
            "--set",
            "scenario.max_slots=40",
            "-o",
            "in.mcap",
        ]
        .map(String::from),
        &root,
        None,
    );
    assert!(o.status.success(), "{}", text(&o));
    let ws = writers(&root);
    let rows: Vec<Vec<String>> = std::thread::scope(|s| {
        let handles: Vec<_> = ws
            .iter()
            .enumerate()
            .map(|(i, w)| {
                let dir = root.join(format!("w{i}"));
                s.spawn(move || writer_row(w, &dir))
            })
            .collect();
        handles
            .into_iter()
            .map(|h| h.join().expect("a writer's row"))
            .collect()
    });
    let mut table = String::from("| writer |");
    for c in cells([1, 1, 1, 1]) {
        table.push_str(&format!(" {} |", c.column));
    }
    table.push_str(&format!("\n|---|{}\n", "---|".repeat(cells([1; 4]).len())));
    for r in &rows {
        table.push_str(&format!("| {} |\n", r.join(" | ")));
    }
    println!("{table}");
}

fn spawn(args: &[&str], dir: &Path) -> std::process::Child {
    Command::new(env!("CARGO_BIN_EXE_uwhunt"))
        .args(args)
        .current_dir(dir)
        .env_remove("UWHUNT_FAULT")
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("the binary starts")
}

fn signal(child: &std::process::Child, sig: &str) {
    let ok = Command::new("kill")
        .args([sig, &child.id().to_string()])
        .status()
        .expect("kill runs");
    assert!(ok.success());
}

/// Polls (bounded) until `cond`.
fn wait_for(what: &str, cond: impl Fn() -> bool) {
    for _ in 0..2400 {
        if cond() {
            return;
        }
        std::thread::sleep(std::time::Duration::from_millis(25));
    }
    panic!("{what}: not seen within 60 s");
}

fn temporaries(dir: &Path) -> Vec<PathBuf> {
    files(dir)
        .into_iter()
        .map(|(p, _)| p)
        .filter(|p| p.to_string_lossy().ends_with(".tmp"))
        .collect()
}

/// SIGTERM to `train` halfway: it finishes its episode, writes a checkpoint, names it and exits
/// 75; going on from it gives the uninterrupted run's model and recording, byte for byte.
#[test]
fn train_stopped_by_sigterm_goes_on_to_the_same_bytes() {
    let dir = scratch("faults-sigterm-train");
    let mut args = vec!["train", "--episodes", "60", "--checkpoint-every", "5"];
    for s in SMALL_NET_SETS {
        args.extend(["--set", s]);
    }
    let clean = [args.clone(), vec!["-o", "clean.uwm"]].concat();
    let o = Command::new(env!("CARGO_BIN_EXE_uwhunt"))
        .args(&clean)
        .current_dir(&dir)
        .output()
        .expect("runs");
    assert!(o.status.success(), "{}", text(&o));

    let stopped = [args.clone(), vec!["-o", "m.uwm"]].concat();
    let child = spawn(&stopped, &dir);
    // Halfway: after the first periodic checkpoint.
    wait_for("the first checkpoint", || {
        dir.join("m.ckpt/ep0000005.ckpt").exists()
    });
    signal(&child, "-TERM");
    let o = child.wait_with_output().expect("waits");
    let err = String::from_utf8_lossy(&o.stderr).into_owned();
    assert_eq!(o.status.code(), Some(75), "{err}");
    assert!(err.contains("stopped by SIGTERM after"), "{err}");
    assert!(!dir.join("m.uwm").exists() && !dir.join("m.train.mcap").exists());
    assert!(temporaries(&dir).is_empty(), "{:?}", temporaries(&dir));
    let ckpt = err
        .split_whitespace()
        .find(|w| w.contains("m.ckpt/ep") && w.ends_with(".ckpt"))
        .unwrap_or_else(|| panic!("the checkpoint is named: {err}"))
        .to_string();
    let done: u32 = ckpt
        .trim_start_matches("m.ckpt/ep")
        .trim_end_matches(".ckpt")
        .parse()
        .expect("an episode number");
    assert!((6..60).contains(&done), "stopped halfway, at {done}");
    let o = Command::new(env!("CARGO_BIN_EXE_uwhunt"))
        .args(["train", "--resume", &ckpt, "-o", "m.uwm"])
        .current_dir(&dir)
        .output()
        .expect("runs");
    assert!(o.status.success(), "{}", text(&o));
    let read = |f: &str| std::fs::read(dir.join(f)).expect(f);
    assert_eq!(read("m.uwm"), read("clean.uwm"), "the model");
    assert_eq!(
        read("m.train.mcap"),
        read("clean.train.mcap"),
        "the recording"
    );
}

/// SIGINT to `record` and SIGTERM to `export` (both formats) and `diff --rrd`: exit 130 and 143,
/// a message, the temporary file removed, nothing under the final name (an earlier file there
/// untouched).
#[test]
fn record_and_export_end_cleanly_on_signals() {
    let dir = scratch("faults-signals");
    std::fs::write(dir.join("big.mcap"), EARLIER).expect("earlier");
    let child = spawn(&["record", "--episodes", "100000", "-o", "big.mcap"], &dir);
    wait_for("the temporary recording", || !temporaries(&dir).is_empty());
    signal(&child, "-INT");
    let o = child.wait_with_output().expect("waits");
    let err = String::from_utf8_lossy(&o.stderr).into_owned();
    assert_eq!(o.status.code(), Some(130), "{err}");
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(err.contains("interrupted by SIGINT"), "{err}");
    assert!(temporaries(&dir).is_empty(), "{:?}", temporaries(&dir));
    assert_eq!(std::fs::read(dir.join("big.mcap")).expect("kept"), EARLIER);

    let small = ["record", "--episodes", "400", "-o", "in.mcap"];
    let o = Command::new(env!("CARGO_BIN_EXE_uwhunt"))
        .args(small)
        .current_dir(&dir)
        .output()
        .expect("runs");
    assert!(o.status.success(), "{}", text(&o));
    let commands: [(&str, &[&str], &str); 3] = [
        (
            "export --format foxglove",
            &[
                "export", "in.mcap", "--format", "foxglove", "-o", "out.mcap",
            ],
            "out.mcap",
        ),
        ("export", &["export", "in.mcap", "-o", "out.rrd"], "out.rrd"),
        (
            "diff --rrd",
            &["diff", "in.mcap", "in.mcap", "--rrd", "diff.rrd"],
            "diff.rrd",
        ),
    ];
    for (format, args, out) in commands {
        if out.ends_with(".rrd") && !cfg!(feature = "rerun") {
            continue;
        }
        let child = spawn(args, &dir);
        wait_for("the temporary export", || !temporaries(&dir).is_empty());
        signal(&child, "-TERM");
        let o = child.wait_with_output().expect("waits");
        let err = String::from_utf8_lossy(&o.stderr).into_owned();
        // A fast machine may finish first; then the file is whole.
        if o.status.success() {
            assert!(dir.join(out).exists());
            continue;
        }
        assert_eq!(o.status.code(), Some(143), "{format}: {err}");
        assert!(err.contains("interrupted by SIGTERM"), "{err}");
        assert!(temporaries(&dir).is_empty(), "{:?}", temporaries(&dir));
        assert!(!dir.join(out).exists(), "{format}");
    }
}

/// A grid under faults: a failed write, sync or rename (a unit's file, manifest or directory,
/// or the report's) exits 2 naming the file; every unit left is complete (`paper status`), no
/// partial directory or temporary file remains, an earlier report is untouched; run again
/// without the fault, the grid ends with the clean run's report, byte for byte.
#[test]
fn a_grid_under_faults_keeps_its_complete_units() {
    let root = scratch("faults-grid");
    let head = vec![
        "paper",
        "--seeds",
        "1",
        "--episodes",
        "3",
        "--levels",
        "0",
        "--eval-episodes",
        "3",
        "--jobs",
        "1",
        "--out",
        "g",
    ];
    let args: Vec<String> = (crate::with_sets(head, SMALL_NET_SETS).into_iter())
        .map(String::from)
        .collect();
    let clean_dir = root.join("clean");
    std::fs::create_dir_all(&clean_dir).expect("dir");
    let w = Writer {
        name: "paper",
        args: args.clone(),
        finals: vec![],
        deterministic: true,
    };
    let [_, writes, syncs, renames] = counts(&w, &clean_dir);
    let report = std::fs::read(clean_dir.join("g/report.json")).expect("report");
    for spec in [
        format!("write:{}:nospace", writes / 2),
        format!("write:{writes}:nospace"),
        format!("sync:{}:nospace", syncs / 2),
        format!("rename:{}:nospace", renames / 2),
        format!("rename:{renames}:permission"),
    ] {
        let dir = root.join(spec.replace(':', "-"));
        std::fs::create_dir_all(dir.join("g")).expect("dir");
        // An earlier report of this plan (one of another plan is removed as stale).
        std::fs::copy(clean_dir.join("g/plan.json"), dir.join("g/plan.json")).expect("plan");
        std::fs::write(dir.join("g/report.md"), EARLIER).expect("earlier");
        let o = run(&args, &dir, Some(&spec));
        let err = String::from_utf8_lossy(&o.stderr).into_owned();
        assert_eq!(o.status.code(), Some(2), "{spec}: {err}");
        let errors: Vec<&str> = err.lines().filter(|l| l.starts_with("error: ")).collect();
        assert_eq!(errors.len(), 1, "{spec}: {err}");
        assert!(
            errors[0].contains("No space left on device") || errors[0].contains("Permission"),
            "{spec}: {err}"
        );
        let left: Vec<PathBuf> = files(&dir)
            .into_iter()
            .map(|(p, _)| p)
            .filter(|p| {
                let n = p.to_string_lossy();
                n.ends_with(".tmp") || n.contains(".partial-")
            })
            .collect();
        assert!(left.is_empty(), "{spec}: {left:?}");
        assert!(
            std::fs::read(dir.join("g/report.md")).expect("kept") == EARLIER,
            "{spec}: an earlier report.md was replaced"
        );
        // Every unit directory present is complete.
        let status = run(
            &["paper", "status", "--out", "g"].map(String::from),
            &dir,
            None,
        );
        let listing = String::from_utf8_lossy(&status.stdout).into_owned();
        assert!(
            listing.lines().all(|l| !l.contains(" bad")),
            "{spec}: {listing}"
        );
        let o = run(&args, &dir, None);
        assert!(o.status.success(), "{spec}: {}", text(&o));
        assert!(
            std::fs::read(dir.join("g/report.json")).expect("report") == report,
            "{spec}: the report after the rerun differs from the clean run's"
        );
    }
}
