use super::*;

/// Printed by `cargo test` (the calibration's figures): stderr, past the test harness's capture.
fn say(line: &str) {
    use std::io::Write as _;
    let _ = writeln!(std::io::stderr(), "{line}");
}

#[test]
fn iqm_cuts_a_quarter_at_each_end_as_scipy_trim_mean() {
    // scipy.stats.trim_mean([1..8], 0.25) = mean(3, 4, 5, 6) = 4.5; of 10 values 2 are cut.
    let x: Vec<f64> = (1..=8).map(f64::from).collect();
    assert_eq!(iqm(&x), Some(4.5));
    let y = [9.0, 1.0, 100.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, -50.0];
    assert_eq!(iqm(&y), Some((2.0 + 3.0 + 4.0 + 5.0 + 6.0 + 7.0) / 6.0));
    assert_eq!(iqm(&[3.0]), Some(3.0));
    assert_eq!(iqm(&[]), None);
}

#[test]
fn probability_of_improvement_counts_ties_as_half_and_averages_tasks() {
    let x = vec![vec![1.0, 2.0], vec![0.5]];
    let y = vec![vec![1.0, 0.0], vec![0.5]];
    // Task 0: pairs (1,1) tie, (1,0) win, (2,1) win, (2,0) win = 3.5 / 4; task 1: tie = 0.5.
    assert_eq!(
        probability_of_improvement(&x, &y),
        Some((3.5 / 4.0 + 0.5) / 2.0)
    );
    assert_eq!(probability_of_improvement(&y, &y), Some(0.5));
}

#[test]
fn a_performance_profile_counts_runs_strictly_above_tau() {
    let t = vec![vec![0.0, 0.5, 1.0, 1.0], vec![0.25, 0.75]];
    let p = performance_profile(&t, &[0.0, 0.5, 1.0]);
    assert_eq!(p, vec![(0.75 + 1.0) / 2.0, (0.5 + 0.5) / 2.0, 0.0]);
}

#[test]
fn bootstrap_intervals_stay_in_the_values_range_and_need_three_seeds() {
    let mut rng = Stream::new(1, 0, "stats-bootstrap");
    let rates = [0.0, 0.0, 0.05, 0.0, 0.1, 0.0, 0.0, 0.0, 0.02, 0.0];
    let e = bootstrap_mean(&rates, 0.95, &mut rng).expect("values");
    let (lo, hi) = (e.lo.expect("lo"), e.hi.expect("hi"));
    assert!(
        0.0 <= lo && lo <= e.value && e.value <= hi && hi <= 0.1,
        "{e:?}"
    );
    let two = bootstrap_mean(&[0.1, 0.2], 0.95, &mut rng).expect("values");
    assert!(two.lo.is_none() && two.hi.is_none());
    // The same stream gives the same interval.
    let again = bootstrap_mean(&rates, 0.95, &mut Stream::new(1, 0, "stats-bootstrap"));
    assert_eq!(again, Some(e));
    // A stratified IQM interval of rates stays in [0, 1] too.
    let tasks = vec![
        rates.to_vec(),
        vec![1.0, 0.9, 1.0, 0.8, 1.0, 1.0, 0.95, 1.0, 1.0, 0.7],
    ];
    let q = iqm_stratified(&tasks, 2000, 0.95, &mut rng).expect("values");
    assert!(
        0.0 <= q.lo.expect("lo") && q.hi.expect("hi") <= 1.0,
        "{q:?}"
    );
}

/// A five-level ladder of uneven steps (the first one drafted for `experiments/delay-dose.toml`,
/// which runs 0, 5, 10, 20, 30): the calibration's figures are for this ladder.
const LADDER: [f64; 5] = [0.0, 2.0, 5.0, 10.0, 20.0];

/// One synthetic experiment: per seed a response at every level of the ladder, a seed effect
/// (SD `seed_sd`), independent noise (SD `noise_sd`) and `total` change from the first level
/// to the last, linear in the level.
fn draw(
    rng: &mut Stream,
    seeds: usize,
    seed_sd: f64,
    noise_sd: f64,
    total: f64,
) -> Vec<Vec<Option<f64>>> {
    let span = LADDER[LADDER.len() - 1] - LADDER[0];
    (0..seeds)
        .map(|_| {
            let a = seed_sd * rng.normal();
            LADDER
                .iter()
                .map(|l| Some(a + total * (l - LADDER[0]) / span + noise_sd * rng.normal()))
                .collect()
        })
        .collect()
}

#[test]
fn the_trend_test_is_calibrated_on_null_data_and_finds_a_planted_trend() {
    let n: u32 = 1000;
    let alpha = 0.05;
    let mut rng = Stream::new(3, 0, "calibration-trend");
    let mut test_rng = Stream::new(3, 1, "stats-permutation");
    // Null: a seed effect and noise, no trend.
    let mut false_verdicts = 0u32;
    for _ in 0..n {
        let (_, p) = trend_test(&LADDER, &draw(&mut rng, 10, 0.7, 0.7, 0.0), &mut test_rng);
        if p < alpha {
            false_verdicts += 1;
        }
    }
    // A planted trend of 1.5 seed-SDs across the ladder (the SD of a response across seeds at
    // one level is 1 here, all of it noise: the hardest case for a per-seed slope).
    let mut found = 0u32;
    for _ in 0..n {
        let (slopes, p) = trend_test(&LADDER, &draw(&mut rng, 10, 0.0, 1.0, 1.5), &mut test_rng);
        if p < alpha && mean(&slopes).is_some_and(|m| m > 0.0) {
            found += 1;
        }
    }
    say(&format!(
        "trend test: {false_verdicts} false verdicts in {n} null draws ({:.1} %); a planted trend of 1.5 seed-SDs across the ladder {LADDER:?} found in {:.1} % of {n} draws (10 seeds)",
        100.0 * f64::from(false_verdicts) / f64::from(n),
        100.0 * f64::from(found) / f64::from(n)
    ));
    assert!(
        f64::from(false_verdicts) <= alpha * f64::from(n),
        "{false_verdicts} of {n}"
    );
    assert!(f64::from(found) >= 0.8 * f64::from(n), "{found} of {n}");
}

