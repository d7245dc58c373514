//! The DQN (issue 5): training is deterministic, `--resume` gives the same bytes, trained
//! models drive `record`, `eval` and replay, and `paper` gives the same numbers at any --jobs.

use std::path::Path;
use std::process::Output;

use crate::cli::uwhunt;

use uwhunt::learn::dqn::Model;
use uwhunt::learn::train::training_config;
use uwhunt::record::train::{CheckpointBody, Start, TrainPaths, train_to_files};

use crate::{config, scratch};

/// A small, quick training config (debug builds run it in about a second).
/// The paper's preset: the pinned hash is of SPEC 10's Algorithm 1.
const SMALL: &[&str] = &[
    "dqn.preset=paper",
    "dqn.episodes=6",
    "dqn.batch=16",
    "dqn.memory=64",
    "dqn.hidden=[16, 16]",
    "dqn.record_every=2",
    "dqn.checkpoint_every=3",
    "dqn.target_update_steps=10",
    "scenario.max_slots=60",
];

fn ok(o: &Output) {
    assert!(
        o.status.success(),
        "exit {:?}\nstdout: {}\nstderr: {}",
        o.status.code(),
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
}

fn train(dir: &Path, name: &str, start: Start) -> (Vec<u8>, Vec<u8>, Model) {
    let paths = TrainPaths::beside(&dir.join(format!("{name}.uwm")));
    let (_, model) = train_to_files(start, &paths, |_| {}).expect("training succeeds");
    (
        std::fs::read(&paths.model).expect("model file"),
        std::fs::read(&paths.recording).expect("recording"),
        model,
    )
}

fn fresh() -> Start {
    Start::Fresh {
        cfg: training_config(&config(SMALL)),
        record_all_slots: false,
    }
}

#[test]
fn same_seed_same_bytes_and_resume_is_seamless() {
    let dir = scratch("learn-resume");
    let (m1, r1, model) = train(&dir, "a", fresh());
    let (m2, r2, _) = train(&dir, "b", fresh());
    assert_eq!(m1, m2, "model files of two runs with one seed");
    assert_eq!(r1, r2, "training recordings of two runs with one seed");
    assert_eq!(Model::from_bytes(&m1).expect("model loads"), model);
    // The network learned something: it is not the initial one.
    let init = uwhunt::learn::dqn::initial_network(&training_config(&config(SMALL)));
    assert_ne!(model.net, init);

    // A checkpoint after episode 3 holds everything: resuming gives the same bytes.
    let ckpt = dir.join("a.ckpt/ep0000003.ckpt");
    let bytes = std::fs::read(&ckpt).expect("the mid-run checkpoint exists");
    let body = CheckpointBody::from_bytes(&bytes, &ckpt).expect("checkpoint loads");
    assert_eq!(body.state.next_episode, 3);
    // Written by reference during training, re-encoded from the parsed value: the same bytes.
    assert_eq!(body.to_bytes(), bytes, "checkpoint encoding");
    let (m3, r3, _) = train(&dir, "c", Start::Resume(Box::new(body)));
    assert_eq!(m3, m1, "resumed model");
    assert_eq!(r3, r1, "resumed recording");

    // Another seed trains another network.
    let other = Start::Fresh {
        cfg: training_config(&config(&[SMALL, &["run.seed=2"]].concat())),
        record_all_slots: false,
    };
    let (m4, _, _) = train(&dir, "d", other);
    assert_ne!(m4, m1);

    // A damaged checkpoint is refused, naming the file.
    let mut bad = bytes.clone();
    let k = bad.len() / 2;
    bad[k] ^= 0x01;
    let err = CheckpointBody::from_bytes(&bad, &ckpt)
        .expect_err("damaged")
        .to_string();
    assert!(err.contains("ep0000003.ckpt"), "{err}");
}

/// Every training option of issue 11 on: a checkpoint still resumes to the same model and
/// training recording bytes.
#[test]
fn resume_is_seamless_with_every_training_option_on() {
    let dir = scratch("learn-resume-options");
    let options: &[&str] = &[
        "dqn.greedy_start=0.3",
        "dqn.greedy_ramp_episodes=4",
        "dqn.double_dqn=true",
        "dqn.n_step=3",
        "dqn.grad_clip_norm=1.0",
        "dqn.learning_starts=40",
        "dqn.uuv_position_scale_m=20",
        "reward.escape_penalty=-30",
        "reward.w_sep=50",
        "reward.separation_m=30",
        "reward.individual_progress=true",
        "policy.target=dqn",
    ];
    let cfg = training_config(&config(&[SMALL, options].concat()));
    let start = || Start::Fresh {
        cfg: cfg.clone(),
        record_all_slots: false,
    };
    let (m1, r1, _) = train(&dir, "a", start());
    let (m0, _, _) = train(&dir, "plain", fresh());
    assert_ne!(m1, m0, "the options change the training");
    let ckpt = dir.join("a.ckpt/ep0000003.ckpt");
    let bytes = std::fs::read(&ckpt).expect("the mid-run checkpoint exists");
    let body = CheckpointBody::from_bytes(&bytes, &ckpt).expect("checkpoint loads");
    let (m2, r2, _) = train(&dir, "b", Start::Resume(Box::new(body)));
    assert_eq!(m2, m1, "resumed model");
    assert_eq!(r2, r1, "resumed recording");
}

/// The model a fixed small run trains, pinned on every instruction set the CPU has (the same
/// hash in debug and release builds: CI also compares the model files the two builds write).
/// A path the CPU lacks is named on stderr as skipped.
#[test]
fn model_hash_is_pinned_on_every_path() {
    use std::io::Write;
    use uwhunt::learn::nn::isa::{self, Isa};
    let dir = scratch("learn-pinned");
    let mut ran = Vec::new();
    for p in Isa::ALL {
        if !p.supported() {
            let _ = writeln!(
                std::io::stderr(),
                "pinned model hash: SKIPPED {} (this CPU lacks {})",
                p.name(),
                p.requires()
            );
            continue;
        }
        let (_, _, model) = isa::with(p, || train(&dir, p.name(), fresh())).expect("supported");
        // The weights first: a config that gained a key moves only the model hash.
        assert_eq!(
            net_hash(&model),
            PINNED_NET_HASH,
            "{p}: the trained weights changed"
        );
        assert_eq!(
            model.hash(),
            PINNED_MODEL_HASH,
            "{p}: the model file changed (its config or program version)"
        );
        ran.push(p.name());
    }
    let _ = writeln!(
        std::io::stderr(),
        "pinned model hash: ran on {}",
        ran.join(", ")
    );
}

const PINNED_MODEL_HASH: &str = "bf81b2ed72f44c11";

/// The trained weights alone (the model hash also covers the config and program version the
/// model file embeds, which change when the config gains a key): pinned so that a change of
/// the config's keys can be told from a change of the training arithmetic.
const PINNED_NET_HASH: u64 = 7_578_896_364_392_468_024;

fn net_hash(model: &Model) -> u64 {
    uwhunt::config::fnv1a64(&rmp_serde::to_vec_named(&model.net).expect("a network serialises"))
}

#[test]
fn cli_train_eval_record_replay_and_refusals() {
    let dir = scratch("learn-cli");
    let mut args = vec!["train", "-o", "m.uwm", "--json"];
    for s in SMALL {
        args.extend(["--set", s]);
    }
    let o = uwhunt(&args, &dir);
    ok(&o);
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).expect("--json is JSON");
    assert_eq!(v["episodes"], 6);
    assert!(dir.join("m.train.mcap").is_file() && dir.join("m.ckpt").is_dir());

    // The training recording is described, and replayed by training again.
    let o = uwhunt(&["info", "m.train.mcap"], &dir);
    ok(&o);
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(
        text.contains("training recording: 6 of 6 episodes trained"),
        "{text}"
    );
    let o = uwhunt(&["replay", "m.train.mcap"], &dir);
    ok(&o);

    // A run with the model embeds it: replay needs no model file.
    let o = uwhunt(
        &[
            "record",
            "--model",
            "m.uwm",
            "--episodes",
            "2",
            "--set",
            "scenario.max_slots=60",
            "-o",
            "dqn.mcap",
        ],
        &dir,
    );
    ok(&o);
    let o = uwhunt(&["info", "dqn.mcap"], &dir);
    assert!(String::from_utf8_lossy(&o.stdout).contains("hunters: dqn, embedded model"));
    std::fs::remove_file(dir.join("m.uwm")).expect("remove the model");
    let o = uwhunt(&["replay", "dqn.mcap"], &dir);
    ok(&o);

    // dqn hunters without a model, a damaged or foreign model: exit 2 with the reason.
    let o = uwhunt(
        &["record", "--set", "policy.hunters=dqn", "-o", "x.mcap"],
        &dir,
    );
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("--model"));
    std::fs::write(dir.join("bad.uwm"), b"not a model").expect("write");
    let o = uwhunt(&["eval", "--model", "bad.uwm", "--episodes", "2"], &dir);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("bad.uwm"));
    // --resume with scenario options is refused.
    let o = uwhunt(
        &[
            "train",
            "--resume",
            "m.ckpt/ep0000003.ckpt",
            "--seed",
            "3",
            "-o",
            "n.uwm",
        ],
        &dir,
    );
    assert_eq!(o.status.code(), Some(2));
}

