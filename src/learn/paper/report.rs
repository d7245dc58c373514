//! The report's text: the Markdown report of the grid, with its pursuit and target sections.

use super::*;

/// The report's markdown: the tables with their reference rows, the conditions, the claims.
pub fn report_markdown(
    header: &str,
    rows: &[Row],
    conditions: &[ConditionRow],
    claims: &[Claim],
    plots: &[(String, String)],
    sections: &[String],
) -> String {
    let mut s = String::new();
    s.push_str("# uwhunt paper: Fig. 3 reproduced\n\n");
    s.push_str(header);
    s.push('\n');
    s.push_str(&delay_tables(rows));
    s.push_str(&spread_table(rows));
    s.push_str(&conditions_table(conditions));
    for extra in sections {
        s.push_str(extra);
    }
    s.push_str(&claims_section(claims));
    s.push_str(&plots_section(plots));

    s
}

/// The per-delay tables of the cells and reference teams.
fn delay_tables(rows: &[Row]) -> String {
    let mut s = String::new();
    let f = fmt_interval;
    let mut delays: Vec<&str> = rows.iter().map(|r| r.delay.as_str()).collect();
    delays.dedup();
    for d in delays {
        s.push_str(&format!(
            "\n## delta: {}\n\nMean over seeds [95 % t interval]. Training columns are the end of each training run (epsilon-greedy); eval columns are the greedy evaluation episodes.\n\n| tau_max (N) | team | seeds | converged | convergence episode | final windowed kappa | final cumulative kappa | final reward (smoothed) | eval capture rate | eval capture time (slots) | eval kappa | eval reward |\n|---|---|---|---|---|---|---|---|---|---|---|---|\n",
            if d == "none" { "0 (delay model none)" } else { d }
        ));
        for r in rows.iter().filter(|r| r.delay == d) {
            s.push_str(&format!(
                "| {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} |\n",
                r.tau_max_n,
                r.team,
                r.seeds,
                r.converged
                    .map_or("-".into(), |c| format!("{c}/{}", r.seeds)),
                f(r.convergence_episode.as_ref(), 0),
                f(r.final_kappa_window.as_ref(), 4),
                f(r.final_kappa.as_ref(), 4),
                f(r.final_reward.as_ref(), 2),
                f(r.eval_capture_rate.as_ref(), 3),
                f(r.eval_capture_slots.as_ref(), 1),
                f(r.eval_kappa.as_ref(), 4),
                f(r.eval_reward.as_ref(), 2),
            ));
        }
    }
    s
}

/// The seed-to-seed spread of the DQN metrics (with two seeds or more).
fn spread_table(rows: &[Row]) -> String {
    let mut s = String::new();
    let spread: Vec<&Row> = rows
        .iter()
        .filter(|r| (r.team == "modified" || r.team == "baseline") && r.seeds >= 2)
        .collect();
    if !spread.is_empty() {
        s.push_str("\n## Seed-to-seed spread\n\nThe standard deviation across seeds of each DQN metric (what a single-seed comparison is up against).\n\n| delay | tau_max (N) | DQN | seeds | convergence episode | final windowed kappa | final reward | eval capture rate | eval kappa | eval reward |\n|---|---|---|---|---|---|---|---|---|---|\n");
        let sd = |i: &Option<Interval>, digits: usize| {
            i.and_then(|i| i.sd)
                .map_or("-".to_string(), |v| format!("{v:.digits$}"))
        };
        for r in spread {
            s.push_str(&format!(
                "| {} | {} | {} | {} | {} | {} | {} | {} | {} | {} |\n",
                r.delay,
                r.tau_max_n,
                r.team,
                r.seeds,
                sd(&r.convergence_episode, 0),
                sd(&r.final_kappa_window, 4),
                sd(&r.final_reward, 2),
                sd(&r.eval_capture_rate, 3),
                sd(&r.eval_kappa, 4),
                sd(&r.eval_reward, 2),
            ));
        }
    }
    s
}

/// The conditions measured from the pursuit team's evaluation episodes.
fn conditions_table(conditions: &[ConditionRow]) -> String {
    let mut s = String::new();
    let f = fmt_interval;
    if !conditions.is_empty() {
        s.push_str("\n## Conditions (measured from the pursuit team's evaluation episodes)\n\nBelief ages: every UUV's beliefs of every other node at every decision. delta: the paper's average delay (Eq. 7) at the decisions, in s and in whole slots. RMS displacement: distance of the UUVs from where the same episodes (same seed and policy) put them without disturbance, over the slots both runs reach. Mean over seeds [95 % interval]; packet counts summed over seeds.\n\n| delay | tau_max (N) | seeds | belief age mean (s) | p50 (s) | p95 (s) | packets emitted | decoded | lost (by reason) | delta (s) | delta (slots) | RMS displacement (m) |\n|---|---|---|---|---|---|---|---|---|---|---|---|\n");
        for c in conditions {
            let lost = if c.packets_lost.is_empty() {
                "0".to_string()
            } else {
                c.packets_lost
                    .iter()
                    .map(|(k, v)| format!("{k} {v}"))
                    .collect::<Vec<_>>()
                    .join(", ")
            };
            s.push_str(&format!(
                "| {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} |\n",
                c.delay,
                c.tau_max_n,
                c.seeds,
                f(c.belief_age_mean_s.as_ref(), 3),
                f(c.belief_age_p50_s.as_ref(), 3),
                f(c.belief_age_p95_s.as_ref(), 3),
                c.packets_emitted,
                c.packets_decoded,
                lost,
                f(c.delta_mean_s.as_ref(), 4),
                f(c.delta_mean_slots.as_ref(), 3),
                f(c.rms_displacement_m.as_ref(), 2),
            ));
        }
    }
    s
}

