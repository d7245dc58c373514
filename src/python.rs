//! The Python front (feature `python`): the native module `uwhunt._uwhunt` of the Python
//! package `uwhunt` (`pyproject.toml`, built by maturin; the package's Python code is in
//! `src/python/uwhunt/`). It wraps [`crate::experiment::env::Env`]: the same event-time world
//! `record` runs, stepped one decision slot at a time from Python. The PettingZoo environment
//! itself is Python (`uwhunt.parallel_env`), on top of this class. `Reader` streams a
//! recording's messages of one channel for `uwhunt.read` (DataFrames, in Python).
//!
//! Values cross as plain lists (observations as lists of floats, exact: every f32 is a
//! Python float), so the package needs no numpy on the Rust side.

use std::fs::File;
use std::io::BufReader;

use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyByteArray, PyBytes};

use crate::config::Config;
use crate::experiment::env::{Env, EnvError};
use crate::learn::dqn::NUM_ACTIONS;
use crate::msg::Channel;
use crate::record::Recording;

fn value_error(e: impl std::fmt::Display) -> PyErr {
    PyValueError::new_err(e.to_string())
}

fn step_error(e: EnvError) -> PyErr {
    match e {
        EnvError::NotRunning | EnvError::RecordingSeed | EnvError::RecordingComplete(_) => {
            PyRuntimeError::new_err(e.to_string())
        }
        EnvError::Record(_) => pyo3::exceptions::PyOSError::new_err(e.to_string()),
        other => value_error(other),
    }
}

/// The environment: `Env(config_toml="", overrides=[], record_to=None)`, with `overrides` as
/// `--set` takes them (`"key=value"`); with `record_to`, the run of `run.episodes` episodes is
/// recorded there (the file appears when the last one ends, or at `close_recording()` or when
/// the environment is dropped, with the complete episodes). `reset(seed=None)` returns every UUV's observation;
/// `step(actions)` takes one action (0 to 14) per agent (`step_continuous`, with
/// `policy.external_actions = "continuous"`, one (acceleration, turn) pair in [-1, 1]) and returns
/// `(observations, rewards, terminated, truncated, outcome)`, `outcome` the episode's
/// (`"capture"`, `"escape"`, `"collision"`, `"timeout"`) or `None` while it goes on.
#[pyclass(name = "Env", module = "uwhunt._uwhunt", unsendable)]
struct PyEnv {
    env: Env,
}

#[pymethods]
impl PyEnv {
    #[new]
    #[pyo3(signature = (config_toml = "", overrides = Vec::new(), record_to = None))]
    fn new(
        config_toml: &str,
        overrides: Vec<String>,
        record_to: Option<String>,
    ) -> PyResult<PyEnv> {
        let cfg = Config::from_toml_with_overrides(config_toml, &overrides).map_err(value_error)?;
        let path = record_to.as_deref().map(std::path::Path::new);
        Ok(PyEnv {
            env: Env::create(&cfg, path).map_err(step_error)?,
        })
    }

    /// The number of UUVs (the agents).
    #[getter]
    fn num_uuvs(&self) -> usize {
        self.env.num_uuvs()
    }

    /// Whether the target is an agent too (`policy.target = "external"`), after the UUVs.
    #[getter]
    fn external_target(&self) -> bool {
        self.env.external_target()
    }

    /// The length of every agent's observation.
    #[getter]
    fn observation_len(&self) -> usize {
        self.env.observation_len()
    }

    /// The number of actions (the DQN's).
    #[getter]
    fn num_actions(&self) -> usize {
        NUM_ACTIONS
    }

    /// The full config in canonical TOML (every key), its seed the last reset's.
    #[getter]
    fn config_toml(&self) -> String {
        self.env.config().to_canonical_toml()
    }

    #[pyo3(signature = (seed = None))]
    fn reset(&mut self, seed: Option<u64>) -> PyResult<Vec<Vec<f32>>> {
        self.env.reset(seed).map_err(step_error)
    }

    /// `"discrete"` or `"continuous"`: the config's `policy.external_actions`, which of
    /// `step` and `step_continuous` the environment takes.
    #[getter]
    fn external_actions(&self) -> &'static str {
        self.env.external_actions().as_str()
    }

    /// Ends the recording (see `Env`): the file holds the complete episodes, as the run of
    /// that many. Returns `(path, episodes, planned, cut_off)` (`cut_off`: the episode left out
    /// and the slots it had run, or `None`), or `None` when not recording or already closed.
    fn close_recording(&mut self) -> PyResult<Option<ClosedTuple>> {
        let closed = self.env.close_recording().map_err(step_error)?;
        Ok(closed.map(|c| {
            (
                c.path.to_string_lossy().into_owned(),
                c.episodes,
                c.planned,
                c.cut_off,
            )
        }))
    }

    fn step(&mut self, actions: Vec<usize>) -> PyResult<StepTuple> {
        step_tuple(self.env.step(&actions))
    }

    /// `step` with continuous actions: one (acceleration, turn) pair per agent, each in
    /// [-1, 1] (scaled by the vehicle's limits).
    fn step_continuous(&mut self, actions: Vec<[f64; 2]>) -> PyResult<StepTuple> {
        step_tuple(self.env.step_continuous(&actions))
    }
}

