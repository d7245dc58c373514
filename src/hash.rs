//! FNV-1a, 64 bit: a tiny, fully specified hash used for config digests, stream ids, content
//! hashes and digests. At the bottom of the crate: it depends on nothing.

pub fn fnv1a64(bytes: &[u8]) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for &b in bytes {
        h ^= u64::from(b);
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    h
}
