//! `uwhunt export --format foxglove`: a viewer file for Foxglove, which decodes json (not
//! msgpack) messages. The recording is streamed into an MCAP file of json messages:
//!
//! | channel | schema | what |
//! |---|---|---|
//! | `/tf` | `foxglove.FrameTransforms` | world to each vehicle's frame (`uuv{i}`, `target`), every slot |
//! | `/scene` | `foxglove.SceneUpdate` | the vehicles (spheres with labels), the R1/R2 circles around the target, the paths so far (segments of 32 slots); every episode's start deletes the last one's |
//! | `/scene/packets` | `foxglove.SceneUpdate` | each decode (green) or loss (red) as a line from sender to receiver, with a lifetime of one decision slot |
//! | `/log` | `foxglove.Log` | episode outcomes, packet losses, trained episodes |
//! | `/plots/step` | `uwhunt.StepPlot` | per slot: delta (Eq. 7), each UUV's belief age of the target, the running payoff terms, the reward |
//! | `/plots/packet` | `uwhunt.PacketPlot` | per decoded packet: sender, receiver, delay |
//! | `/plots/episode` | `uwhunt.EpisodePlot` | per episode: outcome, slots, reward, payoffs |
//! | `/plots/train` | `uwhunt.TrainPlot` | a training's curves per episode: reward, capture rate (last 100), loss, mean \|Q\|, epsilon, kappa |
//!
//! The `foxglove.*` schemas are Foxglove's published files, pinned in `schemas/foxglove/`
//! (foxglove-sdk `sdk/v0.26.0`); the `uwhunt.*` ones are ours, beside them. Log and publish
//! times are the simulated clock; the file is a function of the recording only (the mcap
//! crate's writer, zstd chunks), written under a temporary name and renamed when complete.
//! `tools/foxglove-layout.json` opens it with a 3D panel and plots.

use std::collections::BTreeMap;
use std::io::{BufWriter, Seek, Write};
use std::ops::Range;
use std::path::Path;

use serde_json::{Value, json};

use super::ExportError;
use crate::msg::{
    Channel, EpisodeEnd, EpisodeStart, Outcome, Packet, PacketEvent, SimStep, TrainEpisode,
    VehicleMsg,
};
use crate::record::{AtomicFile, RawMessage, Recording};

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
const CHANNELS: [(&str, &str); 8] = [
    ("/tf", "foxglove.FrameTransforms"),
    ("/scene", "foxglove.SceneUpdate"),
    ("/scene/packets", "foxglove.SceneUpdate"),
    ("/log", "foxglove.Log"),
    ("/plots/step", "uwhunt.StepPlot"),
    ("/plots/packet", "uwhunt.PacketPlot"),
    ("/plots/episode", "uwhunt.EpisodePlot"),
    ("/plots/train", "uwhunt.TrainPlot"),
];

/// What a Foxglove export wrote.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct FoxgloveExported {
    /// Messages written, per topic.
    pub messages: BTreeMap<String, u64>,
    pub episodes: u32,
    pub trained: u32,
}

fn time(t_ns: u64) -> Value {
    json!({"sec": t_ns / 1_000_000_000, "nsec": t_ns % 1_000_000_000})
}

fn vec3(x: f64, y: f64, z: f64) -> Value {
    json!({"x": x, "y": y, "z": z})
}

fn quat_z(psi_rad: f64) -> Value {
    json!({"x": 0.0, "y": 0.0, "z": libm::sin(psi_rad / 2.0), "w": libm::cos(psi_rad / 2.0)})
}

fn pose(x: f64, y: f64) -> Value {
    json!({"position": vec3(x, y, 0.0), "orientation": quat_z(0.0)})
}

fn rgba([r, g, b]: [u8; 3]) -> Value {
    let c = |v: u8| f64::from(v) / 255.0;
    json!({"r": c(r), "g": c(g), "b": c(b), "a": 1.0})
}

use super::{TARGET_COLOR, flat_name as name, node_rgb as node_color};

/// A scene entity with every field Foxglove's schema requires (empty primitive lists).
fn entity(t_ns: u64, id: String, lifetime_ns: u64) -> serde_json::Map<String, Value> {
    let mut e = serde_json::Map::new();
    e.insert("timestamp".into(), time(t_ns));
    e.insert("frame_id".into(), json!("world"));
    e.insert("id".into(), json!(id));
    e.insert("lifetime".into(), time(lifetime_ns));
    e.insert("frame_locked".into(), json!(false));
    for list in [
        "metadata",
        "arrows",
        "cubes",
        "spheres",
        "cylinders",
        "lines",
        "triangles",
        "texts",
        "models",
    ] {
        e.insert(list.into(), json!([]));
    }
    e
}

