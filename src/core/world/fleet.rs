//! The vehicles and the disturbances that act on them: spawn, sub-steps, resamples, and the
//! true state as the other stages read it.

use super::Sim;
use crate::core::disturbance::Disturbances;
use crate::core::lanes::{self, Forces};
use crate::core::policy::NodeView;
use crate::core::rng::Stream;
use crate::core::vehicle::{Vehicle, VehicleParams};
use crate::core::vehicle::{VehicleState, ground_velocity_from};
use crate::msg::VehicleMsg;

/// Every vehicle (UUVs 0..M, the target M) and the disturbance model with its stream.
#[derive(Debug, Clone)]
pub(super) struct Fleet {
    pub vehicles: Vec<Vehicle>,
    pub dist: Disturbances,
    rng_dist: Stream,
}

impl Fleet {
    /// Asks for the vehicles and their forces ([`crate::core::prefetch`]).
    pub fn prefetch(&self) {
        crate::core::prefetch::slice(&self.vehicles);
        crate::core::prefetch::slice(&self.dist.forces);
    }

    /// Spawn (SPEC 2): UUVs on a ring around O from a seeded angle, the target at a seeded
    /// bearing, UUVs heading at the target, the target at a seeded heading; then the
    /// disturbances' initial state. Draws from the `spawn` and `disturbance` streams of
    /// `seed`'s episode `episode`.
    pub fn spawn(sim: &Sim, seed: u64, episode: u32) -> Fleet {
        use std::f64::consts::{PI, TAU};
        let cfg = &sim.cfg;
        let scope = u64::from(episode);
        let mut rng_spawn = Stream::new(seed, scope, "spawn");
        let mut rng_dist = Stream::new(seed, scope, "disturbance");
        let m = sim.num_uuvs;
        let sc = &cfg.scenario;
        let theta0 = rng_spawn.uniform(-PI, PI);
        let bearing = rng_spawn.uniform(-PI, PI);
        let target_heading = rng_spawn.uniform(-PI, PI);
        let (bs, bc) = libm::sincos(bearing);
        let tx = sc.center_x_m + sc.target_distance_m * bc;
        let ty = sc.center_y_m + sc.target_distance_m * bs;
        let mut vehicles = Vec::with_capacity(sim.num_nodes);
        for i in 0..m {
            let a = theta0 + TAU * i as f64 / m as f64;
            let (s, c) = libm::sincos(a);
            let x = sc.center_x_m + sc.uuv_ring_radius_m * c;
            let y = sc.center_y_m + sc.uuv_ring_radius_m * s;
            vehicles.push(Vehicle::new(VehicleState {
                x_m: x,
                y_m: y,
                psi_rad: libm::atan2(ty - y, tx - x),
                u_mps: cfg.uuv.initial_speed_mps(),
                ..Default::default()
            }));
        }
        vehicles.push(Vehicle::new(VehicleState {
            x_m: tx,
            y_m: ty,
            psi_rad: target_heading,
            u_mps: cfg.target.initial_speed_mps(),
            ..Default::default()
        }));
        let dist = Disturbances::new(&cfg.disturbance, sim.num_nodes, &mut rng_dist);
        Fleet {
            vehicles,
            dist,
            rng_dist,
        }
    }

    pub fn current_mps(&self) -> [f64; 2] {
        self.dist.current.velocity_mps()
    }

    #[cfg(test)]
    pub fn pos(&self, node: usize) -> [f64; 2] {
        let s = &self.vehicles[node].state;
        [s.x_m, s.y_m]
    }

    #[cfg(test)]
    pub fn positions(&self) -> Vec<[f64; 2]> {
        (0..self.vehicles.len()).map(|i| self.pos(i)).collect()
    }

    #[cfg(test)]
    pub fn states(&self) -> Vec<VehicleState> {
        let mut out = Vec::with_capacity(self.vehicles.len());
        self.states_into(&mut out);
        out
    }

    /// [`Fleet::states`] into `out` (its contents replaced).
    pub fn states_into(&self, out: &mut Vec<VehicleState>) {
        out.clear();
        out.extend(self.vehicles.iter().map(|v| v.state));
    }

