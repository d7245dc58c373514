//! A run's entities in the `.rrd`: the map and the plots, slot by slot, with nothing shown before
//! it happens (issue 15).
//!
//! - Paths are revealed as time goes: `map/paths/{node}/{k}` holds the episode's path through
//!   slots `k * PATH_SEGMENT_SLOTS ..= (k + 1) * PATH_SEGMENT_SLOTS`, logged again each slot
//!   with its new point, so at any time the viewer shows the path so far (latest-at queries,
//!   data linear in the run's length). Every episode's start clears `map/paths`. Departure from
//!   the sketch (one point per slot, trails by a visible time range in the blueprint):
//!   the Rust SDK's blueprint builder sets no visible time range, and a Clear does not end a
//!   range query, so such a trail would reach back into the previous episode.
//! - Packet lines (`map/packets/{sender}`: the outcomes so far of the sender's latest emission,
//!   green decoded, red lost) are cleared at every episode's end.
//! - Scalars are grouped: one entity per quantity (and per node where the quantity is the
//!   node's), each value a series whose name and colour are logged once, statically (Rerun's
//!   `SeriesLines` / `SeriesPoints`), so the entity count grows linearly in the number of UUVs.

use std::time::Duration;

use rerun::{Color, Points2D, RecordingStream, SeriesLines, SeriesPoints};

use super::columns::{Columns, Times};
use super::{ExportError, flat_name, rr};
use crate::msg::{EpisodeEnd, Packet, PacketEvent, SimStep, VehicleMsg};

pub use super::segments::PATH_SEGMENT_SLOTS;
use super::segments::Segments;

/// A node's entity name: `uuv/{i}` or `target`.
pub fn node_name(node: usize, m: usize) -> String {
    if node < m {
        format!("uuv/{node}")
    } else {
        "target".to_string()
    }
}

/// A node's colour.
pub fn color(node: usize, m: usize) -> Color {
    let [r, g, b] = super::node_rgb(node, m);
    Color::from_rgb(r, g, b)
}

/// A circle of radius `r` as 65 offsets from its centre (the last closes it).
fn circle_offsets(r: f64) -> Vec<(f64, f64)> {
    (0..=64)
        .map(|k| {
            let a = std::f64::consts::TAU * f64::from(k) / 64.0;
            (r * libm::cos(a), r * libm::sin(a))
        })
        .collect()
}

/// The circle of `offsets` around (cx, cy): the same numbers as computing each point anew.
fn circle(cx: f64, cy: f64, offsets: &[(f64, f64)]) -> Vec<(f32, f32)> {
    (offsets.iter())
        .map(|(dx, dy)| ((cx + dx) as f32, (cy + dy) as f32))
        .collect()
}

/// A sender's latest emission and its outcomes' lines so far (with their colours and labels).
#[derive(Debug, Clone, Default)]
struct Emission {
    packet_id: Option<u64>,
    lines: Vec<Vec<(f32, f32)>>,
    colors: Vec<Color>,
    labels: Vec<String>,
}

/// Chunks are cut at the first episode end after this many slots since the last cut (and at
/// the export's end): a deterministic boundary that bounds the rows held ([`Columns`], so the
/// export's memory) by these slots and one episode (a training recording's curves of episodes whose
/// slots were not recorded are cut only with the next recorded one's). Cutting at every episode would multiply the
/// chunks, and with them the `.rrd` footer's index, which the SDK holds in memory until the
/// file closes (see [`super::rrd`]): about 2 KB per chunk. 2048 (issue 30; was 1024): a
/// 1000-episode export's peak memory is then 1.11x a 100-episode one's (1024: 1.47x; 4096:
/// 1.04x, but with twice the memory of either).
pub const FLUSH_SLOTS: u64 = 2048;

/// The run's view: what is on screen and the timelines' position.
pub struct RunView {
    pub rec: RecordingStream,
    pub m: usize,
    pub episode: u32,
    /// The `slot` timeline's value at the current episode's start.
    pub slot_base: u64,
    /// Slots exported so far.
    pub slots: u64,
    /// Slots logged since the last flush.
    unflushed_slots: u64,
    positions: Vec<(f32, f32)>,
    /// Each node's current path segment and its index.
    segments: Segments<(f32, f32)>,
    /// Each sender's latest emission and the lines of its outcomes so far.
    emissions: Vec<Emission>,
    /// The sensing and attack circles' offsets from the target.
    r1: Vec<(f64, f64)>,
    r2: Vec<(f64, f64)>,
    /// The rows since the last flush, sent as one chunk per entity at the next ([`columns`]).
    cols: Columns,
    /// The time point of the next row (what `set_times` and a packet last set).
    now: Times,
    /// Prepended to every entity path (`a/`, `b/` in a diff's export; empty otherwise).
    prefix: &'static str,
    /// The `slot` timeline's value at each episode's start, when it is given (a diff's export
    /// aligns both runs' episodes); otherwise each episode starts a slot after the last ends.
    bases: Option<std::collections::BTreeMap<u32, u64>>,
    /// Paler colours (the second run of a diff).
    pale: bool,
}

