//! Disturbances tau_d (SPEC 4): a per-vehicle body force held for one slot, and an earth-frame
//! Gauss-Markov current shared by all vehicles. Both draw only from the episode's
//! `disturbance` stream, in a fixed order: per slot, the current first (when on), then every
//! node's force in node order (when tau_max > 0).

use super::rng::Stream;
use crate::config::DisturbanceCfg;

/// The current's state (a plain value of [`crate::msg`]; its methods are here).
pub use crate::msg::Current;

impl Current {
    /// The current as an earth-frame velocity vector.
    pub fn velocity_mps(&self) -> [f64; 2] {
        let (sn, cs) = libm::sincos(self.direction_rad);
        [self.speed_mps * cs, self.speed_mps * sn]
    }
}

/// The disturbance model of one episode.
#[derive(Debug, Clone)]
pub struct Disturbances {
    cfg: DisturbanceCfg,
    pub current: Current,
    /// Body-frame force/torque of each node for the current slot.
    pub forces: Vec<[f64; 3]>,
}

impl Disturbances {
    /// Initial state: no force, the current (when on) at its initial speed and a seeded direction.
    pub fn new(cfg: &DisturbanceCfg, num_nodes: usize, rng: &mut Stream) -> Disturbances {
        let current = if cfg.current {
            Current {
                speed_mps: cfg.current_initial_mps,
                direction_rad: rng.uniform(-std::f64::consts::PI, std::f64::consts::PI),
            }
        } else {
            Current::default()
        };
        Disturbances {
            cfg: cfg.clone(),
            current,
            forces: vec![[0.0; 3]; num_nodes],
        }
    }

    /// Resamples for a new slot of `slot_s` seconds.
    ///
    /// The current follows Vc_dot + mu Vc = w (SPEC 4), stepped once per slot by Euler with
    /// w ~ N(0, sigma^2) held over the slot, then clipped to [0, Vc_max]; the direction follows
    /// the same process unclipped. The force components are uniform in [-tau_max, tau_max], the
    /// torque scaled by `torque_ratio_m`.
    pub fn resample(&mut self, slot_s: f64, rng: &mut Stream) {
        let c = &self.cfg;
        if c.current {
            let w_speed = c.current_sigma_mps2 * rng.normal();
            let w_dir = c.current_dir_sigma_rad_per_s * rng.normal();
            let cur = &mut self.current;
            cur.speed_mps = (cur.speed_mps
                + slot_s * (-c.current_mu_per_s * cur.speed_mps + w_speed))
                .clamp(0.0, c.current_max_mps);
            cur.direction_rad += slot_s * (-c.current_dir_mu_per_s * cur.direction_rad + w_dir);
        }
        if c.tau_max_n > 0.0 {
            let t = c.tau_max_n;
            for f in &mut self.forces {
                *f = [
                    rng.uniform(-t, t),
                    rng.uniform(-t, t),
                    c.torque_ratio_m * rng.uniform(-t, t),
                ];
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn forces_stay_in_range_and_current_is_clipped() {
        let cfg = DisturbanceCfg {
            tau_max_n: 10.0,
            current: true,
            current_sigma_mps2: 1.0,
            ..DisturbanceCfg::default()
        };
        let mut rng = Stream::new(1, 0, "disturbance");
        let mut d = Disturbances::new(&cfg, 4, &mut rng);
        let mut any_nonzero = false;
        for _ in 0..1000 {
            d.resample(1.0, &mut rng);
            for f in &d.forces {
                assert!(f[0].abs() <= 10.0 && f[1].abs() <= 10.0 && f[2].abs() <= 1.0);
                any_nonzero |= f[0] != 0.0;
            }
            assert!((0.0..=cfg.current_max_mps).contains(&d.current.speed_mps));
        }
        assert!(any_nonzero);
    }

    #[test]
    fn zero_range_means_no_force_and_no_draws() {
        let cfg = DisturbanceCfg::default();
        let mut rng = Stream::new(1, 0, "disturbance");
        let mut d = Disturbances::new(&cfg, 4, &mut rng);
        d.resample(1.0, &mut rng);
        assert!(d.forces.iter().all(|f| *f == [0.0; 3]));
        let mut fresh = Stream::new(1, 0, "disturbance");
        assert_eq!(rng.next_u64(), fresh.next_u64());
    }
}