/// `paper --seeds 2`: the report (intervals, tests, reference rows, conditions, figures) is the
/// same bytes at --jobs 1 and 2, and so are the runs' model files.
#[test]
fn paper_report_is_the_same_at_any_jobs() {
    let dir = scratch("learn-paper");
    let run = |jobs: &str, out: &str| {
        let mut args = vec![
            "paper",
            "--seeds",
            "2",
            "--episodes",
            "3",
            "--levels",
            "0,10",
            "--eval-episodes",
            "4",
            "--jobs",
            jobs,
            "--out",
            out,
        ];
        for s in SMALL.iter().filter(|s| !s.starts_with("dqn.episodes")) {
            args.extend(["--set", s]);
        }
        let o = uwhunt(&args, &dir);
        ok(&o);
        let err = String::from_utf8_lossy(&o.stderr).into_owned();
        assert!(
            err.contains("16 trainings (8 cells x 2 seeds)") && err.contains("core-hours"),
            "{err}"
        );
    };
    run("1", "p1");
    run("2", "p2");
    let files = [
        "report.md",
        "report.json",
        "fig3-reward-none.svg",
        "fig3-kappa-none.svg",
        "fig3-reward-acoustic.svg",
        "fig3-kappa-acoustic.svg",
    ];
    for f in files {
        let a = std::fs::read(dir.join("p1").join(f)).expect("written at --jobs 1");
        let b = std::fs::read(dir.join("p2").join(f)).expect("written at --jobs 2");
        assert_eq!(a, b, "{f} at --jobs 1 and 2");
    }
    let json = std::fs::read_to_string(dir.join("p1/report.json")).expect("report.json");
    let v: serde_json::Value = serde_json::from_str(&json).expect("JSON");
    assert_eq!(v["runs"].as_array().map(Vec::len), Some(16));
    assert_eq!(v["references"].as_array().map(Vec::len), Some(8));
    assert_eq!(v["claims"].as_array().map(Vec::len), Some(4));
    assert_eq!(v["seeds"], serde_json::json!([1, 2]));
    let md = std::fs::read_to_string(dir.join("p1/report.md")).expect("report.md");
    for part in [
        "1. **",
        "4. **",
        "sign-flip p =",
        "Holm p =",
        "| untrained network |",
        "| never learns (training curve) |",
        "| pursuit |",
        "| random turns |",
        "## Conditions",
        "RMS displacement",
        "](fig3-kappa-acoustic.svg)",
        "**inconclusive**",
    ] {
        assert!(md.contains(part), "no {part:?} in\n{md}");
    }
    // Two seeds cannot pass the Holm level, and the report says so.
    assert!(md.contains("no verdict can pass the Holm level"), "{md}");
    for f in ["none-tau0-modified-s1", "acoustic-tau10-baseline-s2"] {
        let a = std::fs::read(dir.join(format!("p1/units/{f}/{f}.uwm"))).expect("run model");
        let b = std::fs::read(dir.join(format!("p2/units/{f}/{f}.uwm"))).expect("run model");
        assert_eq!(a, b, "{f}");
    }
    // Run again into the same directory: every unit is complete, none runs, the same report.
    let mut args = vec![
        "paper",
        "--seeds",
        "2",
        "--episodes",
        "3",
        "--levels",
        "0,10",
        "--eval-episodes",
        "4",
        "--out",
        "p1",
    ];
    for s in SMALL.iter().filter(|s| !s.starts_with("dqn.episodes")) {
        args.extend(["--set", s]);
    }
    let o = uwhunt(&args, &dir);
    ok(&o);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("24 of 24 units already complete") && err.contains("running the other 0"),
        "{err}"
    );
    assert_eq!(
        std::fs::read_to_string(dir.join("p1/report.md")).expect("report.md"),
        md,
        "report after running again"
    );
    let o = uwhunt(&["paper", "--seeds", "1,1", "--out", "bad"], &dir);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("--seeds"));
}

