//! Vehicles (SPEC 3): the 3-DOF horizontal-plane Fossen model with its autopilot, and the
//! kinematic unicycle. Pure functions of values; every transcendental comes from `libm`.
//!
//! State convention: pose eta = [x, y, psi] in the earth frame, body velocity nu = [u, v, r]
//! **relative to the water**. With a current (SPEC 4) the ground velocity is J(psi) nu + V_c,
//! and the damping and Coriolis terms act on the through-water velocity (the usual relative
//! velocity formulation for an irrotational, slowly varying current). The speed limit applies to
//! the through-water speed ||[u, v]||.

use serde::{Deserialize, Serialize};

use crate::config::{VehicleCfg, VehicleModel};

/// Wraps an angle to (-pi, pi].
pub fn wrap_angle(a: f64) -> f64 {
    use std::f64::consts::{PI, TAU};
    let w = a - TAU * libm::ceil((a - PI) / TAU);
    // ceil can leave -pi exactly at an odd multiple; map it to +pi.
    if w <= -PI { w + TAU } else { w }
}

/// Vehicle parameters in SI units, made from a [`VehicleCfg`].
#[derive(Debug, Clone, PartialEq)]
pub struct VehicleParams {
    pub model: VehicleModel,
    pub max_speed_mps: f64,
    pub max_accel_mps2: f64,
    pub turn_range_rad: f64,
    pub m11: f64,
    pub m22: f64,
    pub m33: f64,
    pub d11_lin: f64,
    pub d11_quad: f64,
    pub d22_lin: f64,
    pub d22_quad: f64,
    pub d33_lin: f64,
    pub d33_quad: f64,
    pub max_tau_u_n: f64,
    pub max_tau_r_nm: f64,
    pub speed_gain_per_s: f64,
    pub kp: f64,
    pub kd: f64,
}

impl From<&VehicleCfg> for VehicleParams {
    fn from(c: &VehicleCfg) -> Self {
        VehicleParams {
            model: c.model,
            max_speed_mps: c.max_speed_mps(),
            max_accel_mps2: c.max_accel_mps2(),
            turn_range_rad: c.turn_range_rad,
            m11: c.mass_surge_kg,
            m22: c.mass_sway_kg,
            m33: c.inertia_yaw_kgm2,
            d11_lin: c.damping_surge_lin_ns_per_m,
            d11_quad: c.damping_surge_quad_ns2_per_m2,
            d22_lin: c.damping_sway_lin_ns_per_m,
            d22_quad: c.damping_sway_quad_ns2_per_m2,
            d33_lin: c.damping_yaw_lin_nms,
            d33_quad: c.damping_yaw_quad_nms2,
            max_tau_u_n: c.max_surge_force_n,
            max_tau_r_nm: c.max_yaw_torque_nm,
            speed_gain_per_s: c.speed_gain_per_s,
            kp: c.heading_kp_nm_per_rad,
            kd: c.heading_kd_nms_per_rad,
        }
    }
}

/// Pose and through-water body velocity of one vehicle.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
pub struct VehicleState {
    pub x_m: f64,
    pub y_m: f64,
    pub psi_rad: f64,
    pub u_mps: f64,
    pub v_mps: f64,
    pub r_radps: f64,
}

/// A decision for one slot (a plain value of [`crate::msg`]).
pub use crate::msg::Command;

/// Control forces (surge force, yaw torque) held over one sub-step.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Actuation {
    pub tau_u_n: f64,
    pub tau_r_nm: f64,
}

/// The environment acting on a vehicle over one sub-step.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Environment {
    /// Body-frame disturbance [tau_du, tau_dv, tau_dr] (N, N, N m).
    pub tau_d: [f64; 3],
    /// Earth-frame current velocity (m/s).
    pub current_mps: [f64; 2],
}

