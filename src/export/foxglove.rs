//! `uwhunt export --format foxglove`: a viewer file for Foxglove, which decodes json (not
//! msgpack) messages. The recording is streamed into an MCAP file of json messages:
//!
//! | channel | schema | what |
//! |---|---|---|
//! | `/tf` | `foxglove.FrameTransforms` | world to each vehicle's frame (`uuv{i}`, `target`), every slot |
//! | `/scene` | `foxglove.SceneUpdate` | the vehicles (spheres with labels) and the paths so far (segments of 32 slots), every slot; every episode's start deletes the last one's |
//! | `/scene/circles` | `foxglove.SceneUpdate` | the R1/R2 circles, once per episode, in the target's frame and locked to it (`frame_locked`), so they follow the target's `/tf` |
//! | `/scene/packets` | `foxglove.SceneUpdate` | each decode (green) or loss (red) as a line from sender to receiver, with a lifetime of one decision slot |
//! | `/log` | `foxglove.Log` | episode outcomes, packet losses, trained episodes |
//! | `/plots/step` | `uwhunt.StepPlot` | per slot: delta (Eq. 7), each UUV's belief age of the target, the running payoff terms, the reward |
//! | `/plots/packet` | `uwhunt.PacketPlot` | per decoded packet: sender, receiver, delay |
//! | `/plots/episode` | `uwhunt.EpisodePlot` | per episode: outcome, slots, reward, payoffs |
//! | `/plots/train` | `uwhunt.TrainPlot` | a training's curves per episode: reward, capture rate (last 100), loss, mean \|Q\|, epsilon, kappa |
//!
//! The `foxglove.*` schemas are Foxglove's published files, pinned in `schemas/foxglove/`
//! (foxglove-sdk `sdk/v0.26.0`); the `uwhunt.*` ones are ours, beside them. Log and publish
//! times are the simulated clock; the file is a function of the recording only (uwhunt's own
//! MCAP writer on a writer thread, [`super::fox_writer`], zstd chunks), written under a
//! temporary name and renamed when complete.
//! `tools/foxglove-layout.json` opens it with a 3D panel and plots.

use std::collections::BTreeMap;
use std::io::{BufWriter, Write};
use std::ops::Range;
use std::path::Path;

use serde_json::{Value, json};

use super::ExportError;
use super::fox_writer::{FoxWriter, SendError};
use crate::msg::{
    Channel, EpisodeEnd, EpisodeStart, Message, Outcome, Packet, PacketEvent, SimStep,
    TrainEpisode, VehicleMsg,
};
use crate::record::mcapw::McapWriter;
use crate::record::{AtomicFile, Recording};

const SCHEMAS: [(&str, &str); 7] = [
    (
        "foxglove.FrameTransforms",
        include_str!("../../schemas/foxglove/FrameTransforms.json"),
    ),
    (
        "foxglove.SceneUpdate",
        include_str!("../../schemas/foxglove/SceneUpdate.json"),
    ),
    (
        "foxglove.Log",
        include_str!("../../schemas/foxglove/Log.json"),
    ),
    (
        "uwhunt.StepPlot",
        include_str!("../../schemas/foxglove/uwhunt.StepPlot.json"),
    ),
    (
        "uwhunt.PacketPlot",
        include_str!("../../schemas/foxglove/uwhunt.PacketPlot.json"),
    ),
    (
        "uwhunt.EpisodePlot",
        include_str!("../../schemas/foxglove/uwhunt.EpisodePlot.json"),
    ),
    (
        "uwhunt.TrainPlot",
        include_str!("../../schemas/foxglove/uwhunt.TrainPlot.json"),
    ),
];

/// (topic, schema) of every channel, in registration order.
const CHANNELS: [(&str, &str); 9] = [
    ("/tf", "foxglove.FrameTransforms"),
    ("/scene", "foxglove.SceneUpdate"),
    ("/scene/packets", "foxglove.SceneUpdate"),
    ("/log", "foxglove.Log"),
    ("/plots/step", "uwhunt.StepPlot"),
    ("/plots/packet", "uwhunt.PacketPlot"),
    ("/plots/episode", "uwhunt.EpisodePlot"),
    ("/plots/train", "uwhunt.TrainPlot"),
    ("/scene/circles", "foxglove.SceneUpdate"),
];

