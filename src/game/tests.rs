//! The solver against closed forms, its order of convergence, and the saddle-point
//! inequalities of Eq. 16 on random instances.

use super::*;
use crate::core::rng::Stream;

fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs().max(1e-300)
}

/// The scalar game x' = u - w: P(τ) = q_f / (1 + q_f (1/r_u - 1/r_w) τ).
fn scalar_closed(qf: f64, ru: f64, rw: f64, tau: f64) -> f64 {
    qf / (1.0 + qf * (1.0 / ru - 1.0 / rw) * tau)
}

#[test]
fn scalar_game_matches_its_closed_form() {
    for (qf, ru, rw, h) in [
        (1.0, 1.0, 4.0, 30.0),
        (2.5, 0.3, 10.0, 10.0),
        (0.1, 2.0, 1e6, 50.0),
    ] {
        let w = GameWeights {
            r: vec![ru],
            r_t: rw,
            w_f: qf,
        };
        let (sol, _) = solve_rk4(&w, h, 1e-3, 1e12);
        assert!(sol.conjugate.is_none());
        let want = scalar_closed(qf, ru, rw, h);
        assert!(
            rel(sol.p[(0, 0)], want) < 1e-9,
            "rk4 {} vs {want}",
            sol.p[(0, 0)]
        );
        let exact = solve_exact(&w, h, 0.9);
        assert!(
            rel(exact.p[(0, 0)], want) < 1e-12,
            "exact {} vs {want}",
            exact.p[(0, 0)]
        );
    }
}

#[test]
fn scalar_blow_up_time_is_found() {
    // 1/r_u < 1/r_w: P blows up at τ = 1 / (q_f (1/r_w - 1/r_u)).
    let (qf, ru, rw) = (1.0, 4.0, 1.0);
    let tc = 1.0 / (qf * (1.0 / rw - 1.0 / ru));
    let w = GameWeights {
        r: vec![ru],
        r_t: rw,
        w_f: qf,
    };
    assert!(rel(conjugate_tau(&w).unwrap(), tc) < 1e-12);
    let step = 1e-4;
    let (sol, _) = solve_rk4(&w, 10.0, step, 1e9);
    let found = sol.conjugate.expect("a conjugate point").tau_s;
    // The blow-up is caught within a few steps of τ_c (P ~ 1/(τ_c - τ)).
    assert!(
        found <= tc + 5.0 * step && found > tc - 1e-3,
        "{found} vs {tc}"
    );
    let exact = solve_exact(&w, 10.0, 0.9);
    assert_eq!(exact.conjugate.unwrap().tau_s, conjugate_tau(&w).unwrap());
    assert!(rel(exact.horizon_s, 0.9 * tc) < 1e-12);
}

#[test]
fn m_hunter_game_with_equal_weights_matches_its_closed_form() {
    // R_i = ρ, Qf = w_f I: P = w_f/(1 + w_f τ/ρ) on the directions where the e_i differ and
    // w_f/(1 + s w_f τ) on the common direction, s = 1/ρ - M/R_T.
    for (m, rho, rt, wf, tau) in [
        (3usize, 0.7206, 1e4, 1.0, 30.0),
        (2, 1.0, 50.0, 2.0, 12.0),
        (5, 0.3, 3.0, 1.0, 5.0),
    ] {
        let w = GameWeights {
            r: vec![rho; m],
            r_t: rt,
            w_f: wf,
        };
        let s = 1.0 / rho - m as f64 / rt;
        let a = wf / (1.0 + wf * tau / rho);
        let b = wf / (1.0 + s * wf * tau);
        let ones = DMatrix::<f64>::from_element(m, m, 1.0 / m as f64);
        let want = (DMatrix::<f64>::identity(m, m) - &ones) * a + ones * b;
        let (sol, _) = solve_rk4(&w, tau, 1e-3, 1e12);
        let exact = solve_exact(&w, tau, 0.9);
        for i in 0..m {
            for j in 0..m {
                let scale = want[(i, i)].abs();
                assert!(
                    (sol.p[(i, j)] - want[(i, j)]).abs() < 1e-9 * scale,
                    "rk4 M={m} ({i},{j})"
                );
                assert!(
                    (exact.p[(i, j)] - want[(i, j)]).abs() < 1e-12 * scale,
                    "exact M={m} ({i},{j})"
                );
            }
        }
        // The conjugate point: at τ = 1/(w_f |s|) when s < 0, so a saddle point at every
        // horizon exactly when R_T >= M ρ.
        match conjugate_tau(&w) {
            None => assert!(s >= 0.0),
            Some(tc) => assert!(s < 0.0 && rel(tc, 1.0 / (wf * -s)) < 1e-9),
        }
    }
}

