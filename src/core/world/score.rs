//! The episode's accounting: each closed slot's payoff terms and reward (SPEC 7, 10), the
//! running totals, and the episode's end with its payoffs and counters.

use super::Sim;
use super::fleet::dist;
use super::network::PacketCounts;
use super::outcome::Check;
use super::recorder::At;
use crate::config::RewardKind;
use crate::core::payoff::{self, PayoffTotals, SlotPayoff};
use crate::core::vehicle::VehicleState;
use crate::msg::{BeliefMsg, Command, EpisodeEnd, Outcome};

/// What a slot's decision saw and chose; closed into a `/sim/step` at the slot's end.
#[derive(Debug, Clone, Default)]
pub(super) struct OpenSlot {
    pub start: Vec<VehicleState>,
    pub commands: Vec<Command>,
    /// What every node believed of every other at the decision (recording only).
    pub beliefs: Vec<BeliefMsg>,
    pub delta_paper_s: f64,
}

/// A closed slot's payoff terms and rewards.
#[derive(Debug, Clone, PartialEq)]
pub struct Closed {
    pub payoff: SlotPayoff,
    /// The hunters' team reward. The target's policy is handed this same value (a learning
    /// target negates it itself: its reward is the negative of the hunters').
    pub reward: f64,
    /// The reward was clipped by the guard of SPEC 10.
    pub reward_guarded: bool,
    /// Each UUV's own reward (`reward.individual_progress` with the shaped reward).
    pub uuv_rewards: Option<Vec<f64>>,
}

/// The running sums of an episode.
#[derive(Debug, Clone)]
pub(super) struct Score {
    totals: PayoffTotals,
    age_sum_s: f64,
    age_count: u64,
    collision_slots: u32,
    reward_total: f64,
    reward_guard_count: u32,
}

/// [`Score::close`]'s arrays: each UUV's control, start position, start distance to the
/// target and end position.
#[derive(Debug, Clone, Default)]
pub(super) struct CloseScratch {
    p: Vec<[f64; 4]>,
    start_pos: Vec<[f64; 2]>,
    e_start: Vec<f64>,
    end_pos: Vec<[f64; 2]>,
}

impl Score {
    /// Asks for the running totals ([`crate::core::prefetch`]).
    pub fn prefetch(&self) {
        crate::core::prefetch::slice(&self.totals.running_uuv);
        crate::core::prefetch::slice(&self.totals.running_target);
    }

    pub fn new(num_uuvs: usize) -> Score {
        Score {
            totals: PayoffTotals::new(num_uuvs),
            age_sum_s: 0.0,
            age_count: 0,
            collision_slots: 0,
            reward_total: 0.0,
            reward_guard_count: 0,
        }
    }

    /// One belief's age at a decision, for the episode's mean belief age.
    pub fn belief_age(&mut self, age_ns: u64) {
        self.age_sum_s += age_ns as f64 / 1e9;
        self.age_count += 1;
    }

    /// Closes a slot that began at `open` and ends at `end` (every vehicle's state) with the
    /// boundary `check`.
    pub fn close(
        &mut self,
        sim: &Sim,
        open: &OpenSlot,
        end: &[VehicleState],
        check: &Check,
        sc: &mut CloseScratch,
    ) -> Closed {
        let m = sim.num_uuvs;
        let dt = sim.slot_s;
        // p_i = [u_dot, v_dot, r_dot, dpsi_cmd]: the slot's mean body accelerations and the
        // commanded heading change (SPEC 7).
        let control = |i: usize| -> [f64; 4] {
            let (a, b) = (&open.start[i], &end[i]);
            [
                (b.u_mps - a.u_mps) / dt,
                (b.v_mps - a.v_mps) / dt,
                (b.r_radps - a.r_radps) / dt,
                open.commands[i].dpsi_rad,
            ]
        };
        let CloseScratch {
            p,
            start_pos,
            e_start,
            end_pos,
        } = sc;
        p.clear();
        p.extend((0..m).map(control));
        let q = control(m);
        start_pos.clear();
        start_pos.extend(open.start[..m].iter().map(|s| [s.x_m, s.y_m]));
        let tstart = [open.start[m].x_m, open.start[m].y_m];
        let cfg = &sim.cfg;
        let sp = payoff::slot_payoff(
            &cfg.payoff,
            cfg.scenario.safe_radius_m,
            dt,
            start_pos,
            tstart,
            p,
            &q,
        );
        self.totals.add(&sp, dt);
        e_start.clear();
        e_start.extend(start_pos.iter().map(|&p| dist(p, tstart)));
        let (mut reward, reward_guarded) =
            payoff::slot_reward(cfg, e_start, &check.e, sp.running_system, check.outcome);
        if cfg.reward.w_sep != 0.0 {
            end_pos.clear();
            end_pos.extend(end[..m].iter().map(|s| [s.x_m, s.y_m]));
            reward += payoff::separation_shaping(cfg, start_pos, end_pos);
        }
        self.reward_total += reward;
        self.reward_guard_count += u32::from(reward_guarded);
        let uuv_rewards = (cfg.reward.individual_progress && cfg.reward.kind == RewardKind::Shaped)
            .then(|| {
                let mut own = payoff::individual_progress(cfg, e_start, &check.e);
                for d in &mut own {
                    *d += reward;
                }
                own
            });
        if check.collided {
            self.collision_slots += 1;
        }
        Closed {
            payoff: sp,
            reward,
            reward_guarded,
            uuv_rewards,
        }
    }

