//! A mutation fuzzer for the readers, run in process: random byte flips, overwrites,
//! insertions, deletions and truncations of small recordings, each handed to every reader
//! (`read_messages`, `info`, `diff`, `replay`). None may panic or abort; each either reads the
//! intact prefix or returns an error. `UWHUNT_FUZZ_ITERS` sets the number of mutants (default
//! 400; CI runs 5000), `UWHUNT_SLOW_TESTS=1` makes the truncation test cut at every byte.

use uwhunt::core::rng::Stream;
use uwhunt::record::{Recording, diff::diff, info::describe, read_messages, replay::replay};

use crate::{config, record};

pub fn mutate(base: &[u8], rng: &mut Stream) -> Vec<u8> {
    let mut b = base.to_vec();
    for _ in 0..=rng.below(4) {
        if b.is_empty() {
            break;
        }
        let at = rng.below(b.len() as u64) as usize;
        match rng.below(6) {
            0 => b[at] ^= 1 << rng.below(8),
            1 => b[at] = rng.next_u64() as u8,
            2 => b.insert(at, rng.next_u64() as u8),
            3 => {
                b.remove(at);
            }
            4 => b.truncate(at),
            // Overwrite 8 bytes with an extreme length-like value.
            _ => {
                let v = [u64::MAX, u64::MAX / 2, 1 << 40, 0][rng.below(4) as usize].to_le_bytes();
                for (k, x) in v.iter().enumerate() {
                    if let Some(y) = b.get_mut(at + k) {
                        *y = *x;
                    }
                }
            }
        }
    }
    b
}

#[test]
fn mutated_recordings_never_panic_a_reader() {
    let iters: u64 = std::env::var("UWHUNT_FUZZ_ITERS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(400);
    let bases = [
        record(&config(&["run.episodes=1", "scenario.max_slots=15"]), false),
        record(
            &config(&["run.episodes=2", "scenario.max_slots=5", "delay.model=none"]),
            true,
        ),
    ];
    let mut rng = Stream::new(2026, 0, "fuzz");
    let (mut intact, mut refused) = (0u64, 0u64);
    for i in 0..iters {
        let base = &bases[(i % 2) as usize];
        let m = mutate(base, &mut rng);
        let read = read_messages(&m);
        let _ = describe(&m);
        let _ = diff(&m, base, 0.0, &[]);
        if let Ok(rec) = Recording::open(&m[..]) {
            let _ = replay(rec, None, |_| {});
        }
        if read.is_ok() {
            intact += 1
        } else {
            refused += 1
        }
    }
    assert_eq!(intact + refused, iters);
    assert!(
        refused > iters / 2,
        "most mutants are refused: {refused} of {iters}"
    );
}

#[test]
fn every_truncation_point_reads_its_intact_prefix() {
    let full = record(&config(&["run.episodes=1", "scenario.max_slots=3"]), false);
    let (_, all) = read_messages(&full).unwrap();
    // Every byte with UWHUNT_SLOW_TESTS=1 (CI sets it); every 11th byte otherwise.
    let step = if std::env::var("UWHUNT_SLOW_TESTS").is_ok_and(|v| v == "1") {
        1
    } else {
        11
    };
    for cut in (0..full.len()).step_by(step) {
        let part = &full[..cut];
        // Every reader returns, never panics; a prefix never yields more than the whole.
        let _ = describe(part);
        // diff and replay read through read_messages / Recording: a truncated file is refused.
        assert!(
            read_messages(part).is_err(),
            "cut {cut}: a truncated file is refused"
        );
        if let Ok(rec) = Recording::open(part) {
            let mut n = 0;
            for m in rec {
                match m {
                    Ok(m) => {
                        assert_eq!(m, all[n], "cut {cut}: message {n} of the prefix is intact");
                        n += 1;
                    }
                    Err(_) => break,
                }
            }
            assert!(n <= all.len());
        }
        if cut % 97 == 0 {
            assert!(diff(part, &full, 0.0, &[]).is_err(), "cut {cut}");
            if let Ok(rec) = Recording::open(part) {
                assert!(
                    replay(rec, None, |_| {}).is_err(),
                    "cut {cut}: a truncated file does not replay"
                );
            }
        }
    }
}

#[test]
fn foreign_files_are_refused_by_every_reader() {
    let good = record(&config(&["run.episodes=1", "scenario.max_slots=3"]), false);
    for entry in std::fs::read_dir(crate::shared_data().join("foreign-mcap")).unwrap() {
        let p = entry.unwrap().path();
        let bytes = std::fs::read(&p).unwrap();
        let name = p.display().to_string();
        assert!(read_messages(&bytes).is_err(), "{name}");
        assert!(diff(&bytes, &good, 0.0, &[]).is_err(), "{name}");
        assert!(diff(&good, &bytes, 0.0, &[]).is_err(), "{name}");
        assert!(Recording::open(&bytes[..]).is_err(), "{name}");
        if p.extension().is_some_and(|x| x == "mcap") {
            let report = describe(&bytes).unwrap();
            assert!(!report.uwhunt, "{name}");
        }
    }
}
