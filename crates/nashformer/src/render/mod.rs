//! Pictures: bird's-eye scenario plots (PNG).

mod canvas;
mod scene_plot;
mod style;

pub use scene_plot::{render_scenario_with, PlotOptions, SampleOverlay};