/// What a Foxglove export wrote.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct FoxgloveExported {
    /// Messages written, per topic.
    pub messages: BTreeMap<String, u64>,
    pub episodes: u32,
    pub trained: u32,
}

use super::fox_scene::{
    Deletion, Entity, FrameTransforms, Json, SceneUpdate, Sphere, Text, Transform, entity, line,
    pose, quat_z, rgba, time, vec3,
};
use super::{TARGET_COLOR, flat_name as name, node_rgb as node_color};

/// A circle of radius `r` as 64 offsets from its centre (a loop closes it).
fn circle_offsets(r: f64) -> Vec<(f64, f64)> {
    (0..64)
        .map(|k| {
            let a = std::f64::consts::TAU * f64::from(k) / 64.0;
            (r * libm::cos(a), r * libm::sin(a))
        })
        .collect()
}

/// The exporter's state: the writer, its channels and what is on screen.
struct Fox<W: Write + Send + 'static> {
    w: FoxWriter<W>,
    /// Each channel's id (by its place in [`CHANNELS`]) and messages so far.
    ids: [u16; CHANNELS.len()],
    counts: [u64; CHANNELS.len()],
    m: usize,
    /// The sensing and attack circles' points as offsets from the target.
    r1: Vec<(f64, f64)>,
    r2: Vec<(f64, f64)>,
    slot_ns: u64,
    positions: Vec<(f64, f64)>,
    segments: super::segments::Segments<(f64, f64)>,
    captures: super::CaptureWindow,
    /// The output's name, for its write errors.
    out: std::path::PathBuf,
}

/// A write error of the MCAP writer: the OS's, named with the output's path.
fn mcap_error(out: &Path) -> impl Fn(std::io::Error) -> ExportError + use<> {
    let out = out.to_path_buf();
    move |error| {
        ExportError::Io(crate::record::IoError {
            what: "cannot write",
            path: out.clone(),
            error,
        })
    }
}

/// The chunks' zstd level and uncompressed size: those of recordings (`record::writer`), which
/// compress json about as well as zstd's default level at about twice its speed.
const ZSTD_LEVEL: i32 = 1;
const CHUNK_BYTES: usize = 1024 * 1024;