/// Mutated model files and checkpoints are refused with an error, never a panic; the intact
/// ones load.
#[test]
fn mutated_models_and_checkpoints_never_panic() {
    let dir = scratch("learn-fuzz");
    let (model_bytes, _, _) = train(&dir, "f", fresh());
    let ckpt = dir.join("f.ckpt/ep0000003.ckpt");
    let ckpt_bytes = std::fs::read(&ckpt).expect("checkpoint");
    assert!(Model::from_bytes(&model_bytes).is_ok());
    assert!(CheckpointBody::from_bytes(&ckpt_bytes, &ckpt).is_ok());
    let iters: u32 = std::env::var("UWHUNT_FUZZ_ITERS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(300);
    let mut rng = uwhunt::core::rng::Stream::new(5, 0, "policy");
    let mut refused = 0;
    for _ in 0..iters {
        let m = crate::fuzz::mutate(&model_bytes, &mut rng);
        refused += u32::from(Model::from_bytes(&m).is_err());
        let c = crate::fuzz::mutate(&ckpt_bytes, &mut rng);
        refused += u32::from(CheckpointBody::from_bytes(&c, &ckpt).is_err());
    }
    // Nearly every mutant is refused (one that only appends bytes may still read).
    assert!(
        refused >= iters,
        "{refused} of {} mutants refused",
        2 * iters
    );
    for cut in [0, 1, model_bytes.len() / 2, model_bytes.len() - 1] {
        assert!(Model::from_bytes(&model_bytes[..cut]).is_err(), "cut {cut}");
    }
}

/// The learner variants whose models every instruction set must train alike (name, settings):
/// VDN and QMIX (dqn.mixer) mix the agents' Q before the loss, with their own arithmetic (QMIX's
/// hypernetworks on the GEMM kernels); the shield (dqn.shield_m) predicts every action's
/// clearance and overrides unsafe ones in training and in the greedy runs; model selection (dqn.select_every) plays validation
/// episodes with the greedy network and keeps the best (long enough episodes that outcomes
/// differ).
const VARIANTS: [(&str, &[&str]); 4] = [
    ("vdn", &["dqn.mixer=vdn"]),
    ("qmix", &["dqn.mixer=qmix"]),
    (
        "select",
        &[
            "dqn.select_every=2",
            "dqn.select_episodes=4",
            "scenario.max_slots=300",
        ],
    ),
    ("shield", &["dqn.shield_m=20"]),
];

/// `UWHUNT_ISA` forces the kernels' path: every path the CPU has trains the same model file;
/// an unknown name, or a path the CPU lacks, is refused with exit 2 and the reason.
#[test]
fn uwhunt_isa_forces_a_path_with_the_same_bytes_and_refuses_bad_names() {
    use std::process::Command;
    use uwhunt::learn::nn::isa::Isa;
    let dir = scratch("learn-isa");
    let run = |isa: &str, out: &str| {
        let mut args: Vec<String> = ["train", "-o", out, "--checkpoint-every", "0"]
            .map(String::from)
            .to_vec();
        for s in SMALL {
            args.extend(["--set".to_string(), s.to_string()]);
        }
        for (name, sets) in VARIANTS {
            if out.starts_with(name) {
                for s in sets {
                    args.extend(["--set".to_string(), s.to_string()]);
                }
            }
        }
        Command::new(env!("CARGO_BIN_EXE_uwhunt"))
            .args(&args)
            .env("UWHUNT_ISA", isa)
            .current_dir(&dir)
            .output()
            .expect("the binary runs")
    };
    let o = run("auto", "auto.uwm");
    ok(&o);
    let want = std::fs::read(dir.join("auto.uwm")).expect("model");
    let mut want_mixed = Vec::new();
    for (name, _) in VARIANTS {
        ok(&run("auto", &format!("{name}-auto.uwm")));
        let bytes = std::fs::read(dir.join(format!("{name}-auto.uwm"))).expect("model");
        assert_ne!(want, bytes, "{name} is ignored");
        want_mixed.push(bytes);
    }
    assert_ne!(want_mixed[0], want_mixed[1], "QMIX trains as VDN");
    for p in Isa::ALL {
        let out = format!("{}.uwm", p.name());
        let o = run(p.name(), &out);
        if p.supported() {
            ok(&o);
            assert_eq!(
                std::fs::read(dir.join(&out)).expect("model"),
                want,
                "{p}: another model"
            );
            for ((name, _), want_mixed) in VARIANTS.iter().zip(&want_mixed) {
                let out = format!("{name}-{}.uwm", p.name());
                ok(&run(p.name(), &out));
                assert!(
                    &std::fs::read(dir.join(&out)).expect("model") == want_mixed,
                    "{p}: another {name} model"
                );
            }
        } else {
            assert_eq!(o.status.code(), Some(2), "{p}");
            let err = String::from_utf8_lossy(&o.stderr);
            assert!(err.contains(p.requires()), "{err}");
        }
    }
    let o = run("neon", "x.uwm");
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("UWHUNT_ISA=\"neon\"") && err.contains("avx2"),
        "{err}"
    );
    assert!(!dir.join("x.uwm").exists());
}

