//! Pictures: bird's-eye scenario plots and line charts (PNG).

mod canvas;
mod chart;
mod scene_plot;
mod style;

pub use canvas::side_by_side;
pub use chart::{draw_charts, LineChart, Series, SERIES_COLORS};
pub use scene_plot::{render_scenario_with, PlotOptions, SampleOverlay};