#[test]
fn a_seed_slope_skips_levels_without_a_response() {
    let s = seed_slope(&[0.0, 1.0, 2.0], &[Some(1.0), None, Some(3.0)]);
    assert_eq!(s, Some(1.0));
    assert_eq!(seed_slope(&[0.0, 1.0], &[Some(1.0), None]), None);
}

/// numpy's legacy generator (MT19937, `np.random.seed(int)`), and its `randint(0, n)`: a
/// masked draw, rejected until below n. Test-only: it replays rliable's resample indices.
struct Mt19937 {
    mt: [u32; 624],
    i: usize,
}

impl Mt19937 {
    fn new(seed: u32) -> Mt19937 {
        let mut mt = [0u32; 624];
        mt[0] = seed;
        for k in 1..624 {
            mt[k] = 1_812_433_253u32
                .wrapping_mul(mt[k - 1] ^ (mt[k - 1] >> 30))
                .wrapping_add(k as u32);
        }
        Mt19937 { mt, i: 624 }
    }
    fn next_u32(&mut self) -> u32 {
        if self.i >= 624 {
            for k in 0..624 {
                let y = (self.mt[k] & 0x8000_0000) | (self.mt[(k + 1) % 624] & 0x7fff_ffff);
                let mut v = self.mt[(k + 397) % 624] ^ (y >> 1);
                if y & 1 == 1 {
                    v ^= 0x9908_b0df;
                }
                self.mt[k] = v;
            }
            self.i = 0;
        }
        let mut y = self.mt[self.i];
        self.i += 1;
        y ^= y >> 11;
        y ^= (y << 7) & 0x9d2c_5680;
        y ^= (y << 15) & 0xefc6_0000;
        y ^ (y >> 18)
    }
    fn below(&mut self, n: u64) -> u64 {
        let max = (n - 1) as u32;
        let mut mask = max;
        for s in [1, 2, 4, 8, 16] {
            mask |= mask >> s;
        }
        loop {
            let v = self.next_u32() & mask;
            if v <= max {
                return u64::from(v);
            }
        }
    }
}

#[test]
fn mt19937_is_numpys_legacy_generator() {
    let mut g = Mt19937::new(0);
    let first: Vec<u32> = (0..5).map(|_| g.next_u32()).collect();
    assert_eq!(
        first,
        [2357136044, 2546248239, 3071714933, 3626093760, 2588848963]
    );
    // np.random.seed(0); np.random.choice(10, (10, 2))
    let mut g = Mt19937::new(0);
    let idx: Vec<u64> = (0..20).map(|_| g.below(10)).collect();
    assert_eq!(
        idx,
        [5, 0, 3, 3, 7, 9, 3, 5, 2, 4, 7, 6, 8, 8, 1, 6, 7, 7, 8, 1]
    );
}

#[test]
fn the_aggregate_views_equal_rliables_on_the_pinned_example() {
    // tools/rliable-example.json: CI's tools/check_rliable.py checks that rliable 1.2.0 gives
    // exactly these "expected" numbers on the same runs.
    let v: serde_json::Value =
        serde_json::from_str(include_str!("../../../tools/rliable-example.json")).expect("json");
    let runs = |k: &str| -> Vec<Vec<f64>> {
        let m: Vec<Vec<f64>> = serde_json::from_value(v[k].clone()).expect("runs x tasks");
        // As tasks (columns) of runs.
        (0..m[0].len())
            .map(|t| m.iter().map(|r| r[t]).collect())
            .collect()
    };
    let (x, y) = (runs("x"), runs("y"));
    let want = &v["expected"];
    let f = |k: &str| want[k].as_f64().expect("number");
    let all = |t: &[Vec<f64>]| t.iter().flatten().copied().collect::<Vec<f64>>();
    let close = |a: f64, b: f64, tol: f64| assert!((a - b).abs() <= tol, "{a} vs {b}");
    close(iqm(&all(&x)).expect("x"), f("iqm_x"), 1e-12);
    close(iqm(&all(&y)).expect("y"), f("iqm_y"), 1e-12);
    close(
        probability_of_improvement(&x, &y).expect("poi"),
        f("probability_of_improvement"),
        1e-12,
    );
    let taus: Vec<f64> = serde_json::from_value(v["taus"].clone()).expect("taus");
    let profile: Vec<f64> =
        serde_json::from_value(want["performance_profile_x"].clone()).expect("p");
    for (a, b) in performance_profile(&x, &taus).iter().zip(&profile) {
        close(*a, *b, 1e-12);
    }
    let mut mt = Mt19937::new(v["seed"].as_u64().expect("seed") as u32);
    let reps = v["reps"].as_u64().expect("reps") as u32;
    let e = iqm_stratified_with(&x, reps, 0.95, &mut |n| mt.below(n)).expect("interval");
    let ci: Vec<f64> = serde_json::from_value(want["ci_iqm_x"].clone()).expect("ci");
    close(e.lo.expect("lo"), ci[0], 1e-9);
    close(e.hi.expect("hi"), ci[1], 1e-9);
}
