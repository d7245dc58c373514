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