/// `(path, episodes, planned, cut_off)` of a closed recording.
type ClosedTuple = (String, u32, u32, Option<(u32, u32)>);

/// `(observations, rewards, terminated, truncated, outcome)`.
type StepTuple = (Vec<Vec<f32>>, Vec<f64>, bool, bool, Option<&'static str>);

fn step_tuple(step: Result<crate::experiment::env::EnvStep, EnvError>) -> PyResult<StepTuple> {
    let s = step.map_err(step_error)?;
    Ok((
        s.observations,
        s.rewards,
        s.terminated,
        s.truncated,
        s.end.map(|e| e.outcome.as_str()),
    ))
}

/// A recording's messages on one channel, streamed: `Reader(path, channel="/sim/step")`
/// iterates over them as dicts (the msgpack maps as they are), reading the file as it goes
/// with the checks of the Rust reader (not an MCAP file, not uwhunt's, damaged, a message
/// that is not msgpack: `ValueError` naming what and where; a missing file: the OSError of
/// its cause). `run_start` is the file's `/run/start` as a dict; `close()` or a `with` block
/// closes the file.
#[pyclass(name = "Reader", module = "uwhunt._uwhunt", unsendable)]
struct PyReader {
    /// None once closed.
    recording: Option<Recording<BufReader<File>>>,
    channel: Channel,
    path: String,
}

#[pymethods]
impl PyReader {
    #[new]
    #[pyo3(signature = (path, channel = "/sim/step"))]
    fn new(path: &str, channel: &str) -> PyResult<PyReader> {
        let Some(ch) = Channel::from_topic(channel) else {
            let topics: Vec<&str> = crate::msg::CHANNELS.iter().map(|c| c.topic).collect();
            return Err(value_error(format!(
                "{channel} is not a uwhunt channel: one of {}",
                topics.join(", ")
            )));
        };
        // An io::Error becomes its Python class (FileNotFoundError, PermissionError, ...).
        let file = File::open(path).map_err(PyErr::from)?;
        let recording = Recording::open(BufReader::new(file))
            .map_err(|e| value_error(format!("{path}: {e}")))?;
        Ok(PyReader {
            recording: Some(recording),
            channel: ch,
            path: path.to_string(),
        })
    }

    /// The `/run/start` as a dict (encoded again as the file holds it: the same keys).
    #[getter]
    fn run_start<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let rec = self.open()?;
        let mut bytes = Vec::new();
        crate::msg::Message::RunStart(rec.run_start.clone()).encode(&mut bytes);
        decode_value(py, &bytes, &self.path)
    }

    /// Closes the file (also on leaving a `with` block).
    fn close(&mut self) {
        self.recording = None;
    }

    fn __enter__(slf: PyRef<'_, Self>) -> PyRef<'_, Self> {
        slf
    }

    fn __exit__(
        &mut self,
        _ty: Option<&Bound<'_, PyAny>>,
        _value: Option<&Bound<'_, PyAny>>,
        _tb: Option<&Bound<'_, PyAny>>,
    ) -> bool {
        self.close();
        false
    }

    fn __iter__(slf: PyRef<'_, Self>) -> PyRef<'_, Self> {
        slf
    }

    fn __next__<'py>(&mut self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyAny>>> {
        let rec = self
            .recording
            .as_mut()
            .ok_or_else(|| value_error(format!("{}: the reader is closed", self.path)))?;
        for m in rec.by_ref() {
            let m = m.map_err(|e| value_error(format!("{}: {e}", self.path)))?;
            if m.channel == self.channel {
                return decode_value(py, &m.data, &self.path).map(Some);
            }
        }
        Ok(None)
    }
}

impl PyReader {
    fn open(&self) -> PyResult<&Recording<BufReader<File>>> {
        self.recording
            .as_ref()
            .ok_or_else(|| value_error(format!("{}: the reader is closed", self.path)))
    }
}

/// A msgpack value as Python values (maps as dicts, arrays as lists).
fn decode_value<'py>(py: Python<'py>, bytes: &[u8], path: &str) -> PyResult<Bound<'py, PyAny>> {
    let v = rmpv::decode::read_value(&mut &bytes[..])
        .map_err(|e| value_error(format!("{path}: a message does not decode: {e}")))?;
    to_python(py, &v)
}

