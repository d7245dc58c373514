//! The acoustic channel (SPEC 5): sound speed, propagation delay, link budget and packet error,
//! the TDMA and ALOHA schedules, and the per-receiver bookkeeping that decides collisions and
//! half-duplex losses. Pure values; every transcendental from `libm`.

use crate::config::{AcousticsCfg, Fading, Mac, Modulation, SoundSpeedModel};
use crate::core::rng::Stream;

/// Standard atmosphere in pascals.
const ATM_PA: f64 = 101_325.0;

/// Absolute pressure in atm at `depth_m` (SPEC 5): P = 1 + rho g d / 101325.
pub fn pressure_atm(depth_m: f64, rho_kg_m3: f64, g_mps2: f64) -> f64 {
    1.0 + rho_kg_m3 * g_mps2 * depth_m / ATM_PA
}

/// The paper's Eq. 6: c = 1450 + 4.21 T - 0.037 T^2 + 1.14 (S - 35) + 0.175 P (P in atm).
pub fn sound_speed_paper(t_c: f64, s_ppt: f64, p_atm: f64) -> f64 {
    1450.0 + 4.21 * t_c - 0.037 * t_c * t_c + 1.14 * (s_ppt - 35.0) + 0.175 * p_atm
}

/// Mackenzie (1981), J. Acoust. Soc. Am. 70(3): the nine-term formula, depth in metres.
pub fn sound_speed_mackenzie1981(t_c: f64, s_ppt: f64, depth_m: f64) -> f64 {
    let (t, s, d) = (t_c, s_ppt - 35.0, depth_m);
    1448.96 + 4.591 * t - 5.304e-2 * t * t
        + 2.374e-4 * t * t * t
        + 1.340 * s
        + 1.630e-2 * d
        + 1.675e-7 * d * d
        - 1.025e-2 * t * s
        - 7.139e-13 * t * d * d * d
}

/// Sound speed of the configured model at `depth_m`.
pub fn sound_speed(cfg: &AcousticsCfg, depth_m: f64) -> f64 {
    match cfg.sound_speed_model {
        SoundSpeedModel::Paper => sound_speed_paper(
            cfg.temperature_c,
            cfg.salinity_ppt,
            pressure_atm(depth_m, cfg.water_density_kg_m3, cfg.gravity_mps2),
        ),
        SoundSpeedModel::Mackenzie1981 => {
            sound_speed_mackenzie1981(cfg.temperature_c, cfg.salinity_ppt, depth_m)
        }
    }
}

/// Propagation delay (s) from a sender at `p_s` to a receiver at `p_n` moving with `v_n`,
/// first order in the receiver's motion along the line of sight (SPEC 5):
/// tau = ||p_n - p_s|| / (c - v_n . u_sn).
pub fn propagation_delay_s(p_s: [f64; 2], p_n: [f64; 2], v_n: [f64; 2], c_mps: f64) -> f64 {
    let dx = p_n[0] - p_s[0];
    let dy = p_n[1] - p_s[1];
    let d = libm::sqrt(dx * dx + dy * dy);
    if d == 0.0 {
        return 0.0;
    }
    let closing = (v_n[0] * dx + v_n[1] * dy) / d;
    d / (c_mps - closing)
}

/// Thorp absorption in dB/km, f in kHz.
pub fn thorp_db_per_km(f_khz: f64) -> f64 {
    let f2 = f_khz * f_khz;
    0.11 * f2 / (1.0 + f2) + 44.0 * f2 / (4100.0 + f2) + 2.75e-4 * f2 + 0.003
}

/// Transmission loss in dB over `d_m` metres: k 10 log10(d) + (d / 1000) alpha(f).
/// Distances under 1 m count as 1 m (the source level's reference distance).
pub fn transmission_loss_db(d_m: f64, f_khz: f64, k: f64) -> f64 {
    let d = d_m.max(1.0);
    k * 10.0 * libm::log10(d) + d / 1000.0 * thorp_db_per_km(f_khz)
}

/// Ambient noise power spectral density in dB re uPa^2/Hz at f kHz (Coates; Stojanovic 2007):
/// turbulence, shipping (activity s in [0, 1]), wind (w m/s) and thermal noise, added as powers.
pub fn noise_psd_db(f_khz: f64, shipping: f64, wind_mps: f64) -> f64 {
    let lf = libm::log10(f_khz);
    let turb = 17.0 - 30.0 * lf;
    let ship = 40.0 + 20.0 * (shipping - 0.5) + 26.0 * lf - 60.0 * libm::log10(f_khz + 0.03);
    let wind = 50.0 + 7.5 * libm::sqrt(wind_mps) + 20.0 * lf - 40.0 * libm::log10(f_khz + 0.4);
    let thermal = -15.0 + 20.0 * lf;
    let p = |db: f64| libm::pow(10.0, db / 10.0);
    10.0 * libm::log10(p(turb) + p(ship) + p(wind) + p(thermal))
}

