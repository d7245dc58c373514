//! The `.rrd` of a `uwhunt sweep` directory: the dose-response series of its report, the same
//! numbers as its `dose-*.svg` figures.
//!
//! | entity | what |
//! |---|---|
//! | `dose/{factor}/{response}/{treatment}/mean` | the treatment's mean over seeds at each level (timeline `level`) |
//! | `dose/{factor}/{response}/{treatment}/min`, `.../max` | the seeds' range (the figures' band) |
//!
//! The timeline `level` is the level's value when every level of the factor is a whole number
//! (delay slots, UUVs), otherwise the level's place in the file (0, 1, ...). One time-series
//! view per factor and response. The recording id is `uwhunt-sweep-` plus the plan's digest,
//! and the entities are logged in a fixed order, so the same report gives the same file.

use std::path::Path;

use rerun::Scalars;
use rerun::blueprint::{Blueprint, BlueprintActivation, Grid, TimeSeriesView};

use super::{ExportError, rr};

/// One treatment's response against the levels of a numeric factor: (level value, mean, min,
/// max) over seeds, in level order.
#[derive(Debug, Clone)]
pub struct DoseSeries {
    pub factor: String,
    pub response: String,
    pub treatment: String,
    pub points: Vec<(f64, f64, f64, f64)>,
}

/// The sequence a level is logged at: its value when whole, else its place.
fn level_time(points: &[(f64, f64, f64, f64)], k: usize) -> i64 {
    if points
        .iter()
        .all(|p| p.0.fract() == 0.0 && p.0.abs() < 1e15)
    {
        points[k].0 as i64
    } else {
        k as i64
    }
}

fn log_series(rec: &rerun::RecordingStream, s: &DoseSeries) -> Result<(), ExportError> {
    let base = format!("dose/{}/{}/{}", s.factor, s.response, s.treatment);
    for part in ["mean", "min", "max"] {
        let name = if part == "mean" {
            s.treatment.clone()
        } else {
            format!("{} {part} over seeds", s.treatment)
        };
        rr(rec.log_static(
            format!("{base}/{part}"),
            &rerun::SeriesLines::new().with_names([name]),
        ))?;
    }
    rr(rec.flush_blocking())?;
    for (k, p) in s.points.iter().enumerate() {
        rec.set_time_sequence("level", level_time(&s.points, k));
        rr(rec.log(format!("{base}/mean"), &Scalars::single(p.1)))?;
        rr(rec.log(format!("{base}/min"), &Scalars::single(p.2)))?;
        rr(rec.log(format!("{base}/max"), &Scalars::single(p.3)))?;
    }
    rr(rec.flush_blocking())
}

/// Writes the dose-response `.rrd` of a sweep to `out` (under a temporary name first).
pub fn export_sweep(
    out: &Path,
    plan_digest: &str,
    series: &[DoseSeries],
) -> Result<(), ExportError> {
    let io = |what: &'static str| {
        let f = crate::record::IoError::at(what, out);
        move |source| ExportError::Io(f(source))
    };
    // Declared before the stream, so on every error path the stream (which holds the file)
    // is dropped first and `atomic` then removes a closed temporary file.
    let mut atomic = crate::record::AtomicFile::create(out).map_err(io("cannot create"))?;
    let (sinks, file) = super::rrd::file_sink(&mut atomic, true)?;
    let rec = rr(rerun::RecordingStreamBuilder::new("uwhunt-sweep")
        .recording_id(format!("uwhunt-sweep-{plan_digest}"))
        .batcher_config(rerun::log::ChunkBatcherConfig::NEVER)
        .set_sinks(sinks))?;
    rec.set_log_time_enabled(false);
    rec.set_log_tick_enabled(false);
    let mut panels: Vec<(String, String)> = series
        .iter()
        .map(|s| (s.factor.clone(), s.response.clone()))
        .collect();
    panels.dedup();
    let result = (|| -> Result<(), ExportError> {
        let views = panels
            .iter()
            .map(|(f, r)| {
                TimeSeriesView::new(format!("{r} against {f}"))
                    .with_origin(format!("/dose/{f}/{r}"))
                    .into()
            })
            .collect::<Vec<_>>();
        rr(Blueprint::new(Grid::new(views).with_grid_columns(2))
            .send(&rec, BlueprintActivation::default()))?;
        for s in series {
            log_series(&rec, s)?;
        }
        Ok(())
    })();
    let flushed = rec.flush_blocking();
    drop(rec);
    super::rrd_sink::close(result, flushed, file, atomic)?;
    Ok(())
}
