//! The wire encoding of every message: msgpack with named maps, exactly the bytes rmp-serde's
//! `write_named` writes (a test compares the two on every channel), written straight from the
//! values: keys are constants made at compile time and no serde machinery runs per field. The
//! [`message!`](super) declarations derive [`Wire`] for every message struct; this module
//! holds the primitives and the impls for the values inside messages.

use super::{Dense, Mlp, Outcome, PacketEvent};
use crate::config::ObservationKind;

/// A value's msgpack encoding as rmp-serde (named structs) writes it.
pub trait Wire {
    /// Appends the encoding to `out`.
    fn wire(&self, out: &mut Vec<u8>);

    /// About how many bytes the encoding takes (a collection counts its first element for
    /// each of its elements), so a message is written after one reservation; O(fields).
    fn size_hint(&self) -> usize;

    /// The encoding alone.
    fn to_wire(&self) -> Vec<u8> {
        let mut out = Vec::new();
        self.wire(&mut out);
        out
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

/// A map key (every key is under 32 bytes) as msgpack: fixstr header and bytes, made at
/// compile time so writing it is one fixed-size copy.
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

#[inline]
pub fn map(out: &mut Vec<u8>, n: usize) {
    if n < 16 {
        out.push(0x80 | n as u8);
    } else if n <= u16::MAX as usize {
        out.push(0xde);
        out.extend_from_slice(&(n as u16).to_be_bytes());
    } else {
        out.push(0xdf);
        out.extend_from_slice(&(n as u32).to_be_bytes());
    }
}

#[inline]
pub fn array(out: &mut Vec<u8>, n: usize) {
    if n < 16 {
        out.push(0x90 | n as u8);
    } else if n <= u16::MAX as usize {
        out.push(0xdc);
        out.extend_from_slice(&(n as u16).to_be_bytes());
    } else {
        out.push(0xdd);
        out.extend_from_slice(&(n as u32).to_be_bytes());
    }
}

#[inline]
pub fn str(out: &mut Vec<u8>, s: &str) {
    let n = s.len();
    if n < 32 {
        // The common case (every key): header and bytes in one copy from a stack buffer.
        let mut b = [0u8; 32];
        b[0] = 0xa0 | n as u8;
        b[1..=n].copy_from_slice(s.as_bytes());
        out.extend_from_slice(&b[..=n]);
        return;
    }
    if n < 256 {
        out.push(0xd9);
        out.push(n as u8);
    } else if n <= u16::MAX as usize {
        out.push(0xda);
        out.extend_from_slice(&(n as u16).to_be_bytes());
    } else {
        out.push(0xdb);
        out.extend_from_slice(&(n as u32).to_be_bytes());
    }
    out.extend_from_slice(s.as_bytes());
}

#[inline]
pub fn uint(out: &mut Vec<u8>, v: u64) {
    if v < 128 {
        out.push(v as u8);
    } else if v < 256 {
        out.extend_from_slice(&[0xcc, v as u8]);
    } else if v < 65_536 {
        out.push(0xcd);
        out.extend_from_slice(&(v as u16).to_be_bytes());
    } else if v < 4_294_967_296 {
        out.push(0xce);
        out.extend_from_slice(&(v as u32).to_be_bytes());
    } else {
        out.push(0xcf);
        out.extend_from_slice(&v.to_be_bytes());
    }
}

impl Wire for f64 {
    fn size_hint(&self) -> usize {
        9
    }
    #[inline]
    fn wire(&self, out: &mut Vec<u8>) {
        let b = self.to_bits().to_be_bytes();
        out.extend_from_slice(&[0xcb, b[0], b[1], b[2], b[3], b[4], b[5], b[6], b[7]]);
    }
}

impl Wire for f32 {
    fn size_hint(&self) -> usize {
        5
    }
    #[inline]
    fn wire(&self, out: &mut Vec<u8>) {
        let b = self.to_bits().to_be_bytes();
        out.extend_from_slice(&[0xca, b[0], b[1], b[2], b[3]]);
    }
}

impl Wire for u64 {
    fn size_hint(&self) -> usize {
        9
    }
    #[inline]
    fn wire(&self, out: &mut Vec<u8>) {
        uint(out, *self);
    }
}

impl Wire for u32 {
    fn size_hint(&self) -> usize {
        5
    }
    #[inline]
    fn wire(&self, out: &mut Vec<u8>) {
        uint(out, u64::from(*self));
    }
}

impl Wire for usize {
    fn size_hint(&self) -> usize {
        9
    }
    #[inline]
    fn wire(&self, out: &mut Vec<u8>) {
        uint(out, *self as u64);
    }
}

impl Wire for bool {
    fn size_hint(&self) -> usize {
        1
    }
    #[inline]
    fn wire(&self, out: &mut Vec<u8>) {
        out.push(if *self { 0xc3 } else { 0xc2 });
    }
}

impl Wire for String {
    fn size_hint(&self) -> usize {
        self.len() + 5
    }
    #[inline]
    fn wire(&self, out: &mut Vec<u8>) {
        str(out, self);
    }
}

impl<T: Wire> Wire for Option<T> {
    fn size_hint(&self) -> usize {
        self.as_ref().map_or(1, Wire::size_hint)
    }
    #[inline]
    fn wire(&self, out: &mut Vec<u8>) {
        match self {
            Some(v) => v.wire(out),
            None => out.push(0xc0),
        }
    }
}

impl<T: Wire> Wire for [T] {
    fn size_hint(&self) -> usize {
        5 + self.len() * self.first().map_or(0, Wire::size_hint)
    }
    #[inline]
    fn wire(&self, out: &mut Vec<u8>) {
        array(out, self.len());
        for v in self {
            v.wire(out);
        }
    }
}

impl<T: Wire> Wire for Vec<T> {
    fn size_hint(&self) -> usize {
        self.as_slice().size_hint()
    }
    #[inline]
    fn wire(&self, out: &mut Vec<u8>) {
        self.as_slice().wire(out);
    }
}

impl<T: Wire, const N: usize> Wire for [T; N] {
    fn size_hint(&self) -> usize {
        self.as_slice().size_hint()
    }
    #[inline]
    fn wire(&self, out: &mut Vec<u8>) {
        self.as_slice().wire(out);
    }
}

/// Unit enums are their serde names (lowercase or snake case).
macro_rules! names {
    ($ty:ty { $($variant:ident => $name:literal),* $(,)? }) => {
        impl Wire for $ty {
            fn size_hint(&self) -> usize {
                12
            }
            #[inline]
            fn wire(&self, out: &mut Vec<u8>) {
                str(out, match self { $(<$ty>::$variant => $name,)* });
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
        $out.extend_from_slice(&K);
        $crate::msg::wire::Wire::wire($value, $out);
    }};
}
pub(crate) use field;

// The network's parameters are generic (f32 or f64), so their two structs are written here,
// field by field in declaration order, as the macro would.
impl<T: Wire> Wire for Dense<T> {
    fn size_hint(&self) -> usize {
        32 + self.w.size_hint() + self.b.size_hint()
    }
    fn wire(&self, out: &mut Vec<u8>) {
        map(out, 4);
        field!(out, "inputs", &self.inputs);
        field!(out, "outputs", &self.outputs);
        field!(out, "w", &self.w);
        field!(out, "b", &self.b);
    }
}

impl<T: Wire> Wire for Mlp<T> {
    fn size_hint(&self) -> usize {
        8 + self.layers.iter().map(Wire::size_hint).sum::<usize>()
    }
    fn wire(&self, out: &mut Vec<u8>) {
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
        // With elements of one size, the hint bounds the encoding from above.
        assert!(net.size_hint() >= net.to_wire().len());
        assert!(net.size_hint() <= 2 * net.to_wire().len());
    }
}
