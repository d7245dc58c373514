//! Range checks for every config value. Each check names the dotted key path and the allowed
//! range; the first violation is returned.

use super::{Config, ConfigError, DelayModel, Fading, Mac, VehicleCfg};

/// Nanoseconds per second.
const NS_PER_S: f64 = 1e9;

fn range_err(path: &str, value: impl ToString, allowed: &str) -> ConfigError {
    ConfigError::Range {
        path: path.to_string(),
        value: value.to_string(),
        allowed: allowed.to_string(),
    }
}

/// A float that must be finite and satisfy `ok`; `allowed` describes the range for the message.
fn check(path: &str, v: f64, ok: impl Fn(f64) -> bool, allowed: &str) -> Result<(), ConfigError> {
    if v.is_finite() && ok(v) {
        Ok(())
    } else {
        Err(range_err(path, v, allowed))
    }
}

fn positive(path: &str, v: f64) -> Result<(), ConfigError> {
    check(path, v, |x| x > 0.0, "finite and > 0")
}

fn non_negative(path: &str, v: f64) -> Result<(), ConfigError> {
    check(path, v, |x| x >= 0.0, "finite and >= 0")
}

fn finite(path: &str, v: f64) -> Result<(), ConfigError> {
    check(path, v, |_| true, "any finite number")
}

fn within(path: &str, v: f64, lo: f64, hi: f64) -> Result<(), ConfigError> {
    check(
        path,
        v,
        |x| (lo..=hi).contains(&x),
        &format!("{lo} to {hi}"),
    )
}

/// Seconds to whole nanoseconds, if the value is a positive whole number of nanoseconds.
pub(crate) fn seconds_to_ns(path: &str, s: f64) -> Result<u64, ConfigError> {
    positive(path, s)?;
    let ns = s * NS_PER_S;
    let rounded = libm::round(ns);
    if !(1.0..=1e15).contains(&rounded) || libm::fabs(ns - rounded) > 1e-3 {
        return Err(range_err(
            path,
            s,
            "a whole number of nanoseconds, 1 ns to 1e6 s",
        ));
    }
    Ok(rounded as u64)
}

fn vehicle(prefix: &str, v: &VehicleCfg) -> Result<(), ConfigError> {
    let p = |k: &str| format!("{prefix}.{k}");
    non_negative(&p("initial_speed_kn"), v.initial_speed_kn)?;
    positive(&p("max_speed_kn"), v.max_speed_kn)?;
    check(
        &p("initial_speed_kn"),
        v.initial_speed_kn,
        |x| x <= v.max_speed_kn,
        &format!("0 to max_speed_kn = {}", v.max_speed_kn),
    )?;
    positive(&p("max_accel_kn_per_s"), v.max_accel_kn_per_s)?;
    check(
        &p("turn_range_rad"),
        v.turn_range_rad,
        |x| x > 0.0 && x <= std::f64::consts::PI,
        "> 0 and <= pi",
    )?;
    positive(&p("mass_surge_kg"), v.mass_surge_kg)?;
    positive(&p("mass_sway_kg"), v.mass_sway_kg)?;
    positive(&p("inertia_yaw_kgm2"), v.inertia_yaw_kgm2)?;
    non_negative(
        &p("damping_surge_lin_ns_per_m"),
        v.damping_surge_lin_ns_per_m,
    )?;
    non_negative(
        &p("damping_surge_quad_ns2_per_m2"),
        v.damping_surge_quad_ns2_per_m2,
    )?;
    non_negative(&p("damping_sway_lin_ns_per_m"), v.damping_sway_lin_ns_per_m)?;
    non_negative(
        &p("damping_sway_quad_ns2_per_m2"),
        v.damping_sway_quad_ns2_per_m2,
    )?;
    non_negative(&p("damping_yaw_lin_nms"), v.damping_yaw_lin_nms)?;
    non_negative(&p("damping_yaw_quad_nms2"), v.damping_yaw_quad_nms2)?;
    positive(&p("max_surge_force_n"), v.max_surge_force_n)?;
    positive(&p("max_yaw_torque_nm"), v.max_yaw_torque_nm)?;
    positive(&p("speed_gain_per_s"), v.speed_gain_per_s)?;
    non_negative(&p("heading_kp_nm_per_rad"), v.heading_kp_nm_per_rad)?;
    non_negative(&p("heading_kd_nms_per_rad"), v.heading_kd_nms_per_rad)?;
    Ok(())
}