    /// The truth about `node` as a view of age 0 (its ground velocity under the current): what
    /// [`Fleet::true_views_into`] gives for it.
    #[cfg(test)]
    pub fn true_view(&self, node: usize) -> NodeView {
        let s = &self.vehicles[node].state;
        let v = crate::core::vehicle::ground_velocity(s, self.current_mps());
        NodeView {
            x_m: s.x_m,
            y_m: s.y_m,
            psi_rad: s.psi_rad,
            vx_mps: v[0],
            vy_mps: v[1],
            age_ns: 0,
        }
    }

    pub fn true_views(&self) -> Vec<NodeView> {
        let mut out = Vec::with_capacity(self.vehicles.len());
        self.true_views_into(&mut out);
        out
    }

    /// [`Fleet::true_views`] into `out` (its contents replaced).
    /// The headings' sines and cosines are taken four at a time ([`lanes::sincos`], the bits
    /// of `libm::sincos`), so each view is the one `ground_velocity` gives (a test compares
    /// them).
    pub fn true_views_into(&self, out: &mut Vec<NodeView>) {
        out.clear();
        let c = self.current_mps();
        for_each_sincos(&self.vehicles, |v, sc| {
            let s = &v.state;
            let g = ground_velocity_from(s, sc, c);
            out.push(NodeView {
                x_m: s.x_m,
                y_m: s.y_m,
                psi_rad: s.psi_rad,
                vx_mps: g[0],
                vy_mps: g[1],
                age_ns: 0,
            });
        });
    }

    /// Every vehicle as recorded (state and ground velocity).
    pub fn vehicle_msgs(&self) -> Vec<VehicleMsg> {
        let mut out = Vec::with_capacity(self.vehicles.len());
        self.vehicle_msgs_into(&mut out);
        out
    }

    /// [`Fleet::vehicle_msgs`] into `out`'s buffer (what it held is dropped).
    pub fn vehicle_msgs_into(&self, out: &mut Vec<VehicleMsg>) {
        let c = self.current_mps();
        out.clear();
        for_each_sincos(&self.vehicles, |v, sc| {
            out.push(vehicle_msg_from(&v.state, sc, c))
        });
    }

    /// Integrates every vehicle over one sub-step under the held disturbance: the Fossen
    /// vehicles in [`Sim::fossen_groups`] of [`lanes::LANES`] ([`lanes::fossen_substep`], the
    /// same bits as one at a time), the others one by one. Each vehicle's sub-step reads only
    /// its own state and forces, so the order cannot change a number.
    pub fn substep(&mut self, sim: &Sim) {
        let forces = Forces {
            tau_d: &self.dist.forces,
            current_mps: self.current_mps(),
        };
        for group in &sim.fossen_groups {
            lanes::fossen_substep(group, &mut self.vehicles, &forces, sim.substep_s);
        }
        for &i in &sim.other_nodes {
            let env = forces.env(i);
            self.vehicles[i].substep(sim.params(i), &env, sim.substep_s, sim.slot_s);
        }
    }

    /// Draws the next slot's disturbance.
    pub fn resample(&mut self, sim: &Sim) {
        self.dist.resample(sim.slot_s, &mut self.rng_dist);
    }

    /// Sets `node`'s command for the slot (clamped to its limits); returns what was applied.
    pub fn command(
        &mut self,
        params: &VehicleParams,
        node: usize,
        raw: crate::msg::Command,
    ) -> crate::msg::Command {
        self.vehicles[node].set_command(params, raw)
    }
}

/// Calls `f` with each vehicle, in order, and `libm::sincos` of its heading, taken four
/// headings at a time ([`lanes::sincos`]; a last group of fewer is filled with copies of its
/// first heading, whose results are dropped).
fn for_each_sincos(vehicles: &[Vehicle], mut f: impl FnMut(&Vehicle, (f64, f64))) {
    for group in vehicles.chunks(lanes::LANES) {
        let psi: [f64; lanes::LANES] =
            std::array::from_fn(|l| group.get(l).unwrap_or(&group[0]).state.psi_rad);
        let (sn, cs) = lanes::sincos(&psi);
        for (l, v) in group.iter().enumerate() {
            f(v, (sn[l], cs[l]));
        }
    }
}

