//! The zero-sum linear-quadratic pursuit game of SPEC 8 (the paper's Eq. 15-26), pure core.
//!
//! State: the relative positions e_i = T - U_i of the M hunters, with single-integrator
//! kinematics e_i' = q - p_i. Cost (the hunters minimise, the target maximises):
//!
//! ```text
//! J = 1/2 e(T)' Qf e(T) + 1/2 ∫ ( Σ_i p_i' R_i p_i - q' R_T q ) dt,  R_i, R_T frozen at the decision
//! ```
//!
//! The planar x and y components decouple identically (every matrix is `X ⊗ I2`), so the game
//! is solved on M×M matrices: B1 = -I (one column per hunter), B2 = 1 (the target moves every
//! e_i), R = diag(R_i), Qf = w_f I. The game Riccati equation (Eq. 25) in time-to-go τ = T - t is
//!
//! ```text
//! dP/dτ = -P S P,   S = B1 R^-1 B1' - B2 R_T^-1 B2' = diag(1/R_i) - (1/R_T) 1 1',   P(0) = Qf
//! ```
//!
//! [`solve_rk4`] integrates it with classical RK4; because S is constant (the weights are
//! frozen), it also has the exact solution P(τ) = (Qf^-1 + τ S)^-1 ([`solve_exact`]), which the
//! policies use (it is exact and ~1000x cheaper) and the tests hold the RK4 solver against.
//! A conjugate point (no saddle point) is where P leaves the positive-definite cone or blows up;
//! for the exact form it is τ_c = 1 / (w_f |λ_min(S)|) when λ_min(S) < 0.
//!
//! Feedback saddle point (Eq. 24, 26): p_i* = (1/R_i) (P e)_i, q* = (1/R_T) Σ_i (P e)_i.
//!
//! The hunters' separation enters only through the frozen R_i, so the saddle point never
//! steers a hunter away from a teammate: game hunters collide in most episodes ([`safety`]
//! says why, and filters them apart under `game.safety = "cbf"`, a departure from the paper).

use nalgebra::{DMatrix, DVector};

pub mod policy;
pub mod safety;

/// The frozen weights of one game.
#[derive(Debug, Clone, PartialEq)]
pub struct GameWeights {
    /// R_i of every hunter.
    pub r: Vec<f64>,
    /// R_T of the target.
    pub r_t: f64,
    /// Qf = w_f I.
    pub w_f: f64,
}

impl GameWeights {
    pub fn m(&self) -> usize {
        self.r.len()
    }

    /// S = diag(1/R_i) - (1/R_T) 1 1'.
    pub fn s(&self) -> DMatrix<f64> {
        let m = self.m();
        DMatrix::from_fn(m, m, |i, j| {
            let d = if i == j { 1.0 / self.r[i] } else { 0.0 };
            d - 1.0 / self.r_t
        })
    }
}

/// Where the solve failed to reach the asked horizon.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ConjugatePoint {
    /// Time-to-go at which P stopped being positive definite or bounded.
    pub tau_s: f64,
}

/// A solved game: P at the decision (time-to-go `horizon_s`).
#[derive(Debug, Clone, PartialEq)]
pub struct Solution {
    pub p: DMatrix<f64>,
    /// The horizon the solution is for.
    pub horizon_s: f64,
    /// The conjugate point that forced a shorter horizon, if any.
    pub conjugate: Option<ConjugatePoint>,
}

fn is_positive_definite(p: &DMatrix<f64>) -> bool {
    p.clone().cholesky().is_some()
}

/// The smallest eigenvalue of the symmetric S.
pub fn min_eigenvalue(s: &DMatrix<f64>) -> f64 {
    s.clone()
        .symmetric_eigen()
        .eigenvalues
        .iter()
        .cloned()
        .fold(f64::INFINITY, f64::min)
}

/// The conjugate point of the game, τ_c = 1 / (w_f |λ_min(S)|), or `None` when the game has a
/// saddle point at every horizon (λ_min(S) >= 0).
pub fn conjugate_tau(w: &GameWeights) -> Option<f64> {
    let lmin = min_eigenvalue(&w.s());
    (lmin < 0.0).then(|| 1.0 / (w.w_f * -lmin))
}

/// The exact P at time-to-go `tau`: (Qf^-1 + τ S)^-1. `None` past the conjugate point.
pub fn p_exact(w: &GameWeights, tau: f64) -> Option<DMatrix<f64>> {
    let m = w.m();
    let a = DMatrix::<f64>::identity(m, m) / w.w_f + w.s() * tau;
    let inv = a.cholesky()?.inverse();
    Some(inv)
}