/// Noise level over the band: PSD at the centre frequency plus 10 log10(B in Hz).
pub fn noise_level_db(cfg: &AcousticsCfg) -> f64 {
    noise_psd_db(cfg.frequency_khz, cfg.shipping_activity, cfg.wind_speed_mps)
        + 10.0 * libm::log10(cfg.bandwidth_khz * 1000.0)
}

/// An SNR in dB from which `modulation`'s bit error rate in f64 is exactly 0 (issue 28's
/// shortcut in [`LinkBudget::per`]). BPSK: libm's `erfc(x)` is 0 for x >= 28, and
/// 10^(29/10) = 794 > 28^2 = 784. FSK: libm's `exp(x)` is 0 below -745.14, and
/// 0.5 * 10^(32/10) = 792 > 745.14. The margins (0.057 dB above 10 log10(784) = 28.943 dB,
/// 0.27 dB above 10 log10(1490.3) = 31.73 dB) are far above `pow`'s error of under one ulp.
pub fn zero_ber_snr_db(modulation: Modulation) -> f64 {
    match modulation {
        Modulation::Bpsk => 29.0,
        Modulation::Fsk => 32.0,
    }
}

/// BPSK bit error rate at a linear SNR: 0.5 erfc(sqrt(snr)).
pub fn bpsk_ber(snr_linear: f64) -> f64 {
    0.5 * libm::erfc(libm::sqrt(snr_linear.max(0.0)))
}

/// Non-coherent binary FSK bit error rate at a linear SNR: 0.5 exp(-snr / 2) (SPEC 5).
pub fn fsk_ber(snr_linear: f64) -> f64 {
    0.5 * libm::exp(-0.5 * snr_linear.max(0.0))
}

/// Bit error rate of `modulation` at a linear SNR.
pub fn ber(modulation: Modulation, snr_linear: f64) -> f64 {
    match modulation {
        Modulation::Bpsk => bpsk_ber(snr_linear),
        Modulation::Fsk => fsk_ber(snr_linear),
    }
}

/// A power gain |h|^2 of mean 1 for one reception (SPEC 5), from the `fading` stream: h is a
/// line-of-sight part sqrt(K / (K + 1)) plus a circular Gaussian part of power 1 / (K + 1),
/// whose two components are two normal draws (four uniforms: [`Stream::normal`] uses two
/// each). Rayleigh is K = 0. Every call makes the same number of draws.
pub fn fading_gain(fading: Fading, rician_k: f64, rng: &mut Stream) -> f64 {
    let k = match fading {
        Fading::None => return 1.0,
        Fading::Rayleigh => 0.0,
        Fading::Rician => rician_k,
    };
    let los = libm::sqrt(k / (k + 1.0));
    let sigma = libm::sqrt(0.5 / (k + 1.0));
    let re = los + sigma * rng.normal();
    let im = sigma * rng.normal();
    re * re + im * im
}

/// Packet error rate for `bits` bits: 1 - (1 - BER)^bits, computed as -expm1(bits log1p(-BER))
/// so that tiny BERs do not round away.
pub fn packet_error_rate(ber: f64, bits: u32) -> f64 {
    if ber >= 1.0 {
        return 1.0;
    }
    -libm::expm1(f64::from(bits) * libm::log1p(-ber))
}

/// The link budget of one configuration, precomputed.
#[derive(Debug, Clone, PartialEq)]
pub struct LinkBudget {
    pub source_level_db: f64,
    pub noise_level_db: f64,
    pub frequency_khz: f64,
    pub spreading_k: f64,
    pub bits: u32,
    pub modulation: Modulation,
}

impl LinkBudget {
    pub fn new(cfg: &AcousticsCfg) -> LinkBudget {
        LinkBudget {
            source_level_db: cfg.source_level_db,
            noise_level_db: noise_level_db(cfg),
            frequency_khz: cfg.frequency_khz,
            spreading_k: cfg.spreading_k,
            bits: cfg.packet_bits,
            modulation: cfg.modulation,
        }
    }