/// The paper's claims with their tests and verdicts.
fn claims_section(claims: &[Claim]) -> String {
    let mut s = String::new();
    s.push_str("\n## The paper's claims (SPEC 12)\n\nEach claim: one value per seed from the modified-DQN runs of that seed (paired across cells), the exact sign-flip test of mean 0 (two-sided), Holm's correction across the four claims at a family-wise 5 %. Supported or contradicted only when the corrected p is under 0.05, by the sign of the mean; inconclusive otherwise. The rules were fixed, and calibrated on null data (at most 5 % false verdicts per claim; a planted effect of 1.5 seed-SDs found at least 80 % of the time with 10 seeds), before any result was seen.\n\n");
    for c in claims {
        s.push_str(&format!(
            "{}. **{}**: **{}**. Per seed: {}. {} seeds; mean {} (standardized {}); sign-flip p = {:.4}, Holm p = {:.4}.{}{}\n",
            c.number,
            c.text,
            c.verdict.as_str(),
            c.per_seed,
            c.values.len(),
            fmt_interval(c.effect.as_ref(), 4),
            c.standardized_effect.map_or("-".into(), |d| format!("{d:.2}")),
            c.p,
            c.p_holm,
            c.seeds_for_80_power.map_or(String::new(), |n| format!(
                " At this effect, about {n} seeds would give 80 % power (normal approximation, at least the exact test's minimum)."
            )) + &c.seeds_for_80_power_at_paper_effect.map_or(String::new(), |n| format!(
                " At the paper's effect ({:.0} episodes) and this spread, about {n} seeds.",
                c.paper_effect.unwrap_or(0.0)
            )),
            if c.note.is_empty() {
                String::new()
            } else {
                format!(" Note: {}.", c.note)
            },
        ));
    }
    s
}

/// The figures beside the report.
fn plots_section(plots: &[(String, String)]) -> String {
    let mut s = String::new();
    if !plots.is_empty() {
        s.push_str("\n## Plots\n\n");
        for (title, file) in plots {
            s.push_str(&format!("![{title}]({file})\n\n"));
        }
    }
    s
}

/// Issue 11's reliability target: greedy capture rate at least this ...
pub const TARGET_CAPTURE_RATE: f64 = 0.9;
/// ... with at most this fraction of the evaluation episodes ending in a collision ...
pub const TARGET_COLLISION_RATE: f64 = 0.05;
/// ... and a mean capture time at most this many times pursuit's on the same episodes.
pub const TARGET_CAPTURE_TIME_RATIO: f64 = 1.3;