/// Solves for `horizon_s` exactly; past a conjugate point falls back to `fallback_fraction` of
/// the conjugate time (the longest horizon with a saddle point, with a margin, since P is
/// unbounded at τ_c itself).
pub fn solve_exact(w: &GameWeights, horizon_s: f64, fallback_fraction: f64) -> Solution {
    match conjugate_tau(w) {
        Some(tc) if tc <= horizon_s => {
            let h = fallback_fraction * tc;
            Solution {
                p: p_exact(w, h).expect("a horizon short of the conjugate point has a solution"),
                horizon_s: h,
                conjugate: Some(ConjugatePoint { tau_s: tc }),
            }
        }
        _ => Solution {
            p: p_exact(w, horizon_s).expect("no conjugate point inside the horizon"),
            horizon_s,
            conjugate: None,
        },
    }
}

/// One RK4 step of dP/dτ = -P S P.
fn rk4_step(p: &DMatrix<f64>, s: &DMatrix<f64>, h: f64) -> DMatrix<f64> {
    let f = |x: &DMatrix<f64>| -(x * s * x);
    let k1 = f(p);
    let k2 = f(&(p + &k1 * (0.5 * h)));
    let k3 = f(&(p + &k2 * (0.5 * h)));
    let k4 = f(&(p + &k3 * h));
    p + (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (h / 6.0)
}

/// Integrates the Riccati equation from τ = 0 to `horizon_s` with RK4 steps of at most
/// `step_s`. Stops at the first step where P is no longer positive definite or its largest
/// entry exceeds `blowup`: that is the conjugate point, and the solution is for the last good τ
/// (the longest horizon that exists on this grid). The trajectory of P at every step is
/// returned too (for closed-loop evaluation).
pub fn solve_rk4(
    w: &GameWeights,
    horizon_s: f64,
    step_s: f64,
    blowup: f64,
) -> (Solution, Vec<DMatrix<f64>>) {
    let n = (horizon_s / step_s).ceil().max(1.0) as usize;
    let h = horizon_s / n as f64;
    let s = w.s();
    let m = w.m();
    let mut p = DMatrix::<f64>::identity(m, m) * w.w_f;
    let mut path = vec![p.clone()];
    for k in 0..n {
        let next = rk4_step(&p, &s, h);
        let bad = !next.iter().all(|x| x.is_finite())
            || next.amax() > blowup
            || !is_positive_definite(&next);
        if bad {
            let tau = k as f64 * h;
            return (
                Solution {
                    p,
                    horizon_s: tau,
                    conjugate: Some(ConjugatePoint { tau_s: tau + h }),
                },
                path,
            );
        }
        p = next;
        path.push(p.clone());
    }
    (
        Solution {
            p,
            horizon_s,
            conjugate: None,
        },
        path,
    )
}

/// The feedback saddle point at the decision: hunters' velocities p_i* and the target's q*, for
/// the planar relative positions `e` (one [x, y] per hunter).
pub fn saddle_point(
    w: &GameWeights,
    p: &DMatrix<f64>,
    e: &[[f64; 2]],
) -> (Vec<[f64; 2]>, [f64; 2]) {
    let m = w.m();
    let mut pe = vec![[0.0; 2]; m];
    for (axis, _) in [0usize, 1].iter().enumerate() {
        let v = DVector::from_fn(m, |i, _| e[i][axis]);
        let r = p * v;
        for i in 0..m {
            pe[i][axis] = r[i];
        }
    }
    let hunters = (0..m)
        .map(|i| [pe[i][0] / w.r[i], pe[i][1] / w.r[i]])
        .collect();
    let sum = pe
        .iter()
        .fold([0.0, 0.0], |a, x| [a[0] + x[0], a[1] + x[1]]);
    (hunters, [sum[0] / w.r_t, sum[1] / w.r_t])
}

/// The game's value at the decision, 1/2 e' P e (both axes).
// The axis indexes the inner arrays, in a closure; an iterator would not read better.
#[allow(clippy::needless_range_loop)]
pub fn value(p: &DMatrix<f64>, e: &[[f64; 2]]) -> f64 {
    let m = e.len();
    let mut v = 0.0;
    for axis in 0..2 {
        let x = DVector::from_fn(m, |i, _| e[i][axis]);
        v += 0.5 * x.dot(&(p * &x));
    }
    v
}

#[cfg(test)]
mod tests;
