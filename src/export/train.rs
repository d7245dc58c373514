//! A training recording's curves in the `.rrd` (issue 15): every `/train/episode` on the
//! `episode` timeline (and `sim_time`, its end), beside the recorded episodes' maps.
//!
//! | entity | what |
//! |---|---|
//! | `train/reward/hunters`, `train/reward/target` | the episode's reward (the target's: the negative, when it learns) |
//! | `train/capture_rate` | the capture indicator's trailing mean over the last [`super::CAPTURE_WINDOW`] episodes (fewer at the start; of the whole training, also in a range's export) |
//! | `train/loss/{hunters,target}` | the episode's mean loss (from the first gradient step on) |
//! | `train/mean_abs_q/{hunters,target}` | the episode's mean \|Q\| of the actions taken |
//! | `train/epsilon/{hunters,target}` | the exploration probability, 1 - greedy |
//! | `train/kappa/{cumulative,window}_{tau_a,tau_b}` | Kendall consistency of the UUVs' payoffs, over all episodes so far and over the last `dqn.kappa_window` (when defined) |
//!
//! Each entity is one named series with a static colour (`SeriesLines`), so the legends say
//! what each line is; the `target` series exist only when the target learns.

use std::time::Duration;

use rerun::blueprint::{Grid, TimeSeriesView};
use rerun::{Color, RecordingStream, Scalars, SeriesLines};

use super::{ExportError, rr};
use crate::msg::TrainEpisode;

use super::CAPTURE_WINDOW;

const HUNTERS: [u8; 3] = [66, 135, 245];
const TARGET: [u8; 3] = [231, 76, 60];

/// Every series: (entity, legend name, colour, whether it is the target's).
const SERIES: &[(&str, &str, [u8; 3], bool)] = &[
    ("train/reward/hunters", "hunters' reward", HUNTERS, false),
    ("train/reward/target", "target's reward", TARGET, true),
    ("train/capture_rate", "capture rate", [46, 204, 113], false),
    ("train/loss/hunters", "hunters' loss", HUNTERS, false),
    ("train/loss/target", "target's loss", TARGET, true),
    (
        "train/mean_abs_q/hunters",
        "hunters' mean |Q|",
        HUNTERS,
        false,
    ),
    ("train/mean_abs_q/target", "target's mean |Q|", TARGET, true),
    ("train/epsilon/hunters", "hunters' epsilon", HUNTERS, false),
    ("train/epsilon/target", "target's epsilon", TARGET, true),
    (
        "train/kappa/cumulative_tau_a",
        "kappa, cumulative, tau-a",
        [155, 89, 182],
        false,
    ),
    (
        "train/kappa/cumulative_tau_b",
        "kappa, cumulative, tau-b",
        [200, 150, 230],
        false,
    ),
    (
        "train/kappa/window_tau_a",
        "kappa, windowed, tau-a",
        [230, 126, 34],
        false,
    ),
    (
        "train/kappa/window_tau_b",
        "kappa, windowed, tau-b",
        [241, 196, 15],
        false,
    ),
];

/// The curves' views, for the blueprint.
pub fn views() -> Grid {
    let plot = |name: &str, origin: &str| TimeSeriesView::new(name).with_origin(origin).into();
    Grid::new([
        plot("episode reward", "/train/reward"),
        plot(
            &format!("capture rate (last {CAPTURE_WINDOW})"),
            "/train/capture_rate",
        ),
        plot("loss", "/train/loss"),
        plot("mean |Q|", "/train/mean_abs_q"),
        plot("epsilon", "/train/epsilon"),
        plot("Kendall kappa", "/train/kappa"),
    ])
    .with_grid_columns(2)
}

/// The curves of one training recording, logged episode by episode.
pub struct Curves;

impl Curves {
    /// Declares the series (names and colours, static); `target` when the target learns.
    pub fn new(rec: &RecordingStream, target: bool) -> Result<Curves, ExportError> {
        for (entity, name, [r, g, b], of_target) in SERIES {
            if *of_target && !target {
                continue;
            }
            rr(rec.log_static(
                *entity,
                &SeriesLines::new()
                    .with_names([*name])
                    .with_colors([Color::from_rgb(*r, *g, *b)]),
            ))?;
        }
        Ok(Curves)
    }

    /// Logs episode `e`'s points at its end (`log_time_ns`), the capture rate up to it
    /// `rate`.
    pub fn episode(
        &mut self,
        rec: &RecordingStream,
        log_time_ns: u64,
        e: &TrainEpisode,
        rate: f64,
    ) -> Result<(), ExportError> {
        rec.reset_time();
        rec.set_time("sim_time", Duration::from_nanos(log_time_ns));
        rec.set_time_sequence("episode", i64::from(e.episode));
        let mut points: Vec<(&str, Option<f64>)> = vec![
            ("train/reward/hunters", Some(e.reward_total)),
            ("train/capture_rate", Some(rate)),
            ("train/loss/hunters", e.mean_loss),
            ("train/mean_abs_q/hunters", e.mean_abs_q),
            ("train/epsilon/hunters", Some(e.epsilon)),
            ("train/kappa/cumulative_tau_a", e.kappa_a),
            ("train/kappa/cumulative_tau_b", e.kappa_b),
            ("train/kappa/window_tau_a", e.kappa_window_a),
            ("train/kappa/window_tau_b", e.kappa_window_b),
        ];
        if let Some(t) = &e.target {
            points.extend([
                ("train/reward/target", Some(t.reward_total)),
                ("train/loss/target", t.mean_loss),
                ("train/mean_abs_q/target", t.mean_abs_q),
                ("train/epsilon/target", Some(1.0 - t.greedy_probability)),
            ]);
        }
        for (entity, value) in points {
            if let Some(v) = value {
                rr(rec.log(entity, &Scalars::new([v])))?;
            }
        }
        Ok(())
    }
}
