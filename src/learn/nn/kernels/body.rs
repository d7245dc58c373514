//! The kernels' bodies, generic over [`Simd`]: the register-tiled GEMM, the sparse
//! last-layer gradient rows, and Adam. Every instruction set instantiates these same bodies.

use super::*;

/// Vector `v` of NV at `p`: masked when it is the partial last one (PART).
#[inline(always)]
pub(super) unsafe fn load_vec<V: Simd, const NV: usize, const PART: bool>(
    p: *const V::E,
    v: usize,
    part: usize,
) -> V {
    unsafe {
        if PART && v == NV - 1 {
            V::load_part(p, part)
        } else {
            V::load(p)
        }
    }
}

/// One depth step of a tile: `acc[r][v] = fma(A(r), B[v], acc[r][v])`, then every A pointer
/// moves on by `a_depth`. MASKED: the last vector of B is read masked.
#[inline(always)]
pub(super) unsafe fn depth_step<V: Simd, const R: usize, const NV: usize, const MASKED: bool>(
    acc: &mut [[V; NV]; R],
    arow: &mut [*const V::E; R],
    brow: *const V::E,
    a_depth: usize,
    part: usize,
) {
    let l = V::LANES;
    unsafe {
        let mut bv = [V::zero(); NV];
        for (v, x) in bv.iter_mut().enumerate() {
            *x = load_vec::<V, NV, MASKED>(brow.add(v * l), v, part);
        }
        for r in 0..R {
            let av = V::splat(*arow[r]);
            for v in 0..NV {
                acc[r][v] = V::fma(av, bv[v], acc[r][v]);
            }
            arow[r] = arow[r].add(a_depth);
        }
    }
}

/// One register tile: rows r0..r0+R, NV vectors of columns from `col`; with PART the last
/// vector holds only `part` columns.
#[inline(always)]
pub(super) unsafe fn tile<V: Simd, const R: usize, const NV: usize, const PART: bool>(
    g: &Gemm<'_, V::E>,
    c: *mut V::E,
    r0: usize,
    col: usize,
    part: usize,
) {
    let l = V::LANES;
    unsafe {
        let mut acc = [[V::zero(); NV]; R];
        if let Init::Bias(bias) = g.init {
            for v in 0..NV {
                let bv = load_vec::<V, NV, PART>(bias.as_ptr().add(col + v * l), v, part);
                for row in acc.iter_mut() {
                    row[v] = bv;
                }
            }
        }
        let a = g.a.as_ptr();
        let mut arow = [a; R];
        for (r, p) in arow.iter_mut().enumerate() {
            *p = a.add((r0 + r) * g.a_row);
        }
        // With PART, the rows of B whose last vector can be read whole without leaving `b`
        // are read whole (the extra lanes belong to the next row, feed lanes that are never
        // stored, and cost no masked load); only the rest are read masked.
        let whole = if PART {
            let end = col + NV * l; // one past the last vector's last lane in row 0
            if g.b.len() >= end && g.ldb > 0 {
                g.depth.min((g.b.len() - end) / g.ldb + 1)
            } else {
                0
            }
        } else {
            g.depth
        };
        let mut brow = g.b.as_ptr().add(col);
        for _ in 0..whole {
            depth_step::<V, R, NV, false>(&mut acc, &mut arow, brow, g.a_depth, part);
            brow = brow.add(g.ldb);
        }
        for _ in whole..g.depth {
            depth_step::<V, R, NV, PART>(&mut acc, &mut arow, brow, g.a_depth, part);
            brow = brow.add(g.ldb);
        }
        for (r, row) in acc.iter().enumerate() {
            let out = c.add((r0 + r) * g.cols + col);
            for (v, &x) in row.iter().enumerate() {
                let x = match g.epilogue {
                    Epilogue::None => x,
                    Epilogue::Relu => V::relu(x),
                    Epilogue::KeepPositive(m) => {
                        let mp = m.as_ptr().add((r0 + r) * g.cols + col + v * l);
                        V::keep_positive(load_vec::<V, NV, PART>(mp, v, part), x)
                    }
                };
                if PART && v == NV - 1 {
                    x.store_part(out.add(v * l), part);
                } else {
                    x.store(out.add(v * l));
                }
            }
        }
    }
}

