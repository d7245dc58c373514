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
//! and a medium reduction that needs libm's second round) is computed by `libm::sincos`
//! itself. The tests force each path ([`Path`]) and compare it bit for bit with
//! `libm::sincos` and with the scalar sub-step; the goldens and pinned hashes check whole
//! runs.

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

/// One vehicle of a [`fossen_substep`] call: the vehicle, its parameters and the environment
/// over the sub-step.
#[derive(Debug, Clone, Copy)]
pub struct Lane<'a> {
    pub vehicle: Vehicle,
    pub params: &'a VehicleParams,
    pub env: Environment,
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

/// The Fossen sub-step of `h_s` seconds of [`LANES`] vehicles (the reference's ramp, the
/// autopilot, RK4 and the speed limit): for each lane the vehicle
/// [`Vehicle::fossen_substep`] leaves, bit for bit, on [`Path::best`].
pub fn fossen_substep(lanes: &[Lane<'_>; LANES], h_s: f64) -> [Vehicle; LANES] {
    fossen_substep_on(Path::best(), lanes, h_s)
}

/// [`fossen_substep`] on `path`.
///
/// # Panics
/// If this CPU does not run `path` ([`Path::available`]).
pub fn fossen_substep_on(path: Path, lanes: &[Lane<'_>; LANES], h_s: f64) -> [Vehicle; LANES] {
    match path {
        #[cfg(target_arch = "x86_64")]
        Path::Avx => {
            assert!(path.available(), "this CPU has no AVX");
            // SAFETY: the CPU has AVX (checked above).
            unsafe { avx::fossen_substep(lanes, h_s) }
        }
        #[cfg(not(target_arch = "x86_64"))]
        Path::Avx => panic!("this CPU has no AVX"),
        Path::Scalar => lanes.map(|ln| {
            let mut v = ln.vehicle;
            v.fossen_substep(ln.params, &ln.env, h_s);
            v
        }),
    }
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
