//! Where two runs part (issue 16): `diff` streams both side by side and names, per episode,
//! the first divergent slot and field, the largest and the final position gap, the outcomes.

use uwhunt::record::Recording;
use uwhunt::record::divergence::divergence;

use crate::cli::uwhunt;
use crate::{config, record, repo, scratch};

/// One episode of the default scenario with the disturbance's largest force `tau_max_n`.
fn one_episode(tau_max_n: &str) -> Vec<u8> {
    record(
        &config(&[
            "run.episodes=1",
            &format!("disturbance.tau_max_n={tau_max_n}"),
        ]),
        false,
    )
}

fn diff_json(dir: &std::path::Path, a: &str, b: &str) -> serde_json::Value {
    let o = uwhunt(&["diff", a, b, "--json"], dir);
    serde_json::from_slice(&o.stdout).expect("diff --json is JSON")
}

#[test]
fn a_recording_with_itself_has_no_divergence_and_zero_gaps() {
    let dir = scratch("divergence-self");
    let g = repo().join("recordings/acoustic-disturbed.mcap");
    let g = g.to_str().unwrap();
    let v = diff_json(&dir, g, g);
    let eps = v["divergence"].as_array().expect("per episode");
    assert!(!eps.is_empty());
    for e in eps {
        assert!(e["first_divergent_slot"].is_null(), "{e}");
        assert_eq!(e["max_position_gap_m"], 0.0, "{e}");
        assert_eq!(e["outcome_changed"], false, "{e}");
        assert!(e["aligned_slots"].as_u64().unwrap() > 0);
    }
    // Every slot's gaps exactly zero.
    let bytes = std::fs::read(g).unwrap();
    let (mut slots, mut delays, mut spawns) = (0, 0, 0);
    divergence(
        Recording::open(&bytes[..]).unwrap(),
        Recording::open(&bytes[..]).unwrap(),
        0.0,
        |gap, _, _| {
            slots += 1;
            assert!(gap.identical);
            assert!(
                gap.position_gap_m
                    .iter()
                    .chain(&gap.heading_gap_rad)
                    .all(|x| *x == 0.0)
            );
            assert!(gap.belief_age_gap_s.iter().all(|(_, _, x)| *x == 0.0));
            // A link's delay gap is NaN until a packet is decoded on it, then exactly 0.
            assert!((gap.packet_delay_gap_s.iter()).all(|(_, _, x)| *x == 0.0 || x.is_nan()));
            delays += gap.packet_delay_gap_s.iter().filter(|t| t.2 == 0.0).count();
            assert_eq!((gap.payoff_gap, gap.reward_gap), (0.0, 0.0));
            // The spawn rides on an episode's first slot only, and is exactly 0 too.
            assert_eq!(gap.spawn.is_some(), gap.slot == 0, "slot {}", gap.slot);
            if let Some(sp) = &gap.spawn {
                spawns += 1;
                assert!(
                    sp.position_gap_m
                        .iter()
                        .chain(&sp.heading_gap_rad)
                        .all(|x| *x == 0.0)
                );
            }
        },
    )
    .unwrap();
    assert!(slots > 10);
    assert_eq!(spawns, eps.len(), "a spawn gap per episode");
    assert!(delays > 0, "some links decoded a packet");
}