/// Rows r0..r0+R across all columns: tiles of NVMAX vectors, then one tile for the rest.
#[inline(always)]
pub(super) unsafe fn row_block<V: Simd, const R: usize, const NVMAX: usize>(
    g: &Gemm<'_, V::E>,
    c: *mut V::E,
    r0: usize,
) {
    let l = V::LANES;
    let full = g.cols / l;
    let part = g.cols % l;
    let mut v = 0;
    unsafe {
        while v + NVMAX <= full {
            tile::<V, R, NVMAX, false>(g, c, r0, v * l, 0);
            v += NVMAX;
        }
        let col = v * l;
        match (full - v, part > 0) {
            (0, false) => {}
            (0, true) => tile::<V, R, 1, true>(g, c, r0, col, part),
            (1, false) => tile::<V, R, 1, false>(g, c, r0, col, 0),
            (1, true) => tile::<V, R, 2, true>(g, c, r0, col, part),
            (2, false) => tile::<V, R, 2, false>(g, c, r0, col, 0),
            (2, true) => tile::<V, R, 3, true>(g, c, r0, col, part),
            (3, false) => tile::<V, R, 3, false>(g, c, r0, col, 0),
            (3, true) => tile::<V, R, 4, true>(g, c, r0, col, part),
            (_, _) => {
                // NVMAX <= 4, so at most three full vectors remain.
                unreachable!("row_block: NVMAX > 4")
            }
        }
    }
}

/// The GEMM body: blocks of four rows (two vectors wide); the last 5 or 6 rows in one block
/// (12 accumulators still fit 16 registers), 1 to 3 left over in one narrower block (four
/// vectors wide for a single row, whose chains are otherwise too few to hide the fma latency).
#[inline(always)]
pub(super) unsafe fn gemm_body<V: Simd>(g: &Gemm<'_, V::E>, c: *mut V::E) {
    let mut r0 = 0;
    unsafe {
        while g.rows - r0 >= 8 || g.rows - r0 == 4 || g.rows - r0 == 7 {
            row_block::<V, 4, 2>(g, c, r0);
            r0 += 4;
        }
        match g.rows - r0 {
            0 => {}
            1 => row_block::<V, 1, 4>(g, c, r0),
            2 => row_block::<V, 2, 2>(g, c, r0),
            3 => row_block::<V, 3, 2>(g, c, r0),
            5 => row_block::<V, 5, 2>(g, c, r0),
            6 => row_block::<V, 6, 2>(g, c, r0),
            _ => unreachable!("gemm_body: fewer than 8 rows are left, and not 4 or 7"),
        }
    }
}

/// `g[o][k] = fma(grad[n], x[n][k], g[o][k])` for n ascending with `o = selected[n]`, for
/// every k: the weight gradient of a layer whose output gradient is one value per row (the
/// DQN's chosen action). `g` is outputs × k, row-major; x is rows × k.
#[inline(always)]
pub(super) unsafe fn axpy_rows_body<V: Simd>(
    g: *mut V::E,
    x: *const V::E,
    k: usize,
    selected: &[usize],
    grad: &[V::E],
) {
    let l = V::LANES;
    let (full, part) = (k / l * l, k % l);
    unsafe {
        for (n, (&o, &d)) in selected.iter().zip(grad).enumerate() {
            let dv = V::splat(d);
            let (gr, xr) = (g.add(o * k), x.add(n * k));
            let mut i = 0;
            while i < full {
                V::fma(dv, V::load(xr.add(i)), V::load(gr.add(i))).store(gr.add(i));
                i += l;
            }
            if part > 0 {
                V::fma(
                    dv,
                    V::load_part(xr.add(i), part),
                    V::load_part(gr.add(i), part),
                )
                .store_part(gr.add(i), part);
            }
        }
    }
}

