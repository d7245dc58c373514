//! `uwhunt diff` (and the `.rrd` of `diff --rrd` and `replay --keep-going --rrd`): the files
//! are streamed side by side; a pipe is read once into memory.

use std::path::Path;

use anyhow::{Context, Result};

use super::CheckFailed;
use super::commands::{print_report, refuse_the_input_as_output};

pub(super) fn cmd_diff(
    a: &Path,
    b: &Path,
    tolerance: f64,
    channels: &[String],
    json: bool,
    rrd: Option<&Path>,
    footer: bool,
) -> Result<()> {
    if !(tolerance.is_finite() && tolerance >= 0.0) {
        anyhow::bail!("--tolerance {tolerance}: must be a finite number >= 0");
    }
    if let Some(out) = rrd {
        refuse_the_input_as_output(a, out)?;
        refuse_the_input_as_output(b, out)?;
    }
    let regular = |p: &Path| std::fs::metadata(p).is_ok_and(|m| m.is_file());
    if !(regular(a) && regular(b)) {
        // A pipe (`<(...)`) reads once: held in memory, compared there.
        if rrd.is_some() {
            anyhow::bail!("--rrd reads each input several times: give files, not pipes");
        }
        let read =
            |p: &Path| std::fs::read(p).with_context(|| format!("cannot read {}", p.display()));
        let report = crate::record::diff::diff(&read(a)?, &read(b)?, tolerance, channels)
            .with_context(|| format!("cannot diff {} and {}", a.display(), b.display()))?;
        return finish_diff(a, b, json, &report);
    }
    let mut report = crate::record::diff::diff_streams(
        open_recording(a)?,
        open_recording(b)?,
        tolerance,
        channels,
    )
    .with_context(|| format!("cannot diff {} and {}", a.display(), b.display()))?;
    if let (Some(_), Some(why)) = (rrd, &report.unpaired) {
        anyhow::bail!(
            "--rrd draws the gaps vehicle by vehicle, and these runs do not pair: the divergence is {why}"
        );
    }
    let context = || {
        format!(
            "cannot compare the steps of {} and {}",
            a.display(),
            b.display()
        )
    };
    match rrd {
        // The export streams the divergence it draws: the report takes it from there.
        Some(out) => {
            let episodes = diff_rrd(a, b, out, (tolerance, footer), json)?;
            if report.wants_divergence() {
                report.divergence = episodes;
            }
        }
        None => report
            .add_divergence(open_recording(a)?, open_recording(b)?)
            .with_context(context)?,
    }
    finish_diff(a, b, json, &report)
}

/// Prints a diff's report; exit 1 when the runs differ.
fn finish_diff(
    a: &Path,
    b: &Path,
    json: bool,
    report: &crate::record::diff::DiffReport,
) -> Result<()> {
    print_report(json, report, || report.to_text())?;
    if report.same {
        Ok(())
    } else {
        Err(CheckFailed(format!("{} and {} differ", a.display(), b.display())).into())
    }
}

/// A recording opened for streaming, with the file's name in every error.
pub(super) fn open_recording(
    p: &Path,
) -> Result<crate::record::Recording<std::io::BufReader<std::fs::File>>> {
    let f = std::fs::File::open(p).with_context(|| format!("cannot open {}", p.display()))?;
    crate::record::Recording::open_file(f).with_context(|| format!("cannot read {}", p.display()))
}

/// `--rrd` of diff and of replay --keep-going: both runs and their gaps; returns the
/// divergence it drew.
#[cfg(feature = "rerun")]
pub(super) fn diff_rrd(
    a: &Path,
    b: &Path,
    out: &Path,
    (tolerance, footer): (f64, bool),
    json: bool,
) -> Result<Vec<crate::record::divergence::EpisodeDivergence>> {
    let done =
        crate::export::diff::export_diff(a, b, out, tolerance, footer).with_context(|| {
            format!(
                "cannot export {} and {} to {}",
                a.display(),
                b.display(),
                out.display()
            )
        })?;
    if !json {
        outln!(
            "wrote both runs and their gaps over {} episodes to {} (recording id {})",
            done.episodes.len(),
            out.display(),
            done.recording_id
        )?;
    }
    Ok(done.episodes)
}

#[cfg(not(feature = "rerun"))]
pub(super) fn diff_rrd(
    _: &Path,
    _: &Path,
    _: &Path,
    _: (f64, bool),
    _: bool,
) -> Result<Vec<crate::record::divergence::EpisodeDivergence>> {
    anyhow::bail!("this uwhunt was built without the `rerun` feature: --rrd needs it")
}