/// The DQN teams against pursuit, seed by seed (issue 11's reliability target): per cell and
/// variant, how many seeds reach a greedy capture rate of at least [`TARGET_CAPTURE_RATE`] with
/// at most [`TARGET_COLLISION_RATE`] collisions, the collision and escape rates, and the mean
/// capture time over pursuit's on the same evaluation episodes (paired by seed; against the
/// scripted target the pursuit team of the condition's references, against a learning target
/// the pursuit team facing the run's trained target). Empty without reference teams.
pub fn pursuit_section(units: &[UnitResult], refs: &[ReferenceResult]) -> String {
    let keys = run_groups(units.iter());
    let mut body = String::new();
    let f = fmt_interval;
    for (d, t, v) in keys {
        let g: Vec<&UnitResult> = units
            .iter()
            .filter(|u| u.delay == d && u.tau_max_n == t && u.variant == v)
            .collect();
        let pursuit = |u: &UnitResult| -> Option<OutcomeStats> {
            u.pursuit_vs_target.clone().or_else(|| {
                refs.iter()
                    .find(|r| r.delay == u.delay && r.tau_max_n == u.tau_max_n && r.seed == u.seed)
                    .map(|r| r.pursuit.clone())
            })
        };
        let rate = |e: &OutcomeStats, k: u32| f64::from(k) / f64::from(e.episodes.max(1));
        let ok = g
            .iter()
            .filter(|u| {
                u.eval.capture_rate >= TARGET_CAPTURE_RATE
                    && rate(&u.eval, u.eval.collisions) <= TARGET_COLLISION_RATE
            })
            .count();
        let ratios: Vec<f64> = g
            .iter()
            .filter_map(|u| Some(u.eval.mean_capture_slots? / pursuit(u)?.mean_capture_slots?))
            .collect();
        let within = ratios
            .iter()
            .filter(|r| **r <= TARGET_CAPTURE_TIME_RATIO)
            .count();
        let per_seed: Vec<String> = g
            .iter()
            .map(|u| {
                format!(
                    "s{} {:.2}/{:.2}",
                    u.seed,
                    u.eval.capture_rate,
                    rate(&u.eval, u.eval.collisions)
                )
            })
            .collect();
        body.push_str(&format!(
            "| {d} | {t} | {v} | {} | {ok}/{} | {} | {} | {} | {} | {within}/{} | {} |\n",
            g.len(),
            g.len(),
            f(interval(g.iter().map(|u| u.eval.capture_rate)).as_ref(), 3),
            f(
                interval(g.iter().map(|u| rate(&u.eval, u.eval.collisions))).as_ref(),
                3
            ),
            f(
                interval(g.iter().map(|u| rate(&u.eval, u.eval.escapes))).as_ref(),
                3
            ),
            f(stats::t_interval(&ratios, LEVEL).as_ref(), 2),
            ratios.len(),
            per_seed.join(", "),
        ));
    }
    if body.is_empty() || (refs.is_empty() && units.iter().all(|u| u.pursuit_vs_target.is_none())) {
        return String::new();
    }
    format!(
        "\n## The DQN against pursuit, seed by seed\n\nIssue 11's reliability target: a greedy capture rate of at least {TARGET_CAPTURE_RATE} with at most {} % of the evaluation episodes ending in a collision, on each seed, and a mean capture time within {TARGET_CAPTURE_TIME_RATIO}x pursuit's on the same evaluation episodes (the ratio is per seed, paired). Rates: mean over seeds [95 % t interval]; per seed: capture rate / collision rate.\n\n| delay | tau_max (N) | DQN | seeds | seeds meeting capture and collisions | capture rate | collision rate | escape rate | capture time / pursuit's | seeds within {TARGET_CAPTURE_TIME_RATIO}x | per seed |\n|---|---|---|---|---|---|---|---|---|---|---|\n{body}",
        TARGET_COLLISION_RATE * 100.0
    )
}

/// The learning target's section of the report (empty when every target was scripted): per
/// cell and DQN variant, over seeds, the end of training for both sides and how the trained
/// target holds against the trained hunters and against pursuit.
pub fn target_section(units: &[UnitResult]) -> String {
    let with: Vec<&UnitResult> = units
        .iter()
        .filter(|u| u.training.final_target_reward_smoothed.is_some())
        .collect();
    if with.is_empty() {
        return String::new();
    }
    let mut s = String::from(
        "\n## The learning target (policy.target = \"dqn\")\n\nThe target trained its own Q-network in the same run as the hunters (simultaneous training, its reward the negative of theirs). Training columns: the end of training (moving average of 100 episodes; capture rate over the last 500, exploring). Eval columns: greedy trained hunters against the greedy trained target, and the pursuit team against the same target, on the same evaluation episodes. Mean over seeds [95 % t interval]. The curves (hunter reward, target reward, capture rate) are in the plots below and in paper.rrd.\n\n| delay | tau_max (N) | DQN | seeds | hunter reward (smoothed) | target reward (smoothed) | training capture rate | eval capture rate | eval capture time (slots) | pursuit vs the target: capture rate | capture time (slots) |\n|---|---|---|---|---|---|---|---|---|---|---|\n",
    );
    let keys = run_groups(with.iter().copied());
    let f = fmt_interval;
    for (d, t, v) in keys {
        let g: Vec<&&UnitResult> = with
            .iter()
            .filter(|u| u.delay == d && u.tau_max_n == t && u.variant == v)
            .collect();
        let p: Vec<&OutcomeStats> = g
            .iter()
            .filter_map(|u| u.pursuit_vs_target.as_ref())
            .collect();
        s.push_str(&format!(
            "| {d} | {t} | {v} | {} | {} | {} | {} | {} | {} | {} | {} |\n",
            g.len(),
            f(
                interval(g.iter().map(|u| u.training.final_reward_smoothed)).as_ref(),
                2
            ),
            f(
                interval(
                    g.iter()
                        .filter_map(|u| u.training.final_target_reward_smoothed)
                )
                .as_ref(),
                2
            ),
            f(
                interval(g.iter().map(|u| u.training.tail_capture_rate)).as_ref(),
                3
            ),
            f(interval(g.iter().map(|u| u.eval.capture_rate)).as_ref(), 3),
            f(
                interval(g.iter().filter_map(|u| u.eval.mean_capture_slots)).as_ref(),
                1
            ),
            f(interval(p.iter().map(|e| e.capture_rate)).as_ref(), 3),
            f(
                interval(p.iter().filter_map(|e| e.mean_capture_slots)).as_ref(),
                1
            ),
        ));
    }
    s
}
