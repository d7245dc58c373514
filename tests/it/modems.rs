//! Real modems and real water (issue 25): the modem presets, the lossy scenario presets of
//! `recordings/` and what they lose, and the preset numbers where users meet them.

use uwhunt::config::{Config, Modem};
use uwhunt::core::world::Sink;
use uwhunt::msg::Message;
use uwhunt::policies::World;
use uwhunt::record::info::PacketTally;

use crate::cli::uwhunt;
use crate::{repo, scratch, text};

/// A sink that counts `/acoustic/packet` records and drops everything else.
#[derive(Default)]
struct Tally(PacketTally);

impl Sink for Tally {
    type Error = std::convert::Infallible;
    fn record(&mut self, _: u64, rec: &Message) -> Result<(), Self::Error> {
        if let Message::Packet(p) = rec {
            self.0.add(p);
        }
        Ok(())
    }
}

fn preset(name: &str) -> Config {
    let path = repo().join("recordings").join(format!("{name}.toml"));
    let text = std::fs::read_to_string(&path).expect("the preset reads");
    Config::from_toml(&text).unwrap_or_else(|e| panic!("{name}: {e}"))
}

/// The packets of `episodes` episodes of `cfg` (on two threads; counts add, so the order of
/// the episodes does not matter).
fn tally(cfg: &Config, episodes: u32) -> PacketTally {
    let world = World::new(cfg, None).expect("a scripted world");
    let halves: Vec<PacketTally> = std::thread::scope(|s| {
        let w = &world;
        let jobs: Vec<_> = (0..2u32)
            .map(|k| {
                s.spawn(move || {
                    let mut t = Tally::default();
                    for e in (k..episodes).step_by(2) {
                        let Ok(_) = w.run_episode(e, 0, &mut t);
                    }
                    t.0
                })
            })
            .collect();
        jobs.into_iter()
            .map(|j| j.join().expect("a worker"))
            .collect()
    });
    let mut all = PacketTally::default();
    for h in &halves {
        all.merge(h);
    }
    all
}

/// Each lossy scenario preset loses at least 10 % of its receptions over 200 episodes, by the
/// reasons it is built for: the slow modem by SNR (and nothing else), the crowded ALOHA channel
/// by collision and by half duplex (and not by SNR). The paper's link loses nothing.
#[test]
fn lossy_presets_lose_what_they_are_built_to_lose() {
    let slow = tally(&preset("slow-modem"), 200);
    let by = |t: &PacketTally, r: &str| t.lost_by_reason[r];
    assert!(slow.lost_share() >= 0.10, "slow-modem: {slow:?}");
    assert_eq!(by(&slow, "snr"), slow.lost, "slow-modem: {slow:?}");
    let crowd = tally(&preset("crowded-aloha"), 200);
    assert!(crowd.lost_share() >= 0.10, "crowded-aloha: {crowd:?}");
    assert!(
        by(&crowd, "collision") >= crowd.lost / 10 && by(&crowd, "half_duplex") >= crowd.lost / 10,
        "crowded-aloha: {crowd:?}"
    );
    assert_eq!(by(&crowd, "snr"), 0, "crowded-aloha: {crowd:?}");
    // The README's scenario table gives these numbers (at each preset's own seed).
    let readme = std::fs::read_to_string(repo().join("README.md")).unwrap();
    let pct = |x: u64, of: u64| format!("{:.0} %", 100.0 * x as f64 / of as f64);
    for (name, t, by_reason) in [
        ("slow-modem", &slow, "SNR".to_string()),
        (
            "crowded-aloha",
            &crowd,
            format!(
                "collision {}, half duplex {}",
                pct(by(&crowd, "collision"), crowd.lost),
                pct(by(&crowd, "half_duplex"), crowd.lost)
            ),
        ),
    ] {
        let cells = format!("| {:.1} % | {by_reason} |", 100.0 * t.lost_share());
        let row = readme
            .lines()
            .find(|l| l.starts_with(&format!("| `{name}`")))
            .unwrap_or_else(|| panic!("no README row for {name}"));
        assert!(
            row.contains(&cells),
            "{name}: README says {row:?}, the run {cells:?}"
        );
    }
    let tidal = tally(&preset("tidal-current"), 20);
    assert_eq!(tidal.lost, 0, "tidal-current: {tidal:?}");
    assert!(tidal.decoded > 0);
}