/// Checks every value of `c`; returns the first violation.
pub fn validate(c: &Config) -> Result<(), ConfigError> {
    // The sections in the order their errors are reported: the first failing key wins.
    run_scenario_time(c)?;
    environment(c)?;
    game_and_dqn(c)?;
    dqn_select_and_shield(c)?;
    reward_and_payoff(c)
}

/// `run`, `scenario`, `time` and both vehicles.
fn run_scenario_time(c: &Config) -> Result<(), ConfigError> {
    // run
    if c.run.episodes == 0 || c.run.episodes > 10_000_000 {
        return Err(range_err("run.episodes", c.run.episodes, "1 to 10000000"));
    }

    // scenario
    let s = &c.scenario;
    if !(2..=64).contains(&s.num_uuvs) {
        return Err(range_err("scenario.num_uuvs", s.num_uuvs, "2 to 64"));
    }
    finite("scenario.center_x_m", s.center_x_m)?;
    finite("scenario.center_y_m", s.center_y_m)?;
    within("scenario.depth_m", s.depth_m, 0.0, 11_000.0)?;
    positive("scenario.uuv_ring_radius_m", s.uuv_ring_radius_m)?;
    positive("scenario.target_distance_m", s.target_distance_m)?;
    positive("scenario.safe_radius_m", s.safe_radius_m)?;
    positive("scenario.sensing_radius_m", s.sensing_radius_m)?;
    positive("scenario.attack_radius_m", s.attack_radius_m)?;
    check(
        "scenario.attack_radius_m",
        s.attack_radius_m,
        |x| x < s.sensing_radius_m,
        &format!(
            "> 0 and < scenario.sensing_radius_m = {}",
            s.sensing_radius_m
        ),
    )?;
    if s.max_slots == 0 || s.max_slots > 100_000_000 {
        return Err(range_err(
            "scenario.max_slots",
            s.max_slots,
            "1 to 100000000",
        ));
    }

    // time
    let slot_ns = seconds_to_ns("time.slot_s", c.time.slot_s)?;
    let sub_ns = seconds_to_ns("time.substep_s", c.time.substep_s)?;
    if sub_ns > slot_ns || slot_ns % sub_ns != 0 {
        return Err(range_err(
            "time.substep_s",
            c.time.substep_s,
            &format!("a whole divisor of time.slot_s = {}", c.time.slot_s),
        ));
    }

    vehicle("uuv", &c.uuv)?;
    vehicle("target", &c.target)?;
    Ok(())
}

/// `acoustics` (SPEC 5 and the modem presets).
fn acoustics(a: &super::AcousticsCfg) -> Result<(), ConfigError> {
    within("acoustics.temperature_c", a.temperature_c, -2.0, 40.0)?;
    within("acoustics.salinity_ppt", a.salinity_ppt, 0.0, 45.0)?;
    within(
        "acoustics.water_density_kg_m3",
        a.water_density_kg_m3,
        900.0,
        1100.0,
    )?;
    positive("acoustics.gravity_mps2", a.gravity_mps2)?;
    if a.packet_bits == 0 {
        return Err(range_err("acoustics.packet_bits", a.packet_bits, ">= 1"));
    }
    positive("acoustics.bitrate_bps", a.bitrate_bps)?;
    within("acoustics.overhead_s", a.overhead_s, 0.0, 10.0)?;
    let tx_s = a.overhead_s + f64::from(a.packet_bits) / a.bitrate_bps;
    check(
        "acoustics.bitrate_bps",
        a.bitrate_bps,
        |_| tx_s <= 60.0,
        "large enough that one packet (with acoustics.overhead_s) takes at most 60 s",
    )?;
    if let Some(g) = a.tdma_guard_s {
        non_negative("acoustics.tdma_guard_s", g)?;
        check("acoustics.tdma_guard_s", g, |x| x <= 60.0, "0 to 60")?;
    }
    // A key is checked against the others where it is used: the ALOHA period only under
    // ALOHA (TDMA's slots follow from the airtime), the K-factor only under Rician fading.
    if a.mac == Mac::Aloha {
        check(
            "acoustics.aloha_period_s",
            a.aloha_period_s,
            |x| x > tx_s && x <= 3600.0,
            &format!("> the packet's airtime ({tx_s} s) and <= 3600, under mac = \"aloha\""),
        )?;
    } else {
        within("acoustics.aloha_period_s", a.aloha_period_s, 0.0, 3600.0)?;
    }
    if a.fading == Fading::Rician {
        within("acoustics.rician_k", a.rician_k, 0.0, 1e6)?;
    } else {
        finite("acoustics.rician_k", a.rician_k)?;
    }
    finite("acoustics.source_level_db", a.source_level_db)?;
    within("acoustics.frequency_khz", a.frequency_khz, 0.01, 1000.0)?;
    within("acoustics.bandwidth_khz", a.bandwidth_khz, 0.001, 1000.0)?;
    within("acoustics.spreading_k", a.spreading_k, 0.0, 3.0)?;
    within("acoustics.shipping_activity", a.shipping_activity, 0.0, 1.0)?;
    within("acoustics.wind_speed_mps", a.wind_speed_mps, 0.0, 100.0)?;
    within("acoustics.drop_probability", a.drop_probability, 0.0, 1.0)?;

    Ok(())
}

