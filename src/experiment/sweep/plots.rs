//! The dose-response figures of a sweep: per numeric factor and response, each treatment's mean
//! over seeds at every level (the other factors averaged) with the seeds' range as a band; the
//! x ticks are the levels themselves, a rate's axis is [0, 1]. Pure SVG text (plotters), the
//! same bytes for the same numbers.

use std::path::Path;

use plotters::prelude::*;

use super::analysis::Data;
use super::{Response, Sweep};
use crate::experiment::paper::{PaperError, add};

use crate::learn::paper::plots::PALETTE;

/// The responses drawn against each numeric factor.
const DRAWN: [Response; 4] = [
    Response::CaptureRate,
    Response::CollisionRate,
    Response::EscapeRate,
    Response::CaptureTime,
];

/// One treatment's line: (level, mean, min, max) over seeds.
pub(super) struct Line {
    pub label: String,
    pub points: Vec<(f64, f64, f64, f64)>,
}

/// Per treatment, the per-seed mean over the conditions at each level of factor `fi`.
fn lines(s: &Sweep, d: &Data, r: Response, fi: usize, x: &[f64]) -> Vec<Line> {
    let mut out = Vec::new();
    for (t, tr) in s.exp.treatments.iter().enumerate() {
        let mut points = Vec::new();
        for (k, &xv) in x.iter().enumerate() {
            let per_seed: Vec<f64> = (0..s.exp.seeds.len())
                .filter_map(|seed| {
                    let v: Vec<f64> = s
                        .conditions
                        .iter()
                        .enumerate()
                        .filter(|(_, c)| c[fi] == k)
                        .filter_map(|(ci, _)| d.get(r, t, ci, seed))
                        .collect();
                    crate::learn::stats::mean(&v)
                })
                .collect();
            if let Some(m) = crate::learn::stats::mean(&per_seed) {
                let lo = per_seed.iter().copied().fold(f64::INFINITY, f64::min);
                let hi = per_seed.iter().copied().fold(f64::NEG_INFINITY, f64::max);
                points.push((xv, m, lo, hi));
            }
        }
        // Drawn in the order of the levels' values, whatever the file's order.
        points.sort_by(|a, b| a.0.total_cmp(&b.0));
        if !points.is_empty() {
            out.push(Line {
                label: tr.name.clone(),
                points,
            });
        }
    }
    out
}

/// The y range: [0, 1] for a rate; otherwise the data's, padded, never of zero height.
fn y_range(r: Response, lines: &[Line]) -> (f64, f64) {
    if r.is_rate() {
        return (0.0, 1.0);
    }
    let lo = lines
        .iter()
        .flat_map(|l| l.points.iter().map(|p| p.2))
        .fold(f64::INFINITY, f64::min);
    let hi = lines
        .iter()
        .flat_map(|l| l.points.iter().map(|p| p.3))
        .fold(f64::NEG_INFINITY, f64::max);
    let pad = ((hi - lo) * 0.05).max(hi.abs().max(1.0) * 0.05);
    (lo - pad, hi + pad)
}

/// An SVG of `lines` against the levels `x` (ticks at the levels); None when there is nothing
/// to draw.
pub(super) fn dose_svg(
    title: &str,
    x_label: &str,
    r: Response,
    x: &[f64],
    lines: &[Line],
) -> Option<String> {
    if lines.is_empty() || x.len() < 2 {
        return None;
    }
    let x_lo = x.iter().copied().fold(f64::INFINITY, f64::min);
    let x_hi = x.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let span = (x_hi - x_lo).max(1e-9);
    let (y_lo, y_hi) = y_range(r, lines);
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (900, 520)).into_drawing_area();
        root.fill(&WHITE).ok()?;
        let xs = (x_lo - 0.03 * span)..(x_hi + 0.03 * span);
        let mut chart = ChartBuilder::on(&root)
            .caption(title, ("sans-serif", 18))
            .margin(12)
            .x_label_area_size(36)
            .y_label_area_size(60)
            .build_cartesian_2d(xs, y_lo..y_hi)
            .ok()?;
        chart
            .configure_mesh()
            .x_desc(x_label)
            .y_desc(r.name())
            .x_labels(0)
            .light_line_style(WHITE.mix(0.0))
            .draw()
            .ok()?;
        ticks(&root, &chart, x, y_lo)?;
        for (i, l) in lines.iter().enumerate() {
            draw_line(&mut chart, l, PALETTE[i % PALETTE.len()])?;
        }
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK.mix(0.3))
            .position(SeriesLabelPosition::UpperRight)
            .draw()
            .ok()?;
        root.present().ok()?;
    }
    Some(svg)
}