    /// The episode's end at the boundary `at` (its slot: the number of slots played), with
    /// the final distances `e`.
    pub fn finish(
        &self,
        sim: &Sim,
        episode: u32,
        at: At,
        outcome: Outcome,
        e: &[f64],
        packets: PacketCounts,
    ) -> EpisodeEnd {
        let At {
            t_ns: t,
            slot: slots,
        } = at;
        let cfg = &sim.cfg.payoff;
        let phi = payoff::phi(cfg, outcome == Outcome::Escape, outcome == Outcome::Capture);
        let terminal: Vec<f64> = e.iter().map(|d| -phi * d * d).collect();
        let payoff_uuv: Vec<f64> = self
            .totals
            .running_uuv
            .iter()
            .zip(&terminal)
            .map(|(r, t)| r + t)
            .collect();
        let payoff_target = self.totals.running_target.clone();
        let payoff_system = payoff_uuv
            .iter()
            .zip(&payoff_target)
            .map(|(a, b)| a - b)
            .sum();
        EpisodeEnd {
            episode,
            outcome,
            slots,
            t_ns: t,
            payoff_uuv,
            payoff_target,
            terminal_uuv: terminal,
            payoff_system,
            packets_emitted: packets.emitted,
            packets_decoded: packets.decoded,
            packets_lost: packets.lost,
            packets_collided: packets.collided,
            mean_belief_age_s: if self.age_count > 0 {
                self.age_sum_s / self.age_count as f64
            } else {
                0.0
            },
            collision_slots: self.collision_slots,
            reward_total: self.reward_total,
            reward_guard_count: self.reward_guard_count,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::Config;

    fn state(x_m: f64, u_mps: f64) -> VehicleState {
        VehicleState {
            x_m,
            u_mps,
            ..Default::default()
        }
    }

    fn slot(sim: &Sim, start: Vec<VehicleState>) -> OpenSlot {
        OpenSlot {
            commands: vec![Command::default(); sim.num_nodes],
            start,
            ..Default::default()
        }
    }

    fn check(e: Vec<f64>, collided: bool, outcome: Option<Outcome>) -> Check {
        Check {
            e,
            collided,
            outcome,
        }
    }

    #[test]
    fn closing_slots_sums_rewards_and_collisions_into_the_end() {
        let mut cfg = Config::default();
        cfg.scenario.num_uuvs = 2;
        let sim = Sim::new(&cfg);
        let mut score = Score::new(2);
        let start = vec![state(0.0, 1.0), state(10.0, 1.0), state(50.0, 1.0)];
        let end = vec![state(2.0, 1.5), state(12.0, 1.5), state(51.0, 1.0)];
        // One scratch for both: what the first close left in it changes nothing.
        let mut sc = CloseScratch::default();
        let a = score.close(
            &sim,
            &slot(&sim, start.clone()),
            &end,
            &check(vec![49.0, 39.0], false, None),
            &mut sc,
        );
        let b = score.close(
            &sim,
            &slot(&sim, start),
            &end,
            &check(vec![49.0, 39.0], true, None),
            &mut sc,
        );
        assert_eq!(a, b, "a slot's terms depend on the slot only");
        score.belief_age(1_000_000_000);
        score.belief_age(3_000_000_000);
        let counts = PacketCounts {
            emitted: 3,
            ..Default::default()
        };
        let at = At { t_ns: 20, slot: 2 };
        let end = score.finish(&sim, 7, at, Outcome::Timeout, &[49.0, 39.0], counts);
        assert_eq!((end.episode, end.slots, end.t_ns), (7, 2, 20));
        assert_eq!(end.reward_total, a.reward + b.reward);
        assert_eq!(end.collision_slots, 1);
        assert_eq!(end.mean_belief_age_s, 2.0);
        assert_eq!(end.packets_emitted, 3);
        let running: f64 = end
            .payoff_uuv
            .iter()
            .zip(&end.terminal_uuv)
            .map(|(p, t)| p - t)
            .sum();
        let want: f64 = (0..2)
            .map(|i| 2.0 * sim.slot_s * a.payoff.running_uuv[i])
            .sum();
        assert!((running - want).abs() <= 1e-9 * want.abs().max(1.0));
    }

    #[test]
    fn individual_rewards_only_when_asked() {
        let mut cfg = Config::default();
        cfg.scenario.num_uuvs = 2;
        let start = vec![state(0.0, 1.0), state(10.0, 1.0), state(50.0, 1.0)];
        let end = vec![state(2.0, 1.0), state(10.0, 1.0), state(50.0, 1.0)];
        let c = check(vec![48.0, 40.0], false, None);
        cfg.reward.individual_progress = false;
        let sim = Sim::new(&cfg);
        let mut sc = CloseScratch::default();
        let plain = Score::new(2).close(&sim, &slot(&sim, start.clone()), &end, &c, &mut sc);
        assert_eq!(plain.uuv_rewards, None);
        cfg.reward.individual_progress = true;
        let sim = Sim::new(&cfg);
        let each = Score::new(2).close(&sim, &slot(&sim, start), &end, &c, &mut sc);
        let per = each.uuv_rewards.expect("individual rewards");
        assert_eq!(per.len(), 2);
        assert!(per[0] > per[1], "UUV 0 closed in, UUV 1 did not");
    }
}