/// A vehicle: parameters' index is held by the owner; this is the mutable part.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Vehicle {
    pub state: VehicleState,
    /// Reference speed the autopilot tracks.
    pub u_ref_mps: f64,
    /// Reference heading the autopilot tracks.
    pub psi_ref_rad: f64,
    /// The slot's command after clamping to the limits.
    pub command: Command,
}

impl Vehicle {
    /// A vehicle at `state` whose references hold its current speed and heading.
    pub fn new(state: VehicleState) -> Vehicle {
        Vehicle {
            state,
            u_ref_mps: state.u_mps,
            psi_ref_rad: state.psi_rad,
            command: Command::default(),
        }
    }

    /// Takes a slot's command: clamps it to the limits and sets the heading reference
    /// psi_ref = psi + dpsi (SPEC 3). Returns the clamped command.
    pub fn set_command(&mut self, p: &VehicleParams, cmd: Command) -> Command {
        let clamped = Command {
            accel_mps2: cmd.accel_mps2.clamp(-p.max_accel_mps2, p.max_accel_mps2),
            dpsi_rad: cmd.dpsi_rad.clamp(-p.turn_range_rad, p.turn_range_rad),
        };
        self.command = clamped;
        self.psi_ref_rad = self.state.psi_rad + clamped.dpsi_rad;
        clamped
    }

    /// Advances one sub-step of `h_s` seconds in a slot of `slot_s` seconds.
    pub fn substep(&mut self, p: &VehicleParams, env: &Environment, h_s: f64, slot_s: f64) {
        match p.model {
            VehicleModel::Fossen3dof => self.fossen_substep(p, env, h_s),
            VehicleModel::Kinematic => {
                self.advance_reference(p, h_s);
                let kin = Kinematic {
                    u_target_mps: self.u_ref_mps,
                    u_start_mps: self.state.u_mps,
                    yaw_rate_radps: self.command.dpsi_rad / slot_s,
                    h_s,
                    drift_body_mps: [
                        drift(env.tau_d[0], p.d11_lin),
                        drift(env.tau_d[1], p.d22_lin),
                    ],
                };
                let mut next = rk4(&self.state, h_s, |s| kinematic_derivative(&kin, s, env));
                // The unicycle has no sway or yaw dynamics: these are set, not integrated.
                next.u_mps = self.u_ref_mps;
                next.v_mps = 0.0;
                next.r_radps = kin.yaw_rate_radps;
                self.state = next;
                limit_speed(&mut self.state, p.max_speed_mps);
            }
        }
    }

    /// The speed reference's ramp over one sub-step of `h_s` seconds.
    fn advance_reference(&mut self, p: &VehicleParams, h_s: f64) {
        self.u_ref_mps =
            (self.u_ref_mps + self.command.accel_mps2 * h_s).clamp(0.0, p.max_speed_mps);
    }

    /// A Fossen sub-step of `h_s` seconds: the reference's ramp, the autopilot's actuation
    /// held over the sub-step, then [`fossen_step`] under it.
    /// [`crate::core::lanes::fossen_substep`] does this for four vehicles at once, with the
    /// same bits.
    pub fn fossen_substep(&mut self, p: &VehicleParams, env: &Environment, h_s: f64) {
        self.advance_reference(p, h_s);
        let act = autopilot(p, &self.state, self.u_ref_mps, self.psi_ref_rad);
        self.state = fossen_step(p, &self.state, &act, env, h_s);
    }
}

/// The Fossen model's sub-step of `h_s` seconds from `s` under `act` and `env`: one RK4 step,
/// then the speed limit.
pub fn fossen_step(
    p: &VehicleParams,
    s: &VehicleState,
    act: &Actuation,
    env: &Environment,
    h_s: f64,
) -> VehicleState {
    let mut next = rk4(s, h_s, |s| fossen_derivative(p, s, act, env));
    limit_speed(&mut next, p.max_speed_mps);
    next
}

