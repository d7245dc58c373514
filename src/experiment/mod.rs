//! Experiments as a library: evaluation of a matchup over seeded episodes (`eval`), the
//! paper's grid of units (`paper`) and an environment stepped from outside (`env`). The CLI
//! parses and prints around them.

pub mod env;
pub mod eval;
pub mod matchups;
pub mod paper;
pub mod sweep;
pub mod vector;
