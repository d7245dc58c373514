//! The Python front (feature `python`): the native module `uwhunt._uwhunt` of the Python
//! package `uwhunt` (`pyproject.toml`, built by maturin; the package's Python code is in
//! `src/python/uwhunt/`). It wraps [`crate::experiment::env::Env`]: the same event-time world
//! `record` runs, stepped one decision slot at a time from Python. The PettingZoo environment
//! itself is Python (`uwhunt.parallel_env`), on top of this class.
//!
//! Values cross as plain lists (observations as lists of floats, exact: every f32 is a
//! Python float), so the package needs no numpy on the Rust side.

use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;

use crate::config::Config;
use crate::experiment::env::{Env, EnvError};
use crate::learn::dqn::NUM_ACTIONS;

fn value_error(e: impl std::fmt::Display) -> PyErr {
    PyValueError::new_err(e.to_string())
}

fn step_error(e: EnvError) -> PyErr {
    match e {
        EnvError::NotRunning => PyRuntimeError::new_err(e.to_string()),
        other => value_error(other),
    }
}

/// The environment: `Env(config_toml="", overrides=[])`, with `overrides` as `--set` takes
/// them (`"key=value"`). `reset(seed=None)` returns every UUV's observation;
/// `step(actions)` takes one action (0 to 14) per UUV and returns
/// `(observations, rewards, terminated, truncated, outcome)`, `outcome` the episode's
/// (`"capture"`, `"escape"`, `"collision"`, `"timeout"`) or `None` while it goes on.
#[pyclass(name = "Env", module = "uwhunt._uwhunt", unsendable)]
struct PyEnv {
    env: Env,
    config_toml: String,
}

#[pymethods]
impl PyEnv {
    #[new]
    #[pyo3(signature = (config_toml = "", overrides = Vec::new()))]
    fn new(config_toml: &str, overrides: Vec<String>) -> PyResult<PyEnv> {
        let cfg = Config::from_toml_with_overrides(config_toml, &overrides).map_err(value_error)?;
        Ok(PyEnv {
            env: Env::new(&cfg).map_err(value_error)?,
            config_toml: cfg.to_canonical_toml(),
        })
    }

    /// The number of UUVs (the agents).
    #[getter]
    fn num_uuvs(&self) -> usize {
        self.env.num_uuvs()
    }

    /// The length of every UUV's observation.
    #[getter]
    fn observation_len(&self) -> usize {
        self.env.observation_len()
    }

    /// The number of actions (the DQN's).
    #[getter]
    fn num_actions(&self) -> usize {
        NUM_ACTIONS
    }

    /// The full config in canonical TOML (every key).
    #[getter]
    fn config_toml(&self) -> &str {
        &self.config_toml
    }

    #[pyo3(signature = (seed = None))]
    fn reset(&mut self, seed: Option<u64>) -> Vec<Vec<f32>> {
        self.env.reset(seed)
    }

    #[allow(clippy::type_complexity)]
    fn step(
        &mut self,
        actions: Vec<usize>,
    ) -> PyResult<(Vec<Vec<f32>>, Vec<f64>, bool, bool, Option<&'static str>)> {
        let s = self.env.step(&actions).map_err(step_error)?;
        Ok((
            s.observations,
            s.rewards,
            s.terminated,
            s.truncated,
            s.end.map(|e| e.outcome.as_str()),
        ))
    }
}

#[pymodule]
fn _uwhunt(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyEnv>()?;
    m.add("NUM_ACTIONS", NUM_ACTIONS)?;
    m.add("PROGRAM_VERSION", crate::msg::PROGRAM_VERSION)?;
    Ok(())
}
