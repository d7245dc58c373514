use super::*;
use crate::config::VehicleCfg;
use crate::core::rng::Stream;
use crate::core::vehicle::{Vehicle, VehicleState, autopilot, fossen_derivative, rk4};

/// The paths this CPU runs (the AVX one wherever the CPU has AVX, as CI's machines do).
fn paths() -> Vec<Path> {
    [Path::Scalar, Path::Avx]
        .into_iter()
        .filter(|p| p.available())
        .collect()
}

/// Where libm's `sincos` sends `x` (the classes the AVX path treats apart).
fn class(x: f64) -> usize {
    let ix = (x.to_bits() >> 32) as u32 & 0x7fff_ffff;
    match ix {
        0..0x3e46_a09e => 0,                                        // tiny: x itself
        0x3e46_a09e..=0x3fe9_21fb => 1,                             // the kernels on x
        0x3ff9_21fb | 0x4009_21fb | 0x4012_d97c | 0x4019_21fb => 3, // medium, near a multiple
        0x3fe9_21fc..=0x401c_463b => 2,                             // a fixed multiple of pi/2
        0x401c_463c..0x4139_21fb => 3,                              // medium
        _ => 4,                                                     // large, infinite, NaN
    }
}

/// Whether libm's medium reduction of `x` takes its second round (rem_pio2.rs: after the
/// first round, `ex - ey > 16`).
fn second_round(x: f64) -> bool {
    let inv_pio2 = f64::from_bits(0x3fe4_5f30_6dc9_c883);
    let pio2_1 = f64::from_bits(0x3ff9_21fb_5440_0000);
    let pio2_1t = f64::from_bits(0x3dd0_b461_1a62_6331);
    let to_int = 1.5 / f64::EPSILON;
    let f = (x * inv_pio2 + to_int) - to_int;
    let y0 = (x - f * pio2_1) - f * pio2_1t;
    let exponent = |v: f64| ((v.to_bits() >> 52) & 0x7ff) as i32;
    exponent(x) - exponent(y0) > 16
}

/// Whether `|x|`'s high word lies between an odd multiple of pi/4 and libm's fixed-case
/// threshold above it (where libm's fixed multiple of pi/2 is not rint(x / (pi/2))).
fn beside_a_threshold(x: f64) -> bool {
    let ix = (x.to_bits() >> 32) as u32 & 0x7fff_ffff;
    matches!(
        ix,
        0x4002_d97c | 0x400f_6a7a | 0x4015_fdbb | 0x4015_fdbc | 0x401c_463a | 0x401c_463b
    )
}

fn arguments() -> Vec<f64> {
    let mut rng = Stream::new(7, 0, "lanes-test");
    let mut xs = vec![];
    // Headings as the simulator sees them, and wider.
    for &w in &[1e-8, 1.0, 4.0, 8.0, 40.0, 1e3, 1e6, 1.7e6, 1e7] {
        xs.extend((0..4000).map(|_| rng.uniform(-w, w)));
    }
    // Every high-word boundary of libm's decision tree, with neighbours and several low words.
    for &hw in &[
        0x3e46_a09e_u64,
        0x3e50_0000,
        0x3fe9_21fb,
        0x3ff9_21fb,
        0x4002_d97c,
        0x4009_21fb,
        0x400f_6a7a,
        0x4012_d97c,
        0x4015_fdbb,
        0x4015_fdbc,
        0x4019_21fb,
        0x401c_463a,
        0x401c_463b,
        0x4139_21fb,
    ] {
        for d in [-1i64, 0, 1] {
            let hi = (hw as i64 + d) as u64;
            for lo in [0u64, 1, 0x5444_2d18, 0x7fff_ffff, 0xffff_ffff] {
                let b = (hi << 32) | lo;
                xs.push(f64::from_bits(b));
                xs.push(-f64::from_bits(b));
            }
        }
    }
    // Near multiples of pi/2, where libm's reduction takes its second and third rounds, and
    // where its fixed cases and rint(x / (pi/2)) part (3pi/4, 5pi/4, 7pi/4, 9pi/4).
    for k in 1..200 {
        for m in [
            f64::from(k) * std::f64::consts::FRAC_PI_2,
            f64::from(k) * 0.5 * std::f64::consts::FRAC_PI_2,
        ] {
            for d in -3i64..=3 {
                let b = (m.to_bits() as i64 + d) as u64;
                xs.push(f64::from_bits(b));
                xs.push(-f64::from_bits(b));
            }
        }
    }
    // Every distance from a multiple of pi/2 in powers of two, so libm's medium reduction
    // takes or skips its second round at each exponent gap around its threshold (16).
    for k in 1..60 {
        let m = f64::from(k) * std::f64::consts::FRAC_PI_2;
        for e in 8..=40 {
            let d = m * libm::ldexp(1.0, -e);
            xs.extend([m + d, m - d, -(m + d), -(m - d), m + 1.5 * d, m - 1.5 * d]);
        }
    }
    xs.extend([
        0.0,
        -0.0,
        1e-300,
        -5e-324,
        1e-9,
        3e-8,
        1e300,
        -1e20,
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::NAN,
        f64::MIN_POSITIVE,
    ]);
    while xs.len() % LANES != 0 {
        xs.push(0.5);
    }
    xs
}

