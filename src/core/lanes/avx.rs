//! The AVX path of [`super`]: four `f64` lanes in one 256-bit register. Every arithmetic
//! operation here is one IEEE operation per lane (`vaddpd`, `vsubpd`, `vmulpd`, `vdivpd`,
//! `vsqrtpd`, rounded to nearest as their scalar forms are; nothing is fused), and sign, abs
//! and select are bit operations, as Rust's `-x` and `f64::abs` are.
//!
//! SAFETY, for every `unsafe` block in this file: each is an AVX intrinsic (or a load or store
//! of exactly four `f64` through an array's pointer). Nothing outside this file can reach
//! them: [`F4`] and every helper are private, and the only entry points are the `unsafe`
//! functions [`sincos4`] and [`fossen_substep`], marked `#[target_feature(enable = "avx")]`,
//! whose callers check the CPU first ([`super::Path::available`]). The helpers are
//! `#[inline(always)]`, so they are compiled inside those two.

use super::{Forces, Group, LANES};
use crate::core::vehicle::{Vehicle, VehicleState};
use std::arch::x86_64::*;
use std::ops::{Add, BitAnd, BitOr, Div, Mul, Sub};

/// Four lanes.
#[derive(Clone, Copy)]
struct F4(__m256d);

macro_rules! binary {
    ($trait:ident, $f:ident, $op:ident) => {
        impl $trait for F4 {
            type Output = F4;
            #[inline(always)]
            fn $f(self, o: F4) -> F4 {
                // SAFETY: see the module's docs.
                F4(unsafe { $op(self.0, o.0) })
            }
        }
    };
}
binary!(Add, add, _mm256_add_pd);
binary!(Sub, sub, _mm256_sub_pd);
binary!(Mul, mul, _mm256_mul_pd);
binary!(Div, div, _mm256_div_pd);
binary!(BitAnd, bitand, _mm256_and_pd);
binary!(BitOr, bitor, _mm256_or_pd);

const SIGN: u64 = 1 << 63;