#[test]
fn halving_the_step_shrinks_the_error_sixteenfold() {
    let w = GameWeights {
        r: vec![0.5],
        r_t: 2.0,
        w_f: 3.0,
    };
    let want = scalar_closed(3.0, 0.5, 2.0, 5.0);
    let err = |h: f64| (solve_rk4(&w, 5.0, h, 1e12).0.p[(0, 0)] - want).abs();
    let (e1, e2) = (err(0.02), err(0.01));
    let ratio = e1 / e2;
    assert!(
        (13.0..19.0).contains(&ratio),
        "error ratio {ratio} ({e1:e} / {e2:e})"
    );
}

/// J of the closed loop on [0, T]: hunters play `p(t, e)`, the target `q(t, e)`; RK4 with step h
/// on e and the running cost.
#[allow(clippy::type_complexity)]
fn cost(
    w: &GameWeights,
    e0: &[[f64; 2]],
    horizon: f64,
    p: &dyn Fn(f64, &[[f64; 2]]) -> Vec<[f64; 2]>,
    q: &dyn Fn(f64, &[[f64; 2]]) -> [f64; 2],
) -> f64 {
    let m = w.m();
    let n = 800;
    let h = horizon / n as f64;
    // state: e (m x 2), running cost
    let deriv = |t: f64, e: &[[f64; 2]]| -> (Vec<[f64; 2]>, f64) {
        let pv = p(t, e);
        let qv = q(t, e);
        let de = (0..m)
            .map(|i| [qv[0] - pv[i][0], qv[1] - pv[i][1]])
            .collect();
        let run = 0.5
            * ((0..m)
                .map(|i| w.r[i] * (pv[i][0] * pv[i][0] + pv[i][1] * pv[i][1]))
                .sum::<f64>()
                - w.r_t * (qv[0] * qv[0] + qv[1] * qv[1]));
        (de, run)
    };
    let add = |e: &[[f64; 2]], d: &[[f64; 2]], k: f64| -> Vec<[f64; 2]> {
        e.iter()
            .zip(d)
            .map(|(a, b)| [a[0] + k * b[0], a[1] + k * b[1]])
            .collect()
    };
    let mut e: Vec<[f64; 2]> = e0.to_vec();
    let mut j = 0.0;
    for k in 0..n {
        let t = k as f64 * h;
        let (d1, c1) = deriv(t, &e);
        let (d2, c2) = deriv(t + h / 2.0, &add(&e, &d1, h / 2.0));
        let (d3, c3) = deriv(t + h / 2.0, &add(&e, &d2, h / 2.0));
        let (d4, c4) = deriv(t + h, &add(&e, &d3, h));
        for i in 0..m {
            for a in 0..2 {
                e[i][a] += h / 6.0 * (d1[i][a] + 2.0 * d2[i][a] + 2.0 * d3[i][a] + d4[i][a]);
            }
        }
        j += h / 6.0 * (c1 + 2.0 * c2 + 2.0 * c3 + c4);
    }
    j + 0.5 * w.w_f * e.iter().map(|x| x[0] * x[0] + x[1] * x[1]).sum::<f64>()
}

/// The feedback saddle point at time t of a game with horizon T (exact P at τ = T - t).
#[allow(clippy::type_complexity)]
fn feedback(
    w: &GameWeights,
    horizon: f64,
) -> (
    impl Fn(f64, &[[f64; 2]]) -> Vec<[f64; 2]> + '_,
    impl Fn(f64, &[[f64; 2]]) -> [f64; 2] + '_,
) {
    let p = move |t: f64, e: &[[f64; 2]]| {
        let pm = p_exact(w, horizon - t).expect("well-posed on the horizon");
        saddle_point(w, &pm, e).0
    };
    let q = move |t: f64, e: &[[f64; 2]]| {
        let pm = p_exact(w, horizon - t).expect("well-posed on the horizon");
        saddle_point(w, &pm, e).1
    };
    (p, q)
}