impl RunView {
    /// The view of a run of `m` UUVs (and one target), its series declared.
    pub fn new(rec: RecordingStream, m: usize, r1: f64, r2: f64) -> Result<RunView, ExportError> {
        RunView::build(rec, m, (r1, r2), "", None, false)
    }

    /// [`RunView::new`] for one run of a diff's export: its entities under `prefix`, each
    /// episode starting at `bases[episode]` on the `slot` timeline, paler colours with `pale`.
    pub fn for_diff(
        rec: RecordingStream,
        m: usize,
        radii: (f64, f64),
        prefix: &'static str,
        bases: std::collections::BTreeMap<u32, u64>,
        pale: bool,
    ) -> Result<RunView, ExportError> {
        RunView::build(rec, m, radii, prefix, Some(bases), pale)
    }

    fn build(
        rec: RecordingStream,
        m: usize,
        (r1, r2): (f64, f64),
        prefix: &'static str,
        bases: Option<std::collections::BTreeMap<u32, u64>>,
        pale: bool,
    ) -> Result<RunView, ExportError> {
        let n = m + 1;
        let view = RunView {
            rec,
            m,
            episode: 0,
            slot_base: 0,
            slots: 0,
            unflushed_slots: 0,
            positions: vec![(0.0, 0.0); n],
            segments: Segments::new(n),
            emissions: vec![Emission::default(); n],
            r1: circle_offsets(r1),
            r2: circle_offsets(r2),
            cols: Columns::default(),
            now: [0; 3],
            prefix,
            bases,
            pale,
        };
        view.declare_series()?;
        Ok(view)
    }

    /// The run's summary (a text document, static).
    pub fn run_summary(&self, text: String) -> Result<(), ExportError> {
        rr(self
            .rec
            .log_static(self.at("run/summary"), &rerun::TextDocument::new(text)))
    }

    /// An entity path under the prefix.
    fn at(&self, path: impl AsRef<str>) -> String {
        format!("{}{}", self.prefix, path.as_ref())
    }

    /// A node's colour, paler for a diff's second run.
    fn color(&self, node: usize) -> Color {
        let [r, g, b] = super::node_rgb(node, self.m);
        if self.pale {
            let mix = |c: u8| ((u16::from(c) + 255) / 2) as u8;
            Color::from_rgb(mix(r), mix(g), mix(b))
        } else {
            Color::from_rgb(r, g, b)
        }
    }

    /// The series' names and colours, static.
    fn declare_series(&self) -> Result<(), ExportError> {
        let (m, n) = (self.m, self.m + 1);
        let uuvs: Vec<String> = (0..m).map(|i| flat_name(i, m)).collect();
        let uuv_colors: Vec<Color> = (0..m).map(|i| self.color(i)).collect();
        let lines = |entity: String, names: Vec<String>, colors: Vec<Color>| {
            rr(self.rec.log_static(
                self.at(entity),
                &SeriesLines::new().with_names(names).with_colors(colors),
            ))
        };
        let grey = Color::from_rgb(90, 90, 90);
        lines("plots/belief_age".into(), uuvs.clone(), uuv_colors.clone())?;
        lines(
            "plots/delta_paper".into(),
            vec!["delta (Eq. 7)".into()],
            vec![grey],
        )?;
        lines("plots/reward".into(), vec!["reward".into()], vec![grey])?;
        let names = |prefix: &str| (0..m).map(|i| format!("{prefix}{i}")).collect::<Vec<_>>();
        lines("plots/payoff/uuv".into(), names("L_"), uuv_colors.clone())?;
        lines(
            "plots/payoff/target".into(),
            names("L_T^"),
            uuv_colors.clone(),
        )?;
        lines(
            "plots/payoff/system".into(),
            vec!["P_E,k".into()],
            vec![grey],
        )?;
        let mut payoff_names = names("P_");
        payoff_names.push("P_E".into());
        let mut payoff_colors = uuv_colors;
        payoff_colors.push(grey);
        lines("episode/payoff".into(), payoff_names, payoff_colors)?;
        lines(
            "episode/reward".into(),
            vec!["episode reward".into()],
            vec![grey],
        )?;
        lines("episode/slots".into(), vec!["slots".into()], vec![grey])?;
        for node in 0..n {
            let name = flat_name(node, m);
            let c = self.color(node);
            let shades = vec![
                c,
                Color::from_rgb(120, 120, 120),
                Color::from_rgb(30, 30, 30),
            ];
            let uvr = ["u (N)", "v (N)", "r (N m)"]
                .map(|k| format!("{name} {k}"))
                .to_vec();
            lines(format!("plots/disturbance/{name}"), uvr, shades.clone())?;
            let cmd = ["accel (m/s^2)", "turn (rad)"]
                .map(|k| format!("{name} {k}"))
                .to_vec();
            lines(format!("plots/command/{name}"), cmd, shades[..2].to_vec())?;
            rr(self.rec.log_static(
                self.at(format!("plots/delay/{name}")),
                &SeriesPoints::new()
                    .with_names([format!("packets from {name}")])
                    .with_colors([c]),
            ))?;
            // A node's marker: its size, colour and label once; its position every slot.
            rr(self.rec.log_static(
                self.at(format!("map/{}", node_name(node, m))),
                &Points2D::update_fields()
                    .with_radii([1.0])
                    .with_colors([c])
                    .with_labels([node_name(node, m).replace('/', " ")]),
            ))?;
        }
        Ok(())
    }

