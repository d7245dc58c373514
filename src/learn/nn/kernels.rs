//! The network's kernels: one generic body per operation, instantiated for every instruction
//! set ([`super::isa::Isa`]) and chosen at run time.
//!
//! # The arithmetic (the same bits on every path)
//!
//! Every output element is one sequential chain of correctly rounded fused multiply-adds,
//! `acc = fma(a, b, acc)`, over the reduction index in ascending order. The vector lanes and
//! the register tiles of a path hold *different outputs*, never parts of one sum, so no result
//! depends on the vector width, the tile shape or the batch size: a row computed alone gives
//! the bits it gets inside a batch of 128. Every path uses a correctly rounded fma: the
//! hardware instruction on AVX2 and AVX-512 (`vfmadd`), [`libm::fmaf`] on the scalar path,
//! and on SSE2 (which has no fma instruction) an exact emulation through f64 with round-to-odd
//! ([`Sse2`]). Division and square root are IEEE operations on every path (correctly rounded
//! by definition). Nothing else is computed in floating point.
//!
//! NaN payloads are the one thing the paths may disagree on (each propagates a NaN its own
//! way); a network that produces a NaN has diverged, and a model file refuses it.
//!
//! The kernels read and write through raw pointers inside the tiles; every public function
//! checks its slice lengths first, so the pointer arithmetic stays in bounds.

use super::Real;

/// A vector of `LANES` elements of `E` and the operations the kernels use.
///
/// # Safety
/// The methods are `unsafe`: the caller runs them only on a CPU with the instruction set of the
/// implementation, and the pointers are valid for `LANES` (or `n`) elements.
pub(crate) trait Simd: Copy {
    type E: Real;
    const LANES: usize;
    unsafe fn zero() -> Self;
    unsafe fn splat(x: Self::E) -> Self;
    unsafe fn load(p: *const Self::E) -> Self;
    unsafe fn store(self, p: *mut Self::E);
    /// The first `n` (< LANES) elements at `p`, zeros in the other lanes; reads nothing else.
    unsafe fn load_part(p: *const Self::E, n: usize) -> Self;
    /// Stores the first `n` (< LANES) lanes; writes nothing else.
    unsafe fn store_part(self, p: *mut Self::E, n: usize);
    /// `a * b + c` with one rounding.
    unsafe fn fma(a: Self, b: Self, c: Self) -> Self;
    unsafe fn mul(a: Self, b: Self) -> Self;
    unsafe fn div(a: Self, b: Self) -> Self;
    unsafe fn sqrt(a: Self) -> Self;
    /// `if 0 > a { 0 } else { a }` per lane (so -0 and NaN pass through).
    unsafe fn relu(a: Self) -> Self;
    /// `if x > 0 { v } else { +0 }` per lane (NaN in `x` gives 0).
    unsafe fn keep_positive(x: Self, v: Self) -> Self;
}

/// One element at a time: the reference path, and the only one for f64.
#[derive(Clone, Copy)]
pub(crate) struct Scalar<T>(T);

impl<T: Real> Simd for Scalar<T> {
    type E = T;
    const LANES: usize = 1;
    #[inline(always)]
    unsafe fn zero() -> Self {
        Scalar(T::zero())
    }
    #[inline(always)]
    unsafe fn splat(x: T) -> Self {
        Scalar(x)
    }
    #[inline(always)]
    unsafe fn load(p: *const T) -> Self {
        Scalar(unsafe { *p })
    }
    #[inline(always)]
    unsafe fn store(self, p: *mut T) {
        unsafe { *p = self.0 }
    }
    #[inline(always)]
    unsafe fn load_part(_p: *const T, _n: usize) -> Self {
        // n < LANES = 1: nothing to read.
        Scalar(T::zero())
    }
    #[inline(always)]
    unsafe fn store_part(self, _p: *mut T, _n: usize) {}
    #[inline(always)]
    unsafe fn fma(a: Self, b: Self, c: Self) -> Self {
        Scalar(a.0.mul_add(b.0, c.0))
    }
    #[inline(always)]
    unsafe fn mul(a: Self, b: Self) -> Self {
        Scalar(a.0 * b.0)
    }
    #[inline(always)]
    unsafe fn div(a: Self, b: Self) -> Self {
        Scalar(a.0 / b.0)
    }
    #[inline(always)]
    unsafe fn sqrt(a: Self) -> Self {
        Scalar(a.0.sqrt())
    }
    #[inline(always)]
    unsafe fn relu(a: Self) -> Self {
        if T::zero() > a.0 {
            Scalar(T::zero())
        } else {
            a
        }
    }
    #[inline(always)]
    unsafe fn keep_positive(x: Self, v: Self) -> Self {
        if x.0 > T::zero() {
            v
        } else {
            Scalar(T::zero())
        }
    }
}

