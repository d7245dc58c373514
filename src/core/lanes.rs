//! Four vehicles' Fossen sub-step at once, with the same bits as one at a time (issue 28).
//!
//! A slot integrates every vehicle with RK4 (SPEC 1), and each RK4 stage takes the sine and
//! cosine of the stage's heading: about half of a slot's time was `libm::sincos` and the
//! arithmetic around it, one vehicle after another. [`fossen_substep`] runs the same
//! operations (the reference ramp, the autopilot, RK4 and the speed limit) for [`LANES`]
//! vehicles side by side in one AVX register when the CPU has AVX, and one vehicle after
//! another (the scalar code itself) when it has not.
//!
//! **Same bits on every path.** Each lane performs exactly the IEEE operations, in exactly
//! the order, that the scalar code performs for that vehicle: [`Vehicle::fossen_substep`]
//! (the ramp, [`super::vehicle::autopilot`] with its angle wrap,
//! [`super::vehicle::fossen_derivative`], [`super::vehicle::rk4`] and the speed limit)
//! expression for expression, and for the sine and cosine the operations of `libm::sincos`
//! (0.2, the FreeBSD/musl algorithm) on the path that lane's argument takes there. Vector
//! multiply, add, subtract, divide, square root and compare round exactly as their scalar
//! forms (ceil and square root are exact or correctly rounded on every path), and nothing is
//! fused (Rust contracts no `a * b + c`, and no FMA instruction is used). A lane whose
//! argument takes a path the AVX code does not repeat (tiny, large or non-finite arguments,
//! a reduction that would need libm's second round, and the few high words where libm's fixed
//! multiple of pi/2 is not the nearest one) is computed by `libm::sincos` itself. The tests
//! force each path ([`Path`]) and compare it bit for bit with `libm::sincos` and with the
//! scalar sub-step; the goldens and pinned hashes check whole runs.

#[cfg(target_arch = "x86_64")]
mod avx;
#[cfg(test)]
mod tests;

/// Which of four arguments the AVX path hands to `libm::sincos` (bit l for lane l); `None`
/// where the CPU has no AVX.
#[cfg(test)]
fn avx_fallback_lanes(x: &[f64; LANES]) -> Option<i32> {
    #[cfg(target_arch = "x86_64")]
    if Path::Avx.available() {
        // SAFETY: the CPU has AVX (checked above).
        return Some(unsafe { avx::fallback_lanes(x) });
    }
    let _ = x;
    None
}

use super::vehicle::{Environment, Vehicle, VehicleParams};

/// Vehicles per call.
pub const LANES: usize = 4;

/// Up to [`LANES`] Fossen vehicles of a fleet, stepped together by [`fossen_substep`]: their
/// nodes and their parameters, also laid out lane by lane, so a sub-step loads each
/// parameter of all four lanes at once instead of gathering it. Built once per config
/// ([`crate::core::world::Sim`]); a group of fewer than [`LANES`] fills its other lanes with
/// copies of its first, whose results are dropped.
#[derive(Debug, Clone)]
pub struct Group {
    nodes: [usize; LANES],
    len: usize,
    /// Each lane's parameters, for the scalar path.
    params: [VehicleParams; LANES],
    /// The same, lane by lane, for the vector path.
    #[cfg_attr(not(target_arch = "x86_64"), allow(dead_code))]
    lanes: LaneParams,
}

/// [`VehicleParams`]' fields that a Fossen sub-step reads, one array of lanes each.
#[derive(Debug, Clone, Copy)]
#[cfg_attr(not(target_arch = "x86_64"), allow(dead_code))]
struct LaneParams {
    m11: [f64; LANES],
    m22: [f64; LANES],
    m33: [f64; LANES],
    d11_lin: [f64; LANES],
    d11_quad: [f64; LANES],
    d22_lin: [f64; LANES],
    d22_quad: [f64; LANES],
    d33_lin: [f64; LANES],
    d33_quad: [f64; LANES],
    max_speed_mps: [f64; LANES],
    speed_gain_per_s: [f64; LANES],
    kp: [f64; LANES],
    kd: [f64; LANES],
    max_tau_u_n: [f64; LANES],
    max_tau_r_nm: [f64; LANES],
}

impl Group {
    /// The group of `members` (node, parameters), 1 to [`LANES`] of them, with distinct nodes
    /// (a sub-step reads every lane before it writes any, so a node twice would be stepped
    /// once on the vector path and twice on the scalar one).
    ///
    /// # Panics
    /// If `members` is empty, longer than [`LANES`], or names a node twice.
    pub fn new(members: &[(usize, &VehicleParams)]) -> Group {
        assert!(
            (1..=LANES).contains(&members.len()),
            "{} vehicles in a group of at most {LANES}",
            members.len()
        );
        for (k, a) in members.iter().enumerate() {
            assert!(
                members[..k].iter().all(|b| b.0 != a.0),
                "node {} twice in a group",
                a.0
            );
        }
        let lane = |l: usize| members[if l < members.len() { l } else { 0 }];
        let params: [VehicleParams; LANES] = std::array::from_fn(|l| lane(l).1.clone());
        let by = |f: fn(&VehicleParams) -> f64| std::array::from_fn(|l| f(&params[l]));
        let lanes = LaneParams {
            m11: by(|p| p.m11),
            m22: by(|p| p.m22),
            m33: by(|p| p.m33),
            d11_lin: by(|p| p.d11_lin),
            d11_quad: by(|p| p.d11_quad),
            d22_lin: by(|p| p.d22_lin),
            d22_quad: by(|p| p.d22_quad),
            d33_lin: by(|p| p.d33_lin),
            d33_quad: by(|p| p.d33_quad),
            max_speed_mps: by(|p| p.max_speed_mps),
            speed_gain_per_s: by(|p| p.speed_gain_per_s),
            kp: by(|p| p.kp),
            kd: by(|p| p.kd),
            max_tau_u_n: by(|p| p.max_tau_u_n),
            max_tau_r_nm: by(|p| p.max_tau_r_nm),
        };
        Group {
            nodes: std::array::from_fn(|l| lane(l).0),
            len: members.len(),
            params,
            lanes,
        }
    }

