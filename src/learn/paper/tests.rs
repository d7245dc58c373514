use std::io::Write;

use super::*;
use crate::learn::kendall::consistency;

/// Writes past the test harness's capture: the calibration figures are meant to be read.
fn say(line: &str) {
    let _ = writeln!(std::io::stderr(), "{line}");
}

/// How many draws the calibration tests take: 1000 (the figure) by default.
fn draws() -> u32 {
    std::env::var("UWHUNT_CALIBRATION_DRAWS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(1000)
}

#[test]
fn smoothing() {
    let x = [1.0, 3.0, 5.0, 7.0];
    assert_eq!(smooth(&x, 2), vec![1.0, 2.0, 4.0, 6.0]);
}

/// Windowed kappa at the block ends of a synthetic run: P_i = S + 0.64 e_i (a shared term, as
/// P_i shares its episode length and outcome terms; kappa about 0.5), plus `rise(e)` added to
/// the UUVs' own terms' weight so that consistency grows when `rise` does.
fn synthetic_windowed(
    rng: &mut Stream,
    episodes: usize,
    window: usize,
    rise: impl Fn(usize) -> f64,
) -> Vec<Option<f64>> {
    let m = 3;
    let mut p: Vec<Vec<f64>> = (0..m).map(|_| Vec::with_capacity(episodes)).collect();
    for e in 0..episodes {
        let s = rng.normal();
        let noise = 0.64 * (1.0 - rise(e));
        for series in p.iter_mut() {
            series.push(s + noise * rng.normal());
        }
    }
    let mut out = vec![None; episodes];
    for j in 0..episodes / window {
        let tail: Vec<Vec<f64>> = p
            .iter()
            .map(|s| s[j * window..(j + 1) * window].to_vec())
            .collect();
        out[(j + 1) * window - 1] = Some(consistency(&tail).a);
    }
    out
}

#[test]
fn convergence_does_not_fire_on_noise_and_finds_a_rise() {
    let n = draws() / 5; // each draw is a 5000-episode run
    let mut rng = Stream::new(1, 0, "calibration-convergence");
    let mut false_fires = 0;
    for _ in 0..n {
        let w = synthetic_windowed(&mut rng, 5000, 200, |_| 0.0);
        if convergence_episode(&w, 200).is_some() {
            false_fires += 1;
        }
    }
    let rate = f64::from(false_fires) / f64::from(n);
    // A rise of the consistency from about 0.5 to about 0.65 over the first 2000 episodes.
    let mut found = 0;
    let mut at = Vec::new();
    for _ in 0..n {
        let w = synthetic_windowed(&mut rng, 5000, 200, |e| 0.4 * (e.min(2000) as f64 / 2000.0));
        if let Some(c) = convergence_episode(&w, 200) {
            found += 1;
            at.push(f64::from(c));
        }
    }
    let power = f64::from(found) / f64::from(n);
    say(&format!(
        "convergence rule: fires on {false_fires} of {n} runs without learning ({:.1} %); finds a rise ending at episode 2000 in {:.1} % (median episode {:.0})",
        100.0 * rate,
        100.0 * power,
        stats::quantile(&at, 0.5).unwrap_or(f64::NAN)
    ));
    assert!(
        rate <= 0.05 + 2.0 * (0.05f64 * 0.95 / f64::from(n)).sqrt(),
        "{rate}"
    );
    assert!(power >= 0.8, "{power}");
    // Too short to tell.
    let w = synthetic_windowed(&mut rng, 1000, 200, |e| e as f64 / 1000.0);
    assert_eq!(convergence_episode(&w, 200), None);
}

#[test]
fn hinge_finds_the_break() {
    let y = [0.0, 1.0, 2.0, 3.0, 3.0, 3.0, 3.0, 3.0];
    let (c, f) = hinge_sup_f(&y).expect("fits");
    assert_eq!(c, 3);
    assert!(f.is_infinite());
    assert!(hinge_critical_value(8) > 1.0);
    assert_eq!(hinge_critical_value(8), hinge_critical_value(8));
}

const LEVELS: [f64; 4] = [0.0, 5.0, 10.0, 20.0];

/// Seed-level metrics of every (delay, level) of `seeds` seeds with no true difference unless
/// `plant` adds one: a seed offset shared by its cells, independent noise per cell.
fn synthetic_runs(
    rng: &mut Stream,
    seeds: u64,
    plant: impl Fn(&str, f64) -> (f64, f64, f64),
) -> Vec<SeedMetrics> {
    let mut out = Vec::new();
    for s in 0..seeds {
        let (uc, uk, ur) = (rng.normal(), rng.normal(), rng.normal());
        for delay in ["none", "acoustic"] {
            for &tau in &LEVELS {
                let (dc, dk, dr) = plant(delay, tau);
                let conv = 2500.0 + 300.0 * uc + 400.0 * rng.normal() + dc;
                out.push(SeedMetrics {
                    delay: delay.into(),
                    tau_max_n: tau,
                    seed: s,
                    episodes: 5000,
                    convergence_episode: Some(conv.clamp(200.0, 5000.0) as u32),
                    final_kappa_window: Some(0.6 + 0.03 * uk + 0.05 * rng.normal() + dk),
                    final_reward: -80.0 + 5.0 * ur + 10.0 * rng.normal() - 3.0 * tau + dr,
                });
            }
        }
    }
    out
}

#[test]
fn claim_rules_are_calibrated_on_null_data_and_find_planted_effects() {
    let n = draws();
    let mut rng = Stream::new(2, 0, "calibration-claims");
    // Null: no delay effect, no disturbance effect on kappa, the same reward slope either way.
    let mut false_verdicts = [0u32; 4];
    for _ in 0..n {
        let claims = judge(&synthetic_runs(&mut rng, 10, |_, _| (0.0, 0.0, 0.0)));
        for (i, c) in claims.iter().enumerate() {
            if c.verdict != Verdict::Inconclusive {
                false_verdicts[i] += 1;
            }
        }
    }
    // Planted effects of 1.5 SDs of each claim's per-seed value (the SDs follow from the
    // generator: 400 per convergence, 0.05 per kappa, 10 per reward, levels 0, 5, 10, 20).
    let sxx: f64 = {
        let m = LEVELS.iter().sum::<f64>() / 4.0;
        LEVELS.iter().map(|t| (t - m) * (t - m)).sum()
    };
    let sd1 = 400.0 * 2f64.sqrt() / 2.0;
    let sd2 = 0.05 * 2f64.sqrt() / 2.0;
    let sd3 = 0.05 / 2f64.sqrt() / sxx.sqrt();
    let sd4 = 10.0 / sxx.sqrt() * 2f64.sqrt();
    type Plant = Box<dyn Fn(&str, f64) -> (f64, f64, f64)>;
    let plants: [Plant; 4] = [
        Box::new(move |d, _| (if d == "acoustic" { 1.5 * sd1 } else { 0.0 }, 0.0, 0.0)),
        Box::new(move |d, _| (0.0, if d == "acoustic" { 1.5 * sd2 } else { 0.0 }, 0.0)),
        Box::new(move |_, t| (0.0, -1.5 * sd3 * t, 0.0)),
        Box::new(move |d, t| (0.0, 0.0, if d == "acoustic" { -1.5 * sd4 * t } else { 0.0 })),
    ];
    let mut found = [0u32; 4];
    for (i, plant) in plants.iter().enumerate() {
        for _ in 0..n {
            let claims = judge(&synthetic_runs(&mut rng, 10, plant));
            if claims[i].verdict == Verdict::Supported {
                found[i] += 1;
            }
        }
    }
    for i in 0..4 {
        say(&format!(
            "claim {}: {} false verdicts in {n} null draws ({:.1} %); a planted 1.5-SD effect found in {:.1} % of {n} draws (10 seeds)",
            i + 1,
            false_verdicts[i],
            100.0 * f64::from(false_verdicts[i]) / f64::from(n),
            100.0 * f64::from(found[i]) / f64::from(n)
        ));
    }
    for i in 0..4 {
        assert!(
            f64::from(false_verdicts[i]) <= 0.05 * f64::from(n),
            "claim {}: {} false verdicts of {n}",
            i + 1,
            false_verdicts[i]
        );
        assert!(
            f64::from(found[i]) >= 0.8 * f64::from(n),
            "claim {}: planted effect found {} of {n}",
            i + 1,
            found[i]
        );
    }
}

#[test]
fn verdicts_follow_the_direction_and_one_seed_decides_nothing() {
    let mut rng = Stream::new(3, 0, "claims-direction");
    // The paper's picture, strongly: later convergence and larger kappa with delay, kappa
    // falling with the disturbance, rewards falling faster with delay.
    let paper = |d: &str, t: f64| {
        let ac = d == "acoustic";
        (
            if ac { 1500.0 } else { 0.0 },
            if ac { 0.2 } else { 0.0 } - 0.01 * t,
            if ac { -5.0 * t } else { 0.0 },
        )
    };
    let v: Vec<Verdict> = judge(&synthetic_runs(&mut rng, 12, paper))
        .iter()
        .map(|c| c.verdict)
        .collect();
    assert_eq!(v, vec![Verdict::Supported; 4]);
    let opposite = |d: &str, t: f64| {
        let ac = d == "acoustic";
        (
            if ac { -1500.0 } else { 0.0 },
            if ac { -0.2 } else { 0.0 } + 0.01 * t,
            if ac { 2.9 * t } else { 0.0 },
        )
    };
    let v: Vec<Verdict> = judge(&synthetic_runs(&mut rng, 12, opposite))
        .iter()
        .map(|c| c.verdict)
        .collect();
    assert_eq!(v, vec![Verdict::Contradicted; 4]);
    let one = judge(&synthetic_runs(&mut rng, 1, paper));
    for c in &one {
        assert_eq!(c.verdict, Verdict::Inconclusive);
        assert_eq!(c.p, 1.0);
        assert!(c.note.contains("one seed"), "{}", c.note);
    }
}