/// `dqn.fixed_hunters` (issue 29's exploitability): the target learns against the scripted
/// hunters, the hunters' learner never steps, the training recording replays, and `eval` puts
/// the trained target against the same hunters.
#[test]
fn a_target_learns_a_best_response_to_fixed_game_hunters() {
    use uwhunt::core::world::NullSink;
    use uwhunt::learn::train::Trainer;
    let dir = scratch("learn-fixed-hunters");
    let sets = [
        SMALL,
        &[
            "policy.hunters=game",
            "policy.target=dqn",
            "dqn.fixed_hunters=true",
        ],
    ]
    .concat();
    let cfg = training_config(&config(&sets));
    assert_eq!(cfg.policy.hunters, uwhunt::config::HunterPolicyKind::Game);
    let mut t = Trainer::new(&cfg);
    let mut target_steps = 0;
    for _ in 0..4 {
        let e = t.train_episode(&mut NullSink, false).expect("infallible");
        assert_eq!(e.learn_steps, 0, "the hunters' learner never steps");
        target_steps = e.target.expect("the target's record").learn_steps;
    }
    assert!(target_steps > 0, "the target learned");
    // Without fixed hunters the same config trains the hunters.
    let mut both = Trainer::new(&training_config(&config(&sets[..sets.len() - 1])));
    let mut hunter_steps = 0;
    for _ in 0..4 {
        hunter_steps = both
            .train_episode(&mut NullSink, false)
            .expect("infallible")
            .learn_steps;
    }
    assert!(hunter_steps > 0);
    // The training recording replays; the model's target faces game hunters in eval.
    let (m, _, _) = train(
        &dir,
        "br",
        Start::Fresh {
            cfg: cfg.clone(),
            record_all_slots: false,
        },
    );
    std::fs::write(dir.join("br.uwm"), &m).expect("write");
    ok(&uwhunt(&["replay", "br.train.mcap"], &dir));
    let eval = uwhunt(
        &[
            "eval",
            "--hunters",
            "game",
            "--target",
            "dqn",
            "--model",
            "br.uwm",
            "--episodes",
            "3",
            "--set",
            "scenario.max_slots=60",
        ],
        &dir,
    );
    ok(&eval);
    // Refused where it means nothing: hunters that are the learner.
    let bad = uwhunt(
        &["train", "--set", "dqn.fixed_hunters=true", "-o", "x.uwm"],
        &dir,
    );
    assert_eq!(bad.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&bad.stderr).contains("dqn.fixed_hunters"));
}

