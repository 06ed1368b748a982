//! Line charts (PNG): several panels side by side, each with its own series, axes and legend.

use std::path::Path;

use anyhow::anyhow;
use plotters::prelude::*;

use super::canvas::{fonts_available, Canvas, FONT, SUPERSAMPLE};

/// One line of a chart.
#[derive(Debug, Clone)]
pub struct Series {
    /// Legend text.
    pub name: String,
    /// Line colour.
    pub color: RGBColor,
    /// Dashed instead of solid.
    pub dashed: bool,
    /// (x, y) points in drawing order; non-finite points are skipped.
    pub points: Vec<(f64, f64)>,
}

/// One panel.
#[derive(Debug, Clone)]
pub struct LineChart {
    /// Title above the panel.
    pub title: String,
    /// Horizontal axis label.
    pub x_label: String,
    /// Vertical axis label.
    pub y_label: String,
    /// The lines.
    pub series: Vec<Series>,
    /// Put the legend in the lower right corner (for rising curves) instead of the upper right.
    pub legend_lower: bool,
    /// Clip the vertical axis here (e.g. to see a loss's tail past its first steps).
    pub y_max: Option<f64>,
}

/// Colours of the charts' lines, in order.
pub const SERIES_COLORS: [RGBColor; 6] = [
    RGBColor(120, 120, 120),
    RGBColor(200, 60, 40),
    RGBColor(30, 110, 190),
    RGBColor(0, 140, 110),
    RGBColor(150, 80, 170),
    RGBColor(230, 150, 0),
];

fn range(values: impl Iterator<Item = f64>) -> (f64, f64) {
    let (lo, hi) = values.filter(|v| v.is_finite()).fold((f64::MAX, f64::MIN), |(lo, hi), v| (lo.min(v), hi.max(v)));
    if lo > hi {
        return (0.0, 1.0);
    }
    let pad = ((hi - lo) * 0.08).max(1e-3 * hi.abs().max(1.0));
    (lo - pad, hi + pad)
}

/// Draws the panels left to right, each `panel_width x height` pixels, to a PNG.
pub fn draw_charts(charts: &[LineChart], panel_width: u32, height: u32, path: &Path) -> anyhow::Result<()> {
    let n = charts.len().max(1) as u32;
    let mut canvas = Canvas::new(panel_width * n, height);
    let text = fonts_available();
    let s = SUPERSAMPLE as i32;
    let err = |e: &dyn std::fmt::Display| anyhow!("drawing a chart: {e}");
    canvas.draw(|root| {
        root.fill(&WHITE).map_err(|e| err(&e))?;
        let panels = root.split_evenly((1, charts.len().max(1)));
        for (chart, area) in charts.iter().zip(&panels) {
            let points =
                || chart.series.iter().flat_map(|s| s.points.iter()).filter(|p| p.0.is_finite() && p.1.is_finite());
            let (x0, x1) = range(points().map(|p| p.0));
            // With a cap, the padding comes from the points under it (a few huge first
            // losses must not stretch the axis below the rest either).
            let cap = chart.y_max.filter(|m| m.is_finite()).unwrap_or(f64::INFINITY);
            let (y0, y1) = match points().any(|p| p.1 <= cap) {
                true => range(points().map(|p| p.1).filter(|y| *y <= cap)),
                false => range(points().map(|p| p.1)),
            };
            let mut builder = ChartBuilder::on(area);
            builder.margin(12 * s);
            if text {
                builder.caption(&chart.title, (FONT, 17 * s)).x_label_area_size(36 * s).y_label_area_size(52 * s);
            }
            let mut ctx = builder.build_cartesian_2d(x0..x1, y0..y1).map_err(|e| err(&e))?;
            let mut mesh = ctx.configure_mesh();
            mesh.light_line_style(RGBColor(235, 235, 235)).bold_line_style(RGBColor(215, 215, 215));
            if text {
                mesh.x_desc(&chart.x_label)
                    .y_desc(&chart.y_label)
                    .label_style((FONT, 13 * s))
                    .axis_desc_style((FONT, 14 * s))
                    .x_labels(8)
                    .x_label_formatter(&|v| format!("{v}"))
                    .y_labels(7);
            } else {
                mesh.x_labels(0).y_labels(0);
            }
            mesh.draw().map_err(|e| err(&e))?;
            for series in &chart.series {
                let style = ShapeStyle { color: series.color.to_rgba(), filled: false, stroke_width: (2 * s) as u32 };
                let pts: Vec<(f64, f64)> = series
                    .points
                    .iter()
                    .filter(|p| p.0.is_finite() && p.1.is_finite())
                    .map(|&(x, y)| (x, y.min(y1)))
                    .collect();
                let drawn = if series.dashed {
                    ctx.draw_series(DashedLineSeries::new(pts.clone(), 9 * s, 5 * s, style)).map_err(|e| err(&e))?
                } else {
                    ctx.draw_series(LineSeries::new(pts.clone(), style)).map_err(|e| err(&e))?
                };
                if text {
                    drawn
                        .label(&series.name)
                        .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 22 * s, y)], style));
                }
                if pts.len() <= 12 {
                    ctx.draw_series(pts.iter().map(|&p| Circle::new(p, 3 * s, series.color.filled())))
                        .map_err(|e| err(&e))?;
                }
            }
            if text {
                ctx.configure_series_labels()
                    .background_style(WHITE.mix(0.85))
                    .border_style(RGBColor(200, 200, 200))
                    .label_font((FONT, 13 * s))
                    .legend_area_size(30 * s)
                    .position(if chart.legend_lower {
                        SeriesLabelPosition::LowerRight
                    } else {
                        SeriesLabelPosition::UpperRight
                    })
                    .draw()
                    .map_err(|e| err(&e))?;
            }
        }
        Ok(())
    })?;
    canvas.save_png(path)
}
