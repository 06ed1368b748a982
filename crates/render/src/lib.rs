//! NashFormer's pictures (PNG): bird's-eye scenario plots with joint samples coloured by
//! equilibrium, line charts, and pictures set side by side. plotters and png live here only.

mod canvas;
mod chart;
mod legend;
mod scene_plot;
mod style;

pub use canvas::side_by_side;
pub use chart::{draw_charts, LineChart, Series, SERIES_COLORS};
pub use scene_plot::{render_scenario_with, PlotOptions, SampleOverlay};
