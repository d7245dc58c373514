//! Policies (SPEC 9) behind one interface: a policy sees one node's [`Observation`] (its own
//! true state and its beliefs of the others) and returns that node's [`Command`] for the slot.
//! Policies never see the true state of other nodes, except under `delay = none` where the
//! beliefs are the truth. Core builds only its baselines (pursuit, flee, random); the registry
//! above it (`crate::policies`) builds every kind, the game's and the learned ones included,
//! and hands them to the world through [`PolicySource`].

use super::rng::Stream;
use super::vehicle::{Command, VehicleParams, VehicleState, wrap_angle};
use crate::config::{Config, HunterPolicyKind, TargetPolicyKind};

/// What a node knows of another node (or of itself: then the truth with age 0).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct NodeView {
    pub x_m: f64,
    pub y_m: f64,
    pub psi_rad: f64,
    /// Earth-frame ground velocity.
    pub vx_mps: f64,
    pub vy_mps: f64,
    /// How old the information is.
    pub age_ns: u64,
}

/// One node's view at a decision.
#[derive(Debug, Clone, Copy)]
pub struct Observation<'a> {
    /// The deciding node's index (UUVs 0..M, the target is M).
    pub node: usize,
    pub num_uuvs: usize,
    /// The node's own true state.
    pub own: &'a VehicleState,
    /// Views of every node, indexed by node; `views[node]` is the node's own truth.
    pub views: &'a [NodeView],
}

impl Observation<'_> {
    pub fn target(&self) -> &NodeView {
        &self.views[self.num_uuvs]
    }

    pub fn uuvs(&self) -> &[NodeView] {
        &self.views[..self.num_uuvs]
    }
}

/// What one game decision used, for the record (`/game/decision`): a policy that solves a
/// game reports it through [`Policy::take_diagnostics`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Diagnostics {
    /// The horizon the saddle point is for (shorter than the configured one after a fallback).
    pub horizon_s: f64,
    /// The conjugate point that forced the fallback, if any.
    pub conjugate_tau_s: Option<f64>,
    /// Frobenius norm of the feedback gain matrix R^-1 P (hunters' rows).
    pub gain_norm: f64,
    /// The game's value 1/2 e' P e.
    pub value: f64,
}

/// Where an episode's policies come from: the configured hunters and target, built fresh for
/// every episode (the registry, `crate::policies::Registry`, implements it).
pub trait PolicySource: Send + Sync {
    fn hunters(&self) -> Box<dyn Policy>;
    fn target(&self) -> Box<dyn Policy>;
    /// The trained model the policies use, recorded in `/run/start` (none for scripted ones).
    fn model(&self) -> Option<&crate::msg::Model> {
        None
    }
}

/// The policy interface.
pub trait Policy: Send {
    /// The command of `obs.node` for this slot; `rng` is the episode's `policy` stream.
    fn decide(&mut self, obs: &Observation, params: &VehicleParams, rng: &mut Stream) -> Command;

    /// What the last decision of a game policy used (recorded on `/game/decision`).
    fn take_diagnostics(&mut self) -> Option<Diagnostics> {
        None
    }

    /// The team's reward for the slot just closed (SPEC 10), before the next decisions;
    /// `terminal` when the episode ends with that slot. Learners use it; others ignore it.
    fn reward(&mut self, _reward: f64, _terminal: bool) {}

    /// The slot's reward with each UUV's own (`reward.individual_progress`): `team` as in
    /// [`Policy::reward`], `uuv[i]` UUV i's. A learner of the hunters uses `uuv`; the default
    /// hands on the team's.
    fn reward_uuvs(&mut self, team: f64, _uuv: &[f64], terminal: bool) {
        self.reward(team, terminal);
    }

    /// Called once per slot after every node has decided (a learner's gradient steps).
    fn after_decisions(&mut self) {}
}

/// Turn toward a bearing: the heading change, wrapped, to reach `bearing` (clamping to the
/// command range happens in the vehicle).
fn turn_to(own: &VehicleState, bearing: f64) -> f64 {
    wrap_angle(bearing - own.psi_rad)
}

/// Hunters' baseline: head at the believed target, full acceleration (SPEC 9).
///
/// Departure from SPEC 9, documented: pure pursuit makes the hunters converge on one another
/// (they all steer at one point), and with the default 5 m safe radius most episodes end in a
/// UUV collision before the capture. So the heading aims along the unit vector to the target
/// plus, for every other UUV believed closer than `separation_m`, a unit vector away from it
/// weighted 2 (separation_m - d) / (separation_m - r). `separation_m = 0` is pure pursuit.
#[derive(Debug, Clone, Default)]
pub struct Pursuit {
    pub separation_m: f64,
    pub safe_radius_m: f64,
}

impl Policy for Pursuit {
    fn decide(&mut self, obs: &Observation, p: &VehicleParams, _rng: &mut Stream) -> Command {
        let t = obs.target();
        let (x, y) = (obs.own.x_m, obs.own.y_m);
        let unit = |dx: f64, dy: f64| {
            let d = libm::sqrt(dx * dx + dy * dy);
            if d > 0.0 {
                (dx / d, dy / d, d)
            } else {
                (0.0, 0.0, 0.0)
            }
        };
        let (mut ax, mut ay, _) = unit(t.x_m - x, t.y_m - y);
        if self.separation_m > 0.0 {
            let span = (self.separation_m - self.safe_radius_m).max(1e-9);
            for (j, u) in obs.uuvs().iter().enumerate() {
                if j == obs.node {
                    continue;
                }
                let (ux, uy, d) = unit(x - u.x_m, y - u.y_m);
                if d > 0.0 && d < self.separation_m {
                    let w = 2.0 * (self.separation_m - d) / span;
                    ax += w * ux;
                    ay += w * uy;
                }
            }
        }
        let bearing = libm::atan2(ay, ax);
        Command {
            accel_mps2: p.max_accel_mps2,
            dpsi_rad: turn_to(obs.own, bearing),
        }
    }
}