#[cfg(target_arch = "x86_64")]
pub(crate) use x86::{Avx2, Avx512, Sse2};

#[cfg(target_arch = "x86_64")]
mod x86 {
    use super::Simd;
    use std::arch::x86_64::*;

    /// Four f32 lanes with SSE2 (every x86-64 CPU). SSE2 has no fma instruction, so
    /// [`Simd::fma`] is emulated exactly: the product of two f32 is exact in f64, the sum is
    /// rounded to f64 and its error found with TwoSum, the f64 result is moved to the
    /// odd neighbour when inexact (round-to-odd, which makes the final rounding to f32
    /// correct; f64 carries 29 more bits than the 2 that needs). Slow, and the same bits.
    #[derive(Clone, Copy)]
    pub(crate) struct Sse2(__m128);

    /// Round-to-odd f64 of `a * b + c` for two lanes of f32 values held as f64.
    #[inline(always)]
    unsafe fn fma_odd_pd(a: __m128d, b: __m128d, c: __m128d) -> __m128d {
        unsafe {
            let p = _mm_mul_pd(a, b); // exact: 24 + 24 bits
            let s = _mm_add_pd(p, c);
            // TwoSum: e = (p + c) - s exactly.
            let bb = _mm_sub_pd(s, p);
            let e = _mm_add_pd(_mm_sub_pd(p, _mm_sub_pd(s, bb)), _mm_sub_pd(c, bb));
            let zero = _mm_setzero_pd();
            // Inexact and finite (e is NaN when an input or s is infinite or NaN).
            let inexact = _mm_castpd_si128(_mm_and_pd(_mm_cmpneq_pd(e, zero), _mm_cmpord_pd(e, e)));
            let si = _mm_castpd_si128(s);
            let one = _mm_set1_epi64x(1);
            // 1 where s is even and inexact: s is not 0 then (p + c is a nonzero multiple of
            // 2^-298), so the odd neighbour towards e is s ± 1 ulp in the bit pattern.
            let fix = _mm_and_si128(_mm_andnot_si128(si, one), inexact);
            let differ = _mm_srli_epi64(_mm_xor_si128(si, _mm_castpd_si128(e)), 63);
            let m = _mm_sub_epi64(_mm_setzero_si128(), differ);
            let adj = _mm_sub_epi64(_mm_xor_si128(fix, m), m); // +fix, or -fix when signs differ
            _mm_castsi128_pd(_mm_add_epi64(si, adj))
        }
    }

    impl Simd for Sse2 {
        type E = f32;
        const LANES: usize = 4;
        #[inline(always)]
        unsafe fn zero() -> Self {
            Sse2(unsafe { _mm_setzero_ps() })
        }
        #[inline(always)]
        unsafe fn splat(x: f32) -> Self {
            Sse2(unsafe { _mm_set1_ps(x) })
        }
        #[inline(always)]
        unsafe fn load(p: *const f32) -> Self {
            Sse2(unsafe { _mm_loadu_ps(p) })
        }
        #[inline(always)]
        unsafe fn store(self, p: *mut f32) {
            unsafe { _mm_storeu_ps(p, self.0) }
        }
        #[inline(always)]
        unsafe fn load_part(p: *const f32, n: usize) -> Self {
            let mut t = [0.0f32; 4];
            unsafe {
                std::ptr::copy_nonoverlapping(p, t.as_mut_ptr(), n);
                Sse2(_mm_loadu_ps(t.as_ptr()))
            }
        }
        #[inline(always)]
        unsafe fn store_part(self, p: *mut f32, n: usize) {
            let mut t = [0.0f32; 4];
            unsafe {
                _mm_storeu_ps(t.as_mut_ptr(), self.0);
                std::ptr::copy_nonoverlapping(t.as_ptr(), p, n);
            }
        }
        #[inline(always)]
        unsafe fn fma(a: Self, b: Self, c: Self) -> Self {
            unsafe {
                let lo = fma_odd_pd(_mm_cvtps_pd(a.0), _mm_cvtps_pd(b.0), _mm_cvtps_pd(c.0));
                let hi = fma_odd_pd(
                    _mm_cvtps_pd(_mm_movehl_ps(a.0, a.0)),
                    _mm_cvtps_pd(_mm_movehl_ps(b.0, b.0)),
                    _mm_cvtps_pd(_mm_movehl_ps(c.0, c.0)),
                );
                Sse2(_mm_movelh_ps(_mm_cvtpd_ps(lo), _mm_cvtpd_ps(hi)))
            }
        }
        #[inline(always)]
        unsafe fn mul(a: Self, b: Self) -> Self {
            Sse2(unsafe { _mm_mul_ps(a.0, b.0) })
        }
        #[inline(always)]
        unsafe fn div(a: Self, b: Self) -> Self {
            Sse2(unsafe { _mm_div_ps(a.0, b.0) })
        }
        #[inline(always)]
        unsafe fn sqrt(a: Self) -> Self {
            Sse2(unsafe { _mm_sqrt_ps(a.0) })
        }
        #[inline(always)]
        unsafe fn relu(a: Self) -> Self {
            // maxps returns its second operand when either is NaN or both are zero.
            Sse2(unsafe { _mm_max_ps(_mm_setzero_ps(), a.0) })
        }
        #[inline(always)]
        unsafe fn keep_positive(x: Self, v: Self) -> Self {
            Sse2(unsafe { _mm_and_ps(_mm_cmpgt_ps(x.0, _mm_setzero_ps()), v.0) })
        }
    }