impl<W: Write + Send + 'static> Fox<W> {
    /// A scene or transform message, its json written by hand ([`Json`]).
    fn send_json<T: Json>(
        &mut self,
        topic: &'static str,
        t_ns: u64,
        v: &T,
    ) -> Result<(), ExportError> {
        self.send_with(topic, t_ns, |buf| {
            v.json(buf);
            Ok::<(), std::convert::Infallible>(())
        })
    }

    fn send<T: serde::Serialize>(
        &mut self,
        topic: &'static str,
        t_ns: u64,
        v: &T,
    ) -> Result<(), ExportError> {
        self.send_with(topic, t_ns, |buf| serde_json::to_writer(buf, v))
    }

    /// A message on `topic` whose bytes `encode` appends.
    fn send_with<E: std::fmt::Display>(
        &mut self,
        topic: &'static str,
        t_ns: u64,
        encode: impl FnOnce(&mut Vec<u8>) -> Result<(), E>,
    ) -> Result<(), ExportError> {
        let k = (CHANNELS.iter().position(|(t, _)| *t == topic))
            .expect("every topic sent is one of CHANNELS");
        let sequence = self.counts[k] as u32;
        self.counts[k] += 1;
        let sent = (self.w).message((self.ids[k], sequence, t_ns), encode);
        sent.map_err(|e| match e {
            SendError::Encode(e) => ExportError::Foxglove(e.to_string()),
            SendError::Write(e) => mcap_error(&self.out)(e),
        })
    }

    fn log(&mut self, t_ns: u64, level: u8, message: String) -> Result<(), ExportError> {
        let v = json!({
            "timestamp": time(t_ns), "level": level, "message": message,
            "name": "uwhunt", "file": "", "line": 0,
        });
        self.send("/log", t_ns, &v)
    }

    /// The vehicles at `t_ns`: transforms, spheres, the circles and the paths so far; at an
    /// episode's start, the last episode's scene deleted first.
    fn vehicles(&mut self, t_ns: u64, vs: &[VehicleMsg], start: bool) -> Result<(), ExportError> {
        let m = self.m;
        let topic = if start { "/episode/start" } else { "/sim/step" };
        super::check_vehicles(topic, vs, m + 1)?;
        let transforms = (vs.iter().enumerate())
            .map(|(i, v)| Transform {
                child_frame_id: name(i, m),
                parent_frame_id: "world",
                rotation: quat_z(v.psi_rad),
                timestamp: time(t_ns),
                translation: vec3(v.x_m, v.y_m, 0.0),
            })
            .collect();
        self.send_json("/tf", t_ns, &FrameTransforms { transforms })?;
        let mut entities = Vec::new();
        for (i, v) in vs.iter().enumerate() {
            self.positions[i] = (v.x_m, v.y_m);
            let mut e = entity(t_ns, format!("vehicle/{}", name(i, m)), 0);
            let color = rgba(node_color(i, m));
            e.spheres.push(Sphere {
                color,
                pose: pose(v.x_m, v.y_m),
                size: vec3(2.0, 2.0, 2.0),
            });
            e.texts.push(Text {
                billboard: true,
                color,
                font_size: 12.0,
                pose: pose(v.x_m, v.y_m + 3.0),
                scale_invariant: true,
                text: name(i, m),
            });
            entities.push(e);
            entities.push(self.path(t_ns, i, (v.x_m, v.y_m)));
        }
        let deletions = if start {
            vec![Deletion {
                id: "",
                timestamp: time(t_ns),
                kind: 1,
            }]
        } else {
            Vec::new()
        };
        let update = SceneUpdate {
            deletions,
            entities,
        };
        self.send_json("/scene", t_ns, &update)?;
        if start {
            self.circles(t_ns)?;
        }
        Ok(())
    }

    /// The R1 and R2 circles at an episode's start: their points are offsets in the target's
    /// frame and the entities are locked to it, so Foxglove moves them with the target's `/tf`
    /// and they are sent once an episode, not every slot (they were half the numbers of a
    /// slot's scene). The target's heading turns the frame, and with it the 64 points along
    /// their circle, which leaves the drawn circle where it was. A topic of their own keeps them
    /// on screen after a seek: the 3D panel shows each topic's latest message.
    fn circles(&mut self, t_ns: u64) -> Result<(), ExportError> {
        let mut entities = Vec::new();
        for (id, offsets, color) in [
            ("r1", &self.r1, [120, 120, 120]),
            ("r2", &self.r2, TARGET_COLOR),
        ] {
            let mut e = entity(t_ns, format!("circle/{id}"), 0);
            e.frame_id = super::TARGET_NAME;
            e.frame_locked = true;
            // A closed polygon (LINE_LOOP): before, type 2 (LINE_LIST) drew 32 dashes.
            e.lines.push(line(1, offsets, color, 0.3));
            entities.push(e);
        }
        let update = SceneUpdate {
            deletions: Vec::new(),
            entities,
        };
        self.send_json("/scene/circles", t_ns, &update)
    }

    /// Node `i`'s current path segment with the point `p` added.
    fn path(&mut self, t_ns: u64, i: usize, p: (f64, f64)) -> Entity {
        let (k, seg) = self.segments.push(i, p);
        let mut e = entity(t_ns, format!("path/{}/{k}", name(i, self.m)), 0);
        e.lines.push(line(0, seg, node_color(i, self.m), 0.4));
        e
    }

    fn episode_start(&mut self, t_ns: u64, s: &EpisodeStart) -> Result<(), ExportError> {
        self.segments.clear();
        self.vehicles(t_ns, &s.vehicles, true)
    }

    fn step(&mut self, t_ns: u64, s: &SimStep) -> Result<(), ExportError> {
        self.vehicles(t_ns, &s.vehicles, false)?;
        let m = self.m;
        let mut ages: Vec<Value> = vec![Value::Null; m];
        for b in &s.beliefs {
            if b.subject as usize == m && (b.observer as usize) < m {
                ages[b.observer as usize] = json!(b.age_ns as f64 / 1e9);
            }
        }
        let v = json!({
            "episode": s.episode, "slot": s.slot, "delta_paper_s": s.delta_paper_s,
            "belief_age_s": ages, "running_uuv": s.running_uuv,
            "running_target": s.running_target, "running_system": s.running_system,
            "reward": s.reward,
        });
        self.send("/plots/step", t_ns, &v)
    }

    fn packet(&mut self, t_ns: u64, p: &Packet) -> Result<(), ExportError> {
        let Some(r) = p.receiver else { return Ok(()) };
        let (s, r) = (p.sender as usize, r as usize);
        if s >= self.positions.len() || r >= self.positions.len() {
            return Ok(());
        }
        let (m, decoded) = (self.m, p.event == PacketEvent::Decode);
        let color = if decoded {
            [46, 204, 113]
        } else {
            [231, 76, 60]
        };
        let id = format!("packet/{}/{}", name(s, m), name(r, m));
        let mut e = entity(t_ns, id, self.slot_ns);
        let pts = [self.positions[s], self.positions[r]];
        e.lines.push(line(0, &pts, color, 0.2));
        let update = SceneUpdate {
            deletions: Vec::new(),
            entities: vec![e],
        };
        self.send_json("/scene/packets", t_ns, &update)?;
        if decoded {
            let v = json!({"episode": p.episode, "packet_id": p.packet_id,
                "sender": name(s, m), "receiver": name(r, m), "delay_s": p.delay_s});
            self.send("/plots/packet", t_ns, &v)
        } else {
            let why = p.reason.as_deref().unwrap_or("?");
            let text = format!(
                "episode {}: packet {} from {} to {} lost: {why}",
                p.episode,
                p.packet_id,
                name(s, m),
                name(r, m)
            );
            self.log(t_ns, 3, text)
        }
    }

    fn episode_end(&mut self, t_ns: u64, e: &EpisodeEnd) -> Result<(), ExportError> {
        let level = if e.outcome == Outcome::Capture { 2 } else { 3 };
        let text = super::outcome_text(e);
        self.log(t_ns, level, text)?;
        let v = json!({"episode": e.episode, "outcome": e.outcome.as_str(), "slots": e.slots,
            "reward_total": e.reward_total, "payoff_uuv": e.payoff_uuv,
            "payoff_system": e.payoff_system});
        self.send("/plots/episode", t_ns, &v)
    }

    /// Trained episode `e`, the capture rate up to it `rate`.
    fn trained(&mut self, t_ns: u64, e: &TrainEpisode, rate: f64) -> Result<(), ExportError> {
        let v = json!({"episode": e.episode, "outcome": e.outcome.as_str(),
            "reward_total": e.reward_total, "capture_rate": rate, "mean_loss": e.mean_loss,
            "mean_abs_q": e.mean_abs_q, "epsilon": e.epsilon, "kappa_a": e.kappa_a,
            "kappa_b": e.kappa_b, "kappa_window_a": e.kappa_window_a,
            "kappa_window_b": e.kappa_window_b,
            "target_reward_total": e.target.as_ref().map(|t| t.reward_total)});
        self.send("/plots/train", t_ns, &v)?;
        let loss = e.mean_loss.map_or("-".into(), |l| format!("{l:.6}"));
        let text = format!(
            "trained episode {}: {}, reward {:.3}, loss {loss}, epsilon {:.3}",
            e.episode,
            e.outcome.as_str(),
            e.reward_total,
            e.epsilon
        );
        self.log(t_ns, 2, text)
    }
}