/// `disturbance`, `acoustics`, `delay` and the pursuit baseline.
fn environment(c: &Config) -> Result<(), ConfigError> {
    // disturbance
    let d = &c.disturbance;
    non_negative("disturbance.tau_max_n", d.tau_max_n)?;
    non_negative("disturbance.torque_ratio_m", d.torque_ratio_m)?;
    non_negative("disturbance.current_max_mps", d.current_max_mps)?;
    check(
        "disturbance.current_initial_mps",
        d.current_initial_mps,
        |x| (0.0..=d.current_max_mps).contains(&x),
        &format!("0 to disturbance.current_max_mps = {}", d.current_max_mps),
    )?;
    non_negative("disturbance.current_mu_per_s", d.current_mu_per_s)?;
    non_negative("disturbance.current_sigma_mps2", d.current_sigma_mps2)?;
    non_negative("disturbance.current_dir_mu_per_s", d.current_dir_mu_per_s)?;
    non_negative(
        "disturbance.current_dir_sigma_rad_per_s",
        d.current_dir_sigma_rad_per_s,
    )?;

    acoustics(&c.acoustics)?;

    // delay
    let s = &c.scenario;
    if c.delay.model == DelayModel::Fixed && c.delay.fixed_slots > s.max_slots {
        return Err(range_err(
            "delay.fixed_slots",
            c.delay.fixed_slots,
            &format!("0 to scenario.max_slots = {}", s.max_slots),
        ));
    }

    non_negative("policy.pursuit_separation_m", c.policy.pursuit_separation_m)?;
    Ok(())
}

