//! The `.rrd` of a `uwhunt paper` directory: every cell's training curves, smoothed as SPEC 12
//! says, and its example paths, laid out like Fig. 3.
//!
//! | entity | what |
//! |---|---|
//! | `fig3/reward/{delay}/{cell}` | episode reward, moving average of 100 (timeline `episode`) — panels (b), (e) |
//! | `fig3/kappa/{delay}/{cell}` | cumulative Kendall kappa (tau-a), smoothed — panels (c), (f) |
//! | `fig3/kappa_window/{delay}/{cell}` | windowed kappa (tau-a), smoothed |
//! | `fig3/capture_rate/{delay}/{cell}` | capture indicator, moving average of 100 |
//! | `fig3/target_reward/{delay}/{cell}` | a learning target's episode reward (the negative of the hunters'), moving average of 100; only when the target learned (`policy.target = "dqn"`) |
//! | `fig3/paths/{delay}/{cell}/uuv/{i}`, `.../target` | the last recorded training episode's paths — panels (a), (d) |
//!
//! | `fig3/{reward,kappa,kappa_window,capture_rate,target_reward}/{delay}/{cell}/{mean,min,max}` | the same curve's mean over the cell's seeds and their range (the band) |
//!
//! A run's `{cell}` is `tau{N}-{modified|baseline}-s{seed}` (the file name without its delay);
//! the across-seed entities drop the `-s{seed}`. Every curve's legend names its delay model and
//! cell (`acoustic tau10-modified-s1`, `acoustic tau10-modified mean`). The recording id is `uwhunt-paper-` plus the
//! FNV-1a of the runs' file hashes in name order, and chunks are cut once per run and per
//! cell, so the same directory gives the same file.

use std::io::BufReader;
use std::path::{Path, PathBuf};

use rerun::blueprint::{Blueprint, BlueprintActivation, Grid, Spatial2DView, TimeSeriesView};
use rerun::{LineStrips2D, Scalars};

use super::{ExportError, color, rr};
use crate::learn::paper::{SMOOTH_WINDOW, smooth};
use crate::msg::{Channel, EpisodeStart, Outcome, SimStep, TrainEpisode};
use crate::record::Recording;

/// The runs' training recordings of a paper directory, sorted by file name: the training units
/// of its `plan.json` (`units/<name>/<name>.train.mcap`), or, in a directory written before
/// plans existed, every `cells/*.train.mcap`.
pub fn cell_files(dir: &Path) -> Result<Vec<PathBuf>, ExportError> {
    use crate::record::grid;
    let plan_path = dir.join(grid::PLAN_FILE);
    if plan_path.is_file() {
        let text = std::fs::read_to_string(&plan_path).map_err(|source| {
            ExportError::Io(crate::record::IoError {
                what: "cannot read",
                path: plan_path.to_path_buf(),
                error: source,
            })
        })?;
        let plan = grid::Plan::from_json(&text, &plan_path)
            .map_err(|e| ExportError::Rerun(e.to_string()))?;
        let mut v: Vec<PathBuf> = plan
            .units
            .iter()
            .filter(|u| u.kind == grid::UnitKind::Run)
            .map(|u| grid::unit_dir(dir, u).join(format!("{}.train.mcap", u.name)))
            .collect();
        v.sort_by(|a, b| a.file_name().cmp(&b.file_name()));
        if v.is_empty() {
            return Err(ExportError::Rerun(format!(
                "{} plans no training unit",
                plan_path.display()
            )));
        }
        return Ok(v);
    }
    let cells = dir.join("cells");
    let io = |source| {
        ExportError::Io(crate::record::IoError {
            what: "cannot list",
            path: cells.to_path_buf(),
            error: source,
        })
    };
    let mut v: Vec<PathBuf> = std::fs::read_dir(&cells)
        .map_err(io)?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.to_string_lossy().ends_with(".train.mcap"))
        .collect();
    v.sort();
    if v.is_empty() {
        return Err(ExportError::Rerun(format!(
            "{} holds no training recordings (*.train.mcap): not a `uwhunt paper` directory",
            cells.display()
        )));
    }
    Ok(v)
}