#[test]
fn sincos_has_libms_bits_on_every_path_and_every_argument_class() {
    let xs = arguments();
    let mut seen = [0usize; 5];
    for &x in &xs {
        seen[class(x)] += 1;
    }
    assert!(
        seen.iter().all(|&n| n >= 40),
        "every class of argument: {seen:?}"
    );
    let paths = paths();
    for &path in &paths {
        for chunk in xs.chunks_exact(LANES) {
            let x: [f64; LANES] = chunk.try_into().expect("four");
            let (s, c) = sincos_on(path, &x);
            for l in 0..LANES {
                let (es, ec) = libm::sincos(x[l]);
                assert_eq!(
                    [s[l], c[l]].map(f64::to_bits),
                    [es, ec].map(f64::to_bits),
                    "{path:?}: sincos({:e} = {:#x}) in lane {l}",
                    x[l],
                    x[l].to_bits()
                );
            }
        }
    }
    // The AVX path computes the classes it claims itself, and hands libm the others: tiny,
    // large and non-finite arguments always; fixed and medium ones only where its rint
    // reduction would take libm's second round, or where libm's fixed multiple is not rint
    // (the high words beside 3pi/4, 5pi/4, 7pi/4 and 9pi/4); direct ones never. (A path that
    // handed every lane to libm would pass the comparisons above.)
    let mut by_class = [[0usize; 2]; 5];
    for &x in &xs {
        if let Some(bits) = avx_fallback_lanes(&[x; LANES]) {
            assert!(bits == 0 || bits == 0b1111, "lanes of one argument agree");
            let fallback = bits != 0;
            by_class[class(x)][usize::from(fallback)] += 1;
            if class(x) == 2 || class(x) == 3 {
                assert_eq!(
                    fallback,
                    second_round(x) || beside_a_threshold(x),
                    "{x:e} ({:#x}): libm only for round two or beside a threshold",
                    x.to_bits()
                );
            }
        }
    }
    if Path::Avx.available() {
        let [tiny, direct, fixed, medium, large] = by_class;
        assert_eq!(
            (tiny[0], large[0], direct[1]),
            (0, 0, 0),
            "tiny and large go to libm, direct stays: {by_class:?}"
        );
        assert!(fixed[0] > 1000 && fixed[1] > 40, "{by_class:?}");
        assert!(medium[0] > 1000 && medium[1] > 1000, "{by_class:?}");
    }
    // The AVX path's lanes are independent: the same argument in another lane, beside other
    // classes, gives the same bits.
    for &path in &paths {
        for w in xs.windows(LANES).step_by(3).take(5000) {
            let mut x: [f64; LANES] = w.try_into().expect("four");
            x.rotate_left(1);
            let (s, c) = sincos_on(path, &x);
            let (es, ec) = libm::sincos(x[0]);
            assert_eq!([s[0], c[0]].map(f64::to_bits), [es, ec].map(f64::to_bits));
        }
    }
}

