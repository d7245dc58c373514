//! Keeping the game's hunters apart (`game.safety = "cbf"`, issue 29): a departure from the
//! paper.
//!
//! **Where the game's collisions come from.** SPEC 8's cost (the paper's Eq. 15-26) weighs each
//! hunter's control effort by R_i = alpha g_i^d + beta g_i^c, frozen at the decision; the
//! separation terms g^d and g^c enter only there, and their gradient in the state is dropped.
//! The saddle point p_i* = (1/R_i) (P e)_i therefore drives every hunter straight at the target
//! (a crowded hunter only moves less eagerly), nothing steers it away from a teammate, and game
//! hunters converging on the target collide in most episodes.
//!
//! **The filter.** A control barrier function on each pair's separation,
//! h_ij = ||U_i - U_j||^2 - d^2 (d = `game.cbf_separation_m`), kept from falling faster than
//! dh/dt >= -gamma h (gamma = `game.cbf_rate_per_s`). Reciprocally, each hunter takes half of
//! it from its own motion alone: a_ij . v_i >= -gamma h_ij / 4 with a_ij = U_i - U_j, so neither
//! needs the other's velocity, and two hunters running the filter together keep the whole
//! condition. The hunters' acceleration limit is tiny (a UUV takes minutes to change speed)
//! while a slot may turn them by up to pi/2, so the filter chooses a **heading** at the
//! hunter's current through-water speed: the direction closest to the saddle point's whose
//! velocity meets every teammate's constraint (the magnitude asked for is kept, for the
//! acceleration command). The teammates' positions are the hunter's beliefs, dead-reckoned over
//! their age with their believed velocity: under delay it steers by what it knows, not by the
//! truth. Where no direction meets every constraint (a hunter squeezed between two), it takes
//! the one that violates them least, relative to each teammate's distance.

use crate::config::GameCfg;
use crate::core::policy::Observation;
use crate::core::vehicle::wrap_angle;

/// The filter's settings (`game.cbf_separation_m`, `game.cbf_rate_per_s`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Barrier {
    pub separation_m: f64,
    pub rate_per_s: f64,
}

impl Barrier {
    pub fn new(game: &GameCfg) -> Barrier {
        Barrier {
            separation_m: game.cbf_separation_m,
            rate_per_s: game.cbf_rate_per_s,
        }
    }
}

/// One teammate's constraint on the hunter's velocity v: a . v >= b.
#[derive(Debug, Clone, Copy)]
struct Constraint {
    /// U_i - U_j.
    a: [f64; 2],
    /// ||a||.
    norm: f64,
    /// -gamma h / 4.
    b: f64,
}

impl Constraint {
    fn slack(&self, v: [f64; 2]) -> f64 {
        self.a[0] * v[0] + self.a[1] * v[1] - self.b
    }

    /// Whether `v` meets it, up to rounding at a boundary direction.
    fn holds(&self, v: [f64; 2]) -> bool {
        self.slack(v) >= -1e-9 * (self.norm * (v[0].abs() + v[1].abs()) + self.b.abs())
    }
}

/// Hunter `obs.node`'s saddle-point velocity `desired` through the filter: `desired` itself
/// (the same bits) when its direction meets every teammate's constraint.
pub fn filter_hunter(obs: &Observation, desired: [f64; 2], barrier: &Barrier) -> [f64; 2] {
    let own = obs.own;
    let others: Vec<[f64; 2]> = obs
        .uuvs()
        .iter()
        .enumerate()
        .filter(|(j, _)| *j != obs.node)
        .map(|(_, u)| {
            let age_s = u.age_ns as f64 / 1e9;
            [u.x_m + u.vx_mps * age_s, u.y_m + u.vy_mps * age_s]
        })
        .collect();
    filter(
        [own.x_m, own.y_m],
        own.psi_rad,
        own.u_mps.max(0.0),
        desired,
        &others,
        barrier,
    )
}

/// The filter on plain values: a hunter at `own_xy` heading `psi_rad` at `speed_mps` through
/// the water wants `desired`; `others` are its teammates' (believed) positions.
pub fn filter(
    own_xy: [f64; 2],
    psi_rad: f64,
    speed_mps: f64,
    desired: [f64; 2],
    others: &[[f64; 2]],
    barrier: &Barrier,
) -> [f64; 2] {
    let constraints = constraints(own_xy, others, barrier);
    let magnitude = libm::sqrt(desired[0] * desired[0] + desired[1] * desired[1]);
    let want = if magnitude > 0.0 {
        libm::atan2(desired[1], desired[0])
    } else {
        psi_rad
    };
    let at = |theta: f64| velocity(speed_mps, theta);
    if constraints.iter().all(|c| c.holds(at(want))) {
        return desired;
    }
    let theta = heading(&constraints, want, speed_mps);
    // The asked magnitude is kept (a tiny one where none was asked, so the heading counts).
    let keep = if magnitude > 0.0 {
        magnitude
    } else {
        f64::MIN_POSITIVE
    };
    velocity(keep, theta)
}

/// The velocity of `speed_mps` along `theta`.
fn velocity(speed_mps: f64, theta: f64) -> [f64; 2] {
    let (s, c) = libm::sincos(theta);
    [speed_mps * c, speed_mps * s]
}

