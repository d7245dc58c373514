//! Learning (SPEC 10-11): the network, the DQN agent and Kendall consistency.

pub mod aggregate;
pub mod dqn;
pub mod kendall;
pub mod nn;
pub mod paper;
pub mod select;
pub mod stats;
pub mod train;