/// `game` and `dqn`.
fn game_and_dqn(c: &Config) -> Result<(), ConfigError> {
    let g = &c.game;
    within("game.horizon_s", g.horizon_s, 1e-3, 1e6)?;
    positive("game.w_f", g.w_f)?;
    positive("game.w_t", g.w_t)?;
    within("game.rk4_step_s", g.rk4_step_s, 1e-6, 1e3)?;
    positive("game.blowup", g.blowup)?;
    check(
        "game.fallback_fraction",
        g.fallback_fraction,
        |x| x > 0.0 && x < 1.0,
        "> 0 and < 1",
    )?;
    within("game.cbf_separation_m", g.cbf_separation_m, 1e-3, 1e4)?;
    within("game.cbf_rate_per_s", g.cbf_rate_per_s, 1e-3, 1e3)?;

    let d = &c.dqn;
    if d.hidden.is_empty() || d.hidden.len() > 8 {
        return Err(range_err(
            "dqn.hidden",
            format!("{:?}", d.hidden),
            "1 to 8 layer widths",
        ));
    }
    for (i, &w) in d.hidden.iter().enumerate() {
        if !(1..=4096).contains(&w) {
            return Err(range_err(&format!("dqn.hidden[{i}]"), w, "1 to 4096"));
        }
    }
    within("dqn.learning_rate", d.learning_rate, 1e-9, 1.0)?;
    if !(1..=65_536).contains(&d.batch) {
        return Err(range_err("dqn.batch", d.batch, "1 to 65536"));
    }
    if d.memory < d.batch || d.memory > 10_000_000 {
        return Err(range_err(
            "dqn.memory",
            d.memory,
            &format!("dqn.batch = {} to 10000000", d.batch),
        ));
    }
    within("dqn.greedy_probability", d.greedy_probability, 0.0, 1.0)?;
    within("dqn.greedy_start", d.greedy_start, 0.0, 1.0)?;
    if d.greedy_ramp_episodes > 10_000_000 {
        return Err(range_err(
            "dqn.greedy_ramp_episodes",
            d.greedy_ramp_episodes,
            "0 to 10000000",
        ));
    }
    if !(1..=64).contains(&d.n_step) {
        return Err(range_err("dqn.n_step", d.n_step, "1 to 64"));
    }
    non_negative("dqn.grad_clip_norm", d.grad_clip_norm)?;
    // dqn.learning_starts above dqn.memory is capped at it (see DqnCfg), so a small memory
    // under the tuned preset's 1000 is not an error.
    if d.learning_starts > 100_000_000 {
        return Err(range_err(
            "dqn.learning_starts",
            d.learning_starts,
            "0 to 100000000",
        ));
    }
    if d.target_update_steps == 0 {
        return Err(range_err("dqn.target_update_steps", 0, ">= 1"));
    }
    within("dqn.target_tau", d.target_tau, 0.0, 1.0)?;
    within("dqn.mixing_embed", f64::from(d.mixing_embed), 1.0, 512.0)?;
    if d.steps_per_slot > 64 {
        return Err(range_err("dqn.steps_per_slot", d.steps_per_slot, "0 to 64"));
    }
    positive("dqn.age_scale_s", d.age_scale_s)?;
    non_negative("dqn.uuv_position_scale_m", d.uuv_position_scale_m)?;
    if d.episodes == 0 || d.episodes > 10_000_000 {
        return Err(range_err("dqn.episodes", d.episodes, "1 to 10000000"));
    }
    if d.kappa_window < 2 {
        return Err(range_err("dqn.kappa_window", d.kappa_window, ">= 2"));
    }
    Ok(())
}

/// Model selection (`dqn.select_every`, `dqn.select_episodes`) and the shield (`dqn.shield_m`,
/// `dqn.shield_horizon_s`).
fn dqn_select_and_shield(c: &Config) -> Result<(), ConfigError> {
    let d = &c.dqn;
    if d.select_every > 10_000_000 {
        return Err(range_err(
            "dqn.select_every",
            d.select_every,
            "0 to 10000000",
        ));
    }
    if d.select_episodes == 0 || d.select_episodes > 100_000 {
        return Err(range_err(
            "dqn.select_episodes",
            d.select_episodes,
            "1 to 100000",
        ));
    }
    within("dqn.shield_m", d.shield_m, 0.0, 1000.0)?;
    if d.fixed_hunters {
        use super::{HunterPolicyKind as H, TargetPolicyKind as T};
        let scripted = matches!(c.policy.hunters, H::Pursuit | H::Game | H::Random);
        if !scripted || c.policy.target != T::Dqn {
            return Err(range_err(
                "dqn.fixed_hunters",
                true,
                "false, or true with policy.target = \"dqn\" and scripted hunters \
                 (policy.hunters = pursuit, game or random)",
            ));
        }
    }
    check(
        "dqn.shield_horizon_s",
        d.shield_horizon_s,
        |x| x > 0.0 && x <= 60.0,
        "> 0 and <= 60",
    )?;
    Ok(())
}

