//! The paper's four claims: the per-seed contrasts, the exact sign-flip test with Holm's
//! correction, and the verdicts.

use super::*;

/// A claim's verdict.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Verdict {
    Supported,
    Contradicted,
    Inconclusive,
}

impl Verdict {
    pub fn as_str(self) -> &'static str {
        match self {
            Verdict::Supported => "supported",
            Verdict::Contradicted => "contradicted",
            Verdict::Inconclusive => "inconclusive",
        }
    }
}

/// One of SPEC 12's claims, judged.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Claim {
    pub number: u32,
    pub text: String,
    /// What one seed contributes.
    pub per_seed: String,
    pub test: String,
    /// The per-seed values, in seed order.
    pub values: Vec<f64>,
    pub effect: Option<Interval>,
    /// Mean over sd of the per-seed values.
    pub standardized_effect: Option<f64>,
    pub p: f64,
    pub p_holm: f64,
    pub verdict: Verdict,
    /// Seeds an exact test at the Holm-corrected level needs for 80 % power at the observed
    /// standardized effect (normal approximation), when that effect is not 0.
    pub seeds_for_80_power: Option<u32>,
    /// The effect the paper reports, in the per-seed value's units, where it gives one (claim
    /// 1: 2300 - 1800 = 500 episodes of 5000, scaled to the run length).
    pub paper_effect: Option<f64>,
    /// Seeds for 80 % power at the paper's effect and the observed seed-to-seed SD.
    pub seeds_for_80_power_at_paper_effect: Option<u32>,
    pub note: String,
}

/// What the claims read of one modified-DQN run.
#[derive(Debug, Clone, PartialEq)]
pub struct SeedMetrics {
    pub delay: String,
    pub tau_max_n: f64,
    pub seed: u64,
    pub episodes: u32,
    pub convergence_episode: Option<u32>,
    pub final_kappa_window: Option<f64>,
    pub final_reward: f64,
}

impl SeedMetrics {
    pub fn of(u: &UnitResult) -> SeedMetrics {
        SeedMetrics {
            delay: u.delay.clone(),
            tau_max_n: u.tau_max_n,
            seed: u.seed,
            episodes: u.training.episodes,
            convergence_episode: u.training.convergence_episode,
            final_kappa_window: u.training.final_kappa_window_a,
            final_reward: u.training.final_reward_smoothed,
        }
    }
}

/// The four claims' per-seed values (seed order), from the modified-DQN runs.
pub fn claim_values(runs: &[SeedMetrics]) -> [Vec<f64>; 4] {
    let seeds: Vec<u64> = {
        let mut s: Vec<u64> = runs.iter().map(|r| r.seed).collect();
        s.sort_unstable();
        s.dedup();
        s
    };
    let mut levels: Vec<f64> = runs.iter().map(|r| r.tau_max_n).collect();
    levels.sort_by(f64::total_cmp);
    levels.dedup();
    let get = |seed: u64, delay: &str, tau: f64| {
        runs.iter()
            .find(|r| r.seed == seed && r.delay == delay && r.tau_max_n == tau)
    };
    let mut out: [Vec<f64>; 4] = Default::default();
    for &s in &seeds {
        let pairs: Vec<(&SeedMetrics, &SeedMetrics)> = levels
            .iter()
            .filter_map(|&t| Some((get(s, "none", t)?, get(s, "acoustic", t)?)))
            .collect();
        if pairs.is_empty() {
            continue;
        }
        let conv = |r: &SeedMetrics| f64::from(r.convergence_episode.unwrap_or(r.episodes));
        let d1: Vec<f64> = pairs.iter().map(|(a, b)| conv(b) - conv(a)).collect();
        out[0].extend(stats::mean(&d1));
        let d2: Vec<f64> = pairs
            .iter()
            .filter_map(|(a, b)| Some(b.final_kappa_window? - a.final_kappa_window?))
            .collect();
        out[1].extend(stats::mean(&d2));
        if pairs.len() >= 2 {
            let taus: Vec<f64> = pairs.iter().map(|(a, _)| a.tau_max_n).collect();
            let kappa: Option<Vec<f64>> = pairs
                .iter()
                .map(|(a, b)| Some(0.5 * (a.final_kappa_window? + b.final_kappa_window?)))
                .collect();
            if let Some(k) = kappa {
                out[2].extend(stats::slope(&taus, &k));
            }
            let rn: Vec<f64> = pairs.iter().map(|(a, _)| a.final_reward).collect();
            let ra: Vec<f64> = pairs.iter().map(|(_, b)| b.final_reward).collect();
            if let (Some(sn), Some(sa)) = (stats::slope(&taus, &rn), stats::slope(&taus, &ra)) {
                out[3].push(sa.abs() - sn.abs());
            }
        }
    }
    out
}