    /// Eight f32 lanes with AVX2 and FMA3.
    #[derive(Clone, Copy)]
    pub(crate) struct Avx2(__m256);

    /// `MASK[8 - n..16 - n]` has its first n lanes set.
    static MASK: [i32; 16] = [-1, -1, -1, -1, -1, -1, -1, -1, 0, 0, 0, 0, 0, 0, 0, 0];

    #[inline(always)]
    unsafe fn mask8(n: usize) -> __m256i {
        unsafe { _mm256_loadu_si256(MASK.as_ptr().add(8 - n) as *const __m256i) }
    }

    impl Simd for Avx2 {
        type E = f32;
        const LANES: usize = 8;
        #[inline(always)]
        unsafe fn zero() -> Self {
            Avx2(unsafe { _mm256_setzero_ps() })
        }
        #[inline(always)]
        unsafe fn splat(x: f32) -> Self {
            Avx2(unsafe { _mm256_set1_ps(x) })
        }
        #[inline(always)]
        unsafe fn load(p: *const f32) -> Self {
            Avx2(unsafe { _mm256_loadu_ps(p) })
        }
        #[inline(always)]
        unsafe fn store(self, p: *mut f32) {
            unsafe { _mm256_storeu_ps(p, self.0) }
        }
        #[inline(always)]
        unsafe fn load_part(p: *const f32, n: usize) -> Self {
            Avx2(unsafe { _mm256_maskload_ps(p, mask8(n)) })
        }
        #[inline(always)]
        unsafe fn store_part(self, p: *mut f32, n: usize) {
            unsafe { _mm256_maskstore_ps(p, mask8(n), self.0) }
        }
        #[inline(always)]
        unsafe fn fma(a: Self, b: Self, c: Self) -> Self {
            Avx2(unsafe { _mm256_fmadd_ps(a.0, b.0, c.0) })
        }
        #[inline(always)]
        unsafe fn mul(a: Self, b: Self) -> Self {
            Avx2(unsafe { _mm256_mul_ps(a.0, b.0) })
        }
        #[inline(always)]
        unsafe fn div(a: Self, b: Self) -> Self {
            Avx2(unsafe { _mm256_div_ps(a.0, b.0) })
        }
        #[inline(always)]
        unsafe fn sqrt(a: Self) -> Self {
            Avx2(unsafe { _mm256_sqrt_ps(a.0) })
        }
        #[inline(always)]
        unsafe fn relu(a: Self) -> Self {
            Avx2(unsafe { _mm256_max_ps(_mm256_setzero_ps(), a.0) })
        }
        #[inline(always)]
        unsafe fn keep_positive(x: Self, v: Self) -> Self {
            unsafe {
                let m = _mm256_cmp_ps::<_CMP_GT_OQ>(x.0, _mm256_setzero_ps());
                Avx2(_mm256_and_ps(m, v.0))
            }
        }
    }

