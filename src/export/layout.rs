//! The blueprints of an export: a run's (the map beside a grid of plots) and a training
//! recording's (the map beside its curves, the time panel on `episode`).

use rerun::blueprint::components::PlayState;
use rerun::blueprint::{
    Blueprint, Grid, Horizontal, Spatial2DView, TextLogView, TimePanel, TimeSeriesView, Vertical,
};

/// The time panel on `timeline`, paused: a recorded file opens still, where the viewer puts
/// the cursor, and plays when asked.
pub(crate) fn time_panel(timeline: &str) -> TimePanel {
    TimePanel::new()
        .with_timeline(timeline)
        .with_play_state(PlayState::Paused)
}

/// The layout of a training recording: the map beside the curves, on the `episode` timeline.
pub fn training_blueprint() -> Blueprint {
    Blueprint::new(Horizontal::new([
        Spatial2DView::new("map").with_origin("/map").into(),
        Vertical::new([
            super::train::views().into(),
            TextLogView::new("outcomes").with_origin("/episode").into(),
        ])
        .with_row_shares([4.0, 1.0])
        .into(),
    ]))
    .with_time_panel(time_panel("episode"))
}

/// The layout of a run: the map beside a grid of plots, the outcomes below them.
pub fn blueprint() -> Blueprint {
    let plot = |name: &str, origin: &str| TimeSeriesView::new(name).with_origin(origin).into();
    Blueprint::new(Horizontal::new([
        Spatial2DView::new("map").with_origin("/map").into(),
        Vertical::new([
            Grid::new([
                plot("packet delay (s)", "/plots/delay"),
                plot("belief age of the target (s)", "/plots/belief_age"),
                plot("delta, Eq. 7 (s)", "/plots/delta_paper"),
                plot("running payoff terms", "/plots/payoff"),
                plot("reward", "/plots/reward"),
                plot("disturbance", "/plots/disturbance"),
                plot("commands", "/plots/command"),
                plot("per-episode payoffs", "/episode/payoff"),
                plot("episode reward", "/episode/reward"),
                plot("episode length (slots)", "/episode/slots"),
            ])
            .with_grid_columns(2)
            .into(),
            TextLogView::new("outcomes").with_origin("/episode").into(),
        ])
        .with_row_shares([4.0, 1.0])
        .into(),
    ]))
    .with_time_panel(time_panel("slot"))
}