/// Target's baseline: head away from the believed UUV centroid, full acceleration.
#[derive(Debug, Clone, Default)]
pub struct Flee;

impl Policy for Flee {
    fn decide(&mut self, obs: &Observation, p: &VehicleParams, _rng: &mut Stream) -> Command {
        let uuvs = obs.uuvs();
        let n = uuvs.len() as f64;
        let cx = uuvs.iter().map(|u| u.x_m).sum::<f64>() / n;
        let cy = uuvs.iter().map(|u| u.y_m).sum::<f64>() / n;
        let bearing = libm::atan2(obs.own.y_m - cy, obs.own.x_m - cx);
        Command {
            accel_mps2: p.max_accel_mps2,
            dpsi_rad: turn_to(obs.own, bearing),
        }
    }
}

/// A node that wanders (the `random` target, and the `random` hunters' reference team):
/// acceleration uniform in [-a_max, a_max], heading change uniform in
/// the command range, two draws per decision from the `policy` stream.
#[derive(Debug, Clone, Default)]
pub struct RandomWalk;

impl Policy for RandomWalk {
    fn decide(&mut self, _obs: &Observation, p: &VehicleParams, rng: &mut Stream) -> Command {
        let a = rng.uniform(-p.max_accel_mps2, p.max_accel_mps2);
        let d = rng.uniform(-p.turn_range_rad, p.turn_range_rad);
        Command {
            accel_mps2: a,
            dpsi_rad: d,
        }
    }
}

/// The hunters' baselines core builds itself.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BaselineHunters {
    Pursuit,
    Random,
}

impl BaselineHunters {
    /// The baseline of a configured kind (none for `game` and `dqn`, which core does not build).
    pub fn of(kind: HunterPolicyKind) -> Option<BaselineHunters> {
        match kind {
            HunterPolicyKind::Pursuit => Some(BaselineHunters::Pursuit),
            HunterPolicyKind::Random => Some(BaselineHunters::Random),
            HunterPolicyKind::Game | HunterPolicyKind::Dqn | HunterPolicyKind::External => None,
        }
    }

    pub fn build(self, cfg: &Config) -> Box<dyn Policy> {
        match self {
            BaselineHunters::Pursuit => Box::new(Pursuit {
                separation_m: cfg.policy.pursuit_separation_m,
                safe_radius_m: cfg.scenario.safe_radius_m,
            }),
            BaselineHunters::Random => Box::new(RandomWalk),
        }
    }
}

/// The target's baselines core builds itself.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BaselineTarget {
    Flee,
    Random,
}

impl BaselineTarget {
    /// The baseline of a configured kind (none for `game` and `dqn`).
    pub fn of(kind: TargetPolicyKind) -> Option<BaselineTarget> {
        match kind {
            TargetPolicyKind::Flee => Some(BaselineTarget::Flee),
            TargetPolicyKind::Random => Some(BaselineTarget::Random),
            TargetPolicyKind::Game | TargetPolicyKind::Dqn | TargetPolicyKind::External => None,
        }
    }

    pub fn build(self) -> Box<dyn Policy> {
        match self {
            BaselineTarget::Flee => Box::new(Flee),
            BaselineTarget::Random => Box::new(RandomWalk),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::VehicleCfg;

    #[test]
    fn pursuit_turns_toward_and_flee_away() {
        let p = VehicleParams::from(&VehicleCfg::uuv_default());
        let own = VehicleState {
            x_m: 0.0,
            y_m: 0.0,
            psi_rad: 0.0,
            ..Default::default()
        };
        let views = [
            NodeView {
                x_m: 0.0,
                y_m: 0.0,
                ..Default::default()
            },
            NodeView {
                x_m: 0.0,
                y_m: -10.0,
                ..Default::default()
            },
            NodeView {
                x_m: 0.0,
                y_m: 10.0,
                ..Default::default()
            },
        ];
        let mut rng = Stream::new(0, 0, "policy");
        let obs = Observation {
            node: 0,
            num_uuvs: 2,
            own: &own,
            views: &views,
        };
        let c = Pursuit::default().decide(&obs, &p, &mut rng);
        assert!((c.dpsi_rad - std::f64::consts::FRAC_PI_2).abs() < 1e-15);
        assert_eq!(c.accel_mps2, p.max_accel_mps2);
        let t_own = VehicleState {
            x_m: 0.0,
            y_m: 10.0,
            psi_rad: 0.0,
            ..Default::default()
        };
        let obs = Observation {
            node: 2,
            num_uuvs: 2,
            own: &t_own,
            views: &views,
        };
        let c = Flee.decide(&obs, &p, &mut rng);
        // Centroid (0, -5): away is +y.
        assert!((c.dpsi_rad - std::f64::consts::FRAC_PI_2).abs() < 1e-15);
    }
}