/// Exports the recording at `src` to the Foxglove file `out` (see the module's documentation);
/// `episodes` narrows it; `on_episode` is called after each episode.
pub fn export_foxglove(
    src: &Path,
    out: &Path,
    episodes: Option<Range<u32>>,
    mut on_episode: impl FnMut(u32),
) -> Result<FoxgloveExported, ExportError> {
    let io = super::io_err;
    let recording = super::open_recording(src)?;
    let cfg = crate::config::Config::from_recorded_toml(&recording.run_start.config_toml)
        .map_err(|e| ExportError::Config(e.to_string()))?;
    let mut atomic = AtomicFile::create(out).map_err(io("cannot create", out))?;
    let fe = mcap_error(out);
    // uwhunt's own MCAP writer (record::mcapw) on the writer thread: one zstd call per chunk,
    // the messages in the order sent, so the bytes depend on nothing but the recording.
    let library = format!("uwhunt {}", crate::msg::PROGRAM_VERSION);
    let out_file = BufWriter::new(atomic.take());
    let mut w = McapWriter::new(out_file, "", &library, ZSTD_LEVEL, CHUNK_BYTES).map_err(&fe)?;
    let mut schema_ids = BTreeMap::new();
    for (name, text) in SCHEMAS {
        let id = w.add_schema(name, "jsonschema", text.as_bytes());
        schema_ids.insert(name, id.map_err(&fe)?);
    }
    let mut ids = [0u16; CHANNELS.len()];
    for (k, (topic, schema)) in CHANNELS.iter().enumerate() {
        ids[k] =
            (w.add_channel(schema_ids[schema], topic, "json", &BTreeMap::new())).map_err(&fe)?;
    }
    let m = cfg.scenario.num_uuvs as usize;
    let mut fox = Fox {
        w: FoxWriter::start(w).map_err(&fe)?,
        ids,
        counts: [0; CHANNELS.len()],
        m,
        r1: circle_offsets(cfg.scenario.sensing_radius_m),
        r2: circle_offsets(cfg.scenario.attack_radius_m),
        slot_ns: (cfg.time.slot_s * 1e9) as u64,
        positions: vec![(0.0, 0.0); m + 1],
        segments: super::segments::Segments::new(m + 1),
        captures: super::CaptureWindow::default(),
        out: out.to_path_buf(),
    };
    let wanted = |e: u32| episodes.as_ref().is_none_or(|r| r.contains(&e));
    let (done, trained) = write_all(recording, &mut fox, wanted, &mut on_episode)?;
    let counts = (CHANNELS.iter().zip(fox.counts))
        .filter(|(_, n)| *n > 0)
        .map(|((topic, _), n)| (topic.to_string(), n))
        .collect();
    let f = fox.w.finish().map_err(fe)?;
    let f = f
        .into_inner()
        .map_err(|e| io("cannot write", out)(e.into_error()))?;
    atomic.commit_file(f).map_err(io("cannot finish", out))?;
    Ok(FoxgloveExported {
        messages: counts,
        episodes: done,
        trained,
    })
}