    /// Sends the rows gathered since the last flush and flushes the stream: a chunk boundary.
    pub fn flush(&mut self) -> Result<(), ExportError> {
        self.cols.send(&self.rec)?;
        rr(self.rec.flush_blocking())
    }

    pub fn set_times(&mut self, log_time_ns: u64, slot: u64) {
        self.now = [log_time_ns as i64, slot as i64, i64::from(self.episode)];
        self.rec
            .set_time("sim_time", Duration::from_nanos(log_time_ns));
        self.rec.set_time_sequence("slot", slot as i64);
        self.rec
            .set_time_sequence("episode", i64::from(self.episode));
    }

    /// An episode starts: the paths so far are cleared.
    pub fn episode_start(
        &mut self,
        log_time_ns: u64,
        episode: u32,
        vs: &[VehicleMsg],
    ) -> Result<(), ExportError> {
        self.episode = episode;
        if let Some(base) = self.bases.as_ref().and_then(|b| b.get(&episode)) {
            self.slot_base = *base;
        }
        self.set_times(log_time_ns, self.slot_base);
        self.cols.clear(self.at("map/paths"), self.now);
        self.segments.clear();
        self.vehicles(vs)
    }

    fn vehicles(&mut self, vs: &[VehicleMsg]) -> Result<(), ExportError> {
        super::check_vehicles("/sim/step", vs, self.m + 1)?;
        for (node, v) in vs.iter().enumerate() {
            let p = (v.x_m as f32, v.y_m as f32);
            self.positions[node] = p;
            let name = node_name(node, self.m);
            self.cols.point(self.at(format!("map/{name}")), self.now, p);
            self.extend_path(node, p);
        }
        let t = vs[self.m];
        let (r1, r2) = (
            circle(t.x_m, t.y_m, &self.r1),
            circle(t.x_m, t.y_m, &self.r2),
        );
        let grey = [Color::from_rgb(120, 120, 120)];
        (self.cols).strips(self.at("map/target/r1"), self.now, [&r1[..]], &grey, None);
        let target = [self.color(self.m)];
        (self.cols).strips(self.at("map/target/r2"), self.now, [&r2[..]], &target, None);
        Ok(())
    }

    /// Adds `p` to `node`'s path and logs its current segment (a full one starts the next,
    /// from its last point, so the segments join).
    fn extend_path(&mut self, node: usize, p: (f32, f32)) {
        let (entity, color) = (self.at("map/paths/"), self.color(node));
        let name = flat_name(node, self.m);
        let (k, seg) = self.segments.push(node, p);
        let entity = format!("{entity}{name}/{k}");
        (self.cols).strips(entity, self.now, [seg], &[color], None);
    }

