//! `uwhunt replay FILE --keep-going` (issue 16): the run re-simulated (with `--set` overrides
//! for a what-if) and compared slot by slot past every mismatch.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};

use super::commands::refuse_the_input_as_output;
use super::diff::{diff_rrd, open_recording};
use super::{CheckFailed, episode_bar};

/// A scratch directory of its own (a name no other process has: the pid and a random
/// suffix, created with `create_dir`, which refuses an existing one; mode 0700), removed when
/// dropped. A run killed by a signal leaves it behind in the temp directory
/// (`uwhunt-keep-going-*`).
struct Scratch(PathBuf);

impl Scratch {
    fn create() -> Result<Scratch> {
        use std::hash::{BuildHasher, Hasher};
        let base = std::env::temp_dir();
        let mut last = None;
        for attempt in 0u32..16 {
            // A randomly keyed hasher: a fresh random number per call, no dependency.
            let mut h = std::collections::hash_map::RandomState::new().build_hasher();
            h.write_u32(attempt);
            let dir = base.join(format!(
                "uwhunt-keep-going-{}-{:016x}",
                std::process::id(),
                h.finish()
            ));
            let mut builder = std::fs::DirBuilder::new();
            #[cfg(unix)]
            std::os::unix::fs::DirBuilderExt::mode(&mut builder, 0o700);
            match builder.create(&dir) {
                Ok(()) => return Ok(Scratch(dir)),
                Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => last = Some(e),
                Err(e) => {
                    return Err(e).with_context(|| format!("cannot create {}", dir.display()));
                }
            }
        }
        Err(last.unwrap_or_else(|| std::io::Error::other("no name")))
            .with_context(|| format!("cannot create a scratch directory in {}", base.display()))
    }
}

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
    footer: bool,
    json: bool,
) -> Result<()> {
    use crate::record::divergence::divergence;
    if let Some(out) = rrd {
        refuse_the_input_as_output(file, out)?;
    }
    let scratch = Scratch::create()?;
    // The re-simulated file's name is the input's: the .rrd names both runs by their files.
    let stem = file
        .file_stem()
        .map_or_else(|| "run".into(), |s| s.to_string_lossy().into_owned());
    let resim = scratch.0.join(format!("{stem}.resimulated.mcap"));
    let bar = episode_bar(0);
    crate::record::whatif::resimulate(file, sets, &resim, |_| bar.inc(1))
        .with_context(|| format!("cannot re-simulate {}", file.display()))?;
    bar.finish_and_clear();
    // The divergence once: drawn into the .rrd, or streamed on its own.
    let episodes = match rrd {
        Some(out) => diff_rrd(file, &resim, out, (0.0, footer), json)?,
        None => divergence(
            open_recording(file)?,
            open_recording(&resim)?,
            0.0,
            |_, _, _| {},
        )
        .with_context(|| format!("cannot compare {} with its re-simulation", file.display()))?,
    };
    let diverged = episodes.iter().filter(|d| d.differs()).count();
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