/// The slow modem's beliefs are 10 s old and more (the bar), from the episodes' own
/// mean belief age; the paper's link keeps them near 2 s.
#[test]
fn the_slow_modem_makes_beliefs_old() {
    let world = World::new(&preset("slow-modem"), None).unwrap();
    let ages: Vec<f64> = (0..10)
        .map(|e| {
            let Ok(s) = world.run_episode(e, 0, &mut uwhunt::core::world::NullSink);
            s.end.mean_belief_age_s
        })
        .collect();
    let mean = ages.iter().sum::<f64>() / ages.len() as f64;
    assert!(mean >= 10.0, "{ages:?}");
}

/// The scenario presets' goldens replay bit-identical, and record the same bytes with the
/// kernels forced onto every instruction set the CPU has.
#[test]
fn scenario_presets_replay_and_record_the_same_bytes_on_every_instruction_set() {
    use uwhunt::learn::nn::isa::Isa;
    let dir = scratch("modem-presets");
    for name in ["slow-modem", "crowded-aloha", "tidal-current"] {
        let golden = repo().join("recordings").join(format!("{name}.mcap"));
        let o = uwhunt(&["replay", golden.to_str().unwrap()], &dir);
        assert_eq!(o.status.code(), Some(0), "{name}: {}", text(&o));
        let want = std::fs::read(&golden).unwrap();
        let toml = repo().join("recordings").join(format!("{name}.toml"));
        for isa in Isa::ALL.iter().filter(|i| i.supported()) {
            let out = dir.join(format!("{name}.{}.mcap", isa.name()));
            let o = std::process::Command::new(env!("CARGO_BIN_EXE_uwhunt"))
                .args(["record", "--config", toml.to_str().unwrap(), "-o"])
                .arg(&out)
                .env("UWHUNT_ISA", isa.name())
                .output()
                .unwrap();
            assert_eq!(o.status.code(), Some(0), "{name} {isa}: {}", text(&o));
            assert!(
                std::fs::read(&out).unwrap() == want,
                "{name} {isa}: other bytes"
            );
        }
    }
    // The presets' hunters are scripted; the untrained DQN's on the slow modem run the network
    // kernels, and record the same bytes on every instruction set too.
    let toml = repo().join("recordings").join("slow-modem.toml");
    let mut first: Option<Vec<u8>> = None;
    for isa in Isa::ALL.iter().filter(|i| i.supported()) {
        let out = dir.join(format!("dqn.{}.mcap", isa.name()));
        let o = std::process::Command::new(env!("CARGO_BIN_EXE_uwhunt"))
            .args(["eval", "--untrained", "--episodes", "2", "--config"])
            .arg(&toml)
            .arg("-o")
            .arg(&out)
            .env("UWHUNT_ISA", isa.name())
            .output()
            .unwrap();
        assert_eq!(o.status.code(), Some(0), "{isa}: {}", text(&o));
        let bytes = std::fs::read(&out).unwrap();
        match &first {
            None => first = Some(bytes),
            Some(f) => assert!(*f == bytes, "{isa}: the untrained DQN's run differs"),
        }
    }
}

