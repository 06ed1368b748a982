//! The scene picture's legend: only what the picture shows, top right.

use plotters::element::DashedPathElement;
use plotters::prelude::*;

use super::canvas::SUPERSAMPLE;
use super::scene_plot::{plot_err, stroke, text_style};
use super::style::*;

type Area<'a> = DrawingArea<BitMapBackend<'a>, plotters::coord::Shift>;

/// How an entry is drawn.
#[derive(Debug, Clone, Copy)]
pub enum Mark {
    /// A filled box (agents).
    Box(RGBColor),
    /// An outlined box (the SDC).
    Outline(RGBColor),
    /// A solid then a dashed line (history / future).
    HistoryFuture(RGBColor),
    /// A line of this width in pixels.
    Line(RGBColor, f64),
    /// A filled polygon with an edge (crosswalks, speed bumps).
    Patch(RGBColor, RGBColor),
    /// Dots in a row (stop signs).
    Dots(&'static [RGBColor]),
    /// Squares in a row (signal states).
    Squares(&'static [RGBColor]),
}

/// One legend line.
#[derive(Debug, Clone)]
pub struct Entry {
    /// The text.
    pub label: String,
    /// Its mark.
    pub mark: Mark,
}

impl Entry {
    /// An entry.
    pub fn new(label: impl Into<String>, mark: Mark) -> Self {
        Self { label: label.into(), mark }
    }
}

/// The legend's width (final pixels).
pub const WIDTH: u32 = 290;

/// The legend's height for `n` entries (final pixels).
pub fn height(n: usize) -> u32 {
    20 * n as u32 + 12
}

/// Draws `entries` in a white box whose top-left corner is at final pixel `at`.
pub fn draw_legend(root: &Area, entries: &[Entry], at: (u32, u32)) -> anyhow::Result<()> {
    let s = f64::from(SUPERSAMPLE);
    let px = |v: f64| (v * s) as i32;
    let (left, top) = ((at.0 * SUPERSAMPLE) as i32, (at.1 * SUPERSAMPLE) as i32);
    let x0 = left + px(10.0);
    let line_h = px(20.0);
    let sample = px(28.0);
    let bottom = top + (height(entries.len()) * SUPERSAMPLE) as i32;
    root.draw(&Rectangle::new(
        [(left, top), (left + (WIDTH * SUPERSAMPLE) as i32, bottom)],
        ShapeStyle { color: WHITE.mix(0.92), filled: true, stroke_width: 0 },
    ))
    .map_err(plot_err)?;
    let mut y = top + px(6.0);
    for entry in entries {
        let mid = y + line_h / 2;
        let (l, r) = (x0, x0 + sample);
        match entry.mark {
            Mark::Box(c) => {
                root.draw(&Rectangle::new([(l, mid - px(5.0)), (r, mid + px(5.0))], c.filled())).map_err(plot_err)?
            }
            Mark::Outline(c) => root
                .draw(&Rectangle::new([(l, mid - px(5.0)), (r, mid + px(5.0))], stroke(c, 2.0)))
                .map_err(plot_err)?,
            Mark::HistoryFuture(c) => {
                root.draw(&PathElement::new(vec![(l, mid), (l + sample / 2 - 2, mid)], stroke(c, 2.0)))
                    .map_err(plot_err)?;
                root.draw(&DashedPathElement::new(
                    vec![(l + sample / 2 + 2, mid), (r, mid)],
                    px(4.0),
                    px(3.0),
                    stroke(c, 2.0),
                ))
                .map_err(plot_err)?;
            }
            Mark::Line(c, width) => {
                root.draw(&PathElement::new(vec![(l, mid), (r, mid)], stroke(c, width))).map_err(plot_err)?
            }
            Mark::Patch(fill, edge) => {
                root.draw(&Rectangle::new([(l, mid - px(5.0)), (r, mid + px(5.0))], fill.filled()))
                    .map_err(plot_err)?;
                root.draw(&Rectangle::new([(l, mid - px(5.0)), (r, mid + px(5.0))], stroke(edge, 1.0)))
                    .map_err(plot_err)?;
            }
            Mark::Squares(colors) => {
                let step = sample / colors.len().max(1) as i32;
                for (i, &c) in colors.iter().enumerate() {
                    let (x, half) = (l + step / 2 + step * i as i32, px(4.0));
                    let corners = [(x - half, mid - half), (x + half, mid + half)];
                    root.draw(&Rectangle::new(corners, c.filled())).map_err(plot_err)?;
                    root.draw(&Rectangle::new(corners, stroke(OUTLINE, 0.8))).map_err(plot_err)?;
                }
            }
            Mark::Dots(colors) => {
                let step = sample / colors.len().max(1) as i32;
                for (i, &c) in colors.iter().enumerate() {
                    let at = (l + step / 2 + step * i as i32, mid);
                    root.draw(&Circle::new(at, px(4.0), c.filled())).map_err(plot_err)?;
                    root.draw(&Circle::new(at, px(4.0), stroke(OUTLINE, 0.6))).map_err(plot_err)?;
                }
            }
        }
        let style = text_style(14.0, TEXT);
        root.draw(&Text::new(entry.label.clone(), (r + px(8.0), mid - px(8.0)), style)).map_err(plot_err)?;
        y += line_h;
    }
    Ok(())
}
