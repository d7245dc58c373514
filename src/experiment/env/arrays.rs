//! The arrays of an [`Env`](super::Env) step: the actions it takes, where it writes the
//! observations, rewards and true state, and how those are made from a boundary.

use crate::core::world::{Scratch, Sim, SlotResult};
use crate::learn::dqn::{ObsScale, observation_len, observe};
use crate::msg::{Command, EpisodeEnd};

/// One step's outcome for the UUVs.
#[derive(Debug, Clone, PartialEq)]
pub struct EnvStep {
    /// Each agent's observation at the new boundary (at the end: of the final state).
    pub observations: Vec<Vec<f32>>,
    /// Each agent's reward for the slot just closed.
    pub rewards: Vec<f64>,
    /// Ended by capture, escape or collision.
    pub terminated: bool,
    /// Ended by the slot limit (`scenario.max_slots`).
    pub truncated: bool,
    /// The episode's end, when it ended.
    pub end: Option<EpisodeEnd>,
    /// Every vehicle's true state at the new boundary ([`true_state`]).
    pub state: Vec<f32>,
}

/// The fields of each vehicle in [`true_state`], in order.
pub const STATE_FIELDS: [&str; 6] = ["x_m", "y_m", "psi_rad", "u_mps", "v_mps", "r_radps"];

/// The world's true state at a boundary, flat: [`STATE_FIELDS`] of every vehicle (the UUVs in
/// node order, then the target), as f32. No agent observes it (each sees its beliefs); it is
/// the global state a centralised critic (MAPPO's, QMIX's mixer outside uwhunt) may take.
pub fn true_state(at: &SlotResult) -> Vec<f32> {
    let mut out = vec![0.0; at.true_states().len() * STATE_FIELDS.len()];
    write_true_state(at, &mut out);
    out
}

/// [`true_state`] into `out`, of its length.
pub(super) fn write_true_state(at: &SlotResult, out: &mut [f32]) {
    for (v, o) in at
        .true_states()
        .iter()
        .zip(out.chunks_exact_mut(STATE_FIELDS.len()))
    {
        let fields = [v.x_m, v.y_m, v.psi_rad, v.u_mps, v.v_mps, v.r_radps];
        for (o, x) in o.iter_mut().zip(fields) {
            *o = x as f32;
        }
    }
}

/// The actions of one step: discrete (one per agent) or continuous (acceleration, turn).
#[derive(Debug, Clone, Copy)]
pub enum Actions<'a> {
    Discrete(&'a [usize]),
    Continuous(&'a [[f64; 2]]),
}

/// Where [`Env::step_into`](super::Env::step_into) writes a step: every agent's observation
/// one after another (agents x [`Env::observation_len`](super::Env::observation_len)), each
/// agent's reward ([`Env::num_agents`](super::Env::num_agents)) and the true state
/// ([`Env::state_len`](super::Env::state_len)).
pub struct StepInto<'a> {
    pub observations: &'a mut [f32],
    pub rewards: &'a mut [f64],
    pub state: &'a mut [f32],
}

/// The working arrays of [`Env::step_into`](super::Env::step_into): the world's
/// ([`Scratch`]), the agents' commands and one agent's observation. What they hold is a step's
/// only, so one serves every environment a thread steps in turn, and its arrays stay in cache
/// from one world to the next.
#[derive(Debug, Default)]
pub struct StepScratch {
    pub(super) world: Scratch,
    pub(super) raw: Vec<Command>,
    pub(super) observation: Vec<f32>,
}

/// How a step [`Env::step_into`](super::Env::step_into) wrote ended.
#[derive(Debug, Clone, PartialEq)]
pub struct Ended {
    /// Ended by capture, escape or collision.
    pub terminated: bool,
    /// Ended by the slot limit (`scenario.max_slots`).
    pub truncated: bool,
    /// The episode's end, when it ended.
    pub end: Option<EpisodeEnd>,
}

/// The command of a continuous action: `action[0] * max_accel_mps2` and
/// `action[1] * turn_range_rad` (each factor in [-1, 1]), so the DQN's 15 actions are 15 of its
/// points: (-1, 0, 1) by (-1, -0.5, 0, 0.5, 1).
pub fn continuous_command(action: [f64; 2], p: &crate::core::vehicle::VehicleParams) -> Command {
    Command {
        accel_mps2: action[0] * p.max_accel_mps2,
        dpsi_rad: action[1] * p.turn_range_rad,
    }
}

/// Each agent's observation at the boundary `at` (the first `agents` nodes):
/// [`write_observations`] split per agent.
pub(super) fn observations(
    sim: &Sim,
    scale: &ObsScale,
    at: &SlotResult,
    agents: usize,
) -> Vec<Vec<f32>> {
    let n = observation_len(scale.kind, sim.num_uuvs);
    let mut flat = vec![0.0; agents * n];
    write_observations(sim, scale, at, &mut Vec::new(), &mut flat);
    per_agent(&flat, n)
}

/// Flat observations, `n` per agent, as one vector per agent.
pub(super) fn per_agent(flat: &[f32], n: usize) -> Vec<Vec<f32>> {
    flat.chunks_exact(n).map(<[f32]>::to_vec).collect()
}

/// Each agent's observation, one after another, into `out` (its length: a whole number of
/// them), through `scratch`.
pub(super) fn write_observations(
    sim: &Sim,
    scale: &ObsScale,
    at: &SlotResult,
    scratch: &mut Vec<f32>,
    out: &mut [f32],
) {
    let n = observation_len(scale.kind, sim.num_uuvs);
    for (i, o) in out.chunks_exact_mut(n).enumerate() {
        observe(&at.observation(i), scale, scratch);
        o.copy_from_slice(scratch);
    }
}
