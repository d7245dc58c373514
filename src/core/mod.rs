//! The pure simulation core: values in, values out. Nothing here does IO, reads a clock or
//! iterates a hash map; every random draw comes from a named [`rng::Stream`].

pub mod acoustics;
pub mod disturbance;
pub mod lanes;
pub mod payoff;
pub mod policy;
pub mod prefetch;
pub mod rng;
pub mod sched;
pub mod vehicle;
pub mod world;
