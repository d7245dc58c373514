//! Payoffs (SPEC 7, the paper's Eq. 9-14), per slot and per episode.

use serde::{Deserialize, Serialize};

use crate::config::PayoffCfg;

/// The running payoff terms of one slot.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct SlotPayoff {
    /// g_i^d per UUV (collision avoidance); +inf inside the safe radius.
    pub g_d: Vec<f64>,
    /// g_i^c per UUV (consistency).
    pub g_c: Vec<f64>,
    /// L_i per UUV: 1/2 p_i^T (alpha g_i^d + beta g_i^c) p_i.
    pub running_uuv: Vec<f64>,
    /// L_T^i per UUV: 1/2 q^T q / ||U_i - T||^2.
    pub running_target: Vec<f64>,
    /// P_E,k = slot_s * sum_i (L_i - L_T^i): the slot's running system payoff.
    pub running_system: f64,
}

fn dist2(a: [f64; 2], b: [f64; 2]) -> f64 {
    let dx = a[0] - b[0];
    let dy = a[1] - b[1];
    dx * dx + dy * dy
}

fn dot4(p: &[f64; 4]) -> f64 {
    p[0] * p[0] + p[1] * p[1] + p[2] * p[2] + p[3] * p[3]
}

/// The slot's running terms. `uuv_pos` are the UUV positions the integrand is evaluated at (the
/// slot's start, a left Riemann sum), `p` the UUVs' control vectors [u_dot, v_dot, r_dot,
/// dpsi_cmd] over the slot, `q` the target's, `target_pos` the target's position.
pub fn slot_payoff(
    cfg: &PayoffCfg,
    safe_radius_m: f64,
    slot_s: f64,
    uuv_pos: &[[f64; 2]],
    target_pos: [f64; 2],
    p: &[[f64; 4]],
    q: &[f64; 4],
) -> SlotPayoff {
    let m = uuv_pos.len();
    let r2 = safe_radius_m * safe_radius_m;
    let mut out = SlotPayoff {
        g_d: Vec::with_capacity(m),
        g_c: Vec::with_capacity(m),
        running_uuv: Vec::with_capacity(m),
        running_target: Vec::with_capacity(m),
        running_system: 0.0,
    };
    let qq = dot4(q);
    // Each pair's squared distance and its G_d term, once: dist2(a, b) and dist2(b, a) are
    // the same bits (a - b is -(b - a) exactly), so the pow of pair (i, j) is the pow of
    // (j, i). The sums below take them in the order they always did.
    let mut pair = vec![(0.0, 0.0); m * m];
    for i in 0..m {
        for j in i + 1..m {
            let d2 = dist2(uuv_pos[i], uuv_pos[j]);
            let excess = d2 - r2;
            let term = if excess > 0.0 {
                libm::pow(excess, -cfg.c)
            } else {
                f64::INFINITY
            };
            pair[i * m + j] = (d2, term);
            pair[j * m + i] = (d2, term);
        }
    }
    let mut system = 0.0;
    for i in 0..m {
        let mut gd = 0.0;
        let mut gc = 0.0;
        for j in 0..m {
            if j == i {
                continue;
            }
            let (d2, term) = pair[i * m + j];
            gd += term;
            gc += d2;
        }
        let li = 0.5 * dot4(&p[i]) * (cfg.alpha_d * gd + cfg.beta_c * gc);
        let e2 = dist2(uuv_pos[i], target_pos);
        let lt = if e2 > 0.0 {
            0.5 * qq / e2
        } else {
            f64::INFINITY
        };
        system += li - lt;
        out.g_d.push(gd);
        out.g_c.push(gc);
        out.running_uuv.push(li);
        out.running_target.push(lt);
    }
    out.running_system = slot_s * system;
    out
}

/// The terminal factor phi_i (Eq. 12): 1/a on escape, 1/b on capture, 0 otherwise. Applied
/// to every UUV by the episode's outcome.
pub fn phi(cfg: &PayoffCfg, escaped: bool, captured: bool) -> f64 {
    if captured {
        1.0 / cfg.b
    } else if escaped {
        1.0 / cfg.a
    } else {
        0.0
    }
}

