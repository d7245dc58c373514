//! Export of a recording to a Rerun `.rrd` file (feature `rerun`). An adapter: it streams the
//! recording (memory bounded by one chunk and one episode's paths) and logs what it reads.
//!
//! # What the `.rrd` holds
//! Timelines: `sim_time` (duration, the recording's log time), `slot` (sequence: the decision
//! slot counted over the whole run, so episodes do not overlap) and `episode` (sequence).
//! `log_time` and `log_tick` are off, and the recording id is `uwhunt-` plus the FNV-1a-64 of
//! the source file's bytes, so exporting the same file twice gives the same content.
//!
//! | entity | what |
//! |---|---|
//! | `map/uuv/{i}`, `map/target` | positions every slot (points) |
//! | `map/paths/uuv/{i}`, `map/paths/target` | each episode's whole path (line strip), stamped at the episode's start so it shows while the episode plays |
//! | `map/target/r1`, `map/target/r2` | the sensing and attack circles around the target |
//! | `map/packets/{s}_to_{r}` | a packet as a line from sender to receiver at decode time: green decoded, red lost |
//! | `plots/delay/{s}_to_{r}` | propagation delay of every decoded packet (s) |
//! | `plots/belief_age/uuv{i}` | age of UUV i's belief of the target at each decision (s) |
//! | `plots/delta_paper` | the paper's average delay, Eq. 7 (s) |
//! | `plots/disturbance/{node}/{u,v,r}` | body-frame disturbance (N, N, N m) |
//! | `plots/command/{node}/{accel,dpsi}` | the slot's command |
//! | `plots/payoff/{uuv{i},target{i},system}` | running payoff terms L_i, L_T^i and P_E,k |
//! | `plots/reward` | the learner's reward of the slot (config `reward`) |
//! | `episode/outcome` | each episode's outcome (text log) |
//! | `episode/payoff/{uuv{i},system}`, `episode/reward`, `episode/slots` | per-episode totals P_i, P_E, reward and length |
//! | `run/config`, `run/summary` | the config (TOML) and the run summary (text documents) |
//! | `train/...` | a training recording's curves, episode by episode (see [`train`]) |
//!
//! A blueprint made here lays the map out beside the plots (a training recording's: beside its
//! curves, on the `episode` timeline).

pub mod paper;
pub mod train;

use std::io::{BufReader, Read};
use std::ops::Range;
use std::path::Path;
use std::time::Duration;

use rerun::blueprint::{
    Blueprint, BlueprintActivation, Grid, Horizontal, Spatial2DView, TextLogView, TimePanel,
    TimeSeriesView, Vertical,
};
use rerun::{Color, LineStrips2D, Points2D, RecordingStream, Scalars, TextDocument, TextLog};

use crate::msg::{
    Channel, EpisodeEnd, EpisodeStart, Packet, PacketEvent, RunEnd, SimStep, SubStep, VehicleMsg,
};
use crate::record::{AtomicFile, ReadError, Recording};

/// Why an export failed.
#[derive(Debug, thiserror::Error)]
pub enum ExportError {
    #[error(transparent)]
    Read(#[from] ReadError),
    #[error("message {index} on {topic} does not decode: {what}")]
    Decode {
        index: u64,
        topic: &'static str,
        what: String,
    },
    #[error("rerun: {0}")]
    Rerun(String),
    /// The file's summary says it holds nothing to draw (a filtered copy, say).
    #[error(
        "nothing to export: the file holds no /sim/step messages (the vehicles' states, slot by slot) and no /train/episode messages (a training's curves); uwhunt info lists what it holds"
    )]
    NothingToDraw,
    #[error(transparent)]
    Io(#[from] crate::record::IoError),
}

/// What an export wrote.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Exported {
    pub messages: u64,
    pub episodes: u32,
    pub slots: u64,
    /// Trained episodes whose curves were exported (a training recording's).
    pub trained: u32,
    pub recording_id: String,
}

const UUV_COLORS: [[u8; 3]; 6] = [
    [66, 135, 245],
    [46, 204, 113],
    [155, 89, 182],
    [241, 196, 15],
    [26, 188, 156],
    [230, 126, 34],
];
const TARGET_COLOR: [u8; 3] = [231, 76, 60];