fn to_python<'py>(py: Python<'py>, v: &rmpv::Value) -> PyResult<Bound<'py, PyAny>> {
    use pyo3::types::{PyDict, PyList};
    use rmpv::Value;
    Ok(match v {
        Value::Nil => py.None().into_bound(py),
        Value::Boolean(b) => b.into_pyobject(py)?.to_owned().into_any(),
        Value::Integer(i) => match (i.as_u64(), i.as_i64()) {
            (Some(u), _) => u.into_pyobject(py)?.into_any(),
            (None, Some(x)) => x.into_pyobject(py)?.into_any(),
            _ => return Err(value_error("an integer out of range")),
        },
        Value::F32(x) => f64::from(*x).into_pyobject(py)?.into_any(),
        Value::F64(x) => x.into_pyobject(py)?.into_any(),
        Value::String(s) => String::from_utf8_lossy(s.as_bytes())
            .into_pyobject(py)?
            .into_any(),
        Value::Binary(b) => PyBytes::new(py, b).into_any(),
        Value::Array(items) => {
            let list = PyList::empty(py);
            for x in items {
                list.append(to_python(py, x)?)?;
            }
            list.into_any()
        }
        Value::Map(entries) => {
            let dict = PyDict::new(py);
            for (k, x) in entries {
                dict.set_item(to_python(py, k)?, to_python(py, x)?)?;
            }
            dict.into_any()
        }
        Value::Ext(_, b) => PyBytes::new(py, b).into_any(),
    })
}

/// Many worlds at once (`experiment::vector`): `VecEnv(config_toml, overrides, num_envs,
/// threads=0, autoreset="next_step")` (or `"same_step"`, `experiment::vector::Autoreset`);
/// `reset(seed=None)` gives the observations and `step(actions)` (the actions as
/// little-endian u32 bytes, env-major, one per UUV; `step_continuous`: f64 pairs) gives
/// `(observations, rewards, terminated, truncated, outcomes, uuv_rewards, states, finals)`:
/// observations as little-endian f32 bytes (num_envs x num_uuvs x observation_len), rewards f64
/// bytes, the flags a byte each, the outcomes a list (`None` where no episode ended), each UUV's
/// reward (f64), the worlds' true states (f32, num_envs x state_len), and in `same_step` mode
/// the ended episodes' final observations (f32, like the observations; empty otherwise). The
/// worlds step on threads with the GIL released; the arrays are the same at any thread count.
#[pyclass(name = "VecEnv", module = "uwhunt._uwhunt", unsendable)]
struct PyVecEnv {
    v: crate::experiment::vector::VecEnv,
}

/// `(observations, rewards, terminated, truncated, outcomes, uuv_rewards, states, finals)`.
type VecTuple<'py> = (
    Bound<'py, PyByteArray>,
    Bound<'py, PyByteArray>,
    Bound<'py, PyByteArray>,
    Bound<'py, PyByteArray>,
    Vec<Option<&'static str>>,
    Bound<'py, PyByteArray>,
    Bound<'py, PyByteArray>,
    Bound<'py, PyByteArray>,
);

/// Little-endian bytes of `N`-byte values in a new `bytearray` (which numpy wraps without a
/// copy, writable, as a new array of every step). On a little-endian machine (every one a wheel
/// is built for) the values' own memory is their little-endian bytes: one copy, no conversion
/// and no zero fill (issue 28: converting each value through `to_le` and zeroing the buffer
/// first took 863 of a 1024-world vector's 41 686 instructions per world-step, counted by
/// cachegrind). Elsewhere each value is converted.
fn le_bytes<'py, T: bytemuck::Pod, const N: usize>(
    py: Python<'py>,
    v: &[T],
    to_le: impl Fn(T) -> [u8; N],
) -> Bound<'py, PyByteArray> {
    if cfg!(target_endian = "little") {
        return PyByteArray::new(py, bytemuck::cast_slice(v));
    }
    converted_bytes(py, v, to_le)
}

/// Values of `N` bytes each converted by `to_le` into a new `bytearray`: the flags (a `bool`
/// has no bytes of its own to copy) and [`le_bytes`] on a big-endian machine.
fn converted_bytes<'py, T: Copy, const N: usize>(
    py: Python<'py>,
    v: &[T],
    to_le: impl Fn(T) -> [u8; N],
) -> Bound<'py, PyByteArray> {
    let fill = |buf: &mut [u8]| {
        for (out, &x) in buf.chunks_exact_mut(N).zip(v) {
            out.copy_from_slice(&to_le(x));
        }
        Ok(())
    };
    PyByteArray::new_with(py, v.len() * N, fill).expect("allocating a bytearray")
}