/// Earth-frame ground velocity of a state under a current.
pub fn ground_velocity(s: &VehicleState, current_mps: [f64; 2]) -> [f64; 2] {
    ground_velocity_from(s, libm::sincos(s.psi_rad), current_mps)
}

/// [`ground_velocity`] with `libm::sincos(s.psi_rad)` given (as
/// [`crate::core::lanes::sincos`] computes it for four headings at once).
pub fn ground_velocity_from(
    s: &VehicleState,
    (sn, cs): (f64, f64),
    current_mps: [f64; 2],
) -> [f64; 2] {
    [
        s.u_mps * cs - s.v_mps * sn + current_mps[0],
        s.u_mps * sn + s.v_mps * cs + current_mps[1],
    ]
}

/// The autopilot (SPEC 3): feedback-linearised surge toward `u_ref`, saturated PD on the heading
/// error wrapped to (-pi, pi]. Both outputs are clamped to the actuator limits.
pub fn autopilot(p: &VehicleParams, s: &VehicleState, u_ref: f64, psi_ref: f64) -> Actuation {
    let d11 = p.d11_lin + p.d11_quad * s.u_mps.abs();
    let tau_u = p.m11 * p.speed_gain_per_s * (u_ref - s.u_mps) - p.m22 * s.v_mps * s.r_radps
        + d11 * s.u_mps;
    let err = wrap_angle(psi_ref - s.psi_rad);
    let tau_r = p.kp * err - p.kd * s.r_radps;
    Actuation {
        tau_u_n: tau_u.clamp(-p.max_tau_u_n, p.max_tau_u_n),
        tau_r_nm: tau_r.clamp(-p.max_tau_r_nm, p.max_tau_r_nm),
    }
}

/// Time derivative of the 3-DOF model (Eq. 1-2 with SPEC 3's M, C, D and g = 0).
pub fn fossen_derivative(
    p: &VehicleParams,
    s: &VehicleState,
    act: &Actuation,
    env: &Environment,
) -> VehicleState {
    let (sn, cs) = libm::sincos(s.psi_rad);
    let (u, v, r) = (s.u_mps, s.v_mps, s.r_radps);
    let d11 = p.d11_lin + p.d11_quad * u.abs();
    let d22 = p.d22_lin + p.d22_quad * v.abs();
    let d33 = p.d33_lin + p.d33_quad * r.abs();
    VehicleState {
        x_m: u * cs - v * sn + env.current_mps[0],
        y_m: u * sn + v * cs + env.current_mps[1],
        psi_rad: r,
        u_mps: (act.tau_u_n + env.tau_d[0] + p.m22 * v * r - d11 * u) / p.m11,
        v_mps: (env.tau_d[1] - p.m11 * u * r - d22 * v) / p.m22,
        r_radps: (act.tau_r_nm + env.tau_d[2] - (p.m22 - p.m11) * u * v - d33 * r) / p.m33,
    }
}

/// The kinematic model's inputs over one sub-step.
struct Kinematic {
    u_target_mps: f64,
    u_start_mps: f64,
    yaw_rate_radps: f64,
    h_s: f64,
    drift_body_mps: [f64; 2],
}

/// A body force's steady drift velocity in the kinematic model: force over linear damping
/// (zero when the damping is zero). The kinematic model has no mass, so this is how it feels
/// a force disturbance.
fn drift(force_n: f64, lin_damping: f64) -> f64 {
    if lin_damping > 0.0 {
        force_n / lin_damping
    } else {
        0.0
    }
}

/// Unicycle: the speed ramps linearly to the new reference over the sub-step, the heading turns
/// at dpsi/slot_s so it reaches psi_ref at the slot's end.
fn kinematic_derivative(k: &Kinematic, s: &VehicleState, env: &Environment) -> VehicleState {
    let (sn, cs) = libm::sincos(s.psi_rad);
    let (du, dv) = (k.drift_body_mps[0], k.drift_body_mps[1]);
    let u = s.u_mps + du;
    VehicleState {
        x_m: u * cs - dv * sn + env.current_mps[0],
        y_m: u * sn + dv * cs + env.current_mps[1],
        psi_rad: k.yaw_rate_radps,
        u_mps: (k.u_target_mps - k.u_start_mps) / k.h_s,
        v_mps: 0.0,
        r_radps: 0.0,
    }
}

