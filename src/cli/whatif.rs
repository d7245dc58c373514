//! `uwhunt replay FILE --keep-going` (issue 16): the run re-simulated (with `--set` overrides
//! for a what-if) and compared slot by slot past every mismatch.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};

use super::commands::{diff_rrd, refuse_the_input_as_output};
use super::{CheckFailed, episode_bar};

/// A scratch directory removed when dropped.
struct Scratch(PathBuf);

impl Drop for Scratch {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// `replay --keep-going`: re-simulated (with `sets` for a what-if) into a scratch recording,
/// compared slot by slot past every mismatch, optionally written with the recorded run to an
/// `.rrd`. Exit 1 when anything differs.
pub(super) fn cmd_keep_going(
    file: &Path,
    sets: &[String],
    rrd: Option<&Path>,
    json: bool,
) -> Result<()> {
    use crate::record::divergence::divergence;
    if let Some(out) = rrd {
        refuse_the_input_as_output(file, out)?;
    }
    let dir = std::env::temp_dir().join(format!("uwhunt-keep-going-{}", std::process::id()));
    std::fs::create_dir_all(&dir).with_context(|| format!("cannot create {}", dir.display()))?;
    let scratch = Scratch(dir);
    // The re-simulated file's name is the input's: the .rrd names both runs by their files.
    let stem = file
        .file_stem()
        .map_or_else(|| "run".into(), |s| s.to_string_lossy().into_owned());
    let resim = scratch.0.join(format!("{stem}.resimulated.mcap"));
    let bar = episode_bar(0);
    crate::record::whatif::resimulate(file, sets, &resim, |_| bar.inc(1))
        .with_context(|| format!("cannot re-simulate {}", file.display()))?;
    bar.finish_and_clear();
    let open = |p: &Path| -> Result<_> {
        let f = std::fs::File::open(p).with_context(|| format!("cannot open {}", p.display()))?;
        crate::record::Recording::open_file(f)
            .with_context(|| format!("cannot read {}", p.display()))
    };
    let episodes = divergence(open(file)?, open(&resim)?, |_, _, _| {})
        .with_context(|| format!("cannot compare {} with its re-simulation", file.display()))?;
    if let Some(out) = rrd {
        diff_rrd(file, &resim, out, json)?;
    }
    let diverged = episodes
        .iter()
        .filter(|d| d.first_divergent_slot.is_some() || d.outcome_changed)
        .count();
    if json {
        let v = serde_json::json!({"identical": diverged == 0, "overrides": sets, "episodes": episodes});
        outln!("{v}")?;
    } else {
        for d in &episodes {
            outln!("{}", d.to_text())?;
        }
        let changed = episodes.iter().filter(|d| d.outcome_changed).count();
        outln!(
            "{diverged} of {} episodes diverge; {changed} outcomes changed",
            episodes.len()
        )?;
    }
    drop(scratch);
    if diverged == 0 {
        Ok(())
    } else {
        Err(CheckFailed(format!("{}: the re-simulation differs", file.display())).into())
    }
}