/// `policy.target = "dqn"` (issue 11): the target trains its own network beside the hunters'
/// in the same run, on the negative of their reward; its model lives in the same file; a
/// checkpoint resumes to the same bytes; `record --model` drives both networks and replay
/// proves the recording; a hunters-only model is refused for a learning target.
#[test]
fn a_learning_target_trains_beside_the_hunters_and_replays() {
    use uwhunt::core::world::NullSink;
    use uwhunt::learn::train::Trainer;
    let dir = scratch("learn-target");
    let with_target = [SMALL, &["policy.target=dqn"]].concat();
    let cfg = training_config(&config(&with_target));
    let start = || Start::Fresh {
        cfg: cfg.clone(),
        record_all_slots: false,
    };
    let (m1, r1, model) = train(&dir, "a", start());
    let (m2, r2, _) = train(&dir, "b", start());
    assert_eq!((&m1, &r1), (&m2, &r2), "two runs with one seed");
    let target_net = model
        .target_net
        .as_ref()
        .expect("the model holds the target's network");
    let init = uwhunt::learn::dqn::initial_network_for(&cfg, uwhunt::learn::dqn::Role::Target);
    assert_ne!(*target_net, init, "the target learned");
    assert_ne!(*target_net, model.net, "two networks");
    assert_ne!(
        init,
        uwhunt::learn::dqn::initial_network(&cfg),
        "the target's initial weights come from its own stream"
    );
    // Every episode's record has the target's side: the negative of the hunters' reward, and
    // the target's own gradient steps.
    let mut t = Trainer::new(&cfg);
    for _ in 0..3 {
        let e = t.train_episode(&mut NullSink, false).expect("infallible");
        let tt = e.target.expect("a learning target's record");
        assert_eq!(tt.reward_total, -e.reward_total);
        assert!(tt.gradient_steps > 0 && tt.learn_steps > 0);
    }
    // A scripted target's records have no target side, and its hunters train differently.
    let mut plain = Trainer::new(&training_config(&config(SMALL)));
    let e = plain
        .train_episode(&mut NullSink, false)
        .expect("infallible");
    assert!(e.target.is_none());

    // Resume from the mid-run checkpoint: the same model and recording bytes.
    let ckpt = dir.join("a.ckpt/ep0000003.ckpt");
    let bytes = std::fs::read(&ckpt).expect("the mid-run checkpoint exists");
    let body = CheckpointBody::from_bytes(&bytes, &ckpt).expect("checkpoint loads");
    assert!(body.state.target_learner.is_some());
    let (m3, r3, _) = train(&dir, "c", Start::Resume(Box::new(body)));
    assert_eq!((m3, r3), (m1.clone(), r1), "resumed with a learning target");

    // record --model with the learning target; replay proves it without the model file.
    std::fs::write(dir.join("t.uwm"), &m1).expect("write");
    let rec = |extra: &[&str], out: &str| {
        let mut a = vec!["record", "--model", "t.uwm", "--episodes", "2", "-o", out];
        a.extend(["--set", "scenario.max_slots=60"]);
        a.extend(extra);
        uwhunt(&a, &dir)
    };
    let o = rec(&["--set", "policy.target=dqn"], "t.mcap");
    ok(&o);
    let o2 = rec(&[], "flee.mcap");
    ok(&o2);
    assert_ne!(
        std::fs::read(dir.join("t.mcap")).expect("recording"),
        std::fs::read(dir.join("flee.mcap")).expect("recording"),
        "the learned target is not the scripted one"
    );
    let o = uwhunt(
        &[
            "eval",
            "--model",
            "t.uwm",
            "--episodes",
            "2",
            "--set",
            "policy.target=dqn",
            "--set",
            "scenario.max_slots=60",
            "--vs",
            "pursuit",
        ],
        &dir,
    );
    ok(&o);
    std::fs::remove_file(dir.join("t.uwm")).expect("remove the model");
    ok(&uwhunt(&["replay", "t.mcap"], &dir));

    // A learning target without a model, or with a hunters-only one: exit 2, saying why.
    let o = uwhunt(
        &["record", "--set", "policy.target=dqn", "-o", "x.mcap"],
        &dir,
    );
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("target network"));
    let o = uwhunt(&["eval", "--episodes", "2", "--target", "dqn"], &dir);
    assert_eq!(o.status.code(), Some(2));
    let (_, _, _) = train(&dir, "h", fresh());
    let o = uwhunt(
        &[
            "eval",
            "--model",
            "h.uwm",
            "--episodes",
            "2",
            "--set",
            "policy.target=dqn",
        ],
        &dir,
    );
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("target network"));
}

