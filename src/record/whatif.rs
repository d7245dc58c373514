//! `uwhunt replay FILE --keep-going` (issue 16): the recording re-simulated with the current
//! program, and with `--set` overrides on its config for a what-if, into a second recording,
//! which [`super::divergence`] then compares with the first slot by slot, past any mismatch.
//! The same seed, episodes, embedded model and (for hunters driven from outside) the recorded
//! commands; a training recording is not a run and is refused, and so is a filtered copy
//! without `/sim/step` or `/episode/end` (what the comparison reads).

use std::path::Path;

use super::Recording;
use super::replay::{ReplayError, world_of};
use crate::config::Config;
use crate::msg::{Channel, EpisodeEnd};

/// Re-simulates the recording at `path` (its config with `overrides` applied, `--set` style)
/// into the recording `out` (written atomically). `on_episode` sees every episode's end.
pub fn resimulate(
    path: &Path,
    overrides: &[String],
    out: &Path,
    on_episode: impl FnMut(&EpisodeEnd),
) -> Result<Config, ReplayError> {
    let io = |what: &'static str| {
        let f = super::IoError::at(what, path);
        move |e| ReplayError::Io(f(e))
    };
    let recording = Recording::open_file(std::fs::File::open(path).map_err(io("cannot open"))?)?;
    let rs = recording.run_start.clone();
    if rs.training {
        return Err(ReplayError::Incompatible(
            "--keep-going re-simulates a run; this is a training recording (replay it without \
             --keep-going to train again)"
                .into(),
        ));
    }
    // A filtered copy: what the comparison reads is not there (as plain replay refuses it).
    let missing = [Channel::SimStep, Channel::EpisodeEnd]
        .into_iter()
        .find(|ch| {
            recording
                .summary_channels()
                .is_some_and(|p| !p.contains(ch))
        });
    drop(recording);
    if let Some(ch) = missing {
        return Err(ReplayError::MissingChannel {
            topic: ch.spec().topic,
        });
    }
    let recorded = Config::from_recorded_toml(&rs.config_toml)?;
    let cfg = if overrides.is_empty() {
        recorded
    } else {
        Config::from_toml_with_overrides(&recorded.to_canonical_toml(), overrides)
            .map_err(ReplayError::Overrides)?
    };
    let tape = std::fs::File::open(path)
        .map(std::io::BufReader::new)
        .map_err(io("cannot open"))?;
    let world = world_of(&cfg, &rs, Some(tape), 0)?;
    super::record_sim_to_path(&world, out, rs.substeps, on_episode).map_err(ReplayError::Record)?;
    Ok(cfg)
}
