//! Evaluation: N seeded episodes of a matchup and their statistics. The episodes run in
//! parallel (each derives from (seed, episode) alone); results are collected by episode
//! index, so they are identical at any thread count.

use serde::Serialize;

use crate::core::world::NullSink;
use crate::learn::stats::OutcomeStats;
use crate::msg::EpisodeEnd;
use crate::policies::World;

/// The statistics `eval` reports: the matchup and its outcomes.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct EvalStats {
    pub hunters: String,
    pub target: String,
    pub delay_model: String,
    #[serde(flatten)]
    pub outcomes: OutcomeStats,
}

/// `eval --vs`: the reference run and how the evaluated team compares.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct VsStats {
    #[serde(flatten)]
    pub stats: EvalStats,
    /// Mean capture time of the evaluated hunters over the reference's (absent when either
    /// captured nothing).
    pub capture_time_ratio: Option<f64>,
    /// Capture rate of the evaluated hunters minus the reference's.
    pub capture_rate_difference: f64,
}

impl VsStats {
    /// How `evaluated` compares with `reference`.
    pub fn of(evaluated: &EvalStats, reference: EvalStats) -> VsStats {
        let (a, b) = (&evaluated.outcomes, &reference.outcomes);
        VsStats {
            capture_time_ratio: match (a.mean_capture_slots, b.mean_capture_slots) {
                (Some(x), Some(y)) if y > 0.0 => Some(x / y),
                _ => None,
            },
            capture_rate_difference: a.capture_rate - b.capture_rate,
            stats: reference,
        }
    }
}

/// Runs every episode of `world` on `threads` threads; the ends come back in episode order.
pub fn run_episodes(world: &World, threads: usize) -> Vec<EpisodeEnd> {
    let n = world.cfg.run.episodes as usize;
    let threads = threads.clamp(1, n.max(1));
    let size = n.div_ceil(threads).max(1);
    let mut ends: Vec<Option<EpisodeEnd>> = vec![None; n];
    std::thread::scope(|s| {
        for (k, chunk) in ends.chunks_mut(size).enumerate() {
            s.spawn(move || {
                for (j, slot) in chunk.iter_mut().enumerate() {
                    let e = (k * size + j) as u32;
                    *slot = match world.run_episode(e, 0, &mut NullSink) {
                        Ok(summary) => Some(summary.end),
                        Err(never) => match never {},
                    };
                }
            });
        }
    });
    ends.into_iter().flatten().collect()
}

/// The statistics of `world`'s episode ends (in episode order).
pub fn stats(world: &World, ends: &[EpisodeEnd]) -> EvalStats {
    let cfg = &world.cfg;
    EvalStats {
        hunters: format!("{:?}", cfg.policy.hunters).to_lowercase(),
        target: format!("{:?}", cfg.policy.target).to_lowercase(),
        delay_model: format!("{:?}", cfg.delay.model).to_lowercase(),
        outcomes: OutcomeStats::of(ends),
    }
}