fn axpy(s: &VehicleState, h: f64, d: &VehicleState) -> VehicleState {
    VehicleState {
        x_m: s.x_m + h * d.x_m,
        y_m: s.y_m + h * d.y_m,
        psi_rad: s.psi_rad + h * d.psi_rad,
        u_mps: s.u_mps + h * d.u_mps,
        v_mps: s.v_mps + h * d.v_mps,
        r_radps: s.r_radps + h * d.r_radps,
    }
}

/// One classical RK4 step (SPEC 1), written out so the operation order is fixed.
pub fn rk4(s: &VehicleState, h: f64, f: impl Fn(&VehicleState) -> VehicleState) -> VehicleState {
    let k1 = f(s);
    let k2 = f(&axpy(s, 0.5 * h, &k1));
    let k3 = f(&axpy(s, 0.5 * h, &k2));
    let k4 = f(&axpy(s, h, &k3));
    let c = h / 6.0;
    let comb = |a: f64, b1: f64, b2: f64, b3: f64, b4: f64| a + c * (b1 + 2.0 * b2 + 2.0 * b3 + b4);
    VehicleState {
        x_m: comb(s.x_m, k1.x_m, k2.x_m, k3.x_m, k4.x_m),
        y_m: comb(s.y_m, k1.y_m, k2.y_m, k3.y_m, k4.y_m),
        psi_rad: comb(s.psi_rad, k1.psi_rad, k2.psi_rad, k3.psi_rad, k4.psi_rad),
        u_mps: comb(s.u_mps, k1.u_mps, k2.u_mps, k3.u_mps, k4.u_mps),
        v_mps: comb(s.v_mps, k1.v_mps, k2.v_mps, k3.v_mps, k4.v_mps),
        r_radps: comb(s.r_radps, k1.r_radps, k2.r_radps, k3.r_radps, k4.r_radps),
    }
}