    /// Sixteen f32 lanes with AVX-512F.
    #[derive(Clone, Copy)]
    pub(crate) struct Avx512(__m512);

    #[inline(always)]
    fn mask16(n: usize) -> __mmask16 {
        ((1u32 << n) - 1) as __mmask16
    }

    impl Simd for Avx512 {
        type E = f32;
        const LANES: usize = 16;
        #[inline(always)]
        unsafe fn zero() -> Self {
            Avx512(unsafe { _mm512_setzero_ps() })
        }
        #[inline(always)]
        unsafe fn splat(x: f32) -> Self {
            Avx512(unsafe { _mm512_set1_ps(x) })
        }
        #[inline(always)]
        unsafe fn load(p: *const f32) -> Self {
            Avx512(unsafe { _mm512_loadu_ps(p) })
        }
        #[inline(always)]
        unsafe fn store(self, p: *mut f32) {
            unsafe { _mm512_storeu_ps(p, self.0) }
        }
        #[inline(always)]
        unsafe fn load_part(p: *const f32, n: usize) -> Self {
            Avx512(unsafe { _mm512_maskz_loadu_ps(mask16(n), p) })
        }
        #[inline(always)]
        unsafe fn store_part(self, p: *mut f32, n: usize) {
            unsafe { _mm512_mask_storeu_ps(p, mask16(n), self.0) }
        }
        #[inline(always)]
        unsafe fn fma(a: Self, b: Self, c: Self) -> Self {
            Avx512(unsafe { _mm512_fmadd_ps(a.0, b.0, c.0) })
        }
        #[inline(always)]
        unsafe fn mul(a: Self, b: Self) -> Self {
            Avx512(unsafe { _mm512_mul_ps(a.0, b.0) })
        }
        #[inline(always)]
        unsafe fn div(a: Self, b: Self) -> Self {
            Avx512(unsafe { _mm512_div_ps(a.0, b.0) })
        }
        #[inline(always)]
        unsafe fn sqrt(a: Self) -> Self {
            Avx512(unsafe { _mm512_sqrt_ps(a.0) })
        }
        #[inline(always)]
        unsafe fn relu(a: Self) -> Self {
            Avx512(unsafe { _mm512_max_ps(_mm512_setzero_ps(), a.0) })
        }
        #[inline(always)]
        unsafe fn keep_positive(x: Self, v: Self) -> Self {
            unsafe {
                let m = _mm512_cmp_ps_mask::<_CMP_GT_OQ>(x.0, _mm512_setzero_ps());
                Avx512(_mm512_maskz_mov_ps(m, v.0))
            }
        }
    }
}

/// Where a GEMM's accumulators start.
#[derive(Clone, Copy)]
pub enum Init<'a, E> {
    Zero,
    /// `bias[o]` for every row.
    Bias(&'a [E]),
}

/// What happens to an accumulator before it is stored.
#[derive(Clone, Copy)]
pub enum Epilogue<'a, E> {
    None,
    Relu,
    /// `if mask[r][o] > 0 { acc } else { 0 }`, `mask` laid out like the output.
    KeepPositive(&'a [E]),
}

/// `C[r][o] = epilogue(init[o] + sum over j of A(r, j) B[j][o])`, the sum one fma chain in
/// ascending j. `A(r, j) = a[r * a_row + j * a_depth]` (any strides, so A can be read
/// transposed or broadcast), `B[j][o] = b[j * ldb + o]`, C row-major with `cols` columns.
#[derive(Clone, Copy)]
pub struct Gemm<'a, E> {
    pub rows: usize,
    pub cols: usize,
    pub depth: usize,
    pub a: &'a [E],
    pub a_row: usize,
    pub a_depth: usize,
    pub b: &'a [E],
    pub ldb: usize,
    pub init: Init<'a, E>,
    pub epilogue: Epilogue<'a, E>,
}

impl<E> Gemm<'_, E> {
    /// Panics unless every index the kernel touches is in bounds.
    pub fn check(&self, c_len: usize) {
        assert!(c_len >= self.rows * self.cols, "gemm: output too short");
        if self.rows == 0 || self.cols == 0 {
            return;
        }
        if self.depth > 0 {
            let last_a = (self.rows - 1) * self.a_row + (self.depth - 1) * self.a_depth;
            assert!(last_a < self.a.len(), "gemm: A too short");
            assert!(self.ldb >= self.cols, "gemm: ldb < cols");
            assert!(
                (self.depth - 1) * self.ldb + self.cols <= self.b.len(),
                "gemm: B too short"
            );
        }
        if let Init::Bias(b) = self.init {
            assert!(b.len() >= self.cols, "gemm: bias too short");
        }
        if let Epilogue::KeepPositive(m) = self.epilogue {
            assert!(m.len() >= self.rows * self.cols, "gemm: mask too short");
        }
    }
}

