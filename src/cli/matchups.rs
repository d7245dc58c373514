//! `uwhunt eval --table OUT.md`: the matchup table (`experiment::matchups`), written atomically.

use std::path::Path;
use std::sync::Arc;

use anyhow::{Context, Result};

use super::ScenarioArgs;
use crate::experiment::matchups::{TableSpec, markdown, run_table};

/// Episodes per cell when `--episodes` is not given.
const DEFAULT_EPISODES: u32 = 200;

/// The keys a table sets itself, per cell or for all: `--set` of one is refused.
const TABLE_KEYS: [(&str, &str); 6] = [
    ("run.seed", "--seed"),
    ("run.episodes", "--episodes"),
    ("delay.model", "the table's delay models"),
    ("policy.hunters", "the table's hunters (--model adds one)"),
    ("policy.target", "the table's targets"),
    (
        "game.safety",
        "the table's game rows (the paper's game and `game (cbf)`)",
    ),
];

pub fn run(scenario: &ScenarioArgs, out: &Path, threads: Option<usize>, json: bool) -> Result<()> {
    refuse_table_keys(&scenario.set)?;
    let scenarios = match &scenario.config {
        Some(path) => {
            let name = path
                .file_stem()
                .map_or("scenario".into(), |s| s.to_string_lossy().into_owned());
            // The model's hunters are not the file's policy: load without --model.
            let plain = ScenarioArgs {
                model: None,
                ..scenario.clone()
            };
            vec![(name, plain.load()?)]
        }
        None => TableSpec::built_in(&scenario.set)
            .map_err(|(name, e)| anyhow::Error::new(e).context(format!("scenario {name}")))?,
    };
    let model = match &scenario.model {
        Some(p) => {
            let name = p
                .file_name()
                .map_or("model".into(), |s| s.to_string_lossy().into_owned());
            Some((name, Arc::new(super::load_model(p)?)))
        }
        None => None,
    };
    let spec = TableSpec {
        scenarios,
        seed: scenario.seed.unwrap_or(1),
        episodes: scenario.episodes.unwrap_or(DEFAULT_EPISODES),
        model,
    };
    let threads =
        threads.unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    let bar = indicatif::ProgressBar::new(0);
    bar.set_style(
        indicatif::ProgressStyle::with_template("{bar:40} {pos}/{len} cells [{elapsed}<{eta}]")
            .expect("the template is valid"),
    );
    let cells = run_table(&spec, threads, |done, total| {
        bar.set_length(total as u64);
        bar.set_position(done as u64);
    });
    bar.finish_and_clear();
    let text = markdown(&spec, &cells, &command(scenario, out));
    crate::record::write_atomic(out, text.as_bytes())
        .with_context(|| format!("cannot write {}", out.display()))?;
    let not_run = cells.iter().filter(|c| c.result.is_err()).count();
    if json {
        let v = serde_json::json!({
            "table": out.display().to_string(),
            "cells": cells.len(),
            "not_run": not_run,
            "episodes_per_cell": spec.episodes,
            "seed": spec.seed,
        });
        outln!(
            "{}",
            serde_json::to_string_pretty(&v).context("cannot encode")?
        )?;
    } else {
        outln!(
            "{}: {} cells of {} episodes (seed {}){}",
            out.display(),
            cells.len(),
            spec.episodes,
            spec.seed,
            if not_run > 0 {
                format!(", {not_run} not run (see the table)")
            } else {
                String::new()
            }
        )?;
    }
    Ok(())
}

/// Refuses a `--set` of a key the table sets itself ([`TABLE_KEYS`]).
fn refuse_table_keys(sets: &[String]) -> Result<()> {
    for set in sets {
        let key = set.split_once('=').map_or(set.as_str(), |(k, _)| k).trim();
        if let Some((_, instead)) = TABLE_KEYS.iter().find(|(k, _)| *k == key) {
            anyhow::bail!("--set {key}: a matchup table sets it itself (use {instead})");
        }
    }
    Ok(())
}

/// The command line the table says made it (the options that change its numbers).
fn command(s: &ScenarioArgs, out: &Path) -> String {
    let mut c = format!("uwhunt eval --table {}", out.display());
    if let Some(p) = &s.config {
        c += &format!(" --config {}", p.display());
    }
    if let Some(p) = &s.model {
        c += &format!(" --model {}", p.display());
    }
    for set in &s.set {
        c += &format!(" --set {set}");
    }
    if let Some(n) = s.seed {
        c += &format!(" --seed {n}");
    }
    if let Some(n) = s.episodes {
        c += &format!(" --episodes {n}");
    }
    c
}
