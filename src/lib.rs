//! uwhunt: a deterministic log-and-replay platform for underwater multi-vehicle pursuit
//! experiments (the paper "Underwater Differential Game: Finite-Time Target Hunting Task with
//! Communication Delay", modelled in `SPEC.md`).
//!
//! - [`config`]: the scenario configuration, its defaults and validation (pure).
//! - [`core`]: the simulation (pure): scheduler, vehicles, disturbances, acoustics, payoffs,
//!   policies and the episode loop.
//! - [`msg`]: the recorded message types (one per MCAP channel).
//! - [`record`]: the IO shell around the core: MCAP writing and reading, `info`.
//! - `export` (feature `rerun`): recordings to Rerun `.rrd` files.
//! - [`cli`]: the command-line adapter (clap, anyhow, progress bars).
//! - `python` (feature `python`): the Python package's native module.

pub mod cli;
pub mod config;
pub mod core;
pub mod experiment;
pub mod export;
pub mod game;
pub mod hash;
pub mod learn;
pub mod msg;
pub mod policies;
#[cfg(feature = "python")]
pub mod python;
pub mod record;