/// Vector `v` of NV at `p`: masked when it is the partial last one (PART).
#[inline(always)]
unsafe fn load_vec<V: Simd, const NV: usize, const PART: bool>(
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
unsafe fn depth_step<V: Simd, const R: usize, const NV: usize, const MASKED: bool>(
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
unsafe fn tile<V: Simd, const R: usize, const NV: usize, const PART: bool>(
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
unsafe fn row_block<V: Simd, const R: usize, const NVMAX: usize>(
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
unsafe fn gemm_body<V: Simd>(g: &Gemm<'_, V::E>, c: *mut V::E) {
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
unsafe fn axpy_rows_body<V: Simd>(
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
unsafe fn scale_rows_body<V: Simd>(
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
unsafe fn adam_body<V: Simd>(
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

/// Generates the entry points of one instruction set: each body is compiled inside a function
/// with the set's target features, so the intrinsics inline.
macro_rules! entry_points {
    ($modname:ident, $v:ty, $($feat:literal)?) => {
        pub(crate) mod $modname {
            #[allow(unused_imports)]
            use super::*;
            $(#[target_feature(enable = $feat)])?
            pub(crate) unsafe fn gemm(g: &Gemm<'_, <$v as Simd>::E>, c: *mut <$v as Simd>::E) {
                unsafe { gemm_body::<$v>(g, c) }
            }
            $(#[target_feature(enable = $feat)])?
            pub(crate) unsafe fn axpy_rows(
                g: *mut <$v as Simd>::E,
                x: *const <$v as Simd>::E,
                k: usize,
                selected: &[usize],
                grad: &[<$v as Simd>::E],
            ) {
                unsafe { axpy_rows_body::<$v>(g, x, k, selected, grad) }
            }
            $(#[target_feature(enable = $feat)])?
            pub(crate) unsafe fn scale_rows(
                p: *mut <$v as Simd>::E,
                w: *const <$v as Simd>::E,
                mask: *const <$v as Simd>::E,
                k: usize,
                selected: &[usize],
                grad: &[<$v as Simd>::E],
            ) {
                unsafe { scale_rows_body::<$v>(p, w, mask, k, selected, grad) }
            }
            $(#[target_feature(enable = $feat)])?
            pub(crate) unsafe fn adam(
                p: *mut <$v as Simd>::E,
                g: *const <$v as Simd>::E,
                m: *mut <$v as Simd>::E,
                v: *mut <$v as Simd>::E,
                n: usize,
                s: &AdamStep<<$v as Simd>::E>,
            ) {
                unsafe { adam_body::<$v>(p, g, m, v, n, s) }
            }
        }
    };
}

entry_points!(scalar32, Scalar<f32>,);
entry_points!(scalar64, Scalar<f64>,);
#[cfg(target_arch = "x86_64")]
entry_points!(sse2, Sse2,);
#[cfg(target_arch = "x86_64")]
entry_points!(avx2, Avx2, "avx2,fma");
#[cfg(target_arch = "x86_64")]
entry_points!(avx512, Avx512, "avx512f");

/// The kernels a float type runs on: f32 dispatches on [`super::isa::active`], f64 is scalar.
pub trait Kernels: Sized {
    fn gemm(g: &Gemm<'_, Self>, c: &mut [Self]);
    fn axpy_rows(g: &mut [Self], x: &[Self], k: usize, selected: &[usize], grad: &[Self]);
    fn scale_rows(
        p: &mut [Self],
        w: &[Self],
        mask: &[Self],
        k: usize,
        selected: &[usize],
        grad: &[Self],
    );
    fn adam(p: &mut [Self], g: &[Self], m: &mut [Self], v: &mut [Self], s: &AdamStep<Self>);
}

fn check_rows(out_len: usize, x_len: usize, k: usize, selected: &[usize], grad: &[impl Copy]) {
    assert_eq!(selected.len(), grad.len(), "one gradient per selected row");
    assert!(x_len >= selected.len() * k, "rows too short");
    for &o in selected {
        assert!((o + 1) * k <= out_len, "selected output out of range");
    }
}

fn check_adam<T>(p: &[T], g: &[T], m: &[T], v: &[T]) {
    assert!(
        g.len() == p.len() && m.len() == p.len() && v.len() == p.len(),
        "adam: lengths differ"
    );
}

/// Calls `$f` of the active instruction set's module (f32).
macro_rules! dispatch {
    ($f:ident($($arg:expr),*)) => {{
        use super::isa::Isa;
        match super::isa::active() {
            Isa::Scalar => unsafe { scalar32::$f($($arg),*) },
            #[cfg(target_arch = "x86_64")]
            Isa::Sse2 => unsafe { sse2::$f($($arg),*) },
            // SAFETY: `active` only returns an instruction set the CPU has.
            #[cfg(target_arch = "x86_64")]
            Isa::Avx2 => unsafe { avx2::$f($($arg),*) },
            #[cfg(target_arch = "x86_64")]
            Isa::Avx512 => unsafe { avx512::$f($($arg),*) },
            #[cfg(not(target_arch = "x86_64"))]
            _ => unreachable!("only the scalar path exists on this architecture"),
        }
    }};
}

impl Kernels for f32 {
    fn gemm(g: &Gemm<'_, f32>, c: &mut [f32]) {
        g.check(c.len());
        dispatch!(gemm(g, c.as_mut_ptr()))
    }
    fn axpy_rows(g: &mut [f32], x: &[f32], k: usize, selected: &[usize], grad: &[f32]) {
        check_rows(g.len(), x.len(), k, selected, grad);
        dispatch!(axpy_rows(g.as_mut_ptr(), x.as_ptr(), k, selected, grad))
    }
    fn scale_rows(
        p: &mut [f32],
        w: &[f32],
        mask: &[f32],
        k: usize,
        selected: &[usize],
        grad: &[f32],
    ) {
        check_rows(w.len(), p.len().min(mask.len()), k, selected, grad);
        dispatch!(scale_rows(
            p.as_mut_ptr(),
            w.as_ptr(),
            mask.as_ptr(),
            k,
            selected,
            grad
        ))
    }
    fn adam(p: &mut [f32], g: &[f32], m: &mut [f32], v: &mut [f32], s: &AdamStep<f32>) {
        check_adam(p, g, m, v);
        let n = p.len();
        dispatch!(adam(
            p.as_mut_ptr(),
            g.as_ptr(),
            m.as_mut_ptr(),
            v.as_mut_ptr(),
            n,
            s
        ))
    }
}

impl Kernels for f64 {
    fn gemm(g: &Gemm<'_, f64>, c: &mut [f64]) {
        g.check(c.len());
        unsafe { scalar64::gemm(g, c.as_mut_ptr()) }
    }
    fn axpy_rows(g: &mut [f64], x: &[f64], k: usize, selected: &[usize], grad: &[f64]) {
        check_rows(g.len(), x.len(), k, selected, grad);
        unsafe { scalar64::axpy_rows(g.as_mut_ptr(), x.as_ptr(), k, selected, grad) }
    }
    fn scale_rows(
        p: &mut [f64],
        w: &[f64],
        mask: &[f64],
        k: usize,
        selected: &[usize],
        grad: &[f64],
    ) {
        check_rows(w.len(), p.len().min(mask.len()), k, selected, grad);
        unsafe {
            scalar64::scale_rows(p.as_mut_ptr(), w.as_ptr(), mask.as_ptr(), k, selected, grad)
        }
    }
    fn adam(p: &mut [f64], g: &[f64], m: &mut [f64], v: &mut [f64], s: &AdamStep<f64>) {
        check_adam(p, g, m, v);
        let n = p.len();
        unsafe {
            scalar64::adam(
                p.as_mut_ptr(),
                g.as_ptr(),
                m.as_mut_ptr(),
                v.as_mut_ptr(),
                n,
                s,
            )
        }
    }
}

/// The SSE2 path's fma on four lanes, for the tests of the emulation.
#[cfg(all(test, target_arch = "x86_64"))]
pub(crate) fn sse2_fma(a: [f32; 4], b: [f32; 4], c: [f32; 4]) -> [f32; 4] {
    let mut out = [0.0f32; 4];
    unsafe {
        let v = Sse2::fma(
            Sse2::load(a.as_ptr()),
            Sse2::load(b.as_ptr()),
            Sse2::load(c.as_ptr()),
        );
        v.store(out.as_mut_ptr());
    }
    out
}