#[test]
fn two_seeds_diverge_at_slot_0_and_a_disturbance_drifts_from_zero() {
    let dir = scratch("divergence-seeds");
    let a = record(&config(&["run.episodes=2", "run.seed=1"]), false);
    let b = record(&config(&["run.episodes=2", "run.seed=2"]), false);
    std::fs::write(dir.join("a.mcap"), &a).unwrap();
    std::fs::write(dir.join("b.mcap"), &b).unwrap();
    let v = diff_json(&dir, "a.mcap", "b.mcap");
    assert_eq!(
        v["divergence"][0]["first_divergent_slot"], 0,
        "{}",
        v["divergence"]
    );
    assert!(v["divergence"][0]["first_field"].is_string());
    let o = uwhunt(&["diff", "a.mcap", "b.mcap"], &dir);
    assert!(String::from_utf8_lossy(&o.stdout).contains("episode 0: diverges at slot 0"));
    // Another seed spawns elsewhere: the spawn gap is not 0.
    let mut spawn_gap = 0.0;
    divergence(
        Recording::open(&a[..]).unwrap(),
        Recording::open(&b[..]).unwrap(),
        0.0,
        |gap, _, _| {
            if let Some(sp) = &gap.spawn {
                spawn_gap = sp.position_gap_m.iter().copied().fold(spawn_gap, f64::max);
            }
        },
    )
    .unwrap();
    assert!(spawn_gap > 0.0, "seeds 1 and 2 spawn apart");
    // A what-if: the same seed with a disturbance. The gaps start at exactly 0 (the same
    // spawn), are small after the first slot, and grow.
    let calm = one_episode("0");
    let pushed = one_episode("20");
    let mut worst: Vec<f64> = Vec::new();
    let mut spawn: Option<Vec<f64>> = None;
    let eps = divergence(
        Recording::open(&calm[..]).unwrap(),
        Recording::open(&pushed[..]).unwrap(),
        0.0,
        |gap, _, _| {
            if let Some(sp) = &gap.spawn {
                spawn = Some(
                    sp.position_gap_m
                        .iter()
                        .chain(&sp.heading_gap_rad)
                        .copied()
                        .collect(),
                );
            }
            worst.push(gap.position_gap_m.iter().copied().fold(0.0, f64::max))
        },
    )
    .unwrap();
    let spawn = spawn.expect("the episode's spawn gap");
    assert!(spawn.iter().all(|x| *x == 0.0), "{spawn:?}");
    assert_eq!(eps[0].first_divergent_slot, Some(0));
    assert!(worst[0] < 1.0, "the first slot's gap {}", worst[0]);
    let later = worst[worst.len().min(20) - 1];
    assert!(later > worst[0], "the gap grows: {} then {later}", worst[0]);
    assert_eq!(
        eps[0].max_position_gap_m,
        worst.iter().copied().fold(0.0, f64::max)
    );
    // The vehicles moved apart, so the acoustic paths (and the packets' delays) differ.
    assert!(eps[0].max_packet_delay_gap_s > 0.0, "{:?}", eps[0]);
    assert!(eps[0].max_heading_gap_rad > 0.0, "{:?}", eps[0]);
}

/// The divergence lines follow `--tolerance` as the per-channel comparison does: an episode
/// diverges exactly when its steps differ beyond the tolerance, at the same slot.
#[test]
fn the_divergence_follows_the_tolerance_as_the_channels_do() {
    let dir = scratch("divergence-tolerance");
    let calm = one_episode("0");
    let pushed = one_episode("1");
    std::fs::write(dir.join("calm.mcap"), &calm).unwrap();
    std::fs::write(dir.join("pushed.mcap"), &pushed).unwrap();
    let mut seen = Vec::new();
    for tol in ["0", "1e-9", "1e-3", "1e12"] {
        let o = uwhunt(
            &[
                "diff",
                "calm.mcap",
                "pushed.mcap",
                "--tolerance",
                tol,
                "--channel",
                "/sim/step",
                "--json",
            ],
            &dir,
        );
        let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
        let steps = &v["channels"][0];
        assert_eq!(steps["topic"], "/sim/step");
        let first = &v["divergence"][0];
        let differ = steps["differing"].as_u64().unwrap() > 0;
        assert_eq!(
            first["first_divergent_slot"].is_null(),
            !differ,
            "tolerance {tol}: {v}"
        );
        if differ {
            assert_eq!(
                first["first_divergent_slot"], steps["first"]["slot"],
                "tolerance {tol}"
            );
            assert_eq!(
                first["first_field"], steps["first"]["field"],
                "tolerance {tol}"
            );
        }
        seen.push(differ);
    }
    assert!(seen[0], "the runs differ exactly");
}

