//! The analysis of the paper's Fig. 3 grid (SPEC 12): smoothing, convergence episodes, the
//! per-configuration table and the verdict on each of the paper's four claims. Pure: it takes
//! the training curves and evaluation numbers and returns values and text.

use serde::{Deserialize, Serialize};

use super::kendall::kendall;

/// SPEC 12's smoothing window (moving average).
pub const SMOOTH_WINDOW: usize = 100;

/// "Converged": the smoothed curve stays within this fraction of its final value.
pub const CONVERGENCE_BAND: f64 = 0.05;

/// A trailing moving average over at most `window` points (fewer at the start).
pub fn smooth(x: &[f64], window: usize) -> Vec<f64> {
    let mut out = Vec::with_capacity(x.len());
    let mut sum = 0.0;
    for i in 0..x.len() {
        sum += x[i];
        if i >= window {
            sum -= x[i - window];
        }
        out.push(sum / (i + 1).min(window) as f64);
    }
    out
}

/// The first episode after which `smoothed` stays within [`CONVERGENCE_BAND`] of its final
/// value (relative; absolute when the final value is 0). None for an empty curve.
pub fn convergence_episode(smoothed: &[f64]) -> Option<usize> {
    let last = *smoothed.last()?;
    let band = CONVERGENCE_BAND * last.abs();
    let mut k = smoothed.len();
    while k > 0 && (smoothed[k - 1] - last).abs() <= band {
        k -= 1;
    }
    Some(k)
}

/// One cell of the grid: its configuration and what was measured.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CellResult {
    pub name: String,
    /// "none" or "acoustic".
    pub delay: String,
    pub tau_max_n: f64,
    /// "modified" (delay-aware) or "baseline".
    pub variant: String,
    pub episodes: u32,
    pub model_hash: String,
    /// Convergence episode of the smoothed cumulative kappa (tau-a).
    pub convergence_episode: Option<u32>,
    pub final_kappa_a: Option<f64>,
    pub final_kappa_b: Option<f64>,
    pub final_kappa_window_a: Option<f64>,
    /// Over the last `tail` training episodes.
    pub tail: u32,
    pub train_capture_rate: f64,
    pub train_mean_capture_slots: Option<f64>,
    /// The smoothed episode reward at the end of training.
    pub final_reward_smoothed: f64,
    pub reward_convergence_episode: Option<u32>,
    /// Greedy evaluation of the trained model and of the untrained network.
    pub eval_episodes: u32,
    pub eval_capture_rate: f64,
    pub eval_mean_capture_slots: Option<f64>,
    pub eval_collisions: u32,
    pub eval_escapes: u32,
    pub untrained_capture_rate: f64,
}

/// A claim's verdict.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Verdict {
    Supported,
    NotSupported,
    Inconclusive,
}

impl Verdict {
    pub fn as_str(self) -> &'static str {
        match self {
            Verdict::Supported => "supported",
            Verdict::NotSupported => "not supported",
            Verdict::Inconclusive => "inconclusive",
        }
    }
}

/// One of SPEC 12's claims, judged.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Claim {
    pub number: u32,
    pub text: String,
    pub verdict: Verdict,
    pub evidence: String,
}

fn mean(v: impl Iterator<Item = f64>) -> Option<f64> {
    let (s, n) = v.fold((0.0, 0usize), |(s, n), x| (s + x, n + 1));
    (n > 0).then(|| s / n as f64)
}

fn fmt(x: Option<f64>, digits: usize) -> String {
    x.map_or("-".into(), |v| format!("{v:.digits$}"))
}

/// The modified-DQN cells of one delay model, in disturbance order.
fn modified<'a>(cells: &'a [CellResult], delay: &str) -> Vec<&'a CellResult> {
    let mut v: Vec<&CellResult> = cells
        .iter()
        .filter(|c| c.delay == delay && c.variant == "modified")
        .collect();
    v.sort_by(|a, b| a.tau_max_n.total_cmp(&b.tau_max_n));
    v
}

