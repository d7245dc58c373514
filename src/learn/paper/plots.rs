//! The report's figures: one SVG per Fig. 3 curve panel (episode reward and consistency, per
//! delay model), every cell's mean over seeds as a line and the seeds' range as a band. Pure:
//! returns the SVG text (plotters' SVG backend, no font or system library), the same bytes for
//! the same curves.

use plotters::prelude::*;

/// One line of a panel: a cell's curve in every seed (each the same length, one value per
/// plotted episode).
#[derive(Debug, Clone)]
pub struct Series {
    pub label: String,
    /// 0, 1, 2, ... picks the colour.
    pub color_index: usize,
    /// Drawn lighter (the baseline DQN beside the modified one).
    pub light: bool,
    /// The plotted episodes.
    pub episodes: Vec<u32>,
    /// Per seed, one value per plotted episode.
    pub seeds: Vec<Vec<f64>>,
}

/// The colours of the report figures (the sweep's dose-response figures use them too).
pub const PALETTE: [RGBColor; 6] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
];

/// Mean, min and max across seeds at each plotted episode.
fn envelope(s: &Series) -> Vec<(f64, f64, f64, f64)> {
    s.episodes
        .iter()
        .enumerate()
        .map(|(k, &e)| {
            let v: Vec<f64> = s.seeds.iter().filter_map(|c| c.get(k).copied()).collect();
            let n = v.len().max(1) as f64;
            let mean = v.iter().sum::<f64>() / n;
            let lo = v.iter().copied().fold(f64::INFINITY, f64::min);
            let hi = v.iter().copied().fold(f64::NEG_INFINITY, f64::max);
            (f64::from(e), mean, lo, hi)
        })
        .collect()
}

/// An SVG of `series` with a title and a y-axis label; None when there is nothing to draw or
/// drawing fails.
pub fn panel_svg(title: &str, y_label: &str, series: &[Series]) -> Option<String> {
    let env: Vec<Vec<(f64, f64, f64, f64)>> = series.iter().map(envelope).collect();
    let pts = env.iter().flatten();
    let x_max = pts.clone().map(|p| p.0).fold(0.0f64, f64::max).max(1.0);
    let y_lo = pts
        .clone()
        .map(|p| p.2)
        .filter(|v| v.is_finite())
        .fold(f64::INFINITY, f64::min);
    let y_hi = pts
        .map(|p| p.3)
        .filter(|v| v.is_finite())
        .fold(f64::NEG_INFINITY, f64::max);
    if !(y_lo.is_finite() && y_hi.is_finite()) {
        return None;
    }
    let pad = ((y_hi - y_lo) * 0.05).max(1e-6);
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (900, 520)).into_drawing_area();
        root.fill(&WHITE).ok()?;
        let mut chart = ChartBuilder::on(&root)
            .caption(title, ("sans-serif", 18))
            .margin(12)
            .x_label_area_size(36)
            .y_label_area_size(60)
            .build_cartesian_2d(0.0..x_max, (y_lo - pad)..(y_hi + pad))
            .ok()?;
        chart
            .configure_mesh()
            .x_desc("episode")
            .y_desc(y_label)
            .light_line_style(WHITE.mix(0.0))
            .draw()
            .ok()?;
        for (s, e) in series.iter().zip(&env) {
            let base = PALETTE[s.color_index % PALETTE.len()];
            let color = if s.light {
                base.mix(0.5)
            } else {
                base.mix(1.0)
            };
            if s.seeds.len() > 1 {
                let mut band: Vec<(f64, f64)> = e.iter().map(|p| (p.0, p.3)).collect();
                band.extend(e.iter().rev().map(|p| (p.0, p.2)));
                chart
                    .draw_series(std::iter::once(Polygon::new(band, base.mix(0.15))))
                    .ok()?;
            }
            chart
                .draw_series(LineSeries::new(
                    e.iter().map(|p| (p.0, p.1)),
                    color.stroke_width(if s.light { 1 } else { 2 }),
                ))
                .ok()?
                .label(s.label.clone())
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 18, y)], color.stroke_width(2))
                });
        }
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK.mix(0.3))
            .position(SeriesLabelPosition::LowerRight)
            .draw()
            .ok()?;
        root.present().ok()?;
    }
    Some(svg)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_panel_is_an_svg_with_its_lines_band_and_legend() {
        let s = Series {
            label: "tau 0 modified".into(),
            color_index: 0,
            light: false,
            episodes: vec![0, 10, 20],
            seeds: vec![vec![0.1, 0.2, 0.3], vec![0.3, 0.4, 0.5]],
        };
        let svg = panel_svg("reward", "reward", std::slice::from_ref(&s)).expect("drawn");
        assert!(svg.starts_with("<svg") && svg.trim_end().ends_with("</svg>"));
        assert!(svg.contains("tau 0 modified") && svg.contains("<polygon"));
        assert_eq!(panel_svg("reward", "reward", &[s]).expect("drawn"), svg);
        assert!(panel_svg("empty", "y", &[]).is_none());
    }
}