/// Runs of different sizes still diff by channel, but their vehicles are not paired: the
/// divergence says why it is not measured, and the comparisons that need it refuse (exit 2).
#[test]
fn runs_of_different_sizes_are_not_paired_vehicle_by_vehicle() {
    let dir = scratch("divergence-unpaired");
    let three = record(&config(&["run.episodes=1", "scenario.num_uuvs=3"]), false);
    let four = record(&config(&["run.episodes=1", "scenario.num_uuvs=4"]), false);
    std::fs::write(dir.join("three.mcap"), &three).unwrap();
    std::fs::write(dir.join("four.mcap"), &four).unwrap();
    let o = uwhunt(&["diff", "three.mcap", "four.mcap"], &dir);
    assert_eq!(o.status.code(), Some(1), "{}", crate::text(&o));
    assert!(
        crate::text(&o).contains("divergence: not measured: the first run has 3 UUVs"),
        "{}",
        crate::text(&o)
    );
    if cfg!(feature = "rerun") {
        // Refused before anything is drawn.
        let o = uwhunt(&["diff", "three.mcap", "four.mcap", "--rrd", "x.rrd"], &dir);
        assert_eq!(o.status.code(), Some(2), "{}", crate::text(&o));
        assert!(
            crate::text(&o).contains("do not pair"),
            "{}",
            crate::text(&o)
        );
        assert!(!dir.join("x.rrd").exists());
    }
    let o = uwhunt(
        &[
            "replay",
            "three.mcap",
            "--keep-going",
            "--set",
            "scenario.num_uuvs=4",
        ],
        &dir,
    );
    assert_eq!(o.status.code(), Some(2), "{}", crate::text(&o));
    assert!(
        crate::text(&o).contains("do not pair"),
        "{}",
        crate::text(&o)
    );
}

/// A file whose steps are not in uwhunt's order (another tool re-sorted it) is refused with
/// where, not aligned wrongly.
#[test]
fn steps_out_of_order_are_refused_with_where() {
    use uwhunt::msg::Channel;
    let dir = scratch("divergence-order");
    let bytes = record(&config(&["run.episodes=1"]), false);
    let mut msgs = uwhunt::record::read_messages(&bytes).unwrap().1;
    let steps: Vec<usize> = (0..msgs.len())
        .filter(|&i| msgs[i].channel == Channel::SimStep)
        .collect();
    let (i, j) = (steps[3], steps[4]);
    let (x, y) = (msgs[i].data.clone(), msgs[j].data.clone());
    msgs[i].data = y;
    msgs[j].data = x;
    std::fs::write(dir.join("ok.mcap"), &bytes).unwrap();
    std::fs::write(
        dir.join("swapped.mcap"),
        uwhunt::record::write_raw_recording(&msgs).unwrap(),
    )
    .unwrap();
    let o = uwhunt(&["diff", "ok.mcap", "swapped.mcap"], &dir);
    assert_eq!(o.status.code(), Some(2), "{}", crate::text(&o));
    assert!(
        crate::text(&o).contains(
            "out of order: in the second recording, episode 0 slot 3 after episode 0 slot 4"
        ),
        "{}",
        crate::text(&o)
    );
}