/// `reward` and `payoff`.
fn reward_and_payoff(c: &Config) -> Result<(), ConfigError> {
    let r = &c.reward;
    finite("reward.w_c", r.w_c)?;
    finite("reward.w_d", r.w_d)?;
    within("reward.discount", r.discount, 0.0, 1.0)?;
    within("reward.potential_discount", r.potential_discount, 0.0, 1.0)?;
    positive("reward.guard_eps", r.guard_eps)?;
    finite("reward.collision_penalty", r.collision_penalty)?;
    if let Some(e) = r.escape_penalty {
        finite("reward.escape_penalty", e)?;
    }
    finite("reward.w_sep", r.w_sep)?;
    positive("reward.separation_m", r.separation_m)?;

    // payoff
    let p = &c.payoff;
    check(
        "payoff.a",
        p.a,
        |x| x != 0.0,
        "finite and != 0 (phi uses 1/a)",
    )?;
    check(
        "payoff.b",
        p.b,
        |x| x != 0.0,
        "finite and != 0 (phi uses 1/b)",
    )?;
    positive("payoff.c", p.c)?;
    non_negative("payoff.alpha_d", p.alpha_d)?;
    non_negative("payoff.beta_c", p.beta_c)?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use crate::config::{Config, ConfigError};

    fn refused(set: &str) -> ConfigError {
        Config::from_toml_with_overrides("", &[set.to_string()])
            .expect_err(&format!("{set} should be refused"))
    }

    #[test]
    fn bad_values_name_their_keys() {
        for (set, path) in [
            ("scenario.num_uuvs=0", "scenario.num_uuvs"),
            ("scenario.num_uuvs=1", "scenario.num_uuvs"),
            ("scenario.safe_radius_m=-1", "scenario.safe_radius_m"),
            ("scenario.attack_radius_m=80", "scenario.attack_radius_m"),
            ("scenario.attack_radius_m=nan", "scenario.attack_radius_m"),
            ("uuv.max_speed_kn=inf", "uuv.max_speed_kn"),
            ("acoustics.bitrate_bps=0", "acoustics.bitrate_bps"),
            ("time.substep_s=0.03", "time.substep_s"),
            ("time.substep_s=2", "time.substep_s"),
            (
                "acoustics.drop_probability=1.5",
                "acoustics.drop_probability",
            ),
            ("payoff.a=0", "payoff.a"),
            ("run.episodes=0", "run.episodes"),
            ("target.turn_range_rad=4", "target.turn_range_rad"),
            ("acoustics.overhead_s=-1", "acoustics.overhead_s"),
            ("game.cbf_separation_m=0", "game.cbf_separation_m"),
            ("game.cbf_rate_per_s=-0.5", "game.cbf_rate_per_s"),
            ("dqn.fixed_hunters=true", "dqn.fixed_hunters"),
        ] {
            let e = refused(set);
            assert_eq!(e.path(), Some(path), "{set}: {e}");
            assert!(e.to_string().contains("allowed"), "{e}");
        }
    }

    #[test]
    fn partial_vehicle_section_keeps_class_defaults() {
        let c = Config::from_toml("[target]\nmax_speed_kn = 1.0\n").unwrap();
        assert_eq!(c.target.max_speed_kn, 1.0);
        assert_eq!(c.target.max_accel_kn_per_s, 0.0016);
        assert_eq!(c.uuv.max_speed_kn, 5.0);
    }

    /// A key is checked where it is used: 80 bit/s under TDMA is accepted (its 4 s packets
    /// would not fit the paper's 2.8 s ALOHA period, which TDMA does not use) and refused
    /// under ALOHA with the period's path; the K-factor is checked under Rician fading only.
    #[test]
    fn a_key_is_checked_where_it_is_used() {
        let c = Config::from_toml_with_overrides("", &["acoustics.bitrate_bps=80".into()]);
        assert!(c.is_ok(), "{c:?}");
        let e = Config::from_toml_with_overrides(
            "",
            &[
                "acoustics.bitrate_bps=80".into(),
                "acoustics.mac=aloha".into(),
            ],
        )
        .unwrap_err();
        assert_eq!(e.path(), Some("acoustics.aloha_period_s"), "{e}");
        assert!(e.to_string().contains("4 s"), "{e}");
        let k = ["acoustics.rician_k=-1".to_string()];
        assert!(Config::from_toml_with_overrides("", &k).is_ok());
        let mut rician = k.to_vec();
        rician.push("acoustics.fading=rician".into());
        let e = Config::from_toml_with_overrides("", &rician).unwrap_err();
        assert_eq!(e.path(), Some("acoustics.rician_k"), "{e}");
    }
}