    /// SNR in dB at distance `d_m`: SL - TL - NL.
    pub fn snr_db(&self, d_m: f64) -> f64 {
        self.source_level_db
            - transmission_loss_db(d_m, self.frequency_khz, self.spreading_k)
            - self.noise_level_db
    }

    /// Packet error rate at an SNR in dB.
    ///
    /// Above [`zero_ber_snr_db`] the bit error rate is exactly 0 (and so the PER +0.0), so
    /// the PER is returned without its `pow` and `erfc`/`exp`: the same bits (tested), in
    /// the regime most receptions of a short-range team are in.
    pub fn per(&self, snr_db: f64) -> f64 {
        if snr_db >= zero_ber_snr_db(self.modulation) {
            return 0.0;
        }
        packet_error_rate(
            ber(self.modulation, libm::pow(10.0, snr_db / 10.0)),
            self.bits,
        )
    }
}

/// Seconds to nanoseconds, rounded to the nearest ns.
pub fn s_to_ns(s: f64) -> u64 {
    libm::round(s * 1e9) as u64
}

/// The MAC's timing, in integer nanoseconds.
#[derive(Debug, Clone, PartialEq)]
pub struct MacTiming {
    pub mac: Mac,
    pub tx_ns: u64,
    /// TDMA: length of one node's slot (tx + guard); ALOHA: the period.
    pub slot_ns: u64,
    /// TDMA frame: num_nodes * slot_ns.
    pub frame_ns: u64,
    pub guard_ns: u64,
}

impl MacTiming {
    /// Timing for `num_nodes` nodes. The TDMA guard defaults to R1 / c rounded up to 10 ms
    /// (SPEC 5): the longest propagation inside the sensing radius.
    /// A packet's airtime `tx_ns` is the modem's overhead plus the payload's bits at the
    /// bitrate.
    pub fn new(
        cfg: &AcousticsCfg,
        num_nodes: usize,
        sensing_radius_m: f64,
        c_mps: f64,
    ) -> MacTiming {
        let tx_ns = s_to_ns(cfg.overhead_s + f64::from(cfg.packet_bits) / cfg.bitrate_bps);
        let guard_ns = match cfg.tdma_guard_s {
            Some(g) => s_to_ns(g),
            None => {
                let ten_ms = 10_000_000u64;
                let raw = s_to_ns(sensing_radius_m / c_mps);
                raw.div_ceil(ten_ms) * ten_ms
            }
        };
        match cfg.mac {
            Mac::Tdma => {
                let slot_ns = tx_ns + guard_ns;
                MacTiming {
                    mac: cfg.mac,
                    tx_ns,
                    slot_ns,
                    frame_ns: slot_ns * num_nodes as u64,
                    guard_ns,
                }
            }
            Mac::Aloha => {
                let period = s_to_ns(cfg.aloha_period_s);
                MacTiming {
                    mac: cfg.mac,
                    tx_ns,
                    slot_ns: period,
                    frame_ns: period,
                    guard_ns,
                }
            }
        }
    }
}

/// One reception at one receiver: the interval its bits occupy there.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Interval {
    pub start_ns: u64,
    pub end_ns: u64,
    pub id: u64,
}

/// Open-interval overlap: touching intervals do not collide.
fn overlaps(a: &Interval, b: &Interval) -> bool {
    a.start_ns < b.end_ns && b.start_ns < a.end_ns
}

/// Per-node record of receptions and own transmissions, for collision and half-duplex checks.
#[derive(Debug, Clone, Default)]
pub struct NodeAir {
    receptions: Vec<Interval>,
    transmissions: Vec<Interval>,
}

/// Why a reception failed, checked in this order.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LossReason {
    Collision,
    HalfDuplex,
    Snr,
    Drop,
}

impl LossReason {
    pub fn as_str(self) -> &'static str {
        match self {
            LossReason::Collision => "collision",
            LossReason::HalfDuplex => "half_duplex",
            LossReason::Snr => "snr",
            LossReason::Drop => "drop",
        }
    }
}

impl NodeAir {
    /// Asks for the intervals ([`crate::core::prefetch`]).
    pub fn prefetch(&self) {
        crate::core::prefetch::slice(&self.receptions);
        crate::core::prefetch::slice(&self.transmissions);
    }

    pub fn add_reception(&mut self, iv: Interval) {
        self.receptions.push(iv);
    }

    pub fn add_transmission(&mut self, iv: Interval) {
        self.transmissions.push(iv);
    }

