//! Experiments as a library: evaluation of a matchup over seeded episodes (`eval`). The CLI
//! parses and prints around it.

pub mod eval;