/// `paper --target dqn`: every run trains a learning target; the report has both sides'
/// curves (the target-reward and capture-rate figures) and the learning target's section, and
/// report.json has the pursuit team against each run's trained target; the same bytes at any
/// --jobs.
#[test]
fn paper_against_a_learning_target() {
    let dir = scratch("learn-paper-target");
    let run = |jobs: &str, out: &str| {
        let mut args = vec![
            "paper",
            "--target",
            "dqn",
            "--seeds",
            "2",
            "--episodes",
            "3",
            "--levels",
            "0",
            "--no-baseline",
            "--eval-episodes",
            "3",
            "--jobs",
            jobs,
            "--out",
            out,
        ];
        for s in SMALL.iter().filter(|s| !s.starts_with("dqn.episodes")) {
            args.extend(["--set", s]);
        }
        ok(&uwhunt(&args, &dir));
    };
    run("1", "a");
    run("2", "b");
    for f in [
        "report.md",
        "report.json",
        "fig3-target-reward-none.svg",
        "fig3-target-reward-acoustic.svg",
        "fig3-capture-acoustic.svg",
    ] {
        let a = std::fs::read(dir.join("a").join(f)).expect("written at --jobs 1");
        assert_eq!(
            a,
            std::fs::read(dir.join("b").join(f)).expect("--jobs 2"),
            "{f}"
        );
    }
    let md = std::fs::read_to_string(dir.join("a/report.md")).expect("report.md");
    assert!(
        md.contains("## The learning target (policy.target = \"dqn\")"),
        "{md}"
    );
    assert!(md.contains("The target learns"), "{md}");
    // Seed by seed against pursuit (facing each run's trained target): one row per cell.
    let row = md
        .lines()
        .find(|l| l.starts_with("| acoustic | 0 | modified | 2 |") && l.contains(" s1 "))
        .expect("the against-pursuit row");
    assert!(row.contains("/2 |"), "{row}");
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("a/report.json")).expect("json"))
            .expect("JSON");
    let runs = v["runs"].as_array().expect("runs");
    assert_eq!(runs.len(), 4);
    for r in runs {
        assert!(r["pursuit_vs_target"]["capture_rate"].is_number(), "{r}");
        assert!(
            r["training"]["final_target_reward_smoothed"].is_number(),
            "{r}"
        );
    }
    // The models hold both networks.
    let m = Model::from_bytes(
        &std::fs::read(dir.join("a/units/acoustic-tau0-modified-s1/acoustic-tau0-modified-s1.uwm"))
            .expect("model"),
    )
    .expect("loads");
    assert!(m.target_net.is_some());
}