    pub fn step(&mut self, log_time_ns: u64, s: &SimStep) -> Result<(), ExportError> {
        self.set_times(log_time_ns, self.slot_base + u64::from(s.slot) + 1);
        self.vehicles(&s.vehicles)?;
        let m = self.m;
        let mut ages = vec![f64::NAN; m];
        for b in &s.beliefs {
            if b.subject as usize == m && (b.observer as usize) < m {
                ages[b.observer as usize] = b.age_ns as f64 / 1e9;
            }
        }
        self.scalars("plots/belief_age", &ages);
        self.scalars("plots/delta_paper", &[s.delta_paper_s]);
        for (node, d) in s.disturbance.iter().enumerate() {
            let name = flat_name(node, m);
            self.scalars(&format!("plots/disturbance/{name}"), d);
        }
        for (node, c) in s.commands.iter().enumerate() {
            let name = flat_name(node, m);
            self.scalars(
                &format!("plots/command/{name}"),
                &[c.accel_mps2, c.dpsi_rad],
            );
        }
        self.scalars("plots/payoff/uuv", &s.running_uuv);
        self.scalars("plots/payoff/target", &s.running_target);
        self.scalars("plots/payoff/system", &[s.running_system]);
        self.scalars("plots/reward", &[s.reward]);
        Ok(())
    }

    fn scalars(&mut self, entity: &str, values: &[f64]) {
        let entity = self.at(entity);
        self.cols.scalars(entity, self.now, values);
    }

    pub fn substep(&mut self, vs: &[VehicleMsg]) -> Result<(), ExportError> {
        super::check_vehicles("/sim/substep", vs, self.m + 1)?;
        for (node, v) in vs.iter().enumerate() {
            self.positions[node] = (v.x_m as f32, v.y_m as f32);
        }
        Ok(())
    }

    /// A packet's decode or loss: a line from sender to receiver among its emission's others.
    pub fn packet(&mut self, log_time_ns: u64, p: &Packet) -> Result<(), ExportError> {
        let Some(r) = p.receiver else { return Ok(()) };
        let (s, r) = (p.sender as usize, r as usize);
        if s >= self.positions.len() || r >= self.positions.len() {
            return Ok(());
        }
        self.rec
            .set_time("sim_time", Duration::from_nanos(log_time_ns));
        self.now[0] = log_time_ns as i64;
        let (color, label) = match p.event {
            PacketEvent::Decode => (Color::from_rgb(46, 204, 113), String::new()),
            _ => (
                Color::from_rgb(231, 76, 60),
                format!("lost: {}", p.reason.as_deref().unwrap_or("?")),
            ),
        };
        let line = vec![self.positions[s], self.positions[r]];
        let name = flat_name(s, self.m);
        let entity = self.at(format!("map/packets/{name}"));
        let e = &mut self.emissions[s];
        if e.packet_id != Some(p.packet_id) {
            *e = Emission {
                packet_id: Some(p.packet_id),
                ..Emission::default()
            };
        }
        e.lines.push(line);
        e.colors.push(color);
        e.labels.push(label);
        let lines = e.lines.iter().map(Vec::as_slice);
        (self.cols).strips(entity, self.now, lines, &e.colors, Some(&e.labels));
        if p.event == PacketEvent::Decode
            && let Some(d) = p.delay_s
        {
            self.scalars(&format!("plots/delay/{name}"), &[d]);
        }
        Ok(())
    }

    /// An episode ends: its outcome and totals; the packet lines are cleared.
    pub fn episode_end(&mut self, log_time_ns: u64, e: &EpisodeEnd) -> Result<(), ExportError> {
        self.set_times(log_time_ns, self.slot_base + u64::from(e.slots));
        let level = if e.outcome == crate::msg::Outcome::Capture {
            "INFO"
        } else {
            "WARN"
        };
        let text = super::outcome_text(e);
        (self.cols).text(self.at("episode/outcome"), self.now, text, level);
        let mut payoffs = e.payoff_uuv.clone();
        payoffs.push(e.payoff_system);
        self.scalars("episode/payoff", &payoffs);
        self.scalars("episode/reward", &[e.reward_total]);
        self.scalars("episode/slots", &[f64::from(e.slots)]);
        self.cols.clear(self.at("map/packets"), self.now);
        self.emissions.fill(Emission::default());
        // The next episode starts a slot later: its start (which clears the paths) does not
        // hide this episode's last slot.
        self.slot_base += u64::from(e.slots) + 1;
        self.slots += u64::from(e.slots);
        self.unflushed_slots += u64::from(e.slots);
        if self.unflushed_slots >= FLUSH_SLOTS {
            // A deterministic chunk boundary: the SDK's memory bounded by FLUSH_SLOTS slots
            // and an episode.
            self.unflushed_slots = 0;
            self.flush()?;
        }
        Ok(())
    }
}
