//! Exports of a recording for viewers: a Rerun `.rrd` (feature `rerun`: [`export`], its
//! layout, a run's entities, a training's curves, a paper directory's figures) and a Foxglove
//! MCAP file of json messages with Foxglove's published schemas ([`foxglove`], always built).

#[cfg(feature = "rerun")]
mod columns;
mod decoded;
#[cfg(feature = "rerun")]
pub mod diff;
mod fox_scene;
mod fox_writer;
pub mod foxglove;
#[cfg(feature = "rerun")]
pub mod layout;
#[cfg(feature = "rerun")]
pub mod paper;
#[cfg(feature = "rerun")]
mod rrd;
#[cfg(feature = "rerun")]
mod rrd_sink;
#[cfg(feature = "rerun")]
pub mod run;
pub mod segments;
#[cfg(feature = "rerun")]
pub mod sweep;
#[cfg(feature = "rerun")]
pub mod train;

#[cfg(feature = "rerun")]
pub use layout::{blueprint, training_blueprint};
#[cfg(feature = "rerun")]
pub use rrd::{Exported, export};
#[cfg(feature = "rerun")]
pub(crate) use rrd::{content_hash, rr};
#[cfg(feature = "rerun")]
pub(crate) use run::color;

use std::path::Path;

use crate::msg::Channel;
use crate::record::{ReadError, Recording};

/// An episode's outcome line, as both viewers log it.
pub(crate) fn outcome_text(e: &crate::msg::EpisodeEnd) -> String {
    format!(
        "episode {}: {} after {} slots, P_E = {:.6}",
        e.episode,
        e.outcome.as_str(),
        e.slots,
        e.payoff_system
    )
}

/// The UUVs' colours, in turn, and the target's.
pub(crate) const UUV_COLORS: [[u8; 3]; 6] = [
    [66, 135, 245],
    [46, 204, 113],
    [155, 89, 182],
    [241, 196, 15],
    [26, 188, 156],
    [230, 126, 34],
];
pub(crate) const TARGET_COLOR: [u8; 3] = [231, 76, 60];

/// A node's colour (of `m` UUVs and the target after them).
pub(crate) fn node_rgb(node: usize, m: usize) -> [u8; 3] {
    if node < m {
        UUV_COLORS[node % UUV_COLORS.len()]
    } else {
        TARGET_COLOR
    }
}

/// The target's name (its [`flat_name`], and its frame in the Foxglove export's `/tf`).
pub(crate) const TARGET_NAME: &str = "target";

/// A node's name in a series or an entity's last part: `uuv{i}` or `target`.
pub fn flat_name(node: usize, m: usize) -> String {
    if node < m {
        format!("uuv{node}")
    } else {
        TARGET_NAME.to_string()
    }
}

/// Refuses vehicles that are not the run's `want` (the UUVs and the target).
pub(crate) fn check_vehicles(
    topic: &'static str,
    vs: &[crate::msg::VehicleMsg],
    want: usize,
) -> Result<(), ExportError> {
    if vs.len() == want {
        Ok(())
    } else {
        Err(ExportError::Vehicles {
            topic,
            got: vs.len(),
            want,
        })
    }
}

/// The capture rate over a training's last [`CAPTURE_WINDOW`] episodes (fewer at the start),
/// fed with every trained episode, exported or not, so a range's curve is the whole one's.
#[derive(Debug, Default)]
pub(crate) struct CaptureWindow(std::collections::VecDeque<bool>);

/// The capture rate's window: the paper figures' smoothing.
pub const CAPTURE_WINDOW: usize = crate::learn::paper::SMOOTH_WINDOW;

impl CaptureWindow {
    /// Adds an episode; returns the rate over the window.
    pub(crate) fn push(&mut self, captured: bool) -> f64 {
        if self.0.len() == CAPTURE_WINDOW {
            self.0.pop_front();
        }
        self.0.push_back(captured);
        self.0.iter().filter(|c| **c).count() as f64 / self.0.len() as f64
    }
}

/// An IO error's mapping: what was done to which file.
pub(crate) fn io_err(what: &'static str, p: &Path) -> impl FnOnce(std::io::Error) -> ExportError {
    let f = crate::record::IoError::at(what, p);
    move |source| ExportError::Io(f(source))
}

/// Opens the recording at `src` for an export: refused when its summary says it holds nothing
/// to draw.
pub(crate) fn open_recording(
    src: &Path,
) -> Result<Recording<std::io::BufReader<std::fs::File>>, ExportError> {
    let file = std::fs::File::open(src).map_err(io_err("cannot open", src))?;
    let recording = Recording::open_file(file)?;
    check_drawable(&recording)?;
    Ok(recording)
}

/// Refuses a file whose summary says it holds nothing to draw (a filtered copy, say).
fn check_drawable<R: std::io::Read>(recording: &Recording<R>) -> Result<(), ExportError> {
    if let Some(present) = recording.summary_channels()
        && ![
            Channel::EpisodeStart,
            Channel::SimStep,
            Channel::TrainEpisode,
        ]
        .iter()
        .any(|c| present.contains(c))
    {
        return Err(ExportError::NothingToDraw);
    }
    Ok(())
}

/// Decodes message `index` on `ch` (the Rerun exports' readers of one kind of message).
#[cfg(feature = "rerun")]
pub(crate) fn decode<T: serde::de::DeserializeOwned>(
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
    #[error("foxglove: {0}")]
    Foxglove(String),
    #[error("the recorded config is refused: {0}")]
    Config(String),
    /// A message's vehicles are not the run's (a damaged or edited file).
    #[error("a message on {topic} holds {got} vehicles, the run has {want}")]
    Vehicles {
        topic: &'static str,
        got: usize,
        want: usize,
    },
    /// The file's summary says it holds nothing to draw (a filtered copy, say).
    #[error(
        "nothing to export: the file holds no /episode/start or /sim/step messages (the vehicles' states) and no /train/episode messages (a training's curves); uwhunt info lists what it holds"
    )]
    NothingToDraw,
    #[error(transparent)]
    Io(#[from] crate::record::IoError),
    /// The thread that reads the recording ahead ([`decoded`]) could not start.
    #[error("cannot start the thread that reads the recording: {0}")]
    Thread(std::io::Error),
    /// A signal stopped the export; nothing was written under the output's name.
    #[error(transparent)]
    Interrupted(#[from] crate::record::stop::Interrupted),
}
