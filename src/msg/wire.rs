//! The wire encoding of every message: msgpack with named maps, exactly the bytes rmp-serde's
//! `write_named` writes (a test compares the two on every channel), written straight from the
//! values: keys are constants made at compile time and no serde machinery runs per field. The
//! [`message!`](super) declarations derive [`Wire`] for every message struct; this module
//! holds the primitives and the impls for the values inside messages.

use std::mem::MaybeUninit;

use super::{Dense, Mlp, Outcome, PacketEvent};
use crate::config::ObservationKind;

/// A value's msgpack encoding as rmp-serde (named structs) writes it.
pub trait Wire {
    /// Writes the encoding at `out`'s cursor.
    fn wire(&self, out: &mut Out<'_>);

    /// At least as many bytes as the encoding takes (every header at its widest), so a
    /// message is written after one reservation (each write still checked against it: a
    /// bound too small panics); O(elements), which the compiler folds to a multiplication
    /// for elements of one size.
    fn max_size(&self) -> usize;

    /// Writes `key` (a map key's bytes) and then the value: a fixed-size value overrides it
    /// to check for room once for both.
    #[inline(always)]
    fn wire_field<const N: usize>(&self, key: &[u8; N], out: &mut Out<'_>) {
        out.put(*key);
        self.wire(out);
    }

    /// The encoding alone.
    fn to_wire(&self) -> Vec<u8> {
        let mut out = Vec::new();
        append(self, &mut out);
        out
    }
}

/// Appends `v`'s encoding to `vec`: one reservation of [`Wire::max_size`], then every value
/// written at a cursor into the reserved bytes. The cursor lives in registers, where a
/// `Vec`'s length would be stored back and its pointer reloaded at every value (each push
/// may reallocate); writing is about three times faster.
#[inline]
pub fn append<T: Wire + ?Sized>(v: &T, vec: &mut Vec<u8>) {
    let max = v.max_size();
    vec.reserve(max);
    let len = vec.len();
    let mut out = Out {
        buf: &mut vec.spare_capacity_mut()[..max],
        at: 0,
    };
    v.wire(&mut out);
    let written = out.at;
    assert!(written <= max, "an encoding passed its bound");
    // SAFETY: `Out` writes only at its cursor, every byte it passes, so the first `written`
    // bytes of the spare capacity are initialised (a bound too small panics, at the slice
    // index, before anything is written past it).
    unsafe { vec.set_len(len + written) };
}

/// A cursor over reserved bytes (see [`append`]): writing past them panics.
pub struct Out<'a> {
    buf: &'a mut [MaybeUninit<u8>],
    at: usize,
}

impl Out<'_> {
    /// Writes `N` bytes.
    #[inline(always)]
    pub fn put<const N: usize>(&mut self, bytes: [u8; N]) {
        let dst = &mut self.buf[self.at..self.at + N];
        for (d, b) in dst.iter_mut().zip(bytes) {
            d.write(b);
        }
        self.at += N;
    }

    /// Writes `bytes`.
    #[inline]
    pub fn put_slice(&mut self, bytes: &[u8]) {
        let dst = &mut self.buf[self.at..self.at + bytes.len()];
        for (d, &b) in dst.iter_mut().zip(bytes) {
            d.write(b);
        }
        self.at += bytes.len();
    }

    /// The next `n` bytes, passed at once (one check for room): the caller must write every
    /// one of them, which is why this is private to the module (`append` counts them as
    /// written).
    #[inline(always)]
    fn take(&mut self, n: usize) -> &mut [MaybeUninit<u8>] {
        let at = self.at;
        let dst = &mut self.buf[at..at + n];
        self.at = at + n;
        dst
    }

    /// Writes one byte.
    #[inline(always)]
    pub fn byte(&mut self, b: u8) {
        self.put([b]);
    }
}

/// A value a field marked `omitted_when_empty` may hold: left out of its map (and defaulted
/// on reading) when none, false or 0. Only these types can be so marked.
pub trait Omittable {
    fn omitted(&self) -> bool;
}