struct CellData {
    delay: String,
    cell: String,
    episodes: Vec<TrainEpisode>,
    paths: Vec<Vec<(f32, f32)>>,
}

fn read_cell(path: &Path) -> Result<CellData, ExportError> {
    let file = std::fs::File::open(path).map_err(|source| {
        ExportError::Io(crate::record::IoError {
            what: "cannot open",
            path: path.to_path_buf(),
            error: source,
        })
    })?;
    let rec = Recording::open(BufReader::new(file))?;
    let cfg = crate::config::Config::from_recorded_toml(&rec.run_start.config_toml)
        .map_err(|e| ExportError::Config(e.to_string()))?;
    let n = cfg.num_nodes();
    let name = path
        .file_name()
        .map(|s| {
            s.to_string_lossy()
                .trim_end_matches(".train.mcap")
                .to_string()
        })
        .unwrap_or_default();
    let (delay, cell) = name.split_once('-').unwrap_or(("run", &name));
    let mut episodes = Vec::new();
    let mut current: Vec<Vec<(f32, f32)>> = vec![Vec::new(); n];
    let mut last: Vec<Vec<(f32, f32)>> = vec![Vec::new(); n];
    for (index, m) in rec.enumerate() {
        let m = m?;
        let index = index as u64;
        match m.channel {
            Channel::TrainEpisode => episodes.push(super::decode(index, m.channel, &m.data)?),
            Channel::EpisodeStart => {
                let s: EpisodeStart = super::decode(index, m.channel, &m.data)?;
                for (p, v) in current.iter_mut().zip(&s.vehicles) {
                    p.clear();
                    p.push((v.x_m as f32, v.y_m as f32));
                }
            }
            Channel::SimStep => {
                let s: SimStep = super::decode(index, m.channel, &m.data)?;
                for (p, v) in current.iter_mut().zip(&s.vehicles) {
                    p.push((v.x_m as f32, v.y_m as f32));
                }
            }
            Channel::EpisodeEnd => last.clone_from(&current),
            _ => {}
        }
    }
    Ok(CellData {
        delay: delay.to_string(),
        cell: cell.to_string(),
        episodes,
        paths: last,
    })
}

/// Whether a run's target learned (every `/train/episode` has the target's side).
fn learns(c: &CellData) -> bool {
    !c.episodes.is_empty() && c.episodes.iter().all(|e| e.target.is_some())
}

/// A run's cell name without its `-s{seed}` suffix.
fn seedless(cell: &str) -> &str {
    match cell.rsplit_once("-s") {
        Some((head, seed)) if !seed.is_empty() && seed.bytes().all(|b| b.is_ascii_digit()) => head,
        _ => cell,
    }
}

/// The layout: Fig. 3's six panels. Each example-paths panel shows one cell (the first modified
/// one of its delay model, tau = 0 when the grid has it; the other cells' paths are in the
/// recording, a click away in the blueprint's entity tree).
fn blueprint(delays: &[String], cells: &[CellData]) -> Blueprint {
    let mut views = Vec::new();
    for d in delays {
        let example = cells
            .iter()
            .filter(|c| &c.delay == d)
            .find(|c| seedless(&c.cell).ends_with("-modified"))
            .or_else(|| cells.iter().find(|c| &c.delay == d))
            .map_or(String::new(), |c| format!("/{}", c.cell));
        views.push(
            Spatial2DView::new(format!(
                "example paths, delay {d}{}",
                example.replace('/', ", ")
            ))
            .with_origin(format!("/fig3/paths/{d}{example}"))
            .into(),
        );
        views.push(
            TimeSeriesView::new(format!("episode reward (smoothed), delay {d}"))
                .with_origin(format!("/fig3/reward/{d}"))
                .into(),
        );
        views.push(
            TimeSeriesView::new(format!("consistency kappa (smoothed), delay {d}"))
                .with_origin(format!("/fig3/kappa/{d}"))
                .into(),
        );
        if cells.iter().any(|c| &c.delay == d && learns(c)) {
            views.push(
                TimeSeriesView::new(format!("training capture rate (smoothed), delay {d}"))
                    .with_origin(format!("/fig3/capture_rate/{d}"))
                    .into(),
            );
            views.push(
                TimeSeriesView::new(format!("learning target's reward (smoothed), delay {d}"))
                    .with_origin(format!("/fig3/target_reward/{d}"))
                    .into(),
            );
        }
    }
    Blueprint::new(Grid::new(views).with_grid_columns(3))
}

