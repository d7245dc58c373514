//! The safety shield (`dqn.shield_m`, issue 26; a departure from Algorithm 1 when on): a UUV
//! never takes an action its own belief predicts to bring it within `shield_m` of another UUV
//! within `shield_horizon_s`, when an action exists that does not (shielded reinforcement
//! learning, Alshiekh et al. 2018: the shield sits between the network and the vehicle, in
//! training and in every greedy run of the model, and the learner learns from the action taken).
//!
//! Choices where SPEC and the issue are silent:
//! - The prediction is kinematic: the action's heading change is taken at once and its
//!   acceleration held, the speed clamped to [0, V_max], over the horizon (sampled at four
//!   equal steps); another UUV moves on at its believed velocity from its believed position,
//!   dead-reckoned over the belief's age under the delay-aware observation and taken as it is
//!   under the delay-blind one (the shield knows what the network is shown, no more).
//! - The action taken: the wanted one (the argmax, or the exploring draw) when it is safe;
//!   otherwise the safe action of highest Q; when none is safe, the action that keeps the most
//!   distance (the first on a tie).
//!
//! Plain f64 arithmetic in a fixed order with libm's sin and cos: the same bits everywhere.

use super::{NUM_ACTIONS, action_command};
use crate::config::{Config, ObservationKind};
use crate::core::policy::Observation;
use crate::core::vehicle::VehicleParams;

/// The shield of a model or a training (`dqn.shield_m` > 0): a plain value of [`crate::msg`],
/// in the model file when on.
pub use crate::msg::Shield;

/// Samples of the horizon the distance is checked at.
const SAMPLES: u32 = 4;

impl Shield {
    /// The shield of `cfg`'s hunters (None when `dqn.shield_m` is 0).
    pub fn of(cfg: &Config) -> Option<Shield> {
        (cfg.dqn.shield_m > 0.0).then(|| Shield {
            distance_m: cfg.dqn.shield_m,
            horizon_s: cfg.dqn.shield_horizon_s,
            dead_reckon: cfg.dqn.observation == ObservationKind::DelayAware,
        })
    }

    /// The least predicted distance to another UUV over the horizon, for every action.
    pub fn clearances(&self, obs: &Observation, p: &VehicleParams) -> [f64; NUM_ACTIONS] {
        std::array::from_fn(|a| self.clearance(obs, p, a))
    }

    /// The least predicted distance to another UUV over the horizon under action `a`.
    fn clearance(&self, obs: &Observation, p: &VehicleParams, a: usize) -> f64 {
        let own = obs.own;
        let c = action_command(a, p);
        let psi = own.psi_rad + c.dpsi_rad.clamp(-p.turn_range_rad, p.turn_range_rad);
        let (s, co) = libm::sincos(psi);
        let mut least = f64::INFINITY;
        for k in 1..=SAMPLES {
            let t = self.horizon_s * f64::from(k) / f64::from(SAMPLES);
            let u = (own.u_mps + c.accel_mps2 * t).clamp(0.0, p.max_speed_mps);
            let run = 0.5 * (own.u_mps + u) * t;
            let (x, y) = (own.x_m + run * co, own.y_m + run * s);
            for (j, b) in obs.uuvs().iter().enumerate() {
                if j == obs.node {
                    continue;
                }
                let ahead = t + if self.dead_reckon {
                    b.age_ns as f64 * 1e-9
                } else {
                    0.0
                };
                let dx = b.x_m + b.vx_mps * ahead - x;
                let dy = b.y_m + b.vy_mps * ahead - y;
                least = least.min(libm::sqrt(dx * dx + dy * dy));
            }
        }
        least
    }

    /// Every action's clearance when `wanted` is unsafe (it is then replaced, see
    /// [`Shield::replace`]); None when it is safe, which costs its own clearance alone. The
    /// one check the learner and the greedy policy both make.
    pub fn unsafe_clearances(
        &self,
        obs: &Observation,
        p: &VehicleParams,
        wanted: usize,
    ) -> Option<[f64; NUM_ACTIONS]> {
        (self.clearance(obs, p, wanted) < self.distance_m).then(|| self.clearances(obs, p))
    }

    /// Whether `wanted` is safe: then it is taken as it is.
    pub fn allows(&self, clear: &[f64; NUM_ACTIONS], wanted: usize) -> bool {
        clear[wanted] >= self.distance_m
    }

