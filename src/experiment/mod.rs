//! Experiments as a library: evaluation of a matchup over seeded episodes (`eval`) and the
//! paper's grid of units (`paper`). The CLI parses and prints around them.

pub mod eval;
pub mod paper;