    /// The group's nodes.
    pub fn nodes(&self) -> &[usize] {
        &self.nodes[..self.len]
    }
}

/// What acts on a fleet's vehicles over a sub-step: each node's disturbance force (indexed by
/// node) and the current, the same for every vehicle.
#[derive(Debug, Clone, Copy)]
pub struct Forces<'a> {
    pub tau_d: &'a [[f64; 3]],
    pub current_mps: [f64; 2],
}

impl Forces<'_> {
    /// `node`'s environment over the sub-step.
    pub fn env(&self, node: usize) -> Environment {
        Environment {
            tau_d: self.tau_d[node],
            current_mps: self.current_mps,
        }
    }
}

/// The code that computes the lanes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Path {
    /// One lane after another: `libm::sincos` and the scalar RK4 themselves (every CPU).
    Scalar,
    /// Four lanes in one AVX register (x86_64 CPUs with AVX).
    Avx,
}

impl Path {
    /// The fastest path this CPU runs. The choice cannot change a number: every path gives
    /// the same bits (see the module's docs).
    pub fn best() -> Path {
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx") {
            return Path::Avx;
        }
        Path::Scalar
    }

    /// The path's name, as `uwhunt bench` prints it.
    pub fn name(self) -> &'static str {
        match self {
            Path::Scalar => "scalar",
            Path::Avx => "avx",
        }
    }

    /// Whether this CPU runs `self`.
    pub fn available(self) -> bool {
        match self {
            Path::Scalar => true,
            #[cfg(target_arch = "x86_64")]
            Path::Avx => std::arch::is_x86_feature_detected!("avx"),
            #[cfg(not(target_arch = "x86_64"))]
            Path::Avx => false,
        }
    }
}

/// The Fossen sub-step of `h_s` seconds of `group`'s vehicles in `vehicles` (indexed by
/// node) under `forces` (the reference's ramp, the autopilot, RK4 and the speed limit): each
/// vehicle becomes what [`Vehicle::fossen_substep`] makes of it, bit for bit, on
/// [`Path::best`].
///
/// # Panics
/// If a node of `group` is out of `vehicles`' or `forces.tau_d`'s range.
pub fn fossen_substep(group: &Group, vehicles: &mut [Vehicle], forces: &Forces<'_>, h_s: f64) {
    fossen_substep_on(Path::best(), group, vehicles, forces, h_s)
}

/// [`fossen_substep`] on `path`.
///
/// # Panics
/// If this CPU does not run `path` ([`Path::available`]), or as [`fossen_substep`].
pub fn fossen_substep_on(
    path: Path,
    group: &Group,
    vehicles: &mut [Vehicle],
    forces: &Forces<'_>,
    h_s: f64,
) {
    match path {
        #[cfg(target_arch = "x86_64")]
        Path::Avx => {
            assert!(path.available(), "this CPU has no AVX");
            // SAFETY: the CPU has AVX (checked above).
            unsafe { avx::fossen_substep(group, vehicles, forces, h_s) }
        }
        #[cfg(not(target_arch = "x86_64"))]
        Path::Avx => panic!("this CPU has no AVX"),
        Path::Scalar => {
            for (l, &node) in group.nodes().iter().enumerate() {
                vehicles[node].fossen_substep(&group.params[l], &forces.env(node), h_s);
            }
        }
    }
}

/// `libm::sincos` of each of four arguments, bit for bit, on [`Path::best`]: `(sines,
/// cosines)`.
pub fn sincos(x: &[f64; LANES]) -> ([f64; LANES], [f64; LANES]) {
    sincos_on(Path::best(), x)
}

/// `libm::sincos` of each of four arguments on `path`, bit for bit: `(sines, cosines)`.
///
/// # Panics
/// If this CPU does not run `path` ([`Path::available`]).
pub fn sincos_on(path: Path, x: &[f64; LANES]) -> ([f64; LANES], [f64; LANES]) {
    match path {
        #[cfg(target_arch = "x86_64")]
        Path::Avx => {
            assert!(path.available(), "this CPU has no AVX");
            // SAFETY: the CPU has AVX (checked above).
            unsafe { avx::sincos4(x) }
        }
        #[cfg(not(target_arch = "x86_64"))]
        Path::Avx => panic!("this CPU has no AVX"),
        Path::Scalar => {
            let both: [(f64, f64); LANES] = std::array::from_fn(|l| libm::sincos(x[l]));
            (both.map(|b| b.0), both.map(|b| b.1))
        }
    }
}
