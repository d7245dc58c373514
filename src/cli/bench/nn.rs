//! `uwhunt bench --nn`: the network's figures (a gradient step on every instruction set,
//! acting, DQN training under each mixer).

use super::*;

/// The network's figures: the gradient step on the active path and on every path, acting,
/// and DQN training.
pub(super) struct NnFigures {
    active: crate::learn::nn::isa::Isa,
    step_s: f64,
    macs: u64,
    per_path: Vec<(crate::learn::nn::isa::Isa, f64)>,
    act_s: f64,
    train_rate: f64,
    train_slots: u64,
    train_steps: u64,
    train_episodes: u32,
    warm_episodes: u32,
    memory_len: usize,
    /// The config's mixer, and the training speed (slots/s) under each mixer, none, VDN and
    /// QMIX, in this one run (the config's own among them).
    mixer: crate::config::Mixer,
    by_mixer: Vec<(crate::config::Mixer, f64)>,
}

pub(super) fn nn_figures(cfg: &crate::config::Config, repeat: u32) -> Result<NnFigures> {
    // One DQN gradient step (SPEC 10): 30 -> 64 -> 64 -> 15, batch 128, f32, MSE, Adam, on the
    // active instruction set (medians of `repeat` batches of steps), then on every path the
    // CPU has, to show what each costs (they compute the same bits).
    use crate::learn::nn::isa::{self, Isa};
    use crate::learn::nn::{Loss, StepFixture};
    let active = isa::active();
    let step_time = |n_steps: u32, repeat: u32| -> Result<f64> {
        let mut rng = crate::core::rng::Stream::new(0, crate::core::rng::RUN_SCOPE, "net-init");
        let mut fixture = StepFixture::new(&mut rng);
        fixture.step(Loss::Mse);
        let mut v = Vec::new();
        for _ in 0..repeat.max(1) {
            v.push(
                timed(|| {
                    for _ in 0..n_steps {
                        fixture.step(Loss::Mse);
                    }
                    Ok(())
                })? / f64::from(n_steps),
            );
        }
        Ok(median(v))
    };
    let step_s = step_time(200, repeat)?;
    let mut per_path = Vec::new();
    for p in Isa::available() {
        let n = match p {
            Isa::Scalar => 10,
            Isa::Sse2 => 40,
            _ => 200,
        };
        per_path.push((p, isa::with(p, || step_time(n, 3))??));
    }
    // Acting: one forward pass of a single observation (25-64-64-15).
    let act_s = {
        let mut rng = crate::core::rng::Stream::new(0, crate::core::rng::RUN_SCOPE, "net-init");
        let net = crate::learn::nn::Mlp::<f32>::new(&[25, 64, 64, 15], |f| {
            rng.uniform(-1.0, 1.0) as f32 / (f as f32).sqrt()
        });
        let x: Vec<f32> = (0..25).map(|i| i as f32 / 25.0).collect();
        let mut trace = crate::learn::nn::Trace::default();
        let n = 20_000u32;
        timed(|| {
            for _ in 0..n {
                net.forward_into(std::hint::black_box(&x), 1, &mut trace);
            }
            Ok(())
        })? / f64::from(n)
    };
    let (train_s, train_slots, train_steps, memory_len) =
        train_figures(cfg, WARM_EPISODES, TRAIN_EPISODES)?;
    let by_mixer = mixer_figures(cfg)?;
    Ok(NnFigures {
        active,
        step_s,
        macs: StepFixture::macs_per_step(),
        per_path,
        act_s,
        train_rate: train_slots as f64 / train_s,
        train_slots,
        train_steps,
        train_episodes: TRAIN_EPISODES,
        warm_episodes: WARM_EPISODES,
        memory_len,
        mixer: cfg.dqn.mixer,
        by_mixer,
    })
}

/// The training speed (slots/s) under each mixer, side by side in this run (the machine is
/// shared and noisy): a trainer per mixer, each warmed up alike, then timed in interleaved
/// rounds of `TRAIN_EPISODES / MIXER_ROUNDS` episodes (none, VDN, QMIX, none, ...), so a slow
/// spell of the machine falls on every mixer.
fn mixer_figures(cfg: &crate::config::Config) -> Result<Vec<(crate::config::Mixer, f64)>> {
    use crate::config::Mixer;
    let mixers = [Mixer::None, Mixer::Vdn, Mixer::Qmix];
    let mut trainers = Vec::new();
    for mixer in mixers {
        let mut c = cfg.clone();
        c.dqn.mixer = mixer;
        trainers.push((
            warmed_trainer(&c, WARM_EPISODES, TRAIN_EPISODES),
            0.0f64,
            0u64,
        ));
    }
    for _ in 0..MIXER_ROUNDS {
        for (t, seconds, slots) in trainers.iter_mut() {
            *seconds += timed(|| {
                for _ in 0..TRAIN_EPISODES / MIXER_ROUNDS {
                    let e = t
                        .train_episode(&mut NullSink, false)
                        .expect("NullSink never fails");
                    *slots += u64::from(e.slots);
                }
                Ok(())
            })?;
        }
    }
    Ok(mixers
        .into_iter()
        .zip(trainers)
        .map(|(m, (_, seconds, slots))| (m, slots as f64 / seconds))
        .collect())
}

/// Interleaved rounds of the mixers' training figure.
const MIXER_ROUNDS: u32 = 5;

