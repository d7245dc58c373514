//! The `game` policies (SPEC 8-9): each node solves the game from its own beliefs at every
//! decision and steers along its saddle-point velocity. The paper's game never steers a hunter
//! away from a teammate (see [`super::safety`] for why, and for `game.safety = "cbf"`, which
//! does).

use super::safety::{Barrier, filter_hunter};
use super::{GameWeights, saddle_point, solve_exact, solve_rk4, value};
use crate::config::{Config, GameCfg, GameSafety, GameSolver, PayoffCfg};
use crate::core::policy::{NodeView, Observation, Policy};
use crate::core::rng::Stream;
use crate::core::vehicle::{Command, VehicleParams, wrap_angle};

/// What one game decision used, for the record (core's diagnostics value).
pub use crate::core::policy::Diagnostics as GameDiagnostics;

/// R_i of every believed hunter: alpha g_i^d + beta g_i^c (SPEC 8), capped so a hunter inside
/// another's safe radius (g^d = +inf) still gives a finite, very expensive control.
pub fn hunter_weights(payoff: &PayoffCfg, safe_radius_m: f64, uuvs: &[NodeView]) -> Vec<f64> {
    let r2 = safe_radius_m * safe_radius_m;
    (0..uuvs.len())
        .map(|i| {
            let (mut gd, mut gc) = (0.0, 0.0);
            for (j, u) in uuvs.iter().enumerate() {
                if j == i {
                    continue;
                }
                let dx = uuvs[i].x_m - u.x_m;
                let dy = uuvs[i].y_m - u.y_m;
                let d2 = dx * dx + dy * dy;
                let excess = d2 - r2;
                gd += if excess > 0.0 {
                    libm::pow(excess, -payoff.c)
                } else {
                    f64::INFINITY
                };
                gc += d2;
            }
            (payoff.alpha_d * gd + payoff.beta_c * gc).clamp(1e-9, 1e12)
        })
        .collect()
}

/// The game policy of a hunter or the target.
#[derive(Debug, Clone)]
pub struct GamePolicy {
    game: GameCfg,
    payoff: PayoffCfg,
    safe_radius_m: f64,
    slot_s: f64,
    last: Option<GameDiagnostics>,
}

impl GamePolicy {
    pub fn new(cfg: &Config) -> GamePolicy {
        GamePolicy {
            game: cfg.game.clone(),
            payoff: cfg.payoff.clone(),
            safe_radius_m: cfg.scenario.safe_radius_m,
            slot_s: cfg.time.slot_s,
            last: None,
        }
    }
}

impl Policy for GamePolicy {
    fn decide(&mut self, obs: &Observation, p: &VehicleParams, _rng: &mut Stream) -> Command {
        let uuvs = obs.uuvs();
        let t = obs.target();
        let e: Vec<[f64; 2]> = uuvs
            .iter()
            .map(|u| [t.x_m - u.x_m, t.y_m - u.y_m])
            .collect();
        let inv_d2: f64 = e
            .iter()
            .map(|x| 1.0 / (x[0] * x[0] + x[1] * x[1]).max(1e-6))
            .sum();
        let w = GameWeights {
            r: hunter_weights(&self.payoff, self.safe_radius_m, uuvs),
            r_t: self.game.w_t * inv_d2,
            w_f: self.game.w_f,
        };
        let sol = match self.game.solver {
            GameSolver::Exact => solve_exact(&w, self.game.horizon_s, self.game.fallback_fraction),
            GameSolver::Rk4 => {
                solve_rk4(
                    &w,
                    self.game.horizon_s,
                    self.game.rk4_step_s,
                    self.game.blowup,
                )
                .0
            }
        };
        let (hunters, target) = saddle_point(&w, &sol.p, &e);
        let mut gain2 = 0.0;
        for i in 0..w.m() {
            for j in 0..w.m() {
                let g = sol.p[(i, j)] / w.r[i];
                gain2 += g * g;
            }
        }
        self.last = Some(GameDiagnostics {
            horizon_s: sol.horizon_s,
            conjugate_tau_s: sol.conjugate.map(|c| c.tau_s),
            gain_norm: libm::sqrt(gain2),
            value: value(&sol.p, &e),
        });
        let v = if obs.node < obs.num_uuvs {
            match self.game.safety {
                GameSafety::None => hunters[obs.node],
                GameSafety::Cbf => filter_hunter(obs, hunters[obs.node], &Barrier::new(&self.game)),
            }
        } else {
            target
        };
        velocity_command(obs, p, v, self.slot_s)
    }

    fn take_diagnostics(&mut self) -> Option<GameDiagnostics> {
        self.last.take()
    }
}

/// A desired earth-frame velocity as a slot's command: head along it, accelerate toward its
/// speed (clamped to the vehicle's speed limit) within the acceleration limit.
pub fn velocity_command(obs: &Observation, p: &VehicleParams, v: [f64; 2], slot_s: f64) -> Command {
    let speed = libm::sqrt(v[0] * v[0] + v[1] * v[1]).min(p.max_speed_mps);
    let heading = if speed > 0.0 {
        libm::atan2(v[1], v[0])
    } else {
        obs.own.psi_rad
    };
    Command {
        accel_mps2: ((speed - obs.own.u_mps) / slot_s).clamp(-p.max_accel_mps2, p.max_accel_mps2),
        dpsi_rad: wrap_angle(heading - obs.own.psi_rad),
    }
}