/// Writes the `.rrd` of the paper directory `dir` to `out` (under a temporary name first).
pub fn export_paper(dir: &Path, out: &Path) -> Result<u32, ExportError> {
    let files = cell_files(dir)?;
    let mut hashes = Vec::with_capacity(8 * files.len());
    for f in &files {
        hashes.extend_from_slice(&super::content_hash(f)?.to_le_bytes());
    }
    let h = crate::config::fnv1a64(&hashes);
    let io = |what: &'static str| {
        let f = crate::record::IoError::at(what, out);
        move |source| ExportError::Io(f(source))
    };
    // Declared before the stream, so on every error path the stream (which holds the file)
    // is dropped first and `atomic` then removes a closed temporary file.
    let mut atomic = crate::record::AtomicFile::create(out).map_err(io("cannot create"))?;
    let (sinks, file) = super::rrd::file_sink(&mut atomic, true)?;
    let rec = rr(rerun::RecordingStreamBuilder::new("uwhunt-paper")
        .recording_id(format!("uwhunt-paper-{h:016x}"))
        .batcher_config(rerun::log::ChunkBatcherConfig::NEVER)
        .set_sinks(sinks))?;
    rec.set_log_time_enabled(false);
    rec.set_log_tick_enabled(false);
    let cells: Vec<CellData> = files
        .iter()
        .map(|f| read_cell(f))
        .collect::<Result<_, _>>()?;
    let mut delays: Vec<String> = cells.iter().map(|c| c.delay.clone()).collect();
    delays.dedup();
    let result = (|| -> Result<(), ExportError> {
        rr(blueprint(&delays, &cells).send(&rec, BlueprintActivation::default()))?;
        for c in &cells {
            log_cell(&rec, c)?;
        }
        log_groups(&rec, &cells)?;
        Ok(())
    })();
    let flushed = rec.flush_blocking();
    // The stream closes its file; on an error the temporary file goes with `atomic`, and the
    // final name is never written.
    drop(rec);
    super::rrd_sink::close(result, flushed, file, atomic)?;
    Ok(cells.len() as u32)
}

/// One run's smoothed curves on the episode timeline and its last evaluation's paths.
fn log_cell(rec: &rerun::RecordingStream, c: &CellData) -> Result<(), ExportError> {
    let series = |f: &dyn Fn(&TrainEpisode) -> f64| {
        smooth(&c.episodes.iter().map(f).collect::<Vec<_>>(), SMOOTH_WINDOW)
    };
    let reward = series(&|e| e.reward_total);
    let kappa = series(&|e| e.kappa_a.unwrap_or(0.0));
    let window = series(&|e| e.kappa_window_a.unwrap_or(0.0));
    let capture = series(&|e| f64::from(u8::from(e.outcome == Outcome::Capture)));
    let target = learns(c).then(|| series(&|e| e.target.as_ref().map_or(0.0, |t| t.reward_total)));
    let base = |what: &str| format!("fig3/{what}/{}/{}", c.delay, c.cell);
    // Legends that name the cell (and its delay model), once per entity.
    let mut curves = vec!["reward", "kappa", "kappa_window", "capture_rate"];
    if target.is_some() {
        curves.push("target_reward");
    }
    for what in curves {
        legend(rec, base(what), format!("{} {}", c.delay, c.cell))?;
    }
    // The legends in chunks of their own: one chunk per entity and flush keeps the order.
    rr(rec.flush_blocking())?;
    for (k, e) in c.episodes.iter().enumerate() {
        rec.set_time_sequence("episode", i64::from(e.episode));
        rr(rec.log(base("reward"), &Scalars::single(reward[k])))?;
        rr(rec.log(base("kappa"), &Scalars::single(kappa[k])))?;
        rr(rec.log(base("kappa_window"), &Scalars::single(window[k])))?;
        rr(rec.log(base("capture_rate"), &Scalars::single(capture[k])))?;
        if let Some(t) = &target {
            rr(rec.log(base("target_reward"), &Scalars::single(t[k])))?;
        }
    }
    let m = c.paths.len().saturating_sub(1);
    for (node, p) in c.paths.iter().enumerate() {
        let who = if node < m {
            format!("uuv/{node}")
        } else {
            "target".into()
        };
        rr(rec.log_static(
            format!("fig3/paths/{}/{}/{who}", c.delay, c.cell),
            &LineStrips2D::new([p.clone()]).with_colors([color(node, m)]),
        ))?;
    }
    rr(rec.flush_blocking())?;
    Ok(())
}