/// `dqn.agent_id` (issue 26): the hunters' network reads the observation and a one-hot of the
/// UUV's index (25 + 3 inputs), the model file says so, and `eval` and `record` drive it (they
/// observe as it was trained: without the index its first layer would not fit); a learning
/// target's network never reads the index; a model whose flag is cleared is refused.
#[test]
fn the_agent_index_reaches_the_network_the_model_and_its_policies() {
    let dir = scratch("learn-agent-id");
    let mut args = vec!["train", "-o", "m.uwm", "--checkpoint-every", "0"];
    for s in SMALL {
        args.extend(["--set", s]);
    }
    args.extend(["--set", "dqn.agent_id=true", "--set", "policy.target=dqn"]);
    ok(&uwhunt(&args, &dir));
    let bytes = std::fs::read(dir.join("m.uwm")).expect("model");
    let model = Model::from_bytes(&bytes).expect("reads back");
    assert!(model.agent_id);
    assert_eq!(model.net.layers[0].inputs, 28);
    assert_eq!(
        model.target_net.as_ref().expect("a target").layers[0].inputs,
        25
    );
    let o = uwhunt(
        &[
            "eval",
            "--model",
            "m.uwm",
            "--episodes",
            "3",
            "--set",
            "policy.target=dqn",
            "--json",
        ],
        &dir,
    );
    ok(&o);
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).expect("--json is JSON");
    assert_eq!(v["episodes"], 3);
    let rec = [
        "record",
        "--model",
        "m.uwm",
        "--episodes",
        "2",
        "--set",
        "policy.target=dqn",
        "-o",
        "r.mcap",
    ];
    ok(&uwhunt(&rec, &dir));
    ok(&uwhunt(&["replay", "r.mcap"], &dir));
    let mut wrong = model;
    wrong.agent_id = false;
    let err = Model::from_bytes(&wrong.to_bytes()).expect_err("the network does not fit");
    assert!(err.to_string().contains("28 inputs"), "{err}");
}