fn node_name(node: usize, m: usize) -> String {
    if node < m {
        format!("uuv/{node}")
    } else {
        "target".to_string()
    }
}

fn flat_name(node: usize, m: usize) -> String {
    if node < m {
        format!("uuv{node}")
    } else {
        "target".to_string()
    }
}

fn color(node: usize, m: usize) -> Color {
    let [r, g, b] = if node < m {
        UUV_COLORS[node % UUV_COLORS.len()]
    } else {
        TARGET_COLOR
    };
    Color::from_rgb(r, g, b)
}

fn circle(cx: f64, cy: f64, r: f64) -> Vec<(f32, f32)> {
    (0..=64)
        .map(|k| {
            let a = std::f64::consts::TAU * f64::from(k) / 64.0;
            (
                (cx + r * libm::cos(a)) as f32,
                (cy + r * libm::sin(a)) as f32,
            )
        })
        .collect()
}

fn rr<T>(r: Result<T, impl std::fmt::Display>) -> Result<T, ExportError> {
    r.map_err(|e| ExportError::Rerun(e.to_string()))
}

/// The layout of a training recording: the map beside the curves, on the `episode` timeline.
pub fn training_blueprint() -> Blueprint {
    Blueprint::new(Horizontal::new([
        Spatial2DView::new("map").with_origin("/map").into(),
        Vertical::new([
            train::views().into(),
            TextLogView::new("outcomes").with_origin("/episode").into(),
        ])
        .with_row_shares([4.0, 1.0])
        .into(),
    ]))
    .with_time_panel(TimePanel::new().with_timeline("episode"))
}

/// The layout: the map beside a grid of plots.
pub fn blueprint() -> Blueprint {
    let plot = |name: &str, origin: &str| TimeSeriesView::new(name).with_origin(origin).into();
    Blueprint::new(Horizontal::new([
        Spatial2DView::new("map").with_origin("/map").into(),
        Vertical::new([
            Grid::new([
                plot("packet delay (s)", "/plots/delay"),
                plot("belief age of the target (s)", "/plots/belief_age"),
                plot("delta, Eq. 7 (s)", "/plots/delta_paper"),
                plot("running payoff terms", "/plots/payoff"),
                plot("reward", "/plots/reward"),
                plot("disturbance", "/plots/disturbance"),
                plot("commands", "/plots/command"),
                plot("per-episode payoffs", "/episode/payoff"),
                plot("episode reward", "/episode/reward"),
                plot("episode length (slots)", "/episode/slots"),
            ])
            .with_grid_columns(2)
            .into(),
            TextLogView::new("outcomes").with_origin("/episode").into(),
        ])
        .with_row_shares([4.0, 1.0])
        .into(),
    ]))
}

/// Streams the file once to hash it.
fn content_hash(src: &Path) -> Result<u64, ExportError> {
    let io = |source| {
        ExportError::Io(crate::record::IoError {
            what: "cannot read",
            path: src.to_path_buf(),
            source,
        })
    };
    let mut f = BufReader::new(std::fs::File::open(src).map_err(io)?);
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    let mut buf = vec![0u8; 1 << 16];
    loop {
        let n = f.read(&mut buf).map_err(io)?;
        if n == 0 {
            return Ok(h);
        }
        // The same FNV-1a as config digests, continued across reads.
        for &b in &buf[..n] {
            h ^= u64::from(b);
            h = h.wrapping_mul(0x0000_0100_0000_01b3);
        }
    }
}

struct State {
    rec: RecordingStream,
    m: usize,
    episode: u32,
    slot_base: u64,
    t0_ns: u64,
    positions: Vec<(f32, f32)>,
    paths: Vec<Vec<(f32, f32)>>,
    r1: f64,
    r2: f64,
    curves: Option<train::Curves>,
    trained: u32,
}

impl State {
    fn set_times(&self, log_time_ns: u64, slot: u64) {
        self.rec
            .set_time("sim_time", Duration::from_nanos(log_time_ns));
        self.rec.set_time_sequence("slot", slot as i64);
        self.rec
            .set_time_sequence("episode", i64::from(self.episode));
    }