/// Episodes of the training figure: timed ones after untimed ones that fill most of the
/// replay memory, as in the bulk of a long training.
const WARM_EPISODES: u32 = 40;
const TRAIN_EPISODES: u32 = 30;

/// A trainer of `cfg` for `warm_episodes + train_episodes` episodes, the first
/// `warm_episodes` of them trained (untimed).
fn warmed_trainer(
    cfg: &crate::config::Config,
    warm_episodes: u32,
    train_episodes: u32,
) -> crate::learn::train::Trainer {
    let mut c = cfg.clone();
    c.dqn.episodes = warm_episodes + train_episodes;
    let mut t = crate::learn::train::Trainer::new(&crate::learn::train::training_config(&c));
    for _ in 0..warm_episodes {
        t.train_episode(&mut NullSink, false)
            .expect("NullSink never fails");
    }
    t
}

/// DQN training (SPEC 10 defaults, the paper scenario) with one gradient step per slot:
/// (seconds, slots, gradient steps) of `train_episodes` episodes after `warm_episodes`
/// untimed ones, and the memory's length when the timing starts.
fn train_figures(
    cfg: &crate::config::Config,
    warm_episodes: u32,
    train_episodes: u32,
) -> Result<(f64, u64, u64, usize)> {
    let mut t = warmed_trainer(cfg, warm_episodes, train_episodes);
    let memory_len = t.state_view().learner.memory.len;
    let mut train_slots = 0u64;
    let mut train_steps = 0u64;
    let train_s = timed(|| {
        while !t.finished() {
            let e = t
                .train_episode(&mut NullSink, false)
                .expect("NullSink never fails");
            train_slots += u64::from(e.slots);
            train_steps += u64::from(e.gradient_steps);
        }
        Ok(())
    })?;
    Ok((train_s, train_slots, train_steps, memory_len))
}

impl NnFigures {
    fn forced() -> Option<String> {
        std::env::var(super::super::ISA_ENV).ok()
    }

    pub(super) fn json(&self) -> serde_json::Value {
        use crate::learn::nn::isa::Isa;
        serde_json::json!({
            "nn_isa": self.active.name(),
            "nn_isa_forced": Self::forced(),
            "nn_isa_available": Isa::available().iter().map(|p| p.name()).collect::<Vec<_>>(),
            "nn_gradient_step_s": self.step_s,
            "nn_gradient_steps_per_s": 1.0 / self.step_s,
            "nn_gradient_step_macs": self.macs,
            "nn_gradient_step_gmacs_per_s": self.macs as f64 / self.step_s / 1e9,
            "nn_gradient_step_s_by_isa": self
                .per_path
                .iter()
                .map(|(p, t)| (p.name().to_string(), serde_json::json!(t)))
                .collect::<serde_json::Map<_, _>>(),
            "nn_act_forward_s": self.act_s,
            "train_slots_per_s": self.train_rate,
            "train_gradient_steps": self.train_steps,
            "train_slots": self.train_slots,
            "train_warmup_episodes": self.warm_episodes,
            "train_memory_len_at_start": self.memory_len,
            "train_mixer": self.mixer.name(),
            "train_slots_per_s_by_mixer": self
                .by_mixer
                .iter()
                .map(|(m, r)| (m.name().to_string(), serde_json::json!(r)))
                .collect::<serde_json::Map<_, _>>(),
        })
    }

    pub(super) fn print(&self) -> Result<()> {
        use crate::learn::nn::isa::Isa;
        let forced = Self::forced()
            .map(|v| format!("{}={v}", super::super::ISA_ENV))
            .unwrap_or_else(|| "auto".into());
        let avail: Vec<&str> = Isa::available().iter().map(|p| p.name()).collect();
        outln!(
            "network kernels: {} ({forced}; this CPU runs {})",
            self.active,
            avail.join(", ")
        )?;
        outln!(
            "DQN gradient step (30-64-64-15, batch 128, f32): {:.3} ms ({:.0} steps/s, {:.2} Mmac, {:.1} Gmac/s)",
            self.step_s * 1e3,
            1.0 / self.step_s,
            self.macs as f64 / 1e6,
            self.macs as f64 / self.step_s / 1e9
        )?;
        let by: Vec<String> = self
            .per_path
            .iter()
            .map(|(p, t)| format!("{p} {:.3} ms", t * 1e3))
            .collect();
        outln!(
            "  the same step on every path (same bits): {}",
            by.join(", ")
        )?;
        outln!(
            "acting (one 25-64-64-15 forward pass): {:.2} us",
            self.act_s * 1e6
        )?;
        outln!(
            "DQN training (25-64-64-15, batch 128, one step per slot): {:>8.0} slots/s ({} slots, {} gradient steps, {} episodes after {} warm-up episodes, memory {} at the start)",
            self.train_rate,
            self.train_slots,
            self.train_steps,
            self.train_episodes,
            self.warm_episodes,
            self.memory_len
        )?;
        let plain = self.by_mixer[0].1;
        for &(mixer, rate) in &self.by_mixer[1..] {
            outln!(
                "  with dqn.mixer = {:<6} (same run): {rate:>8.0} slots/s, {:.2} times the plain DQN's {plain:.0}",
                format!("\"{}\"", mixer.name()),
                rate / plain
            )?;
        }
        Ok(())
    }
}