/// Judges SPEC 12's four claims on the modified-DQN cells. The thresholds (stated in each
/// claim's evidence) are this platform's choice: SPEC 12 asks for a verdict, not a test.
pub fn judge(cells: &[CellResult]) -> Vec<Claim> {
    let none = modified(cells, "none");
    let ac = modified(cells, "acoustic");
    let episodes = cells.first().map_or(1, |c| c.episodes).max(1);
    let margin_ep = (f64::from(episodes) * 0.025).max(1.0);
    let conv = |v: &[&CellResult]| {
        mean(
            v.iter()
                .filter_map(|c| c.convergence_episode.map(f64::from)),
        )
    };
    let kap = |v: &[&CellResult]| mean(v.iter().filter_map(|c| c.final_kappa_a));
    let mut claims = Vec::new();

    // 1. Convergence: about 1800 with delta = 0, about 2300 with delay (later with delay).
    let (c0, c1) = (conv(&none), conv(&ac));
    let v1 = match (c0, c1) {
        (Some(a), Some(b)) if b - a > margin_ep => Verdict::Supported,
        (Some(a), Some(b)) if a - b > margin_ep => Verdict::NotSupported,
        _ => Verdict::Inconclusive,
    };
    claims.push(Claim {
        number: 1,
        text: "consistency converges at about episode 1800 with delta = 0 and about 2300 with delay".into(),
        verdict: v1,
        evidence: format!(
            "mean convergence episode of the smoothed cumulative kappa over the disturbance levels: {} (delta = 0) vs {} (acoustic delay); the paper: 1800 vs 2300 of 5000. Judged on the order (delay later by more than {:.0} episodes, 2.5 % of the run), since the absolute episodes depend on the run length ({episodes} here).",
            fmt(c0, 0),
            fmt(c1, 0),
            margin_ep
        ),
    });

    // 2. kappa larger with delay.
    let (k0, k1) = (kap(&none), kap(&ac));
    let v2 = match (k0, k1) {
        (Some(a), Some(b)) if b - a > 0.02 => Verdict::Supported,
        (Some(a), Some(b)) if a - b > 0.02 => Verdict::NotSupported,
        _ => Verdict::Inconclusive,
    };
    claims.push(Claim {
        number: 2,
        text: "kappa is larger with delay than without".into(),
        verdict: v2,
        evidence: format!(
            "mean final cumulative kappa (tau-a) over the disturbance levels: {} (delta = 0) vs {} (acoustic delay); a difference under 0.02 counts as inconclusive.",
            fmt(k0, 4),
            fmt(k1, 4)
        ),
    });

    // 3. Smaller disturbances, better consistency: the rank correlation of tau_max and kappa.
    let trend = |v: &[&CellResult]| -> Option<f64> {
        let pts: Vec<(f64, f64)> = v
            .iter()
            .filter_map(|c| c.final_kappa_a.map(|k| (c.tau_max_n, k)))
            .collect();
        if pts.len() < 2 {
            return None;
        }
        let (x, y): (Vec<f64>, Vec<f64>) = pts.into_iter().unzip();
        let t = kendall(&x, &y).b;
        t.is_finite().then_some(t)
    };
    let (t0, t1) = (trend(&none), trend(&ac));
    let v3 = match (t0, t1) {
        (Some(a), Some(b)) if a <= -0.5 && b <= -0.5 => Verdict::Supported,
        (Some(a), Some(b)) if a >= 0.5 && b >= 0.5 => Verdict::NotSupported,
        (Some(_), Some(_)) => Verdict::Inconclusive,
        _ => Verdict::Inconclusive,
    };
    let series = |v: &[&CellResult]| {
        v.iter()
            .map(|c| format!("{} N: {}", c.tau_max_n, fmt(c.final_kappa_a, 4)))
            .collect::<Vec<_>>()
            .join(", ")
    };
    claims.push(Claim {
        number: 3,
        text: "smaller disturbances give better consistency".into(),
        verdict: v3,
        evidence: format!(
            "final kappa by disturbance, delta = 0: {}; acoustic: {}. Kendall tau-b of (tau_max, kappa): {} and {}; supported when both are <= -0.5, not supported when both are >= 0.5.",
            series(&none),
            series(&ac),
            fmt(t0, 2),
            fmt(t1, 2)
        ),
    });

    // 4. Disturbances affect rewards more with delay: the spread of the final reward.
    let spread = |v: &[&CellResult]| -> Option<f64> {
        let r: Vec<f64> = v.iter().map(|c| c.final_reward_smoothed).collect();
        let hi = r.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let lo = r.iter().copied().fold(f64::INFINITY, f64::min);
        (r.len() >= 2).then_some(hi - lo)
    };
    let (s0, s1) = (spread(&none), spread(&ac));
    let v4 = match (s0, s1) {
        (Some(a), Some(b)) if b > 1.1 * a => Verdict::Supported,
        (Some(a), Some(b)) if a > 1.1 * b => Verdict::NotSupported,
        _ => Verdict::Inconclusive,
    };
    claims.push(Claim {
        number: 4,
        text: "disturbances have a larger effect on rewards when there is delay".into(),
        verdict: v4,
        evidence: format!(
            "spread (max - min over the disturbance levels) of the final smoothed episode reward: {} (delta = 0) vs {} (acoustic delay); supported when the delayed spread is over 1.1 times the other.",
            fmt(s0, 3),
            fmt(s1, 3)
        ),
    });
    claims
}