/// A vehicle's state as recorded, with its ground velocity under `current`: what
/// [`Fleet::vehicle_msgs_into`] gives for it.
#[cfg(test)]
fn vehicle_msg(s: &VehicleState, current: [f64; 2]) -> VehicleMsg {
    vehicle_msg_from(s, libm::sincos(s.psi_rad), current)
}

/// A vehicle's record with `libm::sincos(s.psi_rad)` given.
fn vehicle_msg_from(s: &VehicleState, sc: (f64, f64), current: [f64; 2]) -> VehicleMsg {
    let v = ground_velocity_from(s, sc, current);
    VehicleMsg {
        x_m: s.x_m,
        y_m: s.y_m,
        psi_rad: s.psi_rad,
        u_mps: s.u_mps,
        v_mps: s.v_mps,
        r_radps: s.r_radps,
        vx_mps: v[0],
        vy_mps: v[1],
    }
}

/// Euclidean distance in the plane.
pub(super) fn dist(a: [f64; 2], b: [f64; 2]) -> f64 {
    let dx = a[0] - b[0];
    let dy = a[1] - b[1];
    libm::sqrt(dx * dx + dy * dy)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::{Config, VehicleModel};
    use crate::core::vehicle::Environment;

    fn sim() -> Sim {
        Sim::new(&Config::default())
    }

    #[test]
    fn spawn_puts_the_uuvs_on_the_ring_heading_at_the_target() {
        let sim = sim();
        let sc = &sim.cfg.scenario;
        let fleet = Fleet::spawn(&sim, sim.cfg.run.seed, 3);
        let m = sim.num_uuvs;
        assert_eq!(fleet.vehicles.len(), m + 1);
        let centre = [sc.center_x_m, sc.center_y_m];
        let target = fleet.pos(m);
        assert!((dist(target, centre) - sc.target_distance_m).abs() < 1e-9);
        for i in 0..m {
            let p = fleet.pos(i);
            assert!((dist(p, centre) - sc.uuv_ring_radius_m).abs() < 1e-9);
            let want = libm::atan2(target[1] - p[1], target[0] - p[0]);
            assert_eq!(fleet.vehicles[i].state.psi_rad, want);
        }
    }

    #[test]
    fn spawn_is_a_function_of_seed_and_episode() {
        let sim = sim();
        let a = Fleet::spawn(&sim, sim.cfg.run.seed, 0).states();
        assert_eq!(a, Fleet::spawn(&sim, sim.cfg.run.seed, 0).states());
        assert_ne!(a, Fleet::spawn(&sim, sim.cfg.run.seed, 1).states());
        let mut other = sim.cfg.clone();
        other.run.seed += 1;
        assert_ne!(a, Fleet::spawn(&sim, other.run.seed, 0).states());
    }

    #[test]
    fn a_substep_moves_every_vehicle_and_a_resample_draws_new_forces() {
        let mut cfg = Config::default();
        cfg.disturbance.tau_max_n = 10.0;
        let sim = Sim::new(&cfg);
        let mut fleet = Fleet::spawn(&sim, sim.cfg.run.seed, 0);
        let before = fleet.positions();
        fleet.substep(&sim);
        for (a, b) in before.iter().zip(fleet.positions()) {
            assert!(dist(*a, b) > 0.0, "a vehicle at speed did not move");
        }
        let forces = fleet.dist.forces.clone();
        fleet.resample(&sim);
        assert_ne!(forces, fleet.dist.forces);
    }

    /// Every team size, all Fossen, with kinematic UUVs or with a kinematic target, so groups
    /// of four, a last group of fewer and the vehicles beside them all occur: the fleet's sub-step equals
    /// each vehicle's own [`Vehicle::substep`], bit for bit.
    #[test]
    fn a_substep_in_lanes_is_every_vehicles_own_substep() {
        for m in 2..=9u32 {
            for kinematic in [None, Some(false), Some(true)] {
                let mut cfg = Config::default();
                cfg.scenario.num_uuvs = m;
                cfg.disturbance.tau_max_n = 10.0;
                // Kinematic UUVs (a Fossen target alone in its group), or a kinematic target.
                match kinematic {
                    Some(false) => cfg.uuv.model = VehicleModel::Kinematic,
                    Some(true) => cfg.target.model = VehicleModel::Kinematic,
                    None => {}
                }
                let sim = Sim::new(&cfg);
                let mut fleet = Fleet::spawn(&sim, sim.cfg.run.seed, 1);
                for (i, dpsi_rad) in [0.4, -0.3, 1.0, 0.0, -1.2]
                    .iter()
                    .cycle()
                    .take(m as usize + 1)
                    .enumerate()
                {
                    let p = sim.params(i);
                    let cmd = crate::msg::Command {
                        accel_mps2: 0.3,
                        dpsi_rad: *dpsi_rad,
                    };
                    fleet.command(p, i, cmd);
                }
                fleet.resample(&sim);
                for _ in 0..sim.substeps_per_slot {
                    let mut want = fleet.vehicles.clone();
                    let current = fleet.current_mps();
                    for (i, v) in want.iter_mut().enumerate() {
                        let env = Environment {
                            tau_d: fleet.dist.forces[i],
                            current_mps: current,
                        };
                        v.substep(sim.params(i), &env, sim.substep_s, sim.slot_s);
                    }
                    fleet.substep(&sim);
                    // Debug prints every f64 exactly (-0.0 too), so equal text is equal bits.
                    assert_eq!(
                        format!("{:?}", fleet.vehicles),
                        format!("{want:?}"),
                        "m {m}, kinematic {kinematic:?}"
                    );
                }
            }
        }
    }

    /// The views and records, whose headings' sines and cosines are taken four at a time, are
    /// each vehicle's own, bit for bit, at every team size from 2 to 9 (groups of four and a
    /// last one of fewer) with headings of every size.
    #[test]
    fn views_and_records_of_four_headings_at_once_are_each_vehicles_own() {
        let mut rng = Stream::new(9, 0, "fleet-test");
        for m in 2..=9u32 {
            let mut cfg = Config::default();
            cfg.scenario.num_uuvs = m;
            let sim = Sim::new(&cfg);
            let mut fleet = Fleet::spawn(&sim, sim.cfg.run.seed, 0);
            for round in 0..50 {
                let w = [3.0, 10.0, 1e4][round % 3];
                for v in &mut fleet.vehicles {
                    v.state.psi_rad = rng.uniform(-w, w);
                    v.state.v_mps = rng.uniform(-1.0, 1.0);
                }
                let mut views = vec![];
                fleet.true_views_into(&mut views);
                let mut msgs = vec![];
                fleet.vehicle_msgs_into(&mut msgs);
                let c = fleet.current_mps();
                for (i, v) in fleet.vehicles.iter().enumerate() {
                    // Debug prints every f64 exactly, so equal text is equal bits.
                    assert_eq!(
                        format!("{:?}", views[i]),
                        format!("{:?}", fleet.true_view(i))
                    );
                    assert_eq!(
                        format!("{:?}", msgs[i]),
                        format!("{:?}", vehicle_msg(&v.state, c))
                    );
                }
                assert_eq!((views.len(), msgs.len()), (m as usize + 1, m as usize + 1));
            }
        }
    }

    #[test]
    fn a_command_is_clamped_to_the_vehicle_limits() {
        let sim = sim();
        let mut fleet = Fleet::spawn(&sim, sim.cfg.run.seed, 0);
        let p = sim.params(0);
        let applied = fleet.command(
            p,
            0,
            crate::msg::Command {
                accel_mps2: 1e9,
                dpsi_rad: -1e9,
            },
        );
        assert_eq!(applied.accel_mps2, p.max_accel_mps2);
        assert_eq!(applied.dpsi_rad, -p.turn_range_rad);
    }
}