impl F4 {
    #[inline(always)]
    fn splat(x: f64) -> F4 {
        F4(unsafe { _mm256_set1_pd(x) })
    }
    #[inline(always)]
    fn bits(b: u64) -> F4 {
        F4::splat(f64::from_bits(b))
    }
    #[inline(always)]
    fn load(x: &[f64; LANES]) -> F4 {
        F4(unsafe { _mm256_loadu_pd(x.as_ptr()) })
    }
    #[inline(always)]
    fn store(self) -> [f64; LANES] {
        let mut out = [0.0; LANES];
        unsafe { _mm256_storeu_pd(out.as_mut_ptr(), self.0) };
        out
    }
    /// `|x|`: the sign bit cleared.
    #[inline(always)]
    fn abs(self) -> F4 {
        F4(unsafe { _mm256_andnot_pd(F4::bits(SIGN).0, self.0) })
    }
    /// `-self`: the sign bit flipped.
    #[inline(always)]
    fn neg(self) -> F4 {
        F4(unsafe { _mm256_xor_pd(self.0, F4::bits(SIGN).0) })
    }
    /// `self` where `mask` is zero, zero where it is all ones (`self & !mask`).
    #[inline(always)]
    fn unless(self, mask: F4) -> F4 {
        F4(unsafe { _mm256_andnot_pd(mask.0, self.0) })
    }
    /// The sign bit flipped where `mask` is all ones.
    #[inline(always)]
    fn neg_where(self, mask: F4) -> F4 {
        F4(unsafe { _mm256_xor_pd(self.0, (mask & F4::bits(SIGN)).0) })
    }
    /// `a` where `mask` is all ones, `b` where it is zero.
    #[inline(always)]
    fn select(mask: F4, a: F4, b: F4) -> F4 {
        F4(unsafe { _mm256_blendv_pd(b.0, a.0, mask.0) })
    }
    /// The correctly rounded square root of each lane (as `f64::sqrt` and `libm::sqrt`).
    #[inline(always)]
    fn sqrt(self) -> F4 {
        F4(unsafe { _mm256_sqrt_pd(self.0) })
    }
    /// All ones where `self < o` (ordered: false for NaN).
    #[inline(always)]
    fn lt(self, o: F4) -> F4 {
        F4(unsafe { _mm256_cmp_pd::<_CMP_LT_OQ>(self.0, o.0) })
    }
    /// All ones where `self < o` is false (unordered: true for NaN).
    #[inline(always)]
    fn not_lt(self, o: F4) -> F4 {
        F4(unsafe { _mm256_cmp_pd::<_CMP_NLT_UQ>(self.0, o.0) })
    }
    #[inline(always)]
    fn le(self, o: F4) -> F4 {
        F4(unsafe { _mm256_cmp_pd::<_CMP_LE_OQ>(self.0, o.0) })
    }
    #[inline(always)]
    fn ge(self, o: F4) -> F4 {
        F4(unsafe { _mm256_cmp_pd::<_CMP_GE_OQ>(self.0, o.0) })
    }
    #[inline(always)]
    fn eq(self, o: F4) -> F4 {
        F4(unsafe { _mm256_cmp_pd::<_CMP_EQ_OQ>(self.0, o.0) })
    }
    #[inline(always)]
    fn floor(self) -> F4 {
        F4(unsafe { _mm256_floor_pd(self.0) })
    }
    /// Exact, as `libm::ceil` (the sign of a zero result kept).
    #[inline(always)]
    fn ceil(self) -> F4 {
        F4(unsafe { _mm256_ceil_pd(self.0) })
    }
    /// One bit per lane, lane 0 lowest: the mask's sign bits.
    #[inline(always)]
    fn mask_bits(self) -> i32 {
        unsafe { _mm256_movemask_pd(self.0) }
    }
}

/// The smallest `f64` whose high word is `hi` (so `|x| < bound(h)` is libm's `ix < h`).
#[inline(always)]
fn bound(hi: u32) -> F4 {
    F4::bits(u64::from(hi) << 32)
}

// libm's constants (rem_pio2.rs, k_sin.rs, k_cos.rs), by their bits.
const TO_INT: f64 = 1.5 / f64::EPSILON;
const INV_PIO2: f64 = f64::from_bits(0x3fe4_5f30_6dc9_c883); // 6.36619772367581382433e-01
const PIO2_1: f64 = f64::from_bits(0x3ff9_21fb_5440_0000); // 1.57079632673412561417e+00
const PIO2_1T: f64 = f64::from_bits(0x3dd0_b461_1a62_6331); // 6.07710050650619224932e-11

const S1: f64 = f64::from_bits(0xbfc5_5555_5555_5549); // -1.66666666666666324348e-01
const S2: f64 = f64::from_bits(0x3f81_1111_1110_f8a6); // 8.33333333332248946124e-03
const S3: f64 = f64::from_bits(0xbf2a_01a0_19c1_61d5); // -1.98412698298579493134e-04
const S4: f64 = f64::from_bits(0x3ec7_1de3_57b1_fe7d); // 2.75573137070700676789e-06
const S5: f64 = f64::from_bits(0xbe5a_e5e6_8a2b_9ceb); // -2.50507602534068634195e-08
const S6: f64 = f64::from_bits(0x3de5_d93a_5acf_d57c); // 1.58969099521155010221e-10
const C1: f64 = f64::from_bits(0x3fa5_5555_5555_554c); // 4.16666666666666019037e-02
const C2: f64 = f64::from_bits(0xbf56_c16c_16c1_5177); // -1.38888888888741095749e-03
const C3: f64 = f64::from_bits(0x3efa_01a0_19cb_1590); // 2.48015872894767294178e-05
const C4: f64 = f64::from_bits(0xbe92_7e4f_809c_52ad); // -2.75573143513906633035e-07
const C5: f64 = f64::from_bits(0x3e21_ee9e_bdb4_b1c4); // 2.08757232129817482790e-09
const C6: f64 = f64::from_bits(0xbda8_fae9_be88_38d4); // -1.13596475577881948265e-11