    fn vehicles(&mut self, vs: &[VehicleMsg]) -> Result<(), ExportError> {
        for (node, v) in vs.iter().enumerate() {
            let p = (v.x_m as f32, v.y_m as f32);
            self.positions[node] = p;
            self.paths[node].push(p);
            let name = node_name(node, self.m);
            rr(self.rec.log(
                format!("map/{name}"),
                &Points2D::new([p])
                    .with_radii([1.0])
                    .with_colors([color(node, self.m)])
                    .with_labels([name.replace('/', " ")]),
            ))?;
        }
        let t = vs[self.m];
        rr(self.rec.log(
            "map/target/r1",
            &LineStrips2D::new([circle(t.x_m, t.y_m, self.r1)])
                .with_colors([Color::from_rgb(120, 120, 120)]),
        ))?;
        rr(self.rec.log(
            "map/target/r2",
            &LineStrips2D::new([circle(t.x_m, t.y_m, self.r2)])
                .with_colors([color(self.m, self.m)]),
        ))?;
        Ok(())
    }

    fn scalar(&self, path: String, v: f64) -> Result<(), ExportError> {
        rr(self.rec.log(path, &Scalars::new([v])))
    }

    fn step(&mut self, log_time_ns: u64, s: &SimStep) -> Result<(), ExportError> {
        self.set_times(log_time_ns, self.slot_base + u64::from(s.slot) + 1);
        self.vehicles(&s.vehicles)?;
        let m = self.m;
        for b in s
            .beliefs
            .iter()
            .filter(|b| b.subject as usize == m && (b.observer as usize) < m)
        {
            self.scalar(
                format!("plots/belief_age/uuv{}", b.observer),
                b.age_ns as f64 / 1e9,
            )?;
        }
        self.scalar("plots/delta_paper".into(), s.delta_paper_s)?;
        for (node, d) in s.disturbance.iter().enumerate() {
            let n = flat_name(node, m);
            for (k, v) in ["u", "v", "r"].iter().zip(d) {
                self.scalar(format!("plots/disturbance/{n}/{k}"), *v)?;
            }
        }
        for (node, c) in s.commands.iter().enumerate() {
            let n = flat_name(node, m);
            self.scalar(format!("plots/command/{n}/accel"), c.accel_mps2)?;
            self.scalar(format!("plots/command/{n}/dpsi"), c.dpsi_rad)?;
        }
        for (i, (u, t)) in s.running_uuv.iter().zip(&s.running_target).enumerate() {
            self.scalar(format!("plots/payoff/uuv{i}"), *u)?;
            self.scalar(format!("plots/payoff/target{i}"), *t)?;
        }
        self.scalar("plots/payoff/system".into(), s.running_system)?;
        self.scalar("plots/reward".into(), s.reward)
    }

    fn packet(&mut self, log_time_ns: u64, p: &Packet) -> Result<(), ExportError> {
        let Some(r) = p.receiver else { return Ok(()) };
        let (s, r) = (p.sender as usize, r as usize);
        if s >= self.positions.len() || r >= self.positions.len() {
            return Ok(());
        }
        self.rec
            .set_time("sim_time", Duration::from_nanos(log_time_ns));
        let link = format!("{}_to_{}", flat_name(s, self.m), flat_name(r, self.m));
        // Decoded packets are green lines; lost ones red and labelled with the reason. Every row
        // has the same components (an empty label for a decoded packet), so the entity's rows
        // always batch into the same chunks.
        let (color, label) = match p.event {
            PacketEvent::Decode => (Color::from_rgb(46, 204, 113), String::new()),
            _ => (
                Color::from_rgb(231, 76, 60),
                format!("lost: {}", p.reason.as_deref().unwrap_or("?")),
            ),
        };
        let line = LineStrips2D::new([vec![self.positions[s], self.positions[r]]])
            .with_colors([color])
            .with_labels([label]);
        rr(self.rec.log(format!("map/packets/{link}"), &line))?;
        if p.event == PacketEvent::Decode
            && let Some(d) = p.delay_s
        {
            self.scalar(format!("plots/delay/{link}"), d)?;
        }
        Ok(())
    }