/// A series' legend: `name`, logged statically on `entity`.
fn legend(rec: &rerun::RecordingStream, entity: String, name: String) -> Result<(), ExportError> {
    rr(rec.log_static(entity, &rerun::SeriesLines::new().with_names([name])))
}

/// Across seeds: every cell's curves' mean and range per episode.
fn log_groups(rec: &rerun::RecordingStream, cells: &[CellData]) -> Result<(), ExportError> {
    let mut groups: Vec<(String, String)> = cells
        .iter()
        .map(|c| (c.delay.clone(), seedless(&c.cell).to_string()))
        .collect();
    groups.dedup();
    for (delay, cell) in groups {
        let runs: Vec<&CellData> = cells
            .iter()
            .filter(|c| c.delay == delay && seedless(&c.cell) == cell)
            .collect();
        let n = runs.iter().map(|c| c.episodes.len()).min().unwrap_or(0);
        let curves = |f: &dyn Fn(&TrainEpisode) -> f64| -> Vec<Vec<f64>> {
            runs.iter()
                .map(|c| smooth(&c.episodes.iter().map(f).collect::<Vec<_>>(), SMOOTH_WINDOW))
                .collect()
        };
        let mut what: Vec<(&str, Vec<Vec<f64>>)> = vec![
            ("reward", curves(&|e| e.reward_total)),
            ("kappa", curves(&|e| e.kappa_a.unwrap_or(0.0))),
            ("kappa_window", curves(&|e| e.kappa_window_a.unwrap_or(0.0))),
            (
                "capture_rate",
                curves(&|e| f64::from(u8::from(e.outcome == Outcome::Capture))),
            ),
        ];
        if runs.iter().all(|c| learns(c)) {
            what.push((
                "target_reward",
                curves(&|e| e.target.as_ref().map_or(0.0, |t| t.reward_total)),
            ));
        }
        for (name, _) in &what {
            for stat in ["mean", "min", "max"] {
                let entity = format!("fig3/{name}/{delay}/{cell}/{stat}");
                legend(rec, entity, format!("{delay} {cell} {stat}"))?;
            }
        }
        rr(rec.flush_blocking())?;
        for k in 0..n {
            rec.set_time_sequence("episode", i64::from(runs[0].episodes[k].episode));
            for (name, series) in &what {
                let v: Vec<f64> = series.iter().map(|s| s[k]).collect();
                let mean = v.iter().sum::<f64>() / v.len() as f64;
                let lo = v.iter().copied().fold(f64::INFINITY, f64::min);
                let hi = v.iter().copied().fold(f64::NEG_INFINITY, f64::max);
                let base = format!("fig3/{name}/{delay}/{cell}");
                rr(rec.log(format!("{base}/mean"), &Scalars::single(mean)))?;
                rr(rec.log(format!("{base}/min"), &Scalars::single(lo)))?;
                rr(rec.log(format!("{base}/max"), &Scalars::single(hi)))?;
            }
        }
        rr(rec.flush_blocking())?;
    }
    Ok(())
}