/// `libm::sincos` of each lane, bit for bit (see [`super`] for the argument).
///
/// libm first sorts `x` by its high word: tiny (returned as is), |x| ~<= pi/4 (the kernels on
/// x), up to 9pi/4 a fixed multiple k of pi/2 (chosen by high-word thresholds) unless x is
/// within libm's test of a multiple, then the "medium" reduction by rint(x / (pi/2)) with a
/// second round when it cancels, and the large and non-finite arguments. Here every lane but
/// the direct ones takes `f = rint(x / (pi/2))` and computes the one reduction
/// `r = x - f * PIO2_1, w = f * PIO2_1T`: that is libm's medium case, and its fixed case too
/// wherever k = rint (k * PIO2_1 is exact, PIO2_1 having 33 bits, and libm's fixed case
/// computes the same expressions with k). k differs from rint only beside the odd multiples
/// of pi/4 that separate libm's thresholds, so a lane whose high word is one of those
/// ([`reduce`]'s `window`) is computed by `libm::sincos` itself, as are lanes that are tiny,
/// large or not finite, and every non-direct lane that passes libm's test for a second round
/// (`ex - ey > 16`; in libm's fixed case this only costs a call, since libm gives the same
/// bits either way). The direct lanes (`f = 0`) run the kernels on x itself.
#[inline(always)]
fn sincos(x: F4) -> (F4, F4) {
    let Reduced {
        f,
        y0,
        y1,
        direct,
        scalar,
    } = reduce(x);
    // The quadrant, n & 3, as f - 4 floor(f / 4).
    let q = f - F4::splat(4.0) * (f * F4::splat(0.25)).floor();
    let (q1, q2, q3) = (
        q.eq(F4::splat(1.0)),
        q.eq(F4::splat(2.0)),
        q.eq(F4::splat(3.0)),
    );
    let (s, c) = kernels(y0, y1, direct);
    let swap = q1 | q3;
    let sin = F4::select(swap, c, s).neg_where(q2 | q3);
    let cos = F4::select(swap, s, c).neg_where(q1 | q2);
    let bits = scalar.mask_bits();
    if bits == 0 {
        return (sin, cos);
    }
    let (xs, mut ss, mut cs) = (x.store(), sin.store(), cos.store());
    for l in 0..LANES {
        if bits & (1 << l) != 0 {
            (ss[l], cs[l]) = libm::sincos(xs[l]);
        }
    }
    (F4::load(&ss), F4::load(&cs))
}

/// libm's argument reduction of each lane, as far as [`sincos`] repeats it.
struct Reduced {
    /// The multiple of pi/2 taken off: 0 on the direct lanes, rint(x / (pi/2)) on the others.
    f: F4,
    /// x - f pi/2 as libm's two-part `(y0, y1)`.
    y0: F4,
    y1: F4,
    /// The lanes whose kernels run on x itself (k_sin's iy = 0).
    direct: F4,
    /// The lanes `libm::sincos` computes instead.
    scalar: F4,
}

/// All ones where `|x|`'s high word is in `lo..=hi`.
#[inline(always)]
fn high_word_in(ax: F4, lo: u32, hi: u32) -> F4 {
    ax.ge(bound(lo)) & ax.lt(bound(hi + 1))
}

