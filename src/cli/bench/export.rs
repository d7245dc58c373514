//! `uwhunt bench`'s export figures (issue 30): the recording of the bench's run exported to a
//! Rerun `.rrd` (feature `rerun`) and to a Foxglove MCAP, each timed beside a recording of the
//! same run in the same loop, so a slow spell of a shared machine hits both sides of a pair.
//! Both sides write files as `uwhunt record` and `uwhunt export` do (a temporary name, synced,
//! renamed), so the ratio is what a user waits for each; the recording figures above them
//! record into memory. Files go to a directory of the system's temporary directory, removed
//! afterwards.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};

use super::{median, timed};

/// One exporter's figures.
pub struct ExportFigures {
    /// `rrd` or `foxglove`.
    pub format: &'static str,
    pub slots_per_s: f64,
    /// The median of each pair's export speed over its recording speed.
    pub of_record_speed: f64,
    pub bytes_per_slot: f64,
    /// The process's peak resident memory during one export (Linux: `VmHWM` after resetting
    /// it through `/proc/self/clear_refs`), in bytes; `None` where that cannot be read.
    pub peak_rss_bytes: Option<u64>,
}

impl ExportFigures {
    pub fn json(&self) -> serde_json::Value {
        serde_json::json!({
            "slots_per_s": self.slots_per_s,
            "of_record_speed": self.of_record_speed,
            "bytes_per_slot": self.bytes_per_slot,
            "peak_rss_bytes": self.peak_rss_bytes,
        })
    }

    pub fn line(&self) -> String {
        let peak = self
            .peak_rss_bytes
            .map_or("peak memory unknown".into(), |b| {
                format!("peak memory {:.1} MB", b as f64 / 1e6)
            });
        format!(
            "export ({}): {:>9.0} slots/s ({:.1} % of recording's), {:.0} bytes/slot, {peak}",
            self.format,
            self.slots_per_s,
            self.of_record_speed * 100.0,
            self.bytes_per_slot
        )
    }
}

/// A scratch directory, removed when dropped. `bench` installs no signal handler, so a
/// Ctrl-C during the export figures leaves it (named `uwhunt-bench-*` in the temporary
/// directory): scratch files, never under a name anything reads.
struct Scratch(PathBuf);

impl Scratch {
    /// A new directory of its own (never one that exists already).
    fn create() -> Result<Scratch> {
        let base = std::env::temp_dir();
        let mut last = None;
        for k in 0..100 {
            let p = base.join(format!("uwhunt-bench-{}-{k}", std::process::id()));
            match std::fs::create_dir(&p) {
                Ok(()) => return Ok(Scratch(p)),
                Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => last = Some(p),
                Err(e) => {
                    return Err(e).with_context(|| format!("cannot create {}", p.display()));
                }
            }
        }
        anyhow::bail!("cannot create a scratch directory beside {:?}", last)
    }
}

impl Drop for Scratch {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// The exporters' figures on `cfg`'s run of `slots` slots, `repeat` alternating pairs each.
pub fn export_figures(
    cfg: &crate::config::Config,
    slots: u64,
    repeat: u32,
) -> Result<Vec<ExportFigures>> {
    let sim = crate::policies::World::new(cfg, None)?;
    let dir = Scratch::create()?;
    let src = dir.0.join("run.mcap");
    crate::record::record_sim_to_path(&sim, &src, false, |_| {}).context("recording failed")?;
    let recorded = dir.0.join("again.mcap");
    let record = || {
        timed(|| {
            crate::record::record_sim_to_path(&sim, &recorded, false, |_| {})?;
            Ok(())
        })
    };
    let mut out = Vec::new();
    for (format, export) in exporters() {
        let dst = dir.0.join(format!("run.{format}"));
        let (mut rates, mut ratios) = (Vec::new(), Vec::new());
        for _ in 0..repeat {
            let rec_s = record()?;
            let exp_s = timed(|| export(&src, &dst))?;
            rates.push(slots as f64 / exp_s);
            ratios.push(rec_s / exp_s);
        }
        let reset = reset_peak_rss();
        export(&src, &dst)?;
        let peak_rss_bytes = reset.then(peak_rss).flatten();
        let size = std::fs::metadata(&dst)
            .with_context(|| format!("cannot read {}", dst.display()))?
            .len();
        out.push(ExportFigures {
            format,
            slots_per_s: median(rates),
            of_record_speed: median(ratios),
            bytes_per_slot: size as f64 / slots as f64,
            peak_rss_bytes,
        });
    }
    Ok(out)
}

type Exporter = fn(&Path, &Path) -> Result<()>;

/// The exporters this build has: Foxglove always, Rerun with feature `rerun`.
fn exporters() -> Vec<(&'static str, Exporter)> {
    let fox: Exporter = |src, dst| {
        crate::export::foxglove::export_foxglove(src, dst, None, |_| {})?;
        Ok(())
    };
    #[allow(unused_mut)]
    let mut v = vec![("foxglove", fox)];
    #[cfg(feature = "rerun")]
    {
        let rrd: Exporter = |src, dst| {
            crate::export::export(src, dst, None, true, |_| {})?;
            Ok(())
        };
        v.insert(0, ("rrd", rrd));
    }
    v
}

/// Resets the process's peak resident memory to its current size (Linux); whether it could
/// (without it the peak would be the whole process's, so none is reported).
fn reset_peak_rss() -> bool {
    std::fs::write("/proc/self/clear_refs", "5").is_ok()
}

/// The process's peak resident memory since the last reset, in bytes (Linux's `VmHWM`).
fn peak_rss() -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kb: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb * 1024)
}