/// The reward of one slot (SPEC 10) and whether the paper reward's guard fired.
///
/// `e_start` / `e_end` are every ||e_i|| at the slot's start and end, `running_system` the
/// slot's P_E,k, `outcome` the episode's outcome when it ends at this slot's end.
pub fn slot_reward(
    cfg: &crate::config::Config,
    e_start: &[f64],
    e_end: &[f64],
    running_system: f64,
    outcome: Option<crate::msg::Outcome>,
) -> (f64, bool) {
    use crate::config::RewardKind;
    use crate::msg::Outcome;
    let r = &cfg.reward;
    let (a, b) = (cfg.payoff.a, cfg.payoff.b);
    let sc = &cfg.scenario;
    let terminal = match outcome {
        Some(Outcome::Capture) => b,
        Some(Outcome::Escape) => match r.kind {
            RewardKind::Shaped => r.escape_penalty.unwrap_or(a),
            RewardKind::Paper => a,
        },
        Some(Outcome::Collision) => r.collision_penalty,
        Some(Outcome::Timeout) | None => 0.0,
    };
    match r.kind {
        RewardKind::Shaped => {
            let phi = |e: &[f64]| -(e.iter().sum::<f64>() / e.len() as f64) / sc.sensing_radius_m;
            let shaping = r.potential_discount * phi(e_end) - phi(e_start);
            (-r.w_c * running_system + r.w_d * shaping + terminal, false)
        }
        RewardKind::Paper => match outcome {
            Some(Outcome::Capture | Outcome::Escape) => (terminal, false),
            _ if e_end
                .iter()
                .all(|&d| (sc.attack_radius_m..=sc.sensing_radius_m).contains(&d)) =>
            {
                let guarded = running_system < r.guard_eps;
                (1.0 / running_system.max(r.guard_eps), guarded)
            }
            _ => (terminal, false),
        },
    }
}

/// The separation term of the shaped reward (a departure from SPEC 10 when on, issue 11):
/// w_sep (gamma_phi Psi(s_k+1) - Psi(s_k)) with Psi = -sum_{i<j} max(0, 1 - d_ij / d_sep) / M,
/// d_ij the distance of UUVs i and j, d_sep `reward.separation_m`. It pays the hunters for
/// moving apart when closer than d_sep and charges them for closing in, a dense signal of the
/// collision the -30 terminal penalty gives only at the end. 0 when `reward.w_sep` is 0 (the
/// paper's) or the reward is the paper's.
pub fn separation_shaping(
    cfg: &crate::config::Config,
    uuv_start: &[[f64; 2]],
    uuv_end: &[[f64; 2]],
) -> f64 {
    let r = &cfg.reward;
    if r.w_sep == 0.0 || r.kind != crate::config::RewardKind::Shaped {
        return 0.0;
    }
    let psi = |pos: &[[f64; 2]]| {
        let mut sum = 0.0;
        for i in 0..pos.len() {
            for j in i + 1..pos.len() {
                let d = libm::sqrt(dist2(pos[i], pos[j]));
                sum += (1.0 - d / r.separation_m).max(0.0);
            }
        }
        -sum / pos.len() as f64
    };
    r.w_sep * (r.potential_discount * psi(uuv_end) - psi(uuv_start))
}

/// With `reward.individual_progress` (a departure from SPEC 10, issue 11): what each UUV's
/// reward adds to the team's, by UUV index, w_d (gamma_phi phi_i(s_k+1) - phi_i(s_k)) - w_d (gamma_phi
/// Phi(s_k+1) - Phi(s_k)) with phi_i = -||e_i|| / R1 and Phi their mean: the team's progress
/// term replaced by the UUV's own, so each UUV is paid for its own closing in (the team's
/// reward stays the mean of the UUVs'). Every other term is shared.
pub fn individual_progress(
    cfg: &crate::config::Config,
    e_start: &[f64],
    e_end: &[f64],
) -> Vec<f64> {
    let r = &cfg.reward;
    let r1 = cfg.scenario.sensing_radius_m;
    let phi = |e: &[f64]| -(e.iter().sum::<f64>() / e.len() as f64) / r1;
    // The team's term once; each UUV's own beside it.
    let team = r.potential_discount * phi(e_end) - phi(e_start);
    (0..e_end.len())
        .map(|i| {
            let own = r.potential_discount * (-e_end[i] / r1) - (-e_start[i] / r1);
            r.w_d * own - r.w_d * team
        })
        .collect()
}

/// Running totals of one episode.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct PayoffTotals {
    /// sum over slots of slot_s * L_i.
    pub running_uuv: Vec<f64>,
    /// sum over slots of slot_s * L_T^i.
    pub running_target: Vec<f64>,
}

impl PayoffTotals {
    pub fn new(m: usize) -> PayoffTotals {
        PayoffTotals {
            running_uuv: vec![0.0; m],
            running_target: vec![0.0; m],
        }
    }