#[inline(always)]
fn reduce(x: F4) -> Reduced {
    let ax = x.abs();
    let direct = ax.lt(bound(0x3fe9_21fc));
    let rint = (x * F4::splat(INV_PIO2) + F4::splat(TO_INT)) - F4::splat(TO_INT);
    let f = F4::select(direct, F4::splat(0.0), rint);
    let r = x - f * F4::splat(PIO2_1);
    let w = f * F4::splat(PIO2_1T);
    let y0 = r - w;
    let y1 = (r - y0) - w;
    // libm's fixed multiples k are 1 below 3pi/4, 2 below 5pi/4, 3 below 7pi/4 and 4 below
    // 9pi/4, each threshold a high word: k = rint everywhere but in the high words from each
    // odd multiple of pi/4 to its threshold (3pi/4 = 0x4002d97c_7f3321d2 and libm's
    // threshold 0x4002d97c; 5pi/4 0x400f6a7a_2955385e, 0x400f6a7a; 7pi/4 0x4015fdbb_e9bba775,
    // 0x4015fdbc; 9pi/4 0x401c463a_beccb2bb, 0x401c463b).
    let window = high_word_in(ax, 0x4002_d97c, 0x4002_d97c)
        | high_word_in(ax, 0x400f_6a7a, 0x400f_6a7a)
        | high_word_in(ax, 0x4015_fdbb, 0x4015_fdbc)
        | high_word_in(ax, 0x401c_463a, 0x401c_463b);
    // libm's `ex - ey > 16`: y0 below 2^-16 of x's power of two.
    let pow2 = ax & F4::bits(0x7ff0_0000_0000_0000);
    let second = y0.abs().lt(pow2 * F4::splat(1.0 / 65536.0)).unless(direct);
    // Tiny, or not below libm's medium bound (large, infinite, NaN).
    let scalar = ax.lt(bound(0x3e46_a09e)) | ax.not_lt(bound(0x4139_21fb)) | second | window;
    Reduced {
        f,
        y0,
        y1,
        direct,
        scalar,
    }
}

/// libm's `k_sin(x, y, iy)` (iy = 0 on the `direct` lanes, 1 on the others) and `k_cos(x, y)`.
#[inline(always)]
fn kernels(x: F4, y: F4, direct: F4) -> (F4, F4) {
    let k = F4::splat;
    let z = x * x;
    let w = z * z;
    let r = k(S2) + z * (k(S3) + z * k(S4)) + z * w * (k(S5) + z * k(S6));
    let v = z * x;
    let s0 = x + v * (k(S1) + z * r);
    let s1 = x - ((z * (k(0.5) * y - v * r) - y) - v * k(S1));
    let rc = z * (k(C1) + z * (k(C2) + z * k(C3))) + w * w * (k(C4) + z * (k(C5) + z * k(C6)));
    let hz = k(0.5) * z;
    let wc = k(1.0) - hz;
    let c = wc + (((k(1.0) - wc) - hz) + (z * rc - x * y));
    (F4::select(direct, s0, s1), c)
}

/// Which of `x`'s lanes the AVX path hands to `libm::sincos` (bit l for lane l), for the
/// tests: they assert the vector code itself computes every argument it claims.
///
/// # Safety
/// The CPU must have AVX.
#[cfg(test)]
#[target_feature(enable = "avx")]
pub(super) unsafe fn fallback_lanes(x: &[f64; LANES]) -> i32 {
    reduce(F4::load(x)).scalar.mask_bits()
}

/// [`super::sincos_on`]'s AVX path.
///
/// # Safety
/// The CPU must have AVX.
#[target_feature(enable = "avx")]
pub(super) unsafe fn sincos4(x: &[f64; LANES]) -> ([f64; LANES], [f64; LANES]) {
    let (s, c) = sincos(F4::load(x));
    (s.store(), c.store())
}

/// Lanes of vehicle states.
#[derive(Clone, Copy)]
struct States {
    x: F4,
    y: F4,
    psi: F4,
    u: F4,
    v: F4,
    r: F4,
}