#[test]
fn saddle_point_inequalities_hold_on_random_instances() {
    let mut rng = Stream::new(16, 0, "policy");
    for case in 0..8 {
        let m = 1 + rng.below(4) as usize;
        let r: Vec<f64> = (0..m).map(|_| rng.uniform(0.2, 3.0)).collect();
        let rmax = r.iter().cloned().fold(0.0, f64::max);
        // Well posed: R_T large enough that S is positive definite.
        let w = GameWeights {
            r,
            r_t: m as f64 * rmax * rng.uniform(1.5, 4.0),
            w_f: rng.uniform(0.5, 2.0),
        };
        assert!(conjugate_tau(&w).is_none());
        let horizon = rng.uniform(2.0, 10.0);
        let e0: Vec<[f64; 2]> = (0..m)
            .map(|_| [rng.uniform(-30.0, 30.0), rng.uniform(-30.0, 30.0)])
            .collect();
        let (ps, qs) = feedback(&w, horizon);
        let j_star = cost(&w, &e0, horizon, &ps, &qs);
        // The value of the game is 1/2 e0' P(T) e0.
        let v = value(&p_exact(&w, horizon).unwrap(), &e0);
        assert!(
            rel(j_star, v) < 1e-6,
            "case {case}: J* {j_star} vs value {v}"
        );
        for _ in 0..4 {
            let dp: Vec<[f64; 2]> = (0..m)
                .map(|_| [rng.uniform(-1.0, 1.0), rng.uniform(-1.0, 1.0)])
                .collect();
            let dq = [rng.uniform(-1.0, 1.0), rng.uniform(-1.0, 1.0)];
            let p_dev = |t: f64, e: &[[f64; 2]]| -> Vec<[f64; 2]> {
                ps(t, e)
                    .iter()
                    .zip(&dp)
                    .map(|(a, d)| [a[0] + d[0], a[1] + d[1]])
                    .collect()
            };
            let q_dev = |t: f64, e: &[[f64; 2]]| {
                let a = qs(t, e);
                [a[0] + dq[0], a[1] + dq[1]]
            };
            let j_target_dev = cost(&w, &e0, horizon, &ps, &q_dev);
            let j_hunter_dev = cost(&w, &e0, horizon, &p_dev, &qs);
            let tol = 1e-9 * j_star.abs().max(1.0);
            assert!(
                j_target_dev <= j_star + tol,
                "case {case}: J(p*, q) = {j_target_dev} > J* = {j_star}"
            );
            assert!(
                j_star <= j_hunter_dev + tol,
                "case {case}: J* = {j_star} > J(p, q*) = {j_hunter_dev}"
            );
        }
    }
}

#[test]
fn with_a_conjugate_point_the_saddle_point_inequalities_fail() {
    // R_T < M ρ: a conjugate point at τ_c = 1/(w_f |s|). On a horizon past τ_c there is no
    // saddle point: the best the policies can play is the fallback feedback (the horizon
    // 0.9 τ_c), and the same random deviations that never beat a real saddle point (the test
    // above) now break one of the inequalities of Eq. 16.
    let mut rng = Stream::new(17, 0, "policy");
    let w = GameWeights {
        r: vec![1.0; 3],
        r_t: 1.0,
        w_f: 1.0,
    };
    let tc = conjugate_tau(&w).expect("a conjugate point");
    let horizon = 4.0 * tc;
    let pf = p_exact(&w, 0.9 * tc).unwrap();
    let ps = |_t: f64, e: &[[f64; 2]]| saddle_point(&w, &pf, e).0;
    let qs = |_t: f64, e: &[[f64; 2]]| saddle_point(&w, &pf, e).1;
    let e0 = vec![[10.0, 0.0], [-5.0, 8.0], [-5.0, -8.0]];
    let j_star = cost(&w, &e0, horizon, &ps, &qs);
    let mut violations = 0;
    for _ in 0..6 {
        let dp: Vec<[f64; 2]> = (0..3)
            .map(|_| [rng.uniform(-1.0, 1.0), rng.uniform(-1.0, 1.0)])
            .collect();
        let dq = [rng.uniform(-1.0, 1.0), rng.uniform(-1.0, 1.0)];
        let p_dev = |t: f64, e: &[[f64; 2]]| -> Vec<[f64; 2]> {
            ps(t, e)
                .iter()
                .zip(&dp)
                .map(|(a, d)| [a[0] + d[0], a[1] + d[1]])
                .collect()
        };
        let q_dev = |t: f64, e: &[[f64; 2]]| {
            let a = qs(t, e);
            [a[0] + dq[0], a[1] + dq[1]]
        };
        let tol = 1e-9 * j_star.abs().max(1.0);
        if cost(&w, &e0, horizon, &ps, &q_dev) > j_star + tol {
            violations += 1;
        }
        if j_star > cost(&w, &e0, horizon, &p_dev, &qs) + tol {
            violations += 1;
        }
    }
    assert!(
        violations > 0,
        "no deviation broke Eq. 16 although the game has no saddle point"
    );
}