    pub fn add(&mut self, slot: &SlotPayoff, slot_s: f64) {
        for i in 0..self.running_uuv.len() {
            self.running_uuv[i] += slot_s * slot.running_uuv[i];
            self.running_target[i] += slot_s * slot.running_target[i];
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn spec_value_of_r_i_at_the_default_spawn() {
        // Three UUVs on a 10 m ring: chord 10 sqrt(3). alpha g^d + beta g^c = 0.7206 (SPEC 8).
        let pos: Vec<[f64; 2]> = (0..3)
            .map(|i| {
                let a = 2.0 * std::f64::consts::PI * i as f64 / 3.0;
                [10.0 * libm::cos(a), 10.0 * libm::sin(a)]
            })
            .collect();
        let p = [[1.0, 0.0, 0.0, 0.0]; 3];
        let sp = slot_payoff(
            &PayoffCfg::default(),
            5.0,
            1.0,
            &pos,
            [40.0, 0.0],
            &p,
            &[0.0; 4],
        );
        let weight = 2.0 * sp.running_uuv[0];
        assert!((weight - 0.7206).abs() < 5e-5, "{weight}");
        assert!((sp.g_c[0] - 600.0).abs() < 1e-9);
    }

    #[test]
    fn inside_the_safe_radius_is_infinite() {
        let pos = [[0.0, 0.0], [3.0, 0.0]];
        let sp = slot_payoff(
            &PayoffCfg::default(),
            5.0,
            1.0,
            &pos,
            [40.0, 0.0],
            &[[0.0; 4]; 2],
            &[0.0; 4],
        );
        assert!(sp.g_d[0].is_infinite());
    }

    /// G_d and G_c of every UUV are the sums over its partners, in partner order, each pair's
    /// pow taken once for both (the same bits as each UUV's own), at team sizes 2 to 7 with
    /// random positions and, in some rounds, a pair inside the safe radius.
    #[test]
    fn each_pairs_terms_are_each_uuvs_own_sums_bit_for_bit() {
        let cfg = PayoffCfg::default();
        let mut rng = crate::core::rng::Stream::new(3, 0, "payoff-test");
        for round in 0..600 {
            let m = 2 + round % 6;
            let mut pos: Vec<[f64; 2]> = (0..m)
                .map(|_| [rng.uniform(-80.0, 80.0), rng.uniform(-80.0, 80.0)])
                .collect();
            if round % 5 == 0 {
                pos[1] = [pos[0][0] + 1.0, pos[0][1]];
            }
            let sp = slot_payoff(
                &cfg,
                5.0,
                1.0,
                &pos,
                [40.0, 0.0],
                &vec![[1.0; 4]; m],
                &[0.0; 4],
            );
            for i in 0..m {
                let (mut gd, mut gc) = (0.0, 0.0);
                for j in (0..m).filter(|&j| j != i) {
                    let d2 = dist2(pos[i], pos[j]);
                    gd += if d2 - 25.0 > 0.0 {
                        libm::pow(d2 - 25.0, -cfg.c)
                    } else {
                        f64::INFINITY
                    };
                    gc += d2;
                }
                assert_eq!(
                    (sp.g_d[i].to_bits(), sp.g_c[i].to_bits()),
                    (gd.to_bits(), gc.to_bits()),
                    "round {round}, UUV {i}"
                );
            }
        }
    }

    /// The separation term pays for moving apart inside separation_m, nothing beyond it, and is
    /// off at w_sep = 0 (the paper's) and under the paper reward.
    #[test]
    fn separation_term() {
        use crate::config::{Config, RewardKind};
        let mut cfg = Config::default();
        cfg.reward.w_sep = 0.0;
        cfg.reward.separation_m = 12.0;
        let (near, apart, far) = (
            [[0.0, 0.0], [6.0, 0.0]],
            [[0.0, 0.0], [9.0, 0.0]],
            [[0.0, 0.0], [20.0, 0.0]],
        );
        assert_eq!(separation_shaping(&cfg, &near, &apart), 0.0);
        cfg.reward.w_sep = 10.0;
        // Psi: -(1 - 6/12)/2 = -0.25, then -(1 - 9/12)/2 = -0.125.
        assert!((separation_shaping(&cfg, &near, &apart) - 1.25).abs() < 1e-12);
        assert!((separation_shaping(&cfg, &apart, &near) + 1.25).abs() < 1e-12);
        assert_eq!(separation_shaping(&cfg, &far, &far), 0.0);
        cfg.reward.kind = RewardKind::Paper;
        assert_eq!(separation_shaping(&cfg, &near, &apart), 0.0);
    }

    /// Each UUV's own progress term replaces the team's: UUV 0 closed 10 m, the others none.
    #[test]
    fn individual_progress_pays_each_uuv_its_own_closing_in() {
        let cfg = crate::config::Config::default();
        let wd = cfg.reward.w_d;
        let (start, end) = ([40.0, 40.0, 40.0], [30.0, 40.0, 40.0]);
        let d = individual_progress(&cfg, &start, &end);
        let team = wd * (10.0 / 3.0) / 80.0;
        assert!((d[0] - (wd * 10.0 / 80.0 - team)).abs() < 1e-12, "{d:?}");
        assert!(
            (d[1] + team).abs() < 1e-12 && (d[2] + team).abs() < 1e-12,
            "{d:?}"
        );
        // The team's reward is the mean of the UUVs'.
        assert!(d.iter().sum::<f64>().abs() < 1e-12);
    }

    #[test]
    fn rewards_of_both_kinds() {
        use crate::config::{Config, RewardKind};
        use crate::msg::Outcome;
        let mut cfg = Config::default();
        // Shaped: closing in from 40 m to 30 m on average with no running payoff.
        let (wd, g) = (cfg.reward.w_d, cfg.reward.potential_discount);
        let (r, guarded) = slot_reward(&cfg, &[40.0; 3], &[30.0; 3], 0.0, None);
        let want = wd * (g * (-30.0 / 80.0) - (-40.0 / 80.0));
        assert!((r - want).abs() < 1e-12 && !guarded, "{r}");
        let (r, _) = slot_reward(&cfg, &[20.0; 3], &[14.0; 3], 0.5, Some(Outcome::Capture));
        let want = -0.5 + wd * (g * (-14.0 / 80.0) - (-20.0 / 80.0)) + 10.0;
        assert!((r - want).abs() < 1e-12, "{r}");
        // SPEC 10's formula: the potential discounted by chi = 0.9.
        let mut spec = cfg.clone();
        spec.reward.potential_discount = 0.9;
        spec.reward.w_d = 10.0;
        let (r, _) = slot_reward(&spec, &[40.0; 3], &[30.0; 3], 0.0, None);
        assert!((r - 10.0 * (0.9 * (-30.0 / 80.0) - (-40.0 / 80.0))).abs() < 1e-12);
        // A collision that ends the episode pays the configured penalty.
        let (r, _) = slot_reward(&cfg, &[30.0; 3], &[30.0; 3], 0.0, Some(Outcome::Collision));
        assert!(
            (r - (wd * (g - 1.0) * (-30.0 / 80.0) + cfg.reward.collision_penalty)).abs() < 1e-12
        );
        // An escape pays reward.escape_penalty when set (the tuned preset's -30), else payoff.a
        // (the paper's -1); the paper reward always pays payoff.a.
        let esc = |c: &Config| slot_reward(c, &[70.0; 3], &[70.0; 3], 0.0, Some(Outcome::Escape)).0;
        let stay = wd * (g - 1.0) * (-70.0 / 80.0);
        assert_eq!(cfg.reward.escape_penalty, Some(-30.0));
        assert!((esc(&cfg) - (stay - 30.0)).abs() < 1e-12);
        cfg.reward.escape_penalty = None;
        assert!((esc(&cfg) - (stay + cfg.payoff.a)).abs() < 1e-12);
        cfg.reward.escape_penalty = Some(-30.0);
        // Paper: 1 / P_E inside the ring, guarded below eps; b on capture.
        cfg.reward.kind = RewardKind::Paper;
        assert_eq!(
            slot_reward(&cfg, &[30.0; 3], &[30.0; 3], 0.5, None),
            (2.0, false)
        );
        assert_eq!(
            slot_reward(&cfg, &[30.0; 3], &[30.0; 3], -0.2, None),
            (1000.0, true)
        );
        assert_eq!(
            slot_reward(&cfg, &[20.0; 3], &[14.0; 3], 0.5, Some(Outcome::Capture)),
            (10.0, false)
        );
        assert_eq!(esc(&cfg), cfg.payoff.a);
    }

    #[test]
    fn target_term_and_system_sum() {
        let pos = [[0.0, 0.0], [100.0, 0.0]];
        let q = [1.0, 0.0, 0.0, 1.0];
        let sp = slot_payoff(
            &PayoffCfg::default(),
            5.0,
            2.0,
            &pos,
            [0.0, 10.0],
            &[[0.0; 4]; 2],
            &q,
        );
        assert!((sp.running_target[0] - 0.5 * 2.0 / 100.0).abs() < 1e-15);
        let expect = 2.0 * -(sp.running_target[0] + sp.running_target[1]);
        assert!((sp.running_system - expect).abs() < 1e-15);
        assert_eq!(phi(&PayoffCfg::default(), false, true), 0.1);
        assert_eq!(phi(&PayoffCfg::default(), true, false), -1.0);
    }
}
