//! Learning (SPEC 10-11): the network, the DQN agent and Kendall consistency.

pub mod dqn;
pub mod kendall;
pub mod paper;
pub mod train;
pub mod nn;