impl<T> Omittable for Option<T> {
    fn omitted(&self) -> bool {
        self.is_none()
    }
}

impl Omittable for bool {
    fn omitted(&self) -> bool {
        !*self
    }
}

impl Omittable for f64 {
    fn omitted(&self) -> bool {
        *self == 0.0
    }
}

/// A map key or an enum's name (every one is under 32 bytes) as msgpack: fixstr header and
/// bytes, made at compile time so writing it is one fixed-size copy.
pub const fn key_bytes<const N: usize>(s: &str) -> [u8; N] {
    let b = s.as_bytes();
    assert!(b.len() + 1 == N && b.len() < 32, "a fixstr key");
    let mut out = [0u8; N];
    out[0] = 0xa0 | b.len() as u8;
    let mut i = 0;
    while i < b.len() {
        out[i + 1] = b[i];
        i += 1;
    }
    out
}

/// The widest header of a map, an array or a string: what [`Wire::max_size`] counts.
pub const MAX_HEADER: usize = 5;

#[inline]
pub fn map(out: &mut Out<'_>, n: usize) {
    if n < 16 {
        out.byte(0x80 | n as u8);
    } else if n <= u16::MAX as usize {
        let b = (n as u16).to_be_bytes();
        out.put([0xde, b[0], b[1]]);
    } else {
        let b = (n as u32).to_be_bytes();
        out.put([0xdf, b[0], b[1], b[2], b[3]]);
    }
}

#[inline]
pub fn array(out: &mut Out<'_>, n: usize) {
    if n < 16 {
        out.byte(0x90 | n as u8);
    } else if n <= u16::MAX as usize {
        let b = (n as u16).to_be_bytes();
        out.put([0xdc, b[0], b[1]]);
    } else {
        let b = (n as u32).to_be_bytes();
        out.put([0xdd, b[0], b[1], b[2], b[3]]);
    }
}

#[inline]
pub fn str(out: &mut Out<'_>, s: &str) {
    let n = s.len();
    if n < 32 {
        out.byte(0xa0 | n as u8);
    } else if n < 256 {
        out.put([0xd9, n as u8]);
    } else if n <= u16::MAX as usize {
        let b = (n as u16).to_be_bytes();
        out.put([0xda, b[0], b[1]]);
    } else {
        let b = (n as u32).to_be_bytes();
        out.put([0xdb, b[0], b[1], b[2], b[3]]);
    }
    out.put_slice(s.as_bytes());
}

#[inline(always)]
pub fn uint(out: &mut Out<'_>, v: u64) {
    if v < 128 {
        out.byte(v as u8);
    } else if v < 256 {
        out.put([0xcc, v as u8]);
    } else if v < 65_536 {
        let b = (v as u16).to_be_bytes();
        out.put([0xcd, b[0], b[1]]);
    } else if v < 4_294_967_296 {
        let b = (v as u32).to_be_bytes();
        out.put([0xce, b[0], b[1], b[2], b[3]]);
    } else {
        let b = v.to_be_bytes();
        out.put([0xcf, b[0], b[1], b[2], b[3], b[4], b[5], b[6], b[7]]);
    }
}

impl Wire for f64 {
    fn max_size(&self) -> usize {
        9
    }
    #[inline]
    fn wire(&self, out: &mut Out<'_>) {
        let b = self.to_bits().to_be_bytes();
        out.put([0xcb, b[0], b[1], b[2], b[3], b[4], b[5], b[6], b[7]]);
    }
    #[inline(always)]
    fn wire_field<const N: usize>(&self, key: &[u8; N], out: &mut Out<'_>) {
        let dst = out.take(N + 9);
        let (k, v) = dst.split_at_mut(N);
        for (d, &b) in k.iter_mut().zip(key) {
            d.write(b);
        }
        v[0].write(0xcb);
        for (d, b) in v[1..].iter_mut().zip(self.to_bits().to_be_bytes()) {
            d.write(b);
        }
    }
}

impl Wire for f32 {
    fn max_size(&self) -> usize {
        5
    }
    #[inline]
    fn wire(&self, out: &mut Out<'_>) {
        let b = self.to_bits().to_be_bytes();
        out.put([0xca, b[0], b[1], b[2], b[3]]);
    }
}

