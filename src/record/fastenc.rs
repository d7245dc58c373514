//! Hand-written msgpack encoders for the two high-volume messages (`/sim/step` and
//! `/acoustic/packet`). They write exactly the bytes rmp-serde's `write_named` writes (a test
//! checks this on every message of several runs), only faster: keys are written straight from
//! constants and no serde machinery runs per field. Any other message goes through rmp-serde.

use crate::core::disturbance::Current;
use crate::core::vehicle::Command;
use crate::msg::Channel;
use crate::msg::Message;
use crate::msg::{BeliefMsg, Packet, PacketEvent, SimStep, VehicleMsg};

/// A map key (every key is under 32 bytes) as msgpack: fixstr header and bytes, made at
/// compile time so writing it is one fixed-size copy.
const fn key_bytes<const N: usize>(s: &str) -> [u8; N] {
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

/// Writes the map key `$s`.
macro_rules! key {
    ($out:expr, $s:literal) => {{
        const K: [u8; $s.len() + 1] = key_bytes::<{ $s.len() + 1 }>($s);
        $out.extend_from_slice(&K);
    }};
}

#[inline]
fn map(out: &mut Vec<u8>, n: usize) {
    if n < 16 {
        out.push(0x80 | n as u8);
    } else {
        out.push(0xde);
        out.extend_from_slice(&(n as u16).to_be_bytes());
    }
}

#[inline]
fn array(out: &mut Vec<u8>, n: usize) {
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
fn str(out: &mut Vec<u8>, s: &str) {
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
fn f64(out: &mut Vec<u8>, v: f64) {
    let b = v.to_bits().to_be_bytes();
    out.extend_from_slice(&[0xcb, b[0], b[1], b[2], b[3], b[4], b[5], b[6], b[7]]);
}

#[inline]
fn uint(out: &mut Vec<u8>, v: u64) {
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

#[inline]
fn opt_f64(out: &mut Vec<u8>, v: Option<f64>) {
    match v {
        Some(v) => f64(out, v),
        None => nil(out),
    }
}

#[inline]
fn boolean(out: &mut Vec<u8>, v: bool) {
    out.push(if v { 0xc3 } else { 0xc2 });
}

#[inline]
fn nil(out: &mut Vec<u8>) {
    out.push(0xc0);
}

#[inline]
fn f64s(out: &mut Vec<u8>, v: &[f64]) {
    array(out, v.len());
    for &x in v {
        f64(out, x);
    }
}

#[inline]
fn vehicle(out: &mut Vec<u8>, v: &VehicleMsg) {
    map(out, 8);
    key!(out, "x_m");
    f64(out, v.x_m);
    key!(out, "y_m");
    f64(out, v.y_m);
    key!(out, "psi_rad");
    f64(out, v.psi_rad);
    key!(out, "u_mps");
    f64(out, v.u_mps);
    key!(out, "v_mps");
    f64(out, v.v_mps);
    key!(out, "r_radps");
    f64(out, v.r_radps);
    key!(out, "vx_mps");
    f64(out, v.vx_mps);
    key!(out, "vy_mps");
    f64(out, v.vy_mps);
}

#[inline]
fn command(out: &mut Vec<u8>, c: &Command) {
    map(out, 2);
    key!(out, "accel_mps2");
    f64(out, c.accel_mps2);
    key!(out, "dpsi_rad");
    f64(out, c.dpsi_rad);
}

#[inline]
fn current(out: &mut Vec<u8>, c: &Current) {
    map(out, 2);
    key!(out, "speed_mps");
    f64(out, c.speed_mps);
    key!(out, "direction_rad");
    f64(out, c.direction_rad);
}

#[inline]
fn belief(out: &mut Vec<u8>, b: &BeliefMsg) {
    map(out, 8);
    key!(out, "observer");
    uint(out, u64::from(b.observer));
    key!(out, "subject");
    uint(out, u64::from(b.subject));
    key!(out, "x_m");
    f64(out, b.x_m);
    key!(out, "y_m");
    f64(out, b.y_m);
    key!(out, "psi_rad");
    f64(out, b.psi_rad);
    key!(out, "vx_mps");
    f64(out, b.vx_mps);
    key!(out, "vy_mps");
    f64(out, b.vy_mps);
    key!(out, "age_ns");
    uint(out, b.age_ns);
}

/// Appends `m` as rmp-serde's `write_named` would.
pub fn sim_step(out: &mut Vec<u8>, m: &SimStep) {
    // One reservation for the whole message: about 160 bytes per vehicle, 120 per belief.
    out.reserve(512 + 200 * m.vehicles.len() + 120 * m.beliefs.len());
    map(out, 18);
    key!(out, "episode");
    uint(out, u64::from(m.episode));
    key!(out, "slot");
    uint(out, u64::from(m.slot));
    key!(out, "t_ns");
    uint(out, m.t_ns);
    key!(out, "vehicles");
    array(out, m.vehicles.len());
    for v in &m.vehicles {
        vehicle(out, v);
    }
    key!(out, "commands");
    array(out, m.commands.len());
    for c in &m.commands {
        command(out, c);
    }
    key!(out, "disturbance");
    array(out, m.disturbance.len());
    for d in &m.disturbance {
        f64s(out, d);
    }
    key!(out, "current");
    current(out, &m.current);
    key!(out, "beliefs");
    array(out, m.beliefs.len());
    for b in &m.beliefs {
        belief(out, b);
    }
    key!(out, "g_d");
    f64s(out, &m.g_d);
    key!(out, "g_c");
    f64s(out, &m.g_c);
    key!(out, "running_uuv");
    f64s(out, &m.running_uuv);
    key!(out, "running_target");
    f64s(out, &m.running_target);
    key!(out, "running_system");
    f64(out, m.running_system);
    key!(out, "delta_paper_s");
    f64(out, m.delta_paper_s);
    key!(out, "target_distance_m");
    f64s(out, &m.target_distance_m);
    key!(out, "collided");
    boolean(out, m.collided);
    key!(out, "reward");
    f64(out, m.reward);
    key!(out, "reward_guarded");
    boolean(out, m.reward_guarded);
}

/// `m` encoded alone.
pub fn sim_step_bytes(m: &SimStep) -> Vec<u8> {
    let mut out = Vec::new();
    sim_step(&mut out, m);
    out
}

/// Appends `m` as rmp-serde's `write_named` would.
pub fn packet(out: &mut Vec<u8>, m: &Packet) {
    out.reserve(256);
    map(out, 13);
    key!(out, "episode");
    uint(out, u64::from(m.episode));
    key!(out, "packet_id");
    uint(out, m.packet_id);
    key!(out, "event");
    str(
        out,
        match m.event {
            PacketEvent::Emit => "emit",
            PacketEvent::Decode => "decode",
            PacketEvent::Loss => "loss",
        },
    );
    key!(out, "sender");
    uint(out, u64::from(m.sender));
    key!(out, "receiver");
    match m.receiver {
        Some(r) => uint(out, u64::from(r)),
        None => nil(out),
    }
    key!(out, "t_emit_ns");
    uint(out, m.t_emit_ns);
    key!(out, "t_ns");
    uint(out, m.t_ns);
    key!(out, "t_decode_ns");
    match m.t_decode_ns {
        Some(t) => uint(out, t),
        None => nil(out),
    }
    key!(out, "distance_m");
    opt_f64(out, m.distance_m);
    key!(out, "delay_s");
    opt_f64(out, m.delay_s);
    key!(out, "snr_db");
    opt_f64(out, m.snr_db);
    key!(out, "per");
    opt_f64(out, m.per);
    key!(out, "reason");
    match &m.reason {
        Some(r) => str(out, r),
        None => nil(out),
    }
}

/// Encodes any record exactly as a recording holds it (the hand encoders for the two
/// high-volume channels, rmp-serde's named maps for the rest); returns its channel.
pub fn encode(out: &mut Vec<u8>, rec: &Message) -> Result<Channel, rmp_serde::encode::Error> {
    match rec {
        Message::SimStep(m) => sim_step(out, m),
        Message::Packet(m) => packet(out, m),
        other => other.write_named(out)?,
    }
    Ok(rec.channel())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn integers_and_strings_match_rmp() {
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
            let mut a = Vec::new();
            uint(&mut a, v);
            assert_eq!(a, rmp_serde::to_vec(&v).unwrap(), "{v}");
        }
        for n in [0usize, 31, 32, 255, 256, 70_000] {
            let s = "x".repeat(n);
            let mut a = Vec::new();
            str(&mut a, &s);
            assert_eq!(a, rmp_serde::to_vec(&s).unwrap(), "{n}");
        }
        for n in [0usize, 15, 16, 65_535, 65_536] {
            let v = vec![0.5f64; n];
            let mut a = Vec::new();
            f64s(&mut a, &v);
            assert_eq!(a, rmp_serde::to_vec(&v).unwrap(), "{n}");
        }
    }
}