/// Every teammate's constraint (one believed exactly at `own_xy` gives no direction to keep
/// away along, and none).
fn constraints(own_xy: [f64; 2], others: &[[f64; 2]], barrier: &Barrier) -> Vec<Constraint> {
    let d2 = barrier.separation_m * barrier.separation_m;
    others
        .iter()
        .map(|o| {
            let a = [own_xy[0] - o[0], own_xy[1] - o[1]];
            let n2 = a[0] * a[0] + a[1] * a[1];
            Constraint {
                a,
                norm: libm::sqrt(n2),
                b: -barrier.rate_per_s * (n2 - d2) / 4.0,
            }
        })
        .filter(|c| c.norm > 0.0)
        .collect()
}

/// The heading closest to `want` whose velocity at `speed_mps` meets every constraint, or the
/// one that violates them least (relative to each teammate's distance) where none does. The
/// best direction lies on a constraint's boundary, or straight away from a teammate.
fn heading(constraints: &[Constraint], want: f64, speed_mps: f64) -> f64 {
    let at = |theta: f64| velocity(speed_mps, theta);
    let mut candidates = Vec::with_capacity(3 * constraints.len());
    for c in constraints {
        let away = libm::atan2(c.a[1], c.a[0]);
        candidates.push(away);
        if speed_mps > 0.0 {
            let cos_delta = c.b / (c.norm * speed_mps);
            if (-1.0..=1.0).contains(&cos_delta) {
                let delta = libm::acos(cos_delta);
                candidates.push(away + delta);
                candidates.push(away - delta);
            }
        }
    }
    let off = |theta: f64| wrap_angle(theta - want).abs();
    let feasible = candidates
        .iter()
        .copied()
        .filter(|&t| constraints.iter().all(|c| c.holds(at(t))))
        .fold(None, |best: Option<f64>, t| match best {
            Some(b) if off(b) <= off(t) => Some(b),
            _ => Some(t),
        });
    feasible.unwrap_or_else(|| {
        // None meets them all: the least relative violation.
        let worst = |t: f64| {
            constraints
                .iter()
                .map(|c| c.slack(at(t)) / c.norm)
                .fold(f64::INFINITY, f64::min)
        };
        candidates
            .iter()
            .copied()
            .fold((f64::NEG_INFINITY, want), |(bw, bt), t| {
                let w = worst(t);
                if w > bw { (w, t) } else { (bw, bt) }
            })
            .1
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn barrier() -> Barrier {
        Barrier {
            separation_m: 10.0,
            rate_per_s: 0.5,
        }
    }

    fn dist(a: [f64; 2], b: [f64; 2]) -> f64 {
        libm::sqrt((a[0] - b[0]) * (a[0] - b[0]) + (a[1] - b[1]) * (a[1] - b[1]))
    }

    #[test]
    fn far_apart_the_command_is_unchanged() {
        let desired = [1.3, -0.7];
        let out = filter(
            [0.0, 0.0],
            0.2,
            1.5,
            desired,
            &[[100.0, 0.0], [0.0, -80.0]],
            &barrier(),
        );
        assert_eq!(out.map(f64::to_bits), desired.map(f64::to_bits));
        // Near a teammate but moving away from it: unchanged too.
        let out = filter([0.0, 0.0], 0.0, 1.5, [-1.0, 0.0], &[[8.0, 0.0]], &barrier());
        assert_eq!(out, [-1.0, 0.0]);
    }

    /// Two hunters 60 m apart, each wanting to go straight at the other at 1.5 m/s, with one
    /// heading change per 1 s slot: the closest they come.
    fn closest_approach(filtered: bool) -> f64 {
        let mut p = [[-30.0, 0.0], [30.0, 0.0]];
        let mut psi = [0.0, std::f64::consts::PI];
        let speed = 1.5;
        let mut closest = dist(p[0], p[1]);
        for _ in 0..120 {
            let mut next = p;
            for i in 0..2 {
                let other = p[1 - i];
                let desired = [other[0] - p[i][0], other[1] - p[i][1]];
                let v = if filtered {
                    filter(p[i], psi[i], speed, desired, &[other], &barrier())
                } else {
                    desired
                };
                psi[i] = libm::atan2(v[1], v[0]);
                let (s, c) = libm::sincos(psi[i]);
                next[i] = [p[i][0] + speed * c, p[i][1] + speed * s];
            }
            p = next;
            closest = closest.min(dist(p[0], p[1]));
        }
        closest
    }

    #[test]
    fn two_hunters_on_a_collision_course_separate() {
        // Unfiltered they meet (within the 5 m safe radius); filtered they stay outside it.
        assert!(closest_approach(false) < 5.0, "{}", closest_approach(false));
        let filtered = closest_approach(true);
        assert!(filtered > 5.0, "closest approach {filtered} m");
    }

    #[test]
    fn a_velocity_that_breaks_a_constraint_is_turned_until_it_holds() {
        // A teammate 8 m ahead (inside d = 10 m): straight on is refused; the new direction
        // keeps the speed's magnitude and meets the constraint, turning as little as it can.
        let b = barrier();
        let out = filter([0.0, 0.0], 0.0, 1.5, [2.0, 0.0], &[[8.0, 0.0]], &b);
        assert!((libm::sqrt(out[0] * out[0] + out[1] * out[1]) - 2.0).abs() < 1e-12);
        let v = [1.5 * out[0] / 2.0, 1.5 * out[1] / 2.0];
        let slack = -8.0 * v[0] - (-b.rate_per_s * (64.0 - 100.0) / 4.0);
        assert!(slack >= -1e-9, "slack {slack}");
        assert!(out[0] < 0.0, "it turns away: {out:?}");
    }
}