/// Scales [u, v] down so the through-water speed does not exceed `max_mps`.
fn limit_speed(s: &mut VehicleState, max_mps: f64) {
    let speed = libm::sqrt(s.u_mps * s.u_mps + s.v_mps * s.v_mps);
    if speed > max_mps {
        let k = max_mps / speed;
        s.u_mps *= k;
        s.v_mps *= k;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::VehicleCfg;
    use std::f64::consts::PI;

    #[test]
    fn wrap_angle_range() {
        assert_eq!(wrap_angle(PI), PI);
        assert_eq!(wrap_angle(-PI), PI);
        assert!((wrap_angle(3.0 * PI) - PI).abs() < 1e-12);
        assert!((wrap_angle(0.5) - 0.5).abs() < 1e-15);
        assert!((wrap_angle(-0.5 - 4.0 * PI) + 0.5).abs() < 1e-12);
    }

    fn run_full_accel(model: VehicleModel, seconds: u32) -> (Vehicle, f64) {
        let mut cfg = VehicleCfg::uuv_default();
        cfg.model = model;
        let p = VehicleParams::from(&cfg);
        let mut veh = Vehicle::new(VehicleState {
            u_mps: cfg.initial_speed_mps(),
            ..Default::default()
        });
        let mut max_seen: f64 = 0.0;
        for _ in 0..seconds {
            veh.set_command(
                &p,
                Command {
                    accel_mps2: 1.0,
                    dpsi_rad: 0.0,
                },
            );
            for _ in 0..20 {
                veh.substep(&p, &Environment::default(), 0.05, 1.0);
                let s = &veh.state;
                max_seen = max_seen.max(libm::sqrt(s.u_mps * s.u_mps + s.v_mps * s.v_mps));
            }
        }
        (veh, max_seen)
    }

    #[test]
    fn full_acceleration_settles_at_the_speed_limit() {
        for model in [VehicleModel::Fossen3dof, VehicleModel::Kinematic] {
            let vmax = VehicleCfg::uuv_default().max_speed_mps();
            let (veh, max_seen) = run_full_accel(model, 1200);
            assert!(
                (veh.state.u_mps - vmax).abs() < 1e-3 * vmax,
                "{model:?}: {:?}",
                veh.state
            );
            assert!(
                max_seen <= vmax * (1.0 + 1e-12),
                "{model:?} exceeded: {max_seen}"
            );
            // The acceleration limit holds: after 100 s the speed has grown by at most a_max*100.
            let (early, _) = run_full_accel(model, 100);
            let a = VehicleCfg::uuv_default().max_accel_mps2();
            assert!(
                early.state.u_mps
                    <= VehicleCfg::uuv_default().initial_speed_mps() + a * 100.0 + 1e-9
            );
        }
    }

    #[test]
    fn full_thrust_settles_at_the_speed_limit() {
        // Raw full surge force, bypassing the autopilot: the hull alone would settle where
        // 70 u + 100 u^2 = 1000 N (2.83 m/s, above V1); the speed limit holds it at V1.
        let cfg = VehicleCfg::uuv_default();
        let p = VehicleParams::from(&cfg);
        let act = Actuation {
            tau_u_n: p.max_tau_u_n,
            tau_r_nm: 0.0,
        };
        let mut s = VehicleState::default();
        for _ in 0..20_000 {
            s = rk4(&s, 0.05, |x| {
                fossen_derivative(&p, x, &act, &Environment::default())
            });
            limit_speed(&mut s, p.max_speed_mps);
        }
        assert!((s.u_mps - p.max_speed_mps).abs() < 1e-12, "{s:?}");
        // Without the limit it settles at the damping balance.
        let mut free = VehicleState::default();
        for _ in 0..20_000 {
            free = rk4(&free, 0.05, |x| {
                fossen_derivative(&p, x, &act, &Environment::default())
            });
        }
        let u_balance = (-70.0 + libm::sqrt(4900.0 + 400_000.0)) / 200.0;
        assert!((free.u_mps - u_balance).abs() < 1e-9, "{free:?}");
    }

    #[test]
    fn heading_command_is_tracked() {
        let cfg = VehicleCfg::uuv_default();
        let p = VehicleParams::from(&cfg);
        let mut veh = Vehicle::new(VehicleState {
            u_mps: 1.0,
            ..Default::default()
        });
        veh.set_command(
            &p,
            Command {
                accel_mps2: 0.0,
                dpsi_rad: 1.0,
            },
        );
        for _ in 0..200 {
            veh.substep(&p, &Environment::default(), 0.05, 1.0);
        }
        assert!((veh.state.psi_rad - 1.0).abs() < 0.05, "{:?}", veh.state);
        // Commands outside the range are clamped.
        let c = veh.set_command(
            &p,
            Command {
                accel_mps2: 9.0,
                dpsi_rad: 9.0,
            },
        );
        assert_eq!(c.dpsi_rad, p.turn_range_rad);
        assert_eq!(c.accel_mps2, p.max_accel_mps2);
    }

    #[test]
    fn current_drifts_the_vehicle() {
        let p = VehicleParams::from(&VehicleCfg::uuv_default());
        let mut veh = Vehicle::new(VehicleState::default());
        veh.set_command(&p, Command::default());
        let env = Environment {
            tau_d: [0.0; 3],
            current_mps: [0.0, 0.3],
        };
        for _ in 0..20 {
            veh.substep(&p, &env, 0.05, 1.0);
        }
        assert!((veh.state.y_m - 0.3).abs() < 1e-9, "{:?}", veh.state);
    }
}
