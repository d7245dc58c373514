//! Kendall rank correlation (SPEC 11, the paper's Eq. 30): tau-a as the paper writes it and the
//! tie-corrected tau-b, in O(l log l) by Knight's algorithm, and the team consistency kappa.

/// Kendall's tau-a and tau-b of paired samples.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Tau {
    pub a: f64,
    pub b: f64,
}

/// Counts exchanges while merge-sorting `v` (the discordant pairs), stable on ties.
fn merge_count(v: &mut [f64], buf: &mut [f64]) -> u64 {
    let n = v.len();
    if n < 2 {
        return 0;
    }
    let mid = n / 2;
    let mut swaps =
        merge_count(&mut v[..mid], &mut buf[..mid]) + merge_count(&mut v[mid..], &mut buf[mid..]);
    let (mut i, mut j, mut k) = (0, mid, 0);
    while i < mid && j < n {
        if v[j] < v[i] {
            buf[k] = v[j];
            swaps += (mid - i) as u64;
            j += 1;
        } else {
            buf[k] = v[i];
            i += 1;
        }
        k += 1;
    }
    buf[k..k + (mid - i)].copy_from_slice(&v[i..mid]);
    let k2 = k + (mid - i);
    buf[k2..k2 + (n - j)].copy_from_slice(&v[j..n]);
    v.copy_from_slice(&buf[..n]);
    swaps
}

/// Pairs tied in a sorted sequence: sum over runs of t (t - 1) / 2.
fn tied_pairs(sorted: &[f64]) -> u64 {
    let mut total = 0u64;
    let mut run = 1u64;
    for w in sorted.windows(2) {
        if w[0] == w[1] {
            run += 1;
        } else {
            total += run * (run - 1) / 2;
            run = 1;
        }
    }
    total + run * (run - 1) / 2
}

/// tau-a and tau-b of (x, y) in O(l log l) (Knight 1966). NaN when fewer than two samples, or
/// (tau-b) when one side is constant.
pub fn kendall(x: &[f64], y: &[f64]) -> Tau {
    assert_eq!(x.len(), y.len(), "paired samples");
    let n = x.len();
    if n < 2 {
        return Tau {
            a: f64::NAN,
            b: f64::NAN,
        };
    }
    let mut idx: Vec<usize> = (0..n).collect();
    idx.sort_by(|&i, &j| x[i].total_cmp(&x[j]).then(y[i].total_cmp(&y[j])));
    let xs: Vec<f64> = idx.iter().map(|&i| x[i]).collect();
    let mut ys: Vec<f64> = idx.iter().map(|&i| y[i]).collect();
    let n0 = (n as u64) * (n as u64 - 1) / 2;
    let n1 = tied_pairs(&xs);
    // Joint ties: runs equal in both x and y (adjacent after the lexicographic sort).
    let mut n3 = 0u64;
    let mut run = 1u64;
    for k in 1..n {
        if xs[k] == xs[k - 1] && ys[k] == ys[k - 1] {
            run += 1;
        } else {
            n3 += run * (run - 1) / 2;
            run = 1;
        }
    }
    n3 += run * (run - 1) / 2;
    let mut buf = vec![0.0; n];
    let swaps = merge_count(&mut ys, &mut buf);
    let n2 = tied_pairs(&ys);
    let s = n0 as f64 - n1 as f64 - n2 as f64 + n3 as f64 - 2.0 * swaps as f64;
    Tau {
        a: s / n0 as f64,
        b: s / libm::sqrt((n0 - n1) as f64 * (n0 - n2) as f64),
    }
}

/// The team's consistency: the mean over pairs i < j of Kendall's tau between UUV i's and UUV
/// j's per-episode payoffs P_i (SPEC 11; the paper's 1/M equals this for M = 3).
pub fn consistency(payoffs: &[Vec<f64>]) -> Tau {
    let m = payoffs.len();
    let (mut a, mut b, mut pairs) = (0.0, 0.0, 0.0);
    for i in 0..m {
        for j in i + 1..m {
            let t = kendall(&payoffs[i], &payoffs[j]);
            a += t.a;
            b += t.b;
            pairs += 1.0;
        }
    }
    Tau {
        a: a / pairs,
        b: b / pairs,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::core::rng::Stream;

    fn brute(x: &[f64], y: &[f64]) -> Tau {
        let n = x.len();
        let (mut s, mut tx, mut ty, mut n0) = (0.0f64, 0.0f64, 0.0f64, 0.0f64);
        for i in 0..n {
            for j in i + 1..n {
                let sx = (x[i] - x[j]).signum() * f64::from(u8::from(x[i] != x[j]));
                let sy = (y[i] - y[j]).signum() * f64::from(u8::from(y[i] != y[j]));
                s += sx * sy;
                n0 += 1.0;
                tx += f64::from(u8::from(x[i] == x[j]));
                ty += f64::from(u8::from(y[i] == y[j]));
            }
        }
        Tau {
            a: s / n0,
            b: s / ((n0 - tx) * (n0 - ty)).sqrt(),
        }
    }

    #[test]
    fn matches_the_brute_force_count_with_ties() {
        let mut rng = Stream::new(30, 0, "replay-memory");
        for case in 0..200 {
            let n = 2 + rng.below(60) as usize;
            let levels = 1 + rng.below(12);
            let x: Vec<f64> = (0..n).map(|_| rng.below(levels) as f64).collect();
            let y: Vec<f64> = (0..n).map(|_| rng.below(levels + 3) as f64).collect();
            let (k, b) = (kendall(&x, &y), brute(&x, &y));
            assert!((k.a - b.a).abs() < 1e-12, "case {case}: {k:?} vs {b:?}");
            assert!(
                k.b.is_nan() && b.b.is_nan() || (k.b - b.b).abs() < 1e-12,
                "case {case}: {k:?} vs {b:?}"
            );
        }
    }

    #[test]
    fn published_example() {
        // scipy.stats.kendalltau's documented example: tau-b = -0.47140452079103173.
        let t = kendall(&[12.0, 2.0, 1.0, 12.0, 2.0], &[1.0, 4.0, 7.0, 1.0, 0.0]);
        assert!((t.b - -0.47140452079103173).abs() < 1e-15, "{t:?}");
        // Perfect agreement and reversal.
        assert_eq!(kendall(&[1.0, 2.0, 3.0], &[10.0, 20.0, 30.0]).a, 1.0);
        assert_eq!(kendall(&[1.0, 2.0, 3.0], &[3.0, 2.0, 1.0]).a, -1.0);
        let c = consistency(&[
            vec![1.0, 2.0, 3.0],
            vec![1.0, 2.0, 3.0],
            vec![3.0, 2.0, 1.0],
        ]);
        assert!((c.a - (1.0 - 1.0 - 1.0) / 3.0).abs() < 1e-15);
    }
}