/// Writes the wanted episodes' messages; returns the episodes and trained episodes written.
fn write_all<R: std::io::Read + Send + 'static, W: Write + Send + 'static>(
    recording: Recording<R>,
    fox: &mut Fox<W>,
    wanted: impl Fn(u32) -> bool,
    on_episode: &mut impl FnMut(u32),
) -> Result<(u32, u32), ExportError> {
    let (mut done, mut trained, mut in_episode) = (0u32, 0u32, false);
    // Read and decoded ahead on a thread of their own ([`super::decoded`]), in order; no
    // sub-steps and no run end here.
    const DRAWS: [Channel; 5] = [
        Channel::EpisodeStart,
        Channel::SimStep,
        Channel::Packet,
        Channel::EpisodeEnd,
        Channel::TrainEpisode,
    ];
    for item in super::decoded::decoded(recording, &DRAWS)? {
        crate::record::stop::check()?;
        let item = item?;
        let t_ns = item.log_time_ns;
        if !super::decoded::drawn(item.channel, in_episode) {
            continue;
        }
        match item.message? {
            Message::EpisodeStart(s) => {
                in_episode = wanted(s.episode);
                if in_episode {
                    fox.episode_start(t_ns, &s)?;
                }
            }
            Message::SimStep(s) => fox.step(t_ns, &s)?,
            Message::Packet(p) => fox.packet(t_ns, &p)?,
            Message::EpisodeEnd(e) => {
                fox.episode_end(t_ns, &e)?;
                done += 1;
                on_episode(e.episode);
                in_episode = false;
            }
            Message::TrainEpisode(e) => {
                let rate = fox.captures.push(e.outcome == Outcome::Capture);
                if wanted(e.episode) {
                    fox.trained(t_ns, &e, rate)?;
                    trained += 1;
                }
            }
            _ => {}
        }
    }
    Ok((done, trained))
}