    fn episode_end(&mut self, log_time_ns: u64, e: &EpisodeEnd) -> Result<(), ExportError> {
        self.set_times(log_time_ns, self.slot_base + u64::from(e.slots));
        let level = if e.outcome == crate::msg::Outcome::Capture {
            "INFO"
        } else {
            "WARN"
        };
        rr(self.rec.log(
            "episode/outcome",
            &TextLog::new(format!(
                "episode {}: {} after {} slots, P_E = {:.6}",
                e.episode,
                e.outcome.as_str(),
                e.slots,
                e.payoff_system
            ))
            .with_level(level),
        ))?;
        for (i, p) in e.payoff_uuv.iter().enumerate() {
            self.scalar(format!("episode/payoff/uuv{i}"), *p)?;
        }
        self.scalar("episode/payoff/system".into(), e.payoff_system)?;
        self.scalar("episode/reward".into(), e.reward_total)?;
        self.scalar("episode/slots".into(), f64::from(e.slots))?;
        // The whole path, stamped at the episode's start so it shows while the episode plays.
        self.set_times(self.t0_ns, self.slot_base);
        for (node, path) in self.paths.iter().enumerate() {
            rr(self.rec.log(
                format!("map/paths/{}", node_name(node, self.m)),
                &LineStrips2D::new([path.clone()]).with_colors([color(node, self.m)]),
            ))?;
        }
        self.slot_base += u64::from(e.slots);
        // A deterministic chunk boundary, and memory bounded by one episode.
        rr(self.rec.flush_blocking())
    }
}

fn decode<T: serde::de::DeserializeOwned>(
    index: u64,
    ch: Channel,
    data: &[u8],
) -> Result<T, ExportError> {
    rmp_serde::from_slice(data).map_err(|e| ExportError::Decode {
        index,
        topic: ch.spec().topic,
        what: e.to_string(),
    })
}

/// Exports the recording at `src` to `out` (written under a temporary name and renamed when
/// complete). `episodes` narrows the export; `on_episode` is called after each episode.
pub fn export(
    src: &Path,
    out: &Path,
    episodes: Option<Range<u32>>,
    mut on_episode: impl FnMut(u32),
) -> Result<Exported, ExportError> {
    let io = |what: &'static str, p: &Path| {
        let f = crate::record::IoError::at(what, p);
        move |source| ExportError::Io(f(source))
    };
    let file = std::fs::File::open(src).map_err(io("cannot open", src))?;
    let recording = Recording::open_file(file)?;
    if let Some(present) = recording.summary_channels()
        && !present.contains(&Channel::SimStep)
        && !present.contains(&Channel::TrainEpisode)
    {
        return Err(ExportError::NothingToDraw);
    }
    let recording_id = format!("uwhunt-{:016x}", content_hash(src)?);
    let cfg = crate::config::Config::from_recorded_toml(&recording.run_start.config_toml)
        .map_err(|e| ExportError::Rerun(format!("the recorded config is refused: {e}")))?;
    // Declared before the stream, so on every error path the stream (which holds the file)
    // is dropped first and `atomic` then removes a closed temporary file.
    let mut atomic = AtomicFile::create(out).map_err(io("cannot create", out))?;
    // Chunks are cut only where the export says so (at every episode's end, see `episode_end`),
    // never by a wall-clock tick or by the batcher's own timing, so the same input gives the
    // same chunks.
    let batcher = rerun::log::ChunkBatcherConfig::NEVER;
    let rec = rr(rerun::RecordingStreamBuilder::new("uwhunt")
        .recording_id(recording_id.clone())
        .batcher_config(batcher)
        .recording_name(format!(
            "seed {} ({})",
            recording.run_start.seed, recording.run_start.config_digest
        ))
        .save(atomic.release()))?;
    rec.set_log_time_enabled(false);
    rec.set_log_tick_enabled(false);
    let training = recording.run_start.training;
    let layout = if training {
        training_blueprint()
    } else {
        blueprint()
    };
    rr(layout.send(&rec, BlueprintActivation::default()))?;
    let target_learns = cfg.policy.target == crate::config::TargetPolicyKind::Dqn;
    let curves = training
        .then(|| train::Curves::new(&rec, target_learns))
        .transpose()?;
    rr(rec.log_static(
        "run/config",
        &TextDocument::new(recording.run_start.config_toml.clone())
            .with_media_type(rerun::MediaType::plain_text()),
    ))?;
    let n = cfg.num_nodes();
    let mut st = State {
        rec,
        m: cfg.scenario.num_uuvs as usize,
        episode: 0,
        slot_base: 0,
        t0_ns: 0,
        positions: vec![(0.0, 0.0); n],
        paths: vec![Vec::new(); n],
        r1: cfg.scenario.sensing_radius_m,
        r2: cfg.scenario.attack_radius_m,
        curves,
        trained: 0,
    };
    let wanted = |e: u32| episodes.as_ref().is_none_or(|r| r.contains(&e));
    let result = log_messages(recording, &mut st, wanted, &mut on_episode);
    let flushed = st.rec.flush_blocking();
    let (slots, trained) = (st.slot_base, st.trained);
    drop(st);
    // On an error the temporary file goes with `atomic`; the final name is never written.
    let (messages, exported_episodes) = result?;
    flushed.map_err(|e| ExportError::Rerun(e.to_string()))?;
    atomic.commit_path().map_err(io("cannot finish", out))?;
    Ok(Exported {
        messages,
        episodes: exported_episodes,
        slots,
        trained,
        recording_id,
    })
}