    /// The action taken instead of an unsafe one: the safe action of highest `q` (the first on
    /// a tie), or with none safe the action of greatest clearance (the first on a tie).
    pub fn replace(&self, clear: &[f64; NUM_ACTIONS], q: &[f32]) -> usize {
        let mut best: Option<usize> = None;
        for (a, &qa) in q.iter().enumerate().take(NUM_ACTIONS) {
            if clear[a] >= self.distance_m && best.is_none_or(|b| qa > q[b]) {
                best = Some(a);
            }
        }
        best.unwrap_or_else(|| {
            let mut widest = 0;
            for (a, &c) in clear.iter().enumerate() {
                if c > clear[widest] {
                    widest = a;
                }
            }
            widest
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::core::policy::NodeView;
    use crate::core::vehicle::VehicleState;

    fn params() -> VehicleParams {
        crate::core::world::Sim::new(&Config::default()).uuv
    }

    fn shield(distance_m: f64, dead_reckon: bool) -> Shield {
        Shield {
            distance_m,
            horizon_s: 2.0,
            dead_reckon,
        }
    }

    /// UUV 0 at the origin heading east at 1.5 m/s; UUV 1 `ahead_m` east of it, coming west
    /// at 1.5 m/s (its belief `age_s` old); UUV 2 and the target far away.
    fn head_on(ahead_m: f64, age_s: f64) -> (VehicleState, [NodeView; 4]) {
        let own = VehicleState {
            u_mps: 1.5,
            ..VehicleState::default()
        };
        let view = |x_m: f64, y_m: f64, vx_mps: f64| NodeView {
            x_m,
            y_m,
            vx_mps,
            ..NodeView::default()
        };
        let mut views = [
            view(0.0, 0.0, 1.5),
            view(ahead_m, 0.0, -1.5),
            view(0.0, 500.0, 0.0),
            view(300.0, 300.0, 0.0),
        ];
        views[1].age_ns = (age_s * 1e9) as u64;
        (own, views)
    }

    fn obs<'a>(own: &'a VehicleState, views: &'a [NodeView; 4]) -> Observation<'a> {
        Observation {
            node: 0,
            num_uuvs: 3,
            own,
            views,
        }
    }

    /// Head on, going straight is unsafe and turning away is safe; the replacement is the safe
    /// action of highest Q, and with nothing safe the action that keeps the most distance.
    #[test]
    fn the_shield_replaces_an_unsafe_action_by_the_best_safe_one() {
        let p = params();
        let (own, views) = head_on(10.0, 0.0);
        let o = obs(&own, &views);
        let sh = shield(5.0, true);
        let clear = sh.clearances(&o, &p);
        let straight = 12; // full acceleration, no turn
        assert!(!sh.allows(&clear, straight), "{clear:?}");
        let hard_left = 14; // full acceleration, the full turn
        assert!(clear[hard_left] > clear[straight], "{clear:?}");
        // The safe actions: Q prefers the unsafe straight one, then action 4 if it is safe.
        let safe: Vec<usize> = (0..NUM_ACTIONS).filter(|&a| sh.allows(&clear, a)).collect();
        assert!(!safe.is_empty() && safe.len() < NUM_ACTIONS, "{clear:?}");
        let mut q = [0.0f32; NUM_ACTIONS];
        q[straight] = 10.0;
        let pick = safe[safe.len() - 1];
        q[pick] = 5.0;
        assert_eq!(sh.replace(&clear, &q), pick);
        // Nothing safe at 100 m: the widest clearance.
        let far = shield(100.0, true);
        let widest = (0..NUM_ACTIONS)
            .max_by(|&a, &b| clear[a].total_cmp(&clear[b]).then(b.cmp(&a)))
            .expect("actions");
        assert_eq!(far.replace(&clear, &q), widest);
    }

    /// The delay-aware shield dead-reckons an old belief; the delay-blind one takes it as it is.
    #[test]
    fn only_the_delay_aware_shield_dead_reckons() {
        let p = params();
        // Believed 30 m ahead 12 s ago, coming at 1.5 m/s: now about 12 m ahead.
        let (own, views) = head_on(30.0, 12.0);
        let o = obs(&own, &views);
        let straight = 12;
        let aware = shield(8.0, true).clearances(&o, &p);
        let blind = shield(8.0, false).clearances(&o, &p);
        assert!(aware[straight] < 8.0, "{aware:?}");
        assert!(blind[straight] > 20.0, "{blind:?}");
    }
}
