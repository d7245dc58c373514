//! The outcome check at a slot boundary, on the true positions.

use super::fleet::dist;
use crate::config::ScenarioCfg as Scenario;
use crate::msg::Outcome;

/// What the true state at a slot boundary says.
#[derive(Debug, Clone, PartialEq)]
pub(super) struct Check {
    /// ||e_i||: every UUV's distance to the target.
    pub e: Vec<f64>,
    /// Two UUVs are closer than the safe radius.
    pub collided: bool,
    /// The episode ends here, and how.
    pub outcome: Option<Outcome>,
}

/// Checks the boundary of slot `slot` (`positions`: UUVs 0..M, the target last).
///
/// Priority: capture (wins a tie with escape, SPEC 2), then collision (when it ends the
/// episode), then escape, then timeout.
pub(super) fn check(sc: &Scenario, positions: &[[f64; 2]], slot: u32) -> Check {
    let m = positions.len() - 1;
    let tpos = positions[m];
    let e: Vec<f64> = positions[..m].iter().map(|&p| dist(p, tpos)).collect();
    let mut collided = false;
    for i in 0..m {
        for j in i + 1..m {
            collided |= dist(positions[i], positions[j]) < sc.safe_radius_m;
        }
    }
    let captured = e.iter().any(|&d| d < sc.attack_radius_m);
    let escaped = e.iter().any(|&d| d > sc.sensing_radius_m);
    let outcome = if captured {
        Some(Outcome::Capture)
    } else if collided && sc.end_on_collision {
        Some(Outcome::Collision)
    } else if escaped {
        Some(Outcome::Escape)
    } else if slot >= sc.max_slots {
        Some(Outcome::Timeout)
    } else {
        None
    };
    Check {
        e,
        collided,
        outcome,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scenario() -> Scenario {
        crate::config::Config::default().scenario
    }

    /// Two UUVs at `a` and `b` on the x axis, the target at `t`.
    fn at(a: f64, b: f64, t: f64) -> Vec<[f64; 2]> {
        vec![[a, 0.0], [b, 0.0], [t, 0.0]]
    }

    #[test]
    fn each_outcome_and_its_priority() {
        let sc = scenario();
        let (r, safe, far) = (sc.attack_radius_m, sc.safe_radius_m, sc.sensing_radius_m);
        let spread = 4.0 * safe;
        // Nothing yet.
        let c = check(&sc, &at(0.0, spread, 2.0 * r + spread), 1);
        assert_eq!(c.outcome, None);
        assert!(!c.collided);
        assert_eq!(c.e, vec![2.0 * r + spread, 2.0 * r]);
        // Capture wins a tie with escape.
        let tie = check(&sc, &at(-far - 1.0, spread, spread + r / 2.0), 1);
        assert_eq!(tie.outcome, Some(Outcome::Capture));
        // Escape.
        let gone = check(&sc, &at(0.0, spread, far + 1.0), 1);
        assert_eq!(gone.outcome, Some(Outcome::Escape));
        // Timeout at the last slot only.
        let mid = 2.0 * r + spread;
        assert_eq!(
            check(&sc, &at(0.0, spread, mid), sc.max_slots - 1).outcome,
            None
        );
        assert_eq!(
            check(&sc, &at(0.0, spread, mid), sc.max_slots).outcome,
            Some(Outcome::Timeout)
        );
    }

    #[test]
    fn a_collision_ends_the_episode_only_when_configured() {
        let mut sc = scenario();
        let close = at(0.0, sc.safe_radius_m / 2.0, 3.0 * sc.attack_radius_m + 10.0);
        sc.end_on_collision = true;
        let c = check(&sc, &close, 1);
        assert!(c.collided);
        assert_eq!(c.outcome, Some(Outcome::Collision));
        sc.end_on_collision = false;
        let c = check(&sc, &close, 1);
        assert!(c.collided);
        assert_eq!(c.outcome, None);
    }
}