impl Wire for u64 {
    fn max_size(&self) -> usize {
        9
    }
    #[inline]
    fn wire(&self, out: &mut Out<'_>) {
        uint(out, *self);
    }
}

impl Wire for u32 {
    fn max_size(&self) -> usize {
        5
    }
    #[inline]
    fn wire(&self, out: &mut Out<'_>) {
        uint(out, u64::from(*self));
    }
}

impl Wire for usize {
    fn max_size(&self) -> usize {
        9
    }
    #[inline]
    fn wire(&self, out: &mut Out<'_>) {
        uint(out, *self as u64);
    }
}

impl Wire for bool {
    fn max_size(&self) -> usize {
        1
    }
    #[inline]
    fn wire(&self, out: &mut Out<'_>) {
        out.byte(if *self { 0xc3 } else { 0xc2 });
    }
}

impl Wire for String {
    fn max_size(&self) -> usize {
        MAX_HEADER + self.len()
    }
    #[inline]
    fn wire(&self, out: &mut Out<'_>) {
        str(out, self);
    }
}

impl<T: Wire> Wire for Option<T> {
    fn max_size(&self) -> usize {
        self.as_ref().map_or(1, Wire::max_size)
    }
    #[inline]
    fn wire(&self, out: &mut Out<'_>) {
        match self {
            Some(v) => v.wire(out),
            None => out.byte(0xc0),
        }
    }
    #[inline(always)]
    fn wire_field<const N: usize>(&self, key: &[u8; N], out: &mut Out<'_>) {
        match self {
            Some(v) => v.wire_field(key, out),
            None => {
                out.put(*key);
                out.byte(0xc0);
            }
        }
    }
}

impl<T: Wire> Wire for [T] {
    fn max_size(&self) -> usize {
        MAX_HEADER + self.iter().map(Wire::max_size).sum::<usize>()
    }
    #[inline(always)]
    fn wire(&self, out: &mut Out<'_>) {
        array(out, self.len());
        for v in self {
            v.wire(out);
        }
    }
}

impl<T: Wire> Wire for Vec<T> {
    fn max_size(&self) -> usize {
        self.as_slice().max_size()
    }
    #[inline]
    fn wire(&self, out: &mut Out<'_>) {
        self.as_slice().wire(out);
    }
}

impl<T: Wire, const N: usize> Wire for [T; N] {
    fn max_size(&self) -> usize {
        self.as_slice().max_size()
    }
    #[inline]
    fn wire(&self, out: &mut Out<'_>) {
        self.as_slice().wire(out);
    }
}

/// Unit enums are their serde names (lowercase or snake case).
macro_rules! names {
    ($ty:ty { $($variant:ident => $name:literal),* $(,)? }) => {
        impl Wire for $ty {
            fn max_size(&self) -> usize {
                match self { $(<$ty>::$variant => 1 + $name.len(),)* }
            }
            #[inline]
            fn wire(&self, out: &mut Out<'_>) {
                // Each name as a constant fixstr, one fixed-size copy.
                match self {
                    $(<$ty>::$variant => out.put(const { key_bytes::<{ $name.len() + 1 }>($name) }),)*
                }
            }
        }
    };
}

names!(PacketEvent { Emit => "emit", Decode => "decode", Loss => "loss" });
names!(Outcome {
    Capture => "capture",
    Escape => "escape",
    Collision => "collision",
    Timeout => "timeout",
});
names!(ObservationKind { DelayAware => "delay_aware", Baseline => "baseline" });

/// Writes one field of a named map: its key (a constant) and its value.
macro_rules! field {
    ($out:expr, $name:expr, $value:expr) => {{
        const K: [u8; $name.len() + 1] = $crate::msg::wire::key_bytes::<{ $name.len() + 1 }>($name);
        $crate::msg::wire::Wire::wire_field($value, &K, $out);
    }};
}
pub(crate) use field;