/// The report's markdown: a table per delay model, the learning evidence, and the claims.
pub fn report_markdown(cells: &[CellResult], claims: &[Claim], header: &str) -> String {
    let mut s = String::new();
    s.push_str("# uwhunt paper: Fig. 3 reproduced\n\n");
    s.push_str(header);
    s.push('\n');
    for delay in ["none", "acoustic"] {
        let mut rows: Vec<&CellResult> = cells.iter().filter(|c| c.delay == delay).collect();
        if rows.is_empty() {
            continue;
        }
        rows.sort_by(|a, b| {
            a.tau_max_n
                .total_cmp(&b.tau_max_n)
                .then(b.variant.cmp(&a.variant))
        });
        s.push_str(&format!(
            "\n## delta: {}\n\n| tau_max (N) | DQN | convergence episode | final kappa (tau-a) | final kappa (tau-b) | windowed kappa | capture rate (last {} training episodes) | mean capture time (slots) | final reward (smoothed) | eval capture rate (greedy, {} episodes) | eval capture time | untrained capture rate |\n|---|---|---|---|---|---|---|---|---|---|---|---|\n",
            if delay == "none" { "0 (delay model none)" } else { "acoustic" },
            rows[0].tail,
            rows[0].eval_episodes
        ));
        for c in rows {
            s.push_str(&format!(
                "| {} | {} | {} | {} | {} | {} | {:.3} | {} | {:.2} | {:.3} | {} | {:.3} |\n",
                c.tau_max_n,
                c.variant,
                c.convergence_episode.map_or("-".into(), |e| e.to_string()),
                fmt(c.final_kappa_a, 4),
                fmt(c.final_kappa_b, 4),
                fmt(c.final_kappa_window_a, 4),
                c.train_capture_rate,
                fmt(c.train_mean_capture_slots, 1),
                c.final_reward_smoothed,
                c.eval_capture_rate,
                fmt(c.eval_mean_capture_slots, 1),
                c.untrained_capture_rate
            ));
        }
    }
    s.push_str("\n## The paper's claims (SPEC 12)\n\n");
    for c in claims {
        s.push_str(&format!(
            "{}. **{}**: {}. {}\n",
            c.number,
            c.text,
            c.verdict.as_str(),
            c.evidence
        ));
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn smoothing_and_convergence() {
        let x = [1.0, 3.0, 5.0, 7.0];
        assert_eq!(smooth(&x, 2), vec![1.0, 2.0, 4.0, 6.0]);
        // Rises, then flat at 1.0 from index 5 (within 5 % from index 4: 0.96).
        let c = [0.0, 0.2, 0.5, 0.8, 0.96, 1.0, 1.0, 1.01];
        assert_eq!(convergence_episode(&c), Some(4));
        assert_eq!(convergence_episode(&[]), None);
        assert_eq!(convergence_episode(&[2.0]), Some(0));
    }

    fn cell(delay: &str, tau: f64, kappa: f64, conv: u32, reward: f64) -> CellResult {
        CellResult {
            name: format!("{delay}-{tau}"),
            delay: delay.into(),
            tau_max_n: tau,
            variant: "modified".into(),
            episodes: 1000,
            model_hash: String::new(),
            convergence_episode: Some(conv),
            final_kappa_a: Some(kappa),
            final_kappa_b: Some(kappa),
            final_kappa_window_a: Some(kappa),
            tail: 100,
            train_capture_rate: 0.5,
            train_mean_capture_slots: Some(90.0),
            final_reward_smoothed: reward,
            reward_convergence_episode: None,
            eval_episodes: 200,
            eval_capture_rate: 0.5,
            eval_mean_capture_slots: None,
            eval_collisions: 0,
            eval_escapes: 0,
            untrained_capture_rate: 0.0,
        }
    }

    #[test]
    fn claims_follow_the_numbers() {
        // The paper's picture: delay converges later, with a larger kappa, kappa falls with
        // the disturbance, and rewards spread more with delay.
        let paper = vec![
            cell("none", 0.0, 0.50, 360, 10.0),
            cell("none", 10.0, 0.45, 360, 9.5),
            cell("acoustic", 0.0, 0.60, 460, 10.0),
            cell("acoustic", 10.0, 0.55, 460, 8.0),
        ];
        let v: Vec<Verdict> = judge(&paper).iter().map(|c| c.verdict).collect();
        assert_eq!(v, vec![Verdict::Supported; 4]);
        // The opposite picture.
        let opposite = vec![
            cell("none", 0.0, 0.60, 460, 10.0),
            cell("none", 10.0, 0.65, 460, 8.0),
            cell("acoustic", 0.0, 0.50, 360, 10.0),
            cell("acoustic", 10.0, 0.55, 360, 9.5),
        ];
        let v: Vec<Verdict> = judge(&opposite).iter().map(|c| c.verdict).collect();
        assert_eq!(v, vec![Verdict::NotSupported; 4]);
        let md = report_markdown(&paper, &judge(&paper), "header\n");
        assert!(md.contains("| 10 | modified | 460 |"), "{md}");
        assert!(md.contains("1. **consistency converges"));
    }
}