fn vec_error(e: crate::experiment::vector::VecError) -> PyErr {
    use crate::experiment::vector::VecError;
    match e {
        VecError::Env(e) | VecError::At { source: e, .. } if matches!(e, EnvError::NotRunning) => {
            PyRuntimeError::new_err(e.to_string())
        }
        e => value_error(e),
    }
}

fn vec_tuple<'py>(py: Python<'py>, s: &crate::experiment::vector::VecStep) -> VecTuple<'py> {
    let flag = |b: bool| [u8::from(b)];
    (
        le_bytes(py, &s.observations, f32::to_le_bytes),
        le_bytes(py, &s.rewards, f64::to_le_bytes),
        converted_bytes(py, &s.terminated, flag),
        converted_bytes(py, &s.truncated, flag),
        s.outcomes.iter().map(|o| o.map(|o| o.as_str())).collect(),
        le_bytes(py, &s.uuv_rewards, f64::to_le_bytes),
        le_bytes(py, &s.states, f32::to_le_bytes),
        le_bytes(py, &s.final_observations, f32::to_le_bytes),
    )
}

#[pymethods]
impl PyVecEnv {
    #[new]
    #[pyo3(signature = (config_toml = "", overrides = Vec::new(), num_envs = 1, threads = 0, autoreset = "next_step"))]
    fn new(
        config_toml: &str,
        overrides: Vec<String>,
        num_envs: usize,
        threads: usize,
        autoreset: &str,
    ) -> PyResult<PyVecEnv> {
        use crate::experiment::vector::Autoreset;
        let mode = match autoreset {
            "next_step" => Autoreset::NextStep,
            "same_step" => Autoreset::SameStep,
            other => {
                return Err(PyValueError::new_err(format!(
                    "autoreset {other:?}: \"next_step\" or \"same_step\""
                )));
            }
        };
        let cfg = Config::from_toml_with_overrides(config_toml, &overrides).map_err(value_error)?;
        let v = crate::experiment::vector::VecEnv::new(&cfg, num_envs, threads)
            .map_err(vec_error)?
            .with_autoreset(mode);
        Ok(PyVecEnv { v })
    }

    #[getter]
    fn num_envs(&self) -> usize {
        self.v.num_envs()
    }

    #[getter]
    fn num_uuvs(&self) -> usize {
        self.v.num_uuvs()
    }

    #[getter]
    fn observation_len(&self) -> usize {
        self.v.observation_len()
    }

    #[getter]
    fn threads(&self) -> usize {
        self.v.threads()
    }

    #[getter]
    fn external_actions(&self) -> &'static str {
        self.v.external_actions().as_str()
    }

    /// The length of a world's true state (`experiment::env::true_state`).
    #[getter]
    fn state_len(&self) -> usize {
        self.v.state_len()
    }

    /// `(observations, states)` as little-endian f32 bytes.
    #[pyo3(signature = (seed = None))]
    fn reset<'py>(
        &mut self,
        py: Python<'py>,
        seed: Option<u64>,
    ) -> PyResult<(Bound<'py, PyByteArray>, Bound<'py, PyByteArray>)> {
        let v = &mut self.v;
        let (obs, states) = py.detach(|| v.reset(seed)).map_err(vec_error)?;
        Ok((
            le_bytes(py, &obs, f32::to_le_bytes),
            le_bytes(py, &states, f32::to_le_bytes),
        ))
    }

    fn step<'py>(&mut self, py: Python<'py>, actions: &[u8]) -> PyResult<VecTuple<'py>> {
        let a: Vec<usize> = actions
            .chunks_exact(4)
            .map(|c| u32::from_le_bytes([c[0], c[1], c[2], c[3]]) as usize)
            .collect();
        let v = &mut self.v;
        let s = py.detach(|| v.step(crate::experiment::vector::Actions::Discrete(&a)));
        Ok(vec_tuple(py, s.map_err(vec_error)?))
    }

    fn step_continuous<'py>(&mut self, py: Python<'py>, actions: &[u8]) -> PyResult<VecTuple<'py>> {
        let x: Vec<f64> = actions
            .chunks_exact(8)
            .map(|c| f64::from_le_bytes(c.try_into().expect("8 bytes")))
            .collect();
        let a: Vec<[f64; 2]> = x.chunks_exact(2).map(|p| [p[0], p[1]]).collect();
        let v = &mut self.v;
        let s = py.detach(|| v.step(crate::experiment::vector::Actions::Continuous(&a)));
        Ok(vec_tuple(py, s.map_err(vec_error)?))
    }
}

#[pymodule]
fn _uwhunt(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyEnv>()?;
    m.add_class::<PyVecEnv>()?;
    m.add_class::<PyReader>()?;
    m.add("NUM_ACTIONS", NUM_ACTIONS)?;
    m.add("PROGRAM_VERSION", crate::msg::PROGRAM_VERSION)?;
    Ok(())
}
