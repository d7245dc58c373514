//! Learning (SPEC 10): the network, and (next) the DQN agent.

pub mod kendall;
pub mod nn;