/// `dqn.select_every` from the command line: the summary names the selected network, the model
/// file is that network (its episodes trained), the validations are in the training recording
/// (tools/check-external.sh validates them against the JSON Schema), it replays, and a resume
/// from a checkpoint
/// between validations writes the same model.
#[test]
fn model_selection_from_the_command_line_writes_the_selected_network_and_replays() {
    let dir = scratch("learn-select");
    let train = |out: &str, extra: &[&str]| {
        let mut args = vec!["train", "-o", out];
        for s in SMALL {
            args.extend(["--set", s]);
        }
        for s in [
            "dqn.select_every=2",
            "dqn.select_episodes=4",
            "scenario.max_slots=300",
        ] {
            args.extend(["--set", s]);
        }
        args.extend(extra);
        uwhunt(&args, &dir)
    };
    let o = train("m.uwm", &[]);
    ok(&o);
    let text = String::from_utf8_lossy(&o.stdout).to_string();
    assert!(
        text.contains("model selection: the network after episode"),
        "{text}"
    );
    let o = train("j.uwm", &["--json"]);
    ok(&o);
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).expect("--json is JSON");
    let best = v["last"]["validation"]["best_episode"]
        .as_u64()
        .expect("a selection");
    let model =
        Model::from_bytes(&std::fs::read(dir.join("m.uwm")).expect("model")).expect("reads");
    assert_eq!(u64::from(model.episodes_trained), best);
    assert_eq!(
        std::fs::read(dir.join("m.uwm")).expect("model"),
        std::fs::read(dir.join("j.uwm")).expect("model")
    );
    let bytes = std::fs::read(dir.join("m.train.mcap")).expect("recording");
    let (_, msgs) = uwhunt::record::read_messages(&bytes).expect("reads");
    let validations = msgs
        .iter()
        .filter(|m| m.channel == uwhunt::msg::Channel::TrainEpisode)
        .filter(|m| String::from_utf8_lossy(&m.data).contains("validation"))
        .count();
    assert_eq!(validations, 3, "after episodes 2, 4 and 6");
    ok(&uwhunt(&["replay", "m.train.mcap"], &dir));
    let o = uwhunt(
        &["train", "--resume", "m.ckpt/ep0000003.ckpt", "-o", "r.uwm"],
        &dir,
    );
    ok(&o);
    assert_eq!(
        std::fs::read(dir.join("m.uwm")).expect("model"),
        std::fs::read(dir.join("r.uwm")).expect("resumed model")
    );
}

/// `dqn.shield_m`: the model carries the shield (a model without one has no such key), every
/// run of the model applies it (the same network without it drives differently), and a run of
/// a shielded model replays from its recording alone.
#[test]
fn the_shield_travels_in_the_model_and_acts_in_its_runs() {
    let dir = scratch("learn-shield");
    let mut args = vec!["train", "-o", "m.uwm", "--checkpoint-every", "0"];
    for s in SMALL {
        args.extend(["--set", s]);
    }
    ok(&uwhunt(&args, &dir));
    let plain = std::fs::read(dir.join("m.uwm")).expect("model");
    assert!(!plain.windows(6).any(|w| w == b"shield"));
    args[2] = "s.uwm";
    args.extend(["--set", "dqn.shield_m=20"]);
    ok(&uwhunt(&args, &dir));
    let model =
        Model::from_bytes(&std::fs::read(dir.join("s.uwm")).expect("model")).expect("reads");
    let want = uwhunt::msg::Shield {
        distance_m: 20.0,
        horizon_s: 2.0,
        dead_reckon: true,
    };
    assert_eq!(model.shield, Some(want));
    let bare = Model {
        shield: None,
        ..model.clone()
    };
    std::fs::write(dir.join("bare.uwm"), bare.to_bytes()).expect("write");
    let record = |m: &str, out: &str| {
        let a = [
            "record",
            "--model",
            m,
            "--episodes",
            "2",
            "--set",
            "scenario.max_slots=60",
            "-o",
            out,
        ];
        ok(&uwhunt(&a, &dir));
        // The run's messages after /run/start (which embeds the model, shield and all).
        let bytes = std::fs::read(dir.join(out)).expect("recording");
        let (_, msgs) = uwhunt::record::read_messages(&bytes).expect("reads");
        msgs.into_iter()
            .filter(|m| m.channel != uwhunt::msg::Channel::RunStart)
            .map(|m| m.data)
            .collect::<Vec<_>>()
    };
    assert_ne!(
        record("s.uwm", "s.mcap"),
        record("bare.uwm", "bare.mcap"),
        "the model's shield is ignored"
    );
    std::fs::remove_file(dir.join("s.uwm")).expect("remove");
    ok(&uwhunt(&["replay", "s.mcap"], &dir));
}