/// `uwhunt info` and `info --json` give a file's packets: emitted, decoded and lost by reason.
#[test]
fn info_counts_packets_by_reason() {
    let dir = scratch("modem-info");
    let golden = repo().join("recordings").join("crowded-aloha.mcap");
    let o = uwhunt(&["info", golden.to_str().unwrap(), "--json"], &dir);
    assert_eq!(o.status.code(), Some(0), "{}", text(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let p = &v["run"]["packets"];
    let bytes = std::fs::read(&golden).unwrap();
    let (_, msgs) = uwhunt::record::read_messages(&bytes).unwrap();
    let mut want = PacketTally::default();
    for m in msgs
        .iter()
        .filter(|m| m.channel == uwhunt::msg::Channel::Packet)
    {
        want.add(&rmp_serde::from_slice(&m.data).expect("a packet decodes"));
    }
    assert!(want.lost_by_reason["collision"] > 0 && want.lost_by_reason["half_duplex"] > 0);
    assert_eq!(p["emitted"], want.emitted);
    assert_eq!(p["decoded"], want.decoded);
    for (k, n) in &want.lost_by_reason {
        assert_eq!(p["lost_by_reason"][k], *n, "{k}");
    }
    let o = uwhunt(&["info", golden.to_str().unwrap()], &dir);
    let t = text(&o);
    let line = format!(
        "collision {}, drop 0, half_duplex {}, snr 0",
        want.lost_by_reason["collision"], want.lost_by_reason["half_duplex"]
    );
    assert!(t.contains(&line), "{t}");
}

/// Every preset's numbers appear in `config --print-default` under `acoustics.modem` and in the
/// README's modem table, each beside its source.
#[test]
fn preset_numbers_are_where_users_meet_them() {
    let dir = scratch("modem-docs");
    let o = uwhunt(&["config", "--print-default"], &dir);
    let printed = String::from_utf8_lossy(&o.stdout).into_owned();
    let readme = std::fs::read_to_string(repo().join("README.md")).unwrap();
    for m in Modem::ALL {
        let l = m.link();
        let (bitrate, overhead, f, b, sl) = (
            l.bitrate_bps,
            l.overhead_s,
            l.frequency_khz,
            l.bandwidth_khz,
            l.source_level_db,
        );
        let name = format!("\"{}\"", m.name());
        let line = printed
            .lines()
            .find(|l| l.starts_with("#   ") && l.contains(&name))
            .unwrap_or_else(|| panic!("{name} not under acoustics.modem"));
        let row = readme
            .lines()
            .find(|l| l.starts_with(&format!("| `{}`", m.name())))
            .unwrap_or_else(|| panic!("no README row for {name}"));
        let bitrate = format!("{}", (bitrate * 10.0).round() / 10.0);
        for n in [
            bitrate,
            format!("{overhead}"),
            format!("{f}"),
            format!("{b}"),
            format!("{sl}"),
        ] {
            assert!(
                line.contains(&format!(" {n}")),
                "{name}: {n} not in {line:?}"
            );
            assert!(row.contains(&format!(" {n}")), "{name}: {n} not in {row:?}");
        }
        if m != Modem::Paper {
            assert!(
                row.contains("http") || row.contains("et al."),
                "{row}: its source"
            );
        }
    }
    assert!(printed.contains("modem = \"paper\"") && printed.contains("fading = \"none\""));
}

/// `eval --table`: every scenario, delay model, hunter and target in one markdown file, the
/// same bytes at any thread count, each capture interval around its rate and inside [0, 1]; a
/// model that cannot play a scenario (another fleet size) is a row saying so, not an error.
#[test]
fn eval_table_covers_every_matchup_and_is_the_same_at_any_thread_count() {
    let dir = scratch("modem-table");
    let run = |args: &[&str]| {
        let o = uwhunt(args, &dir);
        assert_eq!(o.status.code(), Some(0), "{args:?}: {}", text(&o));
    };
    let small = ["--episodes", "3", "--set", "scenario.max_slots=40"];
    let mut a = vec!["eval", "--table", "a.md", "--threads", "1"];
    a.extend(small);
    run(&a);
    let mut b = vec!["eval", "--table", "b.md", "--threads", "2"];
    b.extend(small);
    run(&b);
    let ta = std::fs::read_to_string(dir.join("a.md")).unwrap();
    let tb = std::fs::read_to_string(dir.join("b.md")).unwrap();
    assert_eq!(ta.replace("a.md", "b.md"), tb);
    for name in ["paper", "slow-modem", "crowded-aloha", "tidal-current"] {
        assert!(ta.contains(&format!("\n## {name}\n")), "{name}");
    }
    let rows: Vec<&str> = ta
        .lines()
        .filter(|l| {
            l.starts_with("| none") || l.starts_with("| fixed") || l.starts_with("| acoustic")
        })
        .collect();
    assert_eq!(
        rows.len(),
        4 * 3 * 6 * 3,
        "scenarios x delays x hunters (pursuit, game, game (cbf), game (cbf, 10 s), random, \
         the untrained DQN) x targets"
    );
    for r in &rows {
        let cols: Vec<&str> = r.split('|').map(str::trim).collect();
        let nums: Vec<f64> = cols[4]
            .split(['[', ']', ',', ' '])
            .filter_map(|x| x.parse().ok())
            .collect();
        assert!(
            nums.len() == 3
                && 0.0 <= nums[1]
                && nums[1] <= nums[0]
                && nums[0] <= nums[2]
                && nums[2] <= 1.0,
            "{r}"
        );
    }
    // A model of three UUVs in the crowded scenario's four-UUV fleet.
    let mut t = vec![
        "train",
        "-o",
        "m.uwm",
        "--episodes",
        "2",
        "--checkpoint-every",
        "0",
    ];
    for s in crate::TINY_NET_SETS {
        t.extend(["--set", s]);
    }
    run(&t);
    let cfg = repo().join("recordings").join("crowded-aloha.toml");
    let mut c = vec!["eval", "--table", "c.md", "--model", "m.uwm", "--config"];
    c.push(cfg.to_str().unwrap());
    c.extend(small);
    run(&c);
    let tc = std::fs::read_to_string(dir.join("c.md")).unwrap();
    assert!(
        tc.contains("\n## crowded-aloha\n") && !tc.contains("## paper"),
        "{tc}"
    );
    assert_eq!(tc.matches("| dqn (m.uwm) |").count(), 9, "{tc}");
    assert!(tc.contains("| dqn (m.uwm) | flee | not run: "), "{tc}");
    // A scenario valid under its own delay model but not under `fixed` (fixed_slots beyond
    // max_slots, checked only under fixed) gives rows saying so, not a crash.
    std::fs::write(
        dir.join("odd.toml"),
        "[scenario]\nmax_slots = 20\n[delay]\nmodel = \"acoustic\"\nfixed_slots = 30\n",
    )
    .unwrap();
    run(&[
        "eval",
        "--table",
        "odd.md",
        "--config",
        "odd.toml",
        "--episodes",
        "2",
    ]);
    let odd = std::fs::read_to_string(dir.join("odd.md")).unwrap();
    assert_eq!(odd.matches("| fixed |").count(), 18, "{odd}");
    assert_eq!(
        odd.matches("not run: config key `delay.fixed_slots`")
            .count(),
        18,
        "{odd}"
    );
    // The keys the table sets itself are refused with --set (exit 2), naming what to use.
    for (set, instead) in [
        ("run.seed=5", "--seed"),
        ("policy.target=flee", "targets"),
        ("game.safety=cbf", "game rows"),
    ] {
        let o = uwhunt(&["eval", "--table", "x.md", "--set", set], &dir);
        assert_eq!(o.status.code(), Some(2), "{set}");
        assert!(text(&o).contains(instead), "{set}: {}", text(&o));
    }
    assert!(!dir.join("x.md").exists());
}

/// The committed `docs/matchups.md` is this version's table of the built-in scenarios (CI
/// generates it again and compares the bytes; this checks what can be checked cheaply).
#[test]
fn the_committed_matchup_table_is_this_versions() {
    let doc = std::fs::read_to_string(repo().join("docs").join("matchups.md")).unwrap();
    let head = format!(
        "Generated by `uwhunt eval --table docs/matchups.md` (uwhunt {})",
        env!("CARGO_PKG_VERSION")
    );
    assert!(doc.contains(&head), "regenerate docs/matchups.md");
    for (name, _) in uwhunt::experiment::matchups::SCENARIO_PRESETS {
        assert!(doc.contains(&format!("\n## {name}\n")), "{name}");
    }
}