/// `diff --rrd` writes both runs and their gaps (their content is checked with the Rerun CLI in
/// tools/check_rrd.py --diff); it never replaces an input.
#[cfg(feature = "rerun")]
#[test]
fn diff_writes_an_rrd_of_both_runs_and_refuses_an_input_as_output() {
    let dir = scratch("divergence-rrd");
    std::fs::copy(repo().join("recordings/none.mcap"), dir.join("a.mcap")).unwrap();
    let o = uwhunt(&["diff", "a.mcap", "a.mcap", "--rrd", "self.rrd"], &dir);
    let out = String::from_utf8_lossy(&o.stdout).into_owned();
    assert_eq!(
        o.status.code(),
        Some(0),
        "{out}{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(out.contains("wrote both runs and their gaps"), "{out}");
    let rrd = std::fs::read(dir.join("self.rrd")).unwrap();
    assert!(rrd.starts_with(b"RRF"), "an .rrd");
    // Without the footer (the SDK's index, held in memory until the file closes): the same
    // chunks (check-external compares them with the Rerun CLI), a shorter file.
    let o = uwhunt(
        &[
            "diff",
            "a.mcap",
            "a.mcap",
            "--rrd",
            "bare.rrd",
            "--no-footer",
        ],
        &dir,
    );
    assert_eq!(o.status.code(), Some(0), "{}", crate::text(&o));
    let bare = std::fs::read(dir.join("bare.rrd")).unwrap();
    assert!(bare.starts_with(b"RRF") && bare.len() < rrd.len());
    for args in [
        &["diff", "a.mcap", "a.mcap", "--no-footer"][..],
        &["export", "a.mcap", "--format", "foxglove", "--no-footer"],
    ] {
        let o = uwhunt(args, &dir);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {}", crate::text(&o));
    }
    let o = uwhunt(&["diff", "a.mcap", "a.mcap", "--rrd", "a.mcap"], &dir);
    assert_eq!(o.status.code(), Some(2));
    assert_eq!(
        std::fs::read(dir.join("a.mcap")).unwrap(),
        std::fs::read(repo().join("recordings/none.mcap")).unwrap()
    );
}

/// `replay --keep-going`: the same program re-simulates a run identically (exit 0); a what-if
/// (`--set`) keeps going past the first mismatch and names, per episode, where it parts.
#[test]
fn keep_going_replays_past_mismatches_and_names_where_a_what_if_parts() {
    let dir = scratch("divergence-keep-going");
    let calm = record(
        &config(&["run.episodes=2", "disturbance.tau_max_n=0"]),
        false,
    );
    std::fs::write(dir.join("calm.mcap"), &calm).unwrap();
    // Its scratch directory (in TMPDIR) is its own and is gone when it is done.
    let tmp = dir.join("tmp");
    std::fs::create_dir_all(&tmp).unwrap();
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_uwhunt"))
        .args(["replay", "calm.mcap", "--keep-going", "--json"])
        .current_dir(&dir)
        .env("TMPDIR", &tmp)
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(0), "{}", crate::text(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["identical"], true);
    assert_eq!(
        std::fs::read_dir(&tmp).unwrap().count(),
        0,
        "the scratch directory is removed"
    );
    let args = [
        "replay",
        "calm.mcap",
        "--keep-going",
        "--set",
        "disturbance.tau_max_n=20",
        "--json",
    ];
    let o = uwhunt(&args, &dir);
    assert_eq!(
        o.status.code(),
        Some(1),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["identical"], false);
    for (k, e) in v["episodes"].as_array().unwrap().iter().enumerate() {
        assert_eq!(e["episode"], k as u64, "{e}");
        assert_eq!(e["first_divergent_slot"], 0, "{e}");
        assert!(
            e["first_field"].as_str().unwrap().starts_with("vehicles["),
            "{e}"
        );
        assert!(e["max_position_gap_m"].as_f64().unwrap() > 0.0, "{e}");
    }
    assert_eq!(v["episodes"].as_array().unwrap().len(), 2);
    // Refused: an unknown key, --set without --keep-going, a training recording.
    let o = uwhunt(
        &["replay", "calm.mcap", "--keep-going", "--set", "nope.key=1"],
        &dir,
    );
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("--set"));
    // A filtered copy without the steps is refused (exit 2) with what it lacks, not "differs".
    std::fs::write(
        dir.join("nosteps.mcap"),
        crate::channels::copy(&dir.join("calm.mcap"), |t| t != "/sim/step", false),
    )
    .unwrap();
    let o = uwhunt(&["replay", "nosteps.mcap", "--keep-going"], &dir);
    assert_eq!(o.status.code(), Some(2), "{}", crate::text(&o));
    assert!(crate::text(&o).contains("/sim/step"), "{}", crate::text(&o));
    let o = uwhunt(
        &["replay", "calm.mcap", "--set", "disturbance.tau_max_n=20"],
        &dir,
    );
    assert_eq!(o.status.code(), Some(2));
}

/// A pipe is read once: diff holds it in memory and compares there (the files are streamed).
#[test]
fn diff_reads_a_pipe() {
    use std::io::Write;
    let dir = scratch("divergence-pipe");
    let golden = repo().join("recordings/none.mcap");
    let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_uwhunt"))
        .args(["diff", "/dev/stdin", golden.to_str().unwrap(), "--json"])
        .current_dir(&dir)
        .stdin(std::process::Stdio::piped())
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let bytes = std::fs::read(&golden).unwrap();
    let mut stdin = child.stdin.take().unwrap();
    let writer = std::thread::spawn(move || stdin.write_all(&bytes));
    let o = child.wait_with_output().unwrap();
    writer.join().unwrap().unwrap();
    assert_eq!(o.status.code(), Some(0), "{}", crate::text(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["same"], true);
    assert!(!v["divergence"].as_array().unwrap().is_empty());
}