/// What a lane's derivative reads besides its state.
#[derive(Clone, Copy)]
struct Inputs {
    m11: F4,
    m22: F4,
    m33: F4,
    d11: [F4; 2],
    d22: [F4; 2],
    d33: [F4; 2],
    tau_u: F4,
    tau_r: F4,
    tau_d: [F4; 3],
    current: [F4; 2],
}

/// [`crate::core::vehicle::fossen_derivative`] on every lane, expression for expression.
#[inline(always)]
fn derivative(p: &Inputs, s: &States) -> States {
    let (sn, cs) = sincos(s.psi);
    let (u, v, r) = (s.u, s.v, s.r);
    let d11 = p.d11[0] + p.d11[1] * u.abs();
    let d22 = p.d22[0] + p.d22[1] * v.abs();
    let d33 = p.d33[0] + p.d33[1] * r.abs();
    let (m11, m22, m33) = (p.m11, p.m22, p.m33);
    States {
        x: u * cs - v * sn + p.current[0],
        y: u * sn + v * cs + p.current[1],
        psi: r,
        u: (p.tau_u + p.tau_d[0] + m22 * v * r - d11 * u) / m11,
        v: (p.tau_d[1] - m11 * u * r - d22 * v) / m22,
        r: (p.tau_r + p.tau_d[2] - (m22 - m11) * u * v - d33 * r) / m33,
    }
}

/// The scalar `axpy`: `s + h * d` on every lane.
#[inline(always)]
fn axpy(s: &States, h: F4, d: &States) -> States {
    States {
        x: s.x + h * d.x,
        y: s.y + h * d.y,
        psi: s.psi + h * d.psi,
        u: s.u + h * d.u,
        v: s.v + h * d.v,
        r: s.r + h * d.r,
    }
}

/// `x.clamp(lo, hi)` on every lane (`f64::clamp`: below `lo` gives `lo`, above `hi` gives
/// `hi`, NaN stays). `f64::clamp` panics when `lo > hi`; this cannot, and the bounds it gets
/// (0 and a maximum speed, plus and minus an actuator limit) are validated positive.
#[inline(always)]
fn clamp(x: F4, lo: F4, hi: F4) -> F4 {
    let x = F4::select(x.lt(lo), lo, x);
    F4::select(hi.lt(x), hi, x)
}

/// [`crate::core::vehicle::wrap_angle`] on every lane.
#[inline(always)]
fn wrap_angle(a: F4) -> F4 {
    use std::f64::consts::{PI, TAU};
    let w = a - F4::splat(TAU) * ((a - F4::splat(PI)) / F4::splat(TAU)).ceil();
    F4::select(w.le(F4::splat(-PI)), w + F4::splat(TAU), w)
}