#[test]
fn fossen_substep_has_the_scalar_substeps_bits_on_every_path() {
    let uuv = VehicleParams::from(&VehicleCfg::uuv_default());
    let target = VehicleParams::from(&VehicleCfg::target_default());
    let mut rng = Stream::new(11, 0, "lanes-test");
    let paths = paths();
    let mut limited = 0;
    for round in 0..4000 {
        // Wide headings reach every reduction; a few rounds put a lane near a multiple of pi/2.
        let w = [3.0, 12.0, 1e3][round % 3];
        let params: [&VehicleParams; LANES] =
            std::array::from_fn(|l| if l % 2 == 0 { &uuv } else { &target });
        // Groups of 4, 3, 2 and 1 vehicles over 5 nodes (the others are not stepped), so a
        // lane's node need not be its index and a short group's padding lanes are dropped.
        let len = LANES - round % LANES;
        let nodes: Vec<usize> = (0..len).map(|l| (l + round) % 5).collect();
        let members: Vec<(usize, &VehicleParams)> = nodes
            .iter()
            .enumerate()
            .map(|(l, &i)| (i, params[l]))
            .collect();
        let group = Group::new(&members);
        let vehicles: Vec<Vehicle> = (0..5)
            .map(|l| {
                let params = params[l % LANES];
                let psi_rad = if round % 7 == 0 && l == 1 {
                    std::f64::consts::FRAC_PI_2 * f64::from(round as u32 % 9)
                } else {
                    rng.uniform(-w, w)
                };
                Vehicle {
                    state: VehicleState {
                        x_m: rng.uniform(-500.0, 500.0),
                        y_m: rng.uniform(-500.0, 500.0),
                        psi_rad,
                        u_mps: rng.uniform(-1.0, 4.0),
                        v_mps: rng.uniform(-1.0, 1.0),
                        r_radps: rng.uniform(-0.5, 0.5),
                    },
                    u_ref_mps: rng.uniform(-0.5, params.max_speed_mps + 0.5),
                    // Heading errors past +-pi, and near pi, exercise the wrap.
                    psi_ref_rad: if round % 11 == 0 {
                        psi_rad + std::f64::consts::PI
                    } else {
                        psi_rad + rng.uniform(-8.0, 8.0)
                    },
                    command: crate::msg::Command {
                        accel_mps2: rng.uniform(-3.0, 3.0),
                        dpsi_rad: 0.0,
                    },
                }
            })
            .collect();
        let tau_d: Vec<[f64; 3]> = (0..5)
            .map(|_| [rng.normal(), rng.normal(), rng.normal()])
            .collect();
        let forces = Forces {
            tau_d: &tau_d,
            current_mps: [rng.uniform(-0.3, 0.3), rng.uniform(-0.3, 0.3)],
        };
        let h_s = [0.05, 0.025, 0.1][round % 3];
        let mut want = vehicles.clone();
        for (l, &i) in nodes.iter().enumerate() {
            want[i].fossen_substep(params[l], &forces.env(i), h_s);
        }
        // The scalar sub-step, written out here, so the scalar path is checked as well.
        for (l, &i) in nodes.iter().enumerate() {
            let v = &vehicles[i];
            let p = params[l];
            let env = forces.env(i);
            let u_ref = (v.u_ref_mps + v.command.accel_mps2 * h_s).clamp(0.0, p.max_speed_mps);
            let act = autopilot(p, &v.state, u_ref, v.psi_ref_rad);
            let mut s = rk4(&v.state, h_s, |s| fossen_derivative(p, s, &act, &env));
            let speed = libm::sqrt(s.u_mps * s.u_mps + s.v_mps * s.v_mps);
            if speed > p.max_speed_mps {
                limited += 1;
                let k = p.max_speed_mps / speed;
                s.u_mps *= k;
                s.v_mps *= k;
            }
            assert_eq!(
                (want[i].state, want[i].u_ref_mps),
                (s, u_ref),
                "round {round}"
            );
        }
        for &path in &paths {
            let mut got = vehicles.clone();
            fossen_substep_on(path, &group, &mut got, &forces, h_s);
            // Debug prints every f64 exactly (-0.0 too), so equal text is equal bits; the
            // vehicles outside the group are unchanged.
            assert_eq!(
                format!("{got:?}"),
                format!("{want:?}"),
                "{path:?}: round {round}, nodes {nodes:?}"
            );
        }
    }
    assert!(limited > 100, "the speed limit acted {limited} times");
}

#[test]
#[should_panic(expected = "node 2 twice in a group")]
fn a_group_refuses_a_node_twice() {
    let uuv = VehicleParams::from(&VehicleCfg::uuv_default());
    Group::new(&[(2, &uuv), (0, &uuv), (2, &uuv)]);
}