// The network's parameters are generic (f32 or f64), so their two structs are written here,
// field by field in declaration order, as the macro would.
impl<T: Wire> Wire for Dense<T> {
    fn max_size(&self) -> usize {
        MAX_HEADER + 19 + 2 * 9 + self.w.max_size() + self.b.max_size()
    }
    fn wire(&self, out: &mut Out<'_>) {
        map(out, 4);
        field!(out, "inputs", &self.inputs);
        field!(out, "outputs", &self.outputs);
        field!(out, "w", &self.w);
        field!(out, "b", &self.b);
    }
}

impl<T: Wire> Wire for Mlp<T> {
    fn max_size(&self) -> usize {
        MAX_HEADER + 7 + self.layers.max_size()
    }
    fn wire(&self, out: &mut Out<'_>) {
        map(out, 1);
        field!(out, "layers", &self.layers);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn primitives_match_rmp_serde() {
        for v in [
            0u64,
            1,
            127,
            128,
            255,
            256,
            65_535,
            65_536,
            4_294_967_295,
            4_294_967_296,
            u64::MAX,
        ] {
            assert_eq!(v.to_wire(), rmp_serde::to_vec(&v).unwrap(), "{v}");
        }
        for n in [0usize, 31, 32, 255, 256, 70_000] {
            let s = "x".repeat(n);
            assert_eq!(s.to_wire(), rmp_serde::to_vec(&s).unwrap(), "{n}");
        }
        for n in [0usize, 15, 16, 65_535, 65_536] {
            let v = vec![0.5f64; n];
            assert_eq!(v.to_wire(), rmp_serde::to_vec(&v).unwrap(), "{n}");
        }
        for x in [0.0f32, -1.5, f32::NAN, f32::INFINITY] {
            assert_eq!(x.to_wire(), rmp_serde::to_vec(&x).unwrap());
        }
        let nested = [Some([1.0f64, -0.0, 3.0]), None];
        assert_eq!(nested.to_wire(), rmp_serde::to_vec(&nested).unwrap());
        for k in [ObservationKind::DelayAware, ObservationKind::Baseline] {
            assert_eq!(k.to_wire(), rmp_serde::to_vec(&k).unwrap());
        }
        for o in [
            Outcome::Capture,
            Outcome::Escape,
            Outcome::Collision,
            Outcome::Timeout,
        ] {
            assert_eq!(o.to_wire(), rmp_serde::to_vec(&o).unwrap());
        }
        for e in [PacketEvent::Emit, PacketEvent::Decode, PacketEvent::Loss] {
            assert_eq!(e.to_wire(), rmp_serde::to_vec(&e).unwrap());
        }
        let layer = Dense {
            inputs: 2,
            outputs: 1,
            w: vec![0.25f32, -4.0],
            b: vec![1e-3f32],
        };
        let net = Mlp {
            layers: vec![layer.clone(), layer],
        };
        assert_eq!(net.to_wire(), rmp_serde::to_vec_named(&net).unwrap());
        // The bound holds (`append` would panic otherwise) and is near the size.
        assert!(net.max_size() >= net.to_wire().len());
    }

    #[test]
    fn append_keeps_what_the_buffer_held_and_the_bound_holds_for_every_primitive() {
        let mut buf = b"head".to_vec();
        append(&[u64::MAX, 0, 300], &mut buf);
        let mut want = b"head".to_vec();
        want.extend(rmp_serde::to_vec(&[u64::MAX, 0, 300]).unwrap());
        assert_eq!(buf, want);
        let long = "y".repeat(70_000);
        assert!(long.max_size() >= long.to_wire().len());
        assert!(Some(1.5f64).max_size() >= 9 && None::<f64>.max_size() >= 1);
    }

    /// A value whose bound is too small.
    struct Liar;
    impl Wire for Liar {
        fn wire(&self, out: &mut Out<'_>) {
            out.put([1, 2, 3]);
        }
        fn max_size(&self) -> usize {
            2
        }
    }

    #[test]
    #[should_panic(expected = "out of range")]
    fn a_bound_too_small_panics_before_writing_past_it() {
        append(&Liar, &mut Vec::new());
    }
}