/// [`super::fossen_substep_on`]'s AVX path: [`Vehicle::fossen_substep`] on every lane.
///
/// # Safety
/// The CPU must have AVX.
#[target_feature(enable = "avx")]
pub(super) unsafe fn fossen_substep(
    group: &Group,
    vehicles: &mut [Vehicle],
    forces: &Forces<'_>,
    h_s: f64,
) {
    let nodes = group.nodes;
    let (next, u_ref) = {
        let v: [&Vehicle; LANES] = nodes.map(|i| &vehicles[i]);
        let tau: [&[f64; 3]; LANES] = nodes.map(|i| &forces.tau_d[i]);
        // Each field of the four lanes' vehicles into one register.
        macro_rules! g {
            ($($f:tt)+) => {
                F4::load(&[v[0].$($f)+, v[1].$($f)+, v[2].$($f)+, v[3].$($f)+])
            };
        }
        let t = |k: usize| F4::load(&[tau[0][k], tau[1][k], tau[2][k], tau[3][k]]);
        let lp = &group.lanes;
        let s = States {
            x: g!(state.x_m),
            y: g!(state.y_m),
            psi: g!(state.psi_rad),
            u: g!(state.u_mps),
            v: g!(state.v_mps),
            r: g!(state.r_radps),
        };
        let h = F4::splat(h_s);
        let (m11, m22, m33) = (F4::load(&lp.m11), F4::load(&lp.m22), F4::load(&lp.m33));
        let d11 = [F4::load(&lp.d11_lin), F4::load(&lp.d11_quad)];
        let max_speed = F4::load(&lp.max_speed_mps);
        // The reference's ramp: (u_ref + accel h).clamp(0, max speed).
        let u_ref = clamp(
            g!(u_ref_mps) + g!(command.accel_mps2) * h,
            F4::splat(0.0),
            max_speed,
        );
        // The autopilot, held over the sub-step.
        let d11_now = d11[0] + d11[1] * s.u.abs();
        let tau_u =
            m11 * F4::load(&lp.speed_gain_per_s) * (u_ref - s.u) - m22 * s.v * s.r + d11_now * s.u;
        let err = wrap_angle(g!(psi_ref_rad) - s.psi);
        let tau_r = F4::load(&lp.kp) * err - F4::load(&lp.kd) * s.r;
        let (max_u, max_r) = (F4::load(&lp.max_tau_u_n), F4::load(&lp.max_tau_r_nm));
        let p = Inputs {
            m11,
            m22,
            m33,
            d11,
            d22: [F4::load(&lp.d22_lin), F4::load(&lp.d22_quad)],
            d33: [F4::load(&lp.d33_lin), F4::load(&lp.d33_quad)],
            tau_u: clamp(tau_u, max_u.neg(), max_u),
            tau_r: clamp(tau_r, max_r.neg(), max_r),
            tau_d: [t(0), t(1), t(2)],
            current: forces.current_mps.map(F4::splat),
        };
        (rk4(&p, &s, h_s, max_speed), u_ref.store())
    };
    for (l, &node) in nodes[..group.len].iter().enumerate() {
        let ve = &mut vehicles[node];
        ve.state = VehicleState {
            x_m: next[0][l],
            y_m: next[1][l],
            psi_rad: next[2][l],
            u_mps: next[3][l],
            v_mps: next[4][l],
            r_radps: next[5][l],
        };
        ve.u_ref_mps = u_ref[l];
    }
}

/// [`crate::core::vehicle::fossen_step`] on every lane: RK4, then the speed limit. Returns
/// x, y, psi, u, v, r by lane.
#[inline(always)]
fn rk4(p: &Inputs, s: &States, h_s: f64, max_speed: F4) -> [[f64; LANES]; 6] {
    let h = F4::splat(h_s);
    let half = F4::splat(0.5 * h_s);
    let k1 = derivative(p, s);
    let k2 = derivative(p, &axpy(s, half, &k1));
    let k3 = derivative(p, &axpy(s, half, &k2));
    let k4 = derivative(p, &axpy(s, h, &k3));
    let c = F4::splat(h_s / 6.0);
    let two = F4::splat(2.0);
    let comb = |a: F4, b1: F4, b2: F4, b3: F4, b4: F4| a + c * (b1 + two * b2 + two * b3 + b4);
    let (u, v) = (
        comb(s.u, k1.u, k2.u, k3.u, k4.u),
        comb(s.v, k1.v, k2.v, k3.v, k4.v),
    );
    // The speed limit: `if speed > max { k = max / speed; u *= k; v *= k }`.
    let speed = (u * u + v * v).sqrt();
    let over = max_speed.lt(speed);
    let k = max_speed / speed;
    [
        comb(s.x, k1.x, k2.x, k3.x, k4.x).store(),
        comb(s.y, k1.y, k2.y, k3.y, k4.y).store(),
        comb(s.psi, k1.psi, k2.psi, k3.psi, k4.psi).store(),
        F4::select(over, u * k, u).store(),
        F4::select(over, v * k, v).store(),
        comb(s.r, k1.r, k2.r, k3.r, k4.r).store(),
    ]
}
