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

mod body;

pub use body::*;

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
mod x86;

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
