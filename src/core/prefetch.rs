//! Cache hints (issue 28): a vector of many worlds steps them one after another, and a world's
//! state (some 10 KB it reads each slot) has left the core's caches by its next turn. While one
//! world steps, the state of the worlds after it is asked for
//! ([`crate::experiment::env::Env::prefetch`]), so their loads meet it in cache.
//!
//! A prefetch is a hint to the CPU: it reads nothing the program sees, cannot fault, and
//! changes no value or order of any arithmetic, so every number is the same with or without
//! it (the vector's pinned digest holds). On other architectures than x86_64 it does nothing.

const LINE_BYTES: usize = 64;

/// The first byte of every cache line the `len` bytes at address `at` touch: from the line
/// holding the first byte to the one holding the last (a value that does not start on a line
/// boundary spans one line more than `len / 64`).
fn lines(at: usize, len: usize) -> impl Iterator<Item = usize> {
    let first = at - at % LINE_BYTES;
    let end = if len == 0 { first } else { at + len };
    (first..end).step_by(LINE_BYTES)
}

/// Asks for the `len` bytes at `ptr` (one hint per cache line).
#[inline]
fn bytes(ptr: *const u8, len: usize) {
    #[cfg(target_arch = "x86_64")]
    {
        use std::arch::x86_64::{_MM_HINT_T0, _mm_prefetch};
        for line in lines(ptr as usize, len) {
            // SAFETY: SSE is part of x86_64's baseline, and a prefetch never dereferences its
            // address (any value is sound: it cannot fault).
            unsafe { _mm_prefetch::<_MM_HINT_T0>(ptr.with_addr(line).cast()) };
        }
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = (ptr, len);
}

/// Asks for `v`'s own bytes (not what it points to).
#[inline]
pub fn value<T: ?Sized>(v: &T) {
    bytes((v as *const T).cast::<u8>(), size_of_val(v));
}

/// Asks for a slice's elements.
#[inline]
pub fn slice<T>(s: &[T]) {
    bytes(s.as_ptr().cast::<u8>(), size_of_val(s));
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_line_a_value_touches_is_asked_for_once() {
        let got = |at, len| lines(at, len).collect::<Vec<_>>();
        assert_eq!(got(128, 64), [128]);
        assert_eq!(got(128, 65), [128, 192]);
        // Misaligned: 64 bytes from 130 end in the next line.
        assert_eq!(got(130, 64), [128, 192]);
        assert_eq!(got(191, 1), [128]);
        assert_eq!(got(130, 0), Vec::<usize>::new());
        // The 6272-byte Env at a misaligned address spans 99 lines, not 98.
        assert_eq!(lines(1000, 6272).count(), 99);
        assert_eq!(lines(1024, 6272).count(), 98);
    }

    #[test]
    fn hints_on_any_memory_change_nothing() {
        let v: Vec<u64> = (0..1000).collect();
        slice(&v);
        slice::<u64>(&[]);
        value(&v);
        value(&v[..]);
        assert_eq!(v.iter().sum::<u64>(), 499_500);
    }
}