/// The claims' texts, what one seed contributes, and the sign the paper predicts.
pub(super) const CLAIMS: [(&str, &str, f64); 4] = [
    (
        "consistency converges later with delay (the paper: about episode 1800 with delta = 0, 2300 with delay, of 5000)",
        "convergence episode with acoustic delay minus without, mean over the disturbance levels (no convergence counts as the run's last episode)",
        1.0,
    ),
    (
        "kappa is larger with delay than without",
        "final windowed kappa (tau-a) with acoustic delay minus without, mean over the levels",
        1.0,
    ),
    (
        "smaller disturbances give better consistency",
        "least-squares slope of the final windowed kappa (mean of both delay models) on tau_max, per N",
        -1.0,
    ),
    (
        "disturbances have a larger effect on rewards when there is delay",
        "|slope of the final smoothed reward on tau_max| with acoustic delay minus without, per N",
        1.0,
    ),
];

/// Seeds for 80 % power of a two-sided test at level `alpha` for standardized effect `d`:
/// the normal approximation plus one seed for the t distribution's tails, and never fewer than
/// the exact sign-flip test needs to reach `alpha` at all (2 / 2^n <= alpha).
pub fn seeds_for_power(d: f64, alpha: f64) -> Option<u32> {
    if !(d.is_finite() && d != 0.0) {
        return None;
    }
    // Normal quantiles from the t quantile at a huge df.
    let z_a = stats::student_t_quantile(1.0 - alpha / 2.0, 1e9);
    let z_b = stats::student_t_quantile(0.8, 1e9);
    let n = ((z_a + z_b) / d.abs()).powi(2) + 1.0;
    let exact_min = (1..64).find(|&k| 2.0 / 2f64.powi(k) <= alpha).unwrap_or(64);
    Some((libm::ceil(n).clamp(2.0, 1e6) as u32).max(exact_min as u32))
}

/// Judges SPEC 12's four claims on the modified-DQN runs (see the module's rules).
pub fn judge(runs: &[SeedMetrics]) -> Vec<Claim> {
    let values = claim_values(runs);
    let episodes = runs.iter().map(|r| r.episodes).max().unwrap_or(5000);
    let mut rng = Stream::new(0, RUN_SCOPE, "paper-sign-flip");
    let p: Vec<f64> = values
        .iter()
        .map(|v| stats::sign_flip_p(v, &mut rng))
        .collect();
    let p_holm = stats::holm(&p);
    let mut out = Vec::new();
    for (i, ((text, per_seed, sign), v)) in CLAIMS.iter().zip(values).enumerate() {
        let effect = stats::t_interval(&v, LEVEL);
        let mean = effect.map_or(0.0, |e| e.mean);
        let d = effect.and_then(|e| e.sd.filter(|s| *s > 0.0).map(|s| e.mean / s));
        let verdict = if p_holm[i] < ALPHA && mean * sign > 0.0 {
            Verdict::Supported
        } else if p_holm[i] < ALPHA && mean * sign < 0.0 {
            Verdict::Contradicted
        } else {
            Verdict::Inconclusive
        };
        let note = match v.len() {
            0 => "no seed has the cells this claim compares".to_string(),
            1 => "one seed: no test can decide, so the verdict is inconclusive".to_string(),
            n if 2.0 / f64::from(1u32 << n.min(20)) >= ALPHA / 4.0 => format!(
                "{n} seeds: even the most extreme outcome has p >= {:.4}, so no verdict can pass the Holm level",
                2.0 / f64::from(1u32 << n.min(20))
            ),
            _ => String::new(),
        };
        out.push(Claim {
            number: i as u32 + 1,
            text: text.to_string(),
            per_seed: per_seed.to_string(),
            test:
                "exact sign-flip test of mean 0 over seeds (two-sided), Holm across the four claims"
                    .into(),
            effect,
            standardized_effect: d,
            p: p[i],
            p_holm: p_holm[i],
            verdict,
            seeds_for_80_power: d.and_then(|d| seeds_for_power(d, ALPHA / 4.0)),
            paper_effect: (i == 0).then_some(500.0 * f64::from(episodes) / 5000.0),
            seeds_for_80_power_at_paper_effect: (i == 0)
                .then(|| {
                    let sd = effect.and_then(|e| e.sd).filter(|s| *s > 0.0)?;
                    seeds_for_power(500.0 * f64::from(episodes) / 5000.0 / sd, ALPHA / 4.0)
                })
                .flatten(),
            note,
            values: v,
        });
    }
    out
}