type Chart<'a, 'b> = ChartContext<
    'a,
    SVGBackend<'b>,
    Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>,
>;

/// The x ticks at the levels themselves (plotters' own ticks would fall between them).
fn ticks(
    root: &DrawingArea<SVGBackend, plotters::coord::Shift>,
    chart: &Chart,
    x: &[f64],
    y_lo: f64,
) -> Option<()> {
    let integers = x.iter().all(|v| v.fract() == 0.0);
    let style = ("sans-serif", 12).into_text_style(root).color(&BLACK);
    for &v in x {
        let (px, py) = chart.backend_coord(&(v, y_lo));
        let label = if integers {
            format!("{v:.0}")
        } else {
            format!("{v}")
        };
        root.draw(&PathElement::new(
            vec![(px, py), (px, py + 5)],
            BLACK.stroke_width(1),
        ))
        .ok()?;
        let w = 7 * label.len() as i32 / 2;
        root.draw(&Text::new(label, (px - w, py + 8), style.clone()))
            .ok()?;
    }
    Some(())
}

/// One treatment: the seeds' band, the mean line with its legend entry, a dot per level.
fn draw_line(chart: &mut Chart, l: &Line, color: RGBColor) -> Option<()> {
    let mut band: Vec<(f64, f64)> = l.points.iter().map(|p| (p.0, p.3)).collect();
    band.extend(l.points.iter().rev().map(|p| (p.0, p.2)));
    chart
        .draw_series(std::iter::once(Polygon::new(band, color.mix(0.15))))
        .ok()?;
    chart
        .draw_series(LineSeries::new(
            l.points.iter().map(|p| (p.0, p.1)),
            color.stroke_width(2),
        ))
        .ok()?
        .label(l.label.clone())
        .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], color.stroke_width(2)));
    chart
        .draw_series(
            l.points
                .iter()
                .map(|p| Circle::new((p.0, p.1), 3, color.filled())),
        )
        .ok()?;
    Some(())
}

/// Writes `sweep.rrd`: the dose-response series of every numeric factor and drawn response
/// (needs the `rerun` feature; None without it, or without a numeric factor).
#[cfg(feature = "rerun")]
pub(super) fn write_rrd(
    dir: &Path,
    s: &Sweep,
    d: &Data,
    plan_digest: &str,
) -> Result<Option<std::path::PathBuf>, PaperError> {
    use crate::export::sweep::{DoseSeries, export_sweep};
    let mut series = Vec::new();
    for (fi, f) in s.exp.factors.iter().enumerate() {
        let Some(x) = f.values() else { continue };
        for r in DRAWN {
            for l in lines(s, d, r, fi, &x) {
                series.push(DoseSeries {
                    factor: f.name.clone(),
                    response: r.name().into(),
                    treatment: l.label,
                    points: l.points,
                });
            }
        }
    }
    if series.is_empty() {
        return Ok(None);
    }
    let out = dir.join("sweep.rrd");
    export_sweep(&out, plan_digest, &series).map_err(|e| PaperError::Step {
        what: format!("cannot write {}", out.display()),
        source: Box::new(e),
    })?;
    Ok(Some(out))
}

/// Without the `rerun` feature there is no sweep.rrd.
#[cfg(not(feature = "rerun"))]
pub(super) fn write_rrd(
    _: &Path,
    _: &Sweep,
    _: &Data,
    _: &str,
) -> Result<Option<std::path::PathBuf>, PaperError> {
    Ok(None)
}

/// Writes `dose-{factor}-{response}.svg` for every numeric factor and drawn response; returns
/// (title, file name) of each.
pub(super) fn write_figures(
    (dir, files): (&Path, &mut crate::record::FileSet),
    s: &Sweep,
    d: &Data,
) -> Result<Vec<(String, String)>, PaperError> {
    let mut out = Vec::new();
    for (fi, f) in s.exp.factors.iter().enumerate() {
        let Some(x) = f.values() else { continue };
        for r in DRAWN {
            let ls = lines(s, d, r, fi, &x);
            let title = format!("{}: {} against {}", s.exp.name, r.name(), f.name);
            if let Some(svg) = dose_svg(&title, &f.name, r, &x, &ls) {
                let name = format!("dose-{}-{}.svg", f.name, r.name());
                add(files, &dir.join(&name), svg.as_bytes())?;
                out.push((title, name));
            }
        }
    }
    Ok(out)
}