/// A line primitive through `points` (type 0 strip, 2 loop, 1 list).
fn line(kind: u8, points: &[(f64, f64)], color: [u8; 3], thickness: f64) -> Value {
    let pts: Vec<Value> = points.iter().map(|(x, y)| vec3(*x, *y, 0.0)).collect();
    json!({
        "type": kind, "pose": pose(0.0, 0.0), "thickness": thickness, "scale_invariant": false,
        "points": pts, "color": rgba(color), "colors": [], "indices": [],
    })
}

/// The exporter's state: the writer, its channels and what is on screen.
struct Fox<W: Write + Seek> {
    w: mcap::Writer<W>,
    ids: BTreeMap<&'static str, u16>,
    counts: BTreeMap<String, u64>,
    m: usize,
    r1: f64,
    r2: f64,
    slot_ns: u64,
    positions: Vec<(f64, f64)>,
    segments: super::segments::Segments<(f64, f64)>,
    captures: super::CaptureWindow,
    /// The output's name, for its write errors.
    out: std::path::PathBuf,
}

/// An error of the MCAP writer: a write error is the OS's, named with the output's path.
fn mcap_error(out: &Path) -> impl Fn(mcap::McapError) -> ExportError + use<> {
    let out = out.to_path_buf();
    move |e| match e {
        mcap::McapError::Io(error) => ExportError::Io(crate::record::IoError {
            what: "cannot write",
            path: out.clone(),
            error,
        }),
        e => ExportError::Foxglove(e.to_string()),
    }
}

impl<W: Write + Seek> Fox<W> {
    fn send(&mut self, topic: &'static str, t_ns: u64, v: &Value) -> Result<(), ExportError> {
        let data = serde_json::to_vec(v).map_err(|e| ExportError::Foxglove(e.to_string()))?;
        let count = self.counts.entry(topic.to_string()).or_default();
        let header = mcap::records::MessageHeader {
            channel_id: self.ids[topic],
            sequence: *count as u32,
            log_time: t_ns,
            publish_time: t_ns,
        };
        *count += 1;
        (self.w.write_to_known_channel(&header, &data)).map_err(|e| mcap_error(&self.out)(e))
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
        let transforms: Vec<Value> = (vs.iter().enumerate())
            .map(|(i, v)| {
                json!({
                    "timestamp": time(t_ns), "parent_frame_id": "world",
                    "child_frame_id": name(i, m), "translation": vec3(v.x_m, v.y_m, 0.0),
                    "rotation": quat_z(v.psi_rad),
                })
            })
            .collect();
        self.send("/tf", t_ns, &json!({ "transforms": transforms }))?;
        let mut entities = Vec::new();
        for (i, v) in vs.iter().enumerate() {
            self.positions[i] = (v.x_m, v.y_m);
            let mut e = entity(t_ns, format!("vehicle/{}", name(i, m)), 0);
            let sphere = json!({"pose": pose(v.x_m, v.y_m), "size": vec3(2.0, 2.0, 2.0),
                "color": rgba(node_color(i, m))});
            let text = json!({"pose": pose(v.x_m, v.y_m + 3.0), "billboard": true,
                "font_size": 12.0, "scale_invariant": true, "color": rgba(node_color(i, m)),
                "text": name(i, m)});
            e.insert("spheres".into(), json!([sphere]));
            e.insert("texts".into(), json!([text]));
            entities.push(Value::Object(e));
            entities.push(self.path(t_ns, i, (v.x_m, v.y_m)));
        }
        let t = vs[m];
        for (id, r, color) in [
            ("r1", self.r1, [120, 120, 120]),
            ("r2", self.r2, TARGET_COLOR),
        ] {
            let pts: Vec<(f64, f64)> = (0..64)
                .map(|k| {
                    let a = std::f64::consts::TAU * f64::from(k) / 64.0;
                    (t.x_m + r * libm::cos(a), t.y_m + r * libm::sin(a))
                })
                .collect();
            let mut e = entity(t_ns, format!("circle/{id}"), 0);
            e.insert("lines".into(), json!([line(2, &pts, color, 0.3)]));
            entities.push(Value::Object(e));
        }
        let deletions = if start {
            json!([{"timestamp": time(t_ns), "type": 1, "id": ""}])
        } else {
            json!([])
        };
        let update = json!({"deletions": deletions, "entities": entities});
        self.send("/scene", t_ns, &update)
    }