/// `p[n][k] = keep_positive(mask[n][k], grad[n] * w[selected[n]][k])`: the input gradient of
/// such a layer (w outputs × k, row-major), masked by the ReLU of its input.
#[inline(always)]
pub(super) unsafe fn scale_rows_body<V: Simd>(
    p: *mut V::E,
    w: *const V::E,
    mask: *const V::E,
    k: usize,
    selected: &[usize],
    grad: &[V::E],
) {
    let l = V::LANES;
    let (full, part) = (k / l * l, k % l);
    unsafe {
        for (n, (&o, &d)) in selected.iter().zip(grad).enumerate() {
            let dv = V::splat(d);
            let (pr, wr, mr) = (p.add(n * k), w.add(o * k), mask.add(n * k));
            let mut i = 0;
            while i < full {
                let v = V::keep_positive(V::load(mr.add(i)), V::mul(dv, V::load(wr.add(i))));
                v.store(pr.add(i));
                i += l;
            }
            if part > 0 {
                let v = V::keep_positive(
                    V::load_part(mr.add(i), part),
                    V::mul(dv, V::load_part(wr.add(i), part)),
                );
                v.store_part(pr.add(i), part);
            }
        }
    }
}

/// The per-step constants of an Adam update (see [`super::Adam::step`]).
#[derive(Clone, Copy, Debug)]
pub struct AdamStep<E> {
    pub beta1: E,
    pub one_minus_beta1: E,
    pub beta2: E,
    pub one_minus_beta2: E,
    /// 1 / sqrt(1 - beta2^t).
    pub inv_sqrt_c2: E,
    pub eps: E,
    /// -lr / (1 - beta1^t).
    pub neg_step: E,
}

/// Per element: m = fma(b1, m, (1-b1) g); v = fma(b2, v, ((1-b2) g) g);
/// p = fma(-step, m / fma(sqrt(v), 1/sqrt(c2), eps), p).
#[inline(always)]
pub(super) unsafe fn adam_body<V: Simd>(
    p: *mut V::E,
    g: *const V::E,
    m: *mut V::E,
    v: *mut V::E,
    n: usize,
    s: &AdamStep<V::E>,
) {
    let l = V::LANES;
    unsafe {
        let (b1, omb1) = (V::splat(s.beta1), V::splat(s.one_minus_beta1));
        let (b2, omb2) = (V::splat(s.beta2), V::splat(s.one_minus_beta2));
        let (isc2, eps, nstep) = (
            V::splat(s.inv_sqrt_c2),
            V::splat(s.eps),
            V::splat(s.neg_step),
        );
        let one = |gv: V, mv: V, vv: V, pv: V| {
            let mv = V::fma(b1, mv, V::mul(omb1, gv));
            let vv = V::fma(b2, vv, V::mul(V::mul(omb2, gv), gv));
            let den = V::fma(V::sqrt(vv), isc2, eps);
            let pv = V::fma(nstep, V::div(mv, den), pv);
            (mv, vv, pv)
        };
        let mut i = 0;
        while i + l <= n {
            let (mv, vv, pv) = one(
                V::load(g.add(i)),
                V::load(m.add(i)),
                V::load(v.add(i)),
                V::load(p.add(i)),
            );
            mv.store(m.add(i));
            vv.store(v.add(i));
            pv.store(p.add(i));
            i += l;
        }
        let r = n - i;
        if r > 0 {
            let (mv, vv, pv) = one(
                V::load_part(g.add(i), r),
                V::load_part(m.add(i), r),
                V::load_part(v.add(i), r),
                V::load_part(p.add(i), r),
            );
            mv.store_part(m.add(i), r);
            vv.store_part(v.add(i), r);
            pv.store_part(p.add(i), r);
        }
    }
}