    /// Whether reception `iv` (already registered) overlaps another reception, or one of this
    /// node's own transmissions. Everything that can overlap `iv` has been registered by the
    /// time `iv` ends: an overlapping interval starts before `iv` ends, and its emission comes
    /// before its start.
    pub fn interference(&self, iv: &Interval) -> Option<LossReason> {
        if self
            .receptions
            .iter()
            .any(|o| o.id != iv.id && overlaps(o, iv))
        {
            return Some(LossReason::Collision);
        }
        if self.transmissions.iter().any(|o| overlaps(o, iv)) {
            return Some(LossReason::HalfDuplex);
        }
        None
    }

    /// Forgets intervals that end at or before `horizon_ns`: none can overlap a reception that
    /// is still to end (such a reception starts at or after now - tx).
    pub fn prune(&mut self, horizon_ns: u64) {
        self.receptions.retain(|o| o.end_ns > horizon_ns);
        self.transmissions.retain(|o| o.end_ns > horizon_ns);
    }
}

/// The paper's average delay delta (Eq. 7), read along the line of sight as in SPEC 5:
/// delta = 1/(2M) sum_i ( ||e_i|| / (c - v_T . u_{i->T}) + ||e_i|| / (c - v_i . u_{T->i}) ).
pub fn delta_paper_s(
    uuv_pos: &[[f64; 2]],
    uuv_vel: &[[f64; 2]],
    t_pos: [f64; 2],
    t_vel: [f64; 2],
    c: f64,
) -> f64 {
    let m = uuv_pos.len();
    let mut sum = 0.0;
    for i in 0..m {
        sum += propagation_delay_s(uuv_pos[i], t_pos, t_vel, c);
        sum += propagation_delay_s(t_pos, uuv_pos[i], uuv_vel[i], c);
    }
    sum / (2.0 * m as f64)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The shortcut in `LinkBudget::per` gives the full formula's bits at every SNR, on
    /// both sides of its bound, for both modulations.
    #[test]
    fn the_zero_ber_shortcut_changes_no_bit() {
        let mut rng = crate::core::rng::Stream::new(5, 0, "per-test");
        for modulation in [Modulation::Bpsk, Modulation::Fsk] {
            let cfg = crate::config::AcousticsCfg {
                modulation,
                ..Default::default()
            };
            let lb = LinkBudget::new(&cfg);
            let bound = zero_ber_snr_db(modulation);
            let mut snrs: Vec<f64> = (0..20_000).map(|_| rng.uniform(-40.0, 400.0)).collect();
            snrs.extend((0..20_000).map(|_| rng.uniform(bound - 4.0, bound + 1.0)));
            let mut b = bound;
            for _ in 0..1000 {
                b = b.next_down();
                snrs.push(b);
            }
            snrs.extend([bound, bound.next_up(), 1e6, f64::INFINITY]);
            let (mut zero_below, mut shortcut) = (false, 0);
            for snr_db in snrs {
                let full =
                    packet_error_rate(ber(modulation, libm::pow(10.0, snr_db / 10.0)), lb.bits);
                assert_eq!(
                    lb.per(snr_db).to_bits(),
                    full.to_bits(),
                    "{modulation:?} at {snr_db} dB"
                );
                zero_below |= snr_db < bound && full == 0.0;
                shortcut += usize::from(snr_db >= bound);
            }
            // The full formula reaches 0 below the bound too (the bound is safe, not exact),
            // and the shortcut ran.
            assert!(zero_below && shortcut > 1000, "{modulation:?}");
        }
    }

    #[test]
    fn paper_sound_speed_at_the_defaults() {
        let cfg = AcousticsCfg::default();
        let c = sound_speed(&cfg, 200.0);
        assert!((c - 1492.05).abs() < 0.005, "{c}");
        // By hand: P = 1 + 1025 * 9.80665 * 200 / 101325 = 20.84074...
        let p = pressure_atm(200.0, 1025.0, 9.80665);
        assert!((p - 20.840_743).abs() < 1e-5, "{p}");
    }

    #[test]
    fn mackenzie_check_value() {
        // Mackenzie (1981) gives 1550.744 m/s at T = 25 C, S = 35 ppt, D = 1000 m.
        let c = sound_speed_mackenzie1981(25.0, 35.0, 1000.0);
        assert!((c - 1550.744).abs() < 0.001, "{c}");
    }

    #[test]
    fn propagation_delay_by_hand() {
        // 100 m apart, receiver still: 100 / 1500 s.
        let d = propagation_delay_s([0.0, 0.0], [100.0, 0.0], [0.0, 0.0], 1500.0);
        assert!((d - 100.0 / 1500.0).abs() < 1e-15);
        // Receiver moving toward the sender at 2 m/s: the wave closes at c + 2.
        let d = propagation_delay_s([0.0, 0.0], [60.0, 80.0], [-1.2, -1.6], 1500.0);
        assert!((d - 100.0 / 1502.0).abs() < 1e-15, "{d}");
        // Moving away at 2 m/s: c - 2.
        let d = propagation_delay_s([0.0, 0.0], [60.0, 80.0], [1.2, 1.6], 1500.0);
        assert!((d - 100.0 / 1498.0).abs() < 1e-15, "{d}");
    }

    #[test]
    fn thorp_and_noise_values() {
        // Thorp at 25 kHz: 0.1098 + 5.8201 + 0.1719 + 0.003 = 6.1048 dB/km.
        assert!((thorp_db_per_km(25.0) - 6.1048).abs() < 1e-3);
        // Noise at 25 kHz, s = 0.5, w = 5: wind dominates, about 38.6 dB re uPa^2/Hz.
        let n = noise_psd_db(25.0, 0.5, 5.0);
        assert!((n - 38.56).abs() < 0.05, "{n}");
    }

    #[test]
    fn per_is_monotone_and_bounded() {
        let lb = LinkBudget::new(&AcousticsCfg::default());
        let mut last = 0.0;
        for d in [10.0, 100.0, 1000.0, 3000.0, 5000.0, 8000.0, 20000.0] {
            let per = lb.per(lb.snr_db(d));
            assert!((0.0..=1.0).contains(&per));
            assert!(per >= last, "{d}: {per} < {last}");
            last = per;
        }
        assert!(lb.per(lb.snr_db(80.0)) < 1e-12);
        assert!(lb.per(lb.snr_db(50_000.0)) > 0.99);
    }

    #[test]
    fn default_tdma_timing() {
        let cfg = AcousticsCfg::default();
        let t = MacTiming::new(&cfg, 4, 80.0, 1492.05);
        assert_eq!(t.tx_ns, 640_000_000);
        assert_eq!(t.guard_ns, 60_000_000);
        assert_eq!(t.slot_ns, 700_000_000);
        assert_eq!(t.frame_ns, 2_800_000_000);
    }

    #[test]
    fn interference_rules() {
        let mut air = NodeAir::default();
        let a = Interval {
            start_ns: 0,
            end_ns: 10,
            id: 1,
        };
        let b = Interval {
            start_ns: 10,
            end_ns: 20,
            id: 2,
        };
        let c = Interval {
            start_ns: 15,
            end_ns: 25,
            id: 3,
        };
        air.add_reception(a);
        air.add_reception(b);
        assert_eq!(air.interference(&a), None, "touching is not a collision");
        air.add_reception(c);
        assert_eq!(air.interference(&b), Some(LossReason::Collision));
        assert_eq!(air.interference(&c), Some(LossReason::Collision));
        let mut tx = NodeAir::default();
        tx.add_reception(a);
        tx.add_transmission(Interval {
            start_ns: 5,
            end_ns: 30,
            id: 9,
        });
        assert_eq!(tx.interference(&a), Some(LossReason::HalfDuplex));
        air.prune(20);
        assert_eq!(air.receptions.len(), 1);
    }

    /// 10^6 fading draws at mean SNR g against SPEC 5's closed forms: under Rayleigh fading the
    /// mean BPSK BER is 0.5 (1 - sqrt(g / (1 + g))) and the mean non-coherent FSK BER
    /// 1 / (2 + g); each within four standard errors of its Monte Carlo mean. Rician gains
    /// have mean 1 and, for a large K, hardly vary.
    #[test]
    fn fading_matches_the_closed_forms() {
        const N: usize = 1_000_000;
        for g_db in [0.0, 10.0] {
            let g: f64 = libm::pow(10.0, g_db / 10.0);
            let mut rng = Stream::new(3, 0, "fading");
            let (mut b, mut b2, mut f, mut f2) = (0.0, 0.0, 0.0, 0.0);
            for _ in 0..N {
                let h = fading_gain(Fading::Rayleigh, 0.0, &mut rng);
                let (x, y) = (bpsk_ber(g * h), fsk_ber(g * h));
                b += x;
                b2 += x * x;
                f += y;
                f2 += y * y;
            }
            let n = N as f64;
            let se = |s: f64, s2: f64| libm::sqrt((s2 / n - (s / n) * (s / n)) / n);
            let bpsk = 0.5 * (1.0 - libm::sqrt(g / (1.0 + g)));
            let fsk = 1.0 / (2.0 + g);
            assert!(
                (b / n - bpsk).abs() < 4.0 * se(b, b2),
                "bpsk {g_db} dB: {} vs {bpsk}",
                b / n
            );
            assert!(
                (f / n - fsk).abs() < 4.0 * se(f, f2),
                "fsk {g_db} dB: {} vs {fsk}",
                f / n
            );
        }
        // Without fading, non-coherent FSK at g = 10: 0.5 exp(-5).
        assert_eq!(fsk_ber(10.0), 0.5 * libm::exp(-5.0));
        let mut rng = Stream::new(3, 0, "fading");
        let (mut m, mut lo) = (0.0, f64::INFINITY);
        for _ in 0..100_000 {
            let h = fading_gain(Fading::Rician, 1000.0, &mut rng);
            m += h;
            lo = lo.min(h);
        }
        assert!((m / 1e5 - 1.0).abs() < 0.01, "{}", m / 1e5);
        assert!(lo > 0.7, "K = 1000 is nearly a fixed path: {lo}");
        // At the default K = 10: mean 1 and E[h^2] = (K^2 + 4K + 2) / (K + 1)^2 = 142 / 121
        // (Rician power's second moment); Rayleigh's is 2.
        for (k, fading, want) in [
            (10.0, Fading::Rician, 142.0 / 121.0),
            (0.0, Fading::Rayleigh, 2.0),
        ] {
            let (mut m1, mut m2) = (0.0, 0.0);
            for _ in 0..200_000 {
                let h = fading_gain(fading, k, &mut rng);
                m1 += h;
                m2 += h * h;
            }
            let (m1, m2) = (m1 / 2e5, m2 / 2e5);
            assert!((m1 - 1.0).abs() < 0.01, "K = {k}: mean {m1}");
            assert!(
                (m2 - want).abs() < 0.03 * want,
                "K = {k}: E[h^2] {m2}, want {want}"
            );
        }
        assert_eq!(fading_gain(Fading::None, 0.0, &mut rng), 1.0);
    }

    /// Under fading, the mean packet loss rises smoothly with range and falls with source level
    /// (the FSK modem's link at a lowered source level, 2000 draws per point).
    #[test]
    fn faded_loss_rises_with_range_and_falls_with_source_level() {
        let mean_per = |sl: f64, d: f64| {
            let mut cfg = AcousticsCfg {
                modulation: Modulation::Fsk,
                source_level_db: sl,
                ..AcousticsCfg::default()
            };
            cfg.fading = Fading::Rayleigh;
            let lb = LinkBudget::new(&cfg);
            let mut rng = Stream::new(1, 0, "fading");
            let n = 2000;
            let s: f64 = (0..n)
                .map(|_| {
                    let h = fading_gain(cfg.fading, 0.0, &mut rng);
                    lb.per(lb.snr_db(d) + 10.0 * libm::log10(h.max(1e-30)))
                })
                .sum();
            s / f64::from(n)
        };
        let ranges = [5.0, 10.0, 20.0, 40.0, 80.0];
        let at_120: Vec<f64> = ranges.iter().map(|&d| mean_per(120.0, d)).collect();
        for w in at_120.windows(2) {
            assert!(w[1] > w[0], "{at_120:?}");
            assert!(
                w[1] - w[0] < 0.4,
                "no cliff between neighbouring ranges: {at_120:?}"
            );
        }
        assert!(at_120[0] > 0.0 && at_120[4] < 1.0, "{at_120:?}");
        let at_130: Vec<f64> = ranges.iter().map(|&d| mean_per(130.0, d)).collect();
        assert!(
            at_130.iter().zip(&at_120).all(|(a, b)| a < b),
            "{at_130:?} {at_120:?}"
        );
        // Without fading the mean budget is a cliff: at 100 dB the link goes from nearly every
        // packet to nearly none inside the game's ranges.
        let cfg = AcousticsCfg {
            modulation: Modulation::Fsk,
            source_level_db: 100.0,
            ..AcousticsCfg::default()
        };
        let lb = LinkBudget::new(&cfg);
        assert!(lb.per(lb.snr_db(5.0)) < 0.01 && lb.per(lb.snr_db(80.0)) > 0.99);
    }
}