    /// Node `i`'s current path segment with the point `p` added.
    fn path(&mut self, t_ns: u64, i: usize, p: (f64, f64)) -> Value {
        let (k, seg) = self.segments.push(i, p);
        let mut e = entity(t_ns, format!("path/{}/{k}", name(i, self.m)), 0);
        e.insert(
            "lines".into(),
            json!([line(0, seg, node_color(i, self.m), 0.4)]),
        );
        Value::Object(e)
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
        e.insert("lines".into(), json!([line(0, &pts, color, 0.2)]));
        let update = json!({"deletions": [], "entities": [Value::Object(e)]});
        self.send("/scene/packets", t_ns, &update)?;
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
        let text = format!(
            "episode {}: {} after {} slots, P_E = {:.6}",
            e.episode,
            e.outcome.as_str(),
            e.slots,
            e.payoff_system
        );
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
    // One compressing thread: the default (one per physical core) must not be able to change
    // the bytes.
    let opts = mcap::WriteOptions::new()
        .compression(Some(mcap::Compression::Zstd))
        .compression_threads(0)
        .profile("")
        .library(format!("uwhunt {}", crate::msg::PROGRAM_VERSION));
    let mut w = opts.create(BufWriter::new(atomic.take())).map_err(&fe)?;
    let mut schema_ids = BTreeMap::new();
    for (name, text) in SCHEMAS {
        schema_ids.insert(
            name,
            w.add_schema(name, "jsonschema", text.as_bytes())
                .map_err(&fe)?,
        );
    }
    let mut ids = BTreeMap::new();
    for (topic, schema) in CHANNELS {
        let id = w
            .add_channel(schema_ids[schema], topic, "json", &BTreeMap::new())
            .map_err(&fe)?;
        ids.insert(topic, id);
    }
    let m = cfg.scenario.num_uuvs as usize;
    let mut fox = Fox {
        w,
        ids,
        counts: BTreeMap::new(),
        m,
        r1: cfg.scenario.sensing_radius_m,
        r2: cfg.scenario.attack_radius_m,
        slot_ns: (cfg.time.slot_s * 1e9) as u64,
        positions: vec![(0.0, 0.0); m + 1],
        segments: super::segments::Segments::new(m + 1),
        captures: super::CaptureWindow::default(),
        out: out.to_path_buf(),
    };
    let wanted = |e: u32| episodes.as_ref().is_none_or(|r| r.contains(&e));
    let (done, trained) = write_all(recording, &mut fox, wanted, &mut on_episode)?;
    fox.w.finish().map_err(fe)?;
    let counts = fox.counts;
    let f = fox.w.into_inner();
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
fn write_all<R: std::io::Read, W: Write + Seek>(
    recording: Recording<R>,
    fox: &mut Fox<W>,
    wanted: impl Fn(u32) -> bool,
    on_episode: &mut impl FnMut(u32),
) -> Result<(u32, u32), ExportError> {
    let (mut done, mut trained, mut in_episode) = (0u32, 0u32, false);
    for (index, m) in recording.enumerate() {
        crate::record::stop::check()?;
        let RawMessage {
            channel,
            log_time_ns: t,
            data,
        } = m?;
        let index = index as u64;
        match channel {
            Channel::EpisodeStart => {
                let s: EpisodeStart = super::decode(index, channel, &data)?;
                in_episode = wanted(s.episode);
                if in_episode {
                    fox.episode_start(t, &s)?;
                }
            }
            Channel::SimStep if in_episode => {
                fox.step(t, &super::decode(index, channel, &data)?)?
            }
            Channel::Packet if in_episode => {
                fox.packet(t, &super::decode(index, channel, &data)?)?
            }
            Channel::EpisodeEnd if in_episode => {
                let e: EpisodeEnd = super::decode(index, channel, &data)?;
                fox.episode_end(t, &e)?;
                done += 1;
                on_episode(e.episode);
                in_episode = false;
            }
            Channel::TrainEpisode => {
                let e: TrainEpisode = super::decode(index, channel, &data)?;
                let rate = fox.captures.push(e.outcome == Outcome::Capture);
                if wanted(e.episode) {
                    fox.trained(t, &e, rate)?;
                    trained += 1;
                }
            }
            _ => {}
        }
    }
    Ok((done, trained))
}