/// Logs the wanted episodes' messages (and the run's summary) into the stream; returns the
/// number of messages logged and of episodes exported.
fn log_messages<R: std::io::Read>(
    recording: Recording<R>,
    st: &mut State,
    wanted: impl Fn(u32) -> bool,
    on_episode: &mut impl FnMut(u32),
) -> Result<(u64, u32), ExportError> {
    let (mut messages, mut exported_episodes) = (0u64, 0u32);
    let mut in_episode = false;
    for (index, m) in recording.enumerate() {
        let m = m?;
        let index = index as u64;
        match m.channel {
            Channel::EpisodeStart => {
                let s: EpisodeStart = decode(index, m.channel, &m.data)?;
                in_episode = wanted(s.episode);
                if !in_episode {
                    continue;
                }
                st.episode = s.episode;
                st.t0_ns = s.t0_ns;
                st.paths.iter_mut().for_each(Vec::clear);
                st.set_times(m.log_time_ns, st.slot_base);
                st.vehicles(&s.vehicles)?;
            }
            Channel::SimStep if in_episode => {
                st.step(m.log_time_ns, &decode(index, m.channel, &m.data)?)?
            }
            Channel::SubStep if in_episode => {
                let s: SubStep = decode(index, m.channel, &m.data)?;
                for (node, v) in s.vehicles.iter().enumerate() {
                    st.positions[node] = (v.x_m as f32, v.y_m as f32);
                }
            }
            Channel::Packet if in_episode => {
                st.packet(m.log_time_ns, &decode(index, m.channel, &m.data)?)?
            }
            Channel::EpisodeEnd if in_episode => {
                let e: EpisodeEnd = decode(index, m.channel, &m.data)?;
                st.episode_end(m.log_time_ns, &e)?;
                exported_episodes += 1;
                on_episode(e.episode);
                in_episode = false;
            }
            Channel::TrainEpisode => {
                let e: crate::msg::TrainEpisode = decode(index, m.channel, &m.data)?;
                let Some(curves) = st.curves.as_mut().filter(|_| wanted(e.episode)) else {
                    continue;
                };
                curves.episode(&st.rec, m.log_time_ns, &e)?;
                st.trained += 1;
            }
            Channel::RunEnd => {
                let r: RunEnd = decode(index, m.channel, &m.data)?;
                rr(st.rec.log_static(
                    "run/summary",
                    &TextDocument::new(format!(
                        "{} episodes: capture {}, escape {}, collision {}, timeout {}; capture rate {:.3}; {} slots",
                        r.episodes, r.captures, r.escapes, r.collisions, r.timeouts, r.capture_rate, r.total_slots
                    )),
                ))?;
            }
            _ => continue,
        }
        messages += 1;
    }
    Ok((messages, exported_episodes))
}
