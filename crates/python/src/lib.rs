//! The `nashformer._native` extension: the Rust crates' WOMD reading, metrics and game
//! module for Python (the `nashformer` package re-exports it; docs/python.md).

mod arrays;
mod errors;
mod game;
mod json;
mod metrics;
mod scenario;
mod selection;
mod tokens;

use pyo3::prelude::*;

// mimalloc for the extension's own allocations (Python's are its own): the metrics'
// per-scene tracks are many short-lived vectors, and the system allocator took about a
// tenth of `womd_metrics`' time on real scenes (docs/python.md).
#[global_allocator]
static ALLOCATOR: mimalloc::MiMalloc = mimalloc::MiMalloc;

/// The extension module.
#[pymodule]
fn _native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("ScenarioError", m.py().get_type::<errors::ScenarioError>())?;
    m.add_class::<scenario::Scenario>()?;
    m.add_class::<scenario::MapPolylines>()?;
    m.add_class::<scenario::TrafficLights>()?;
    m.add_class::<scenario::ScenarioIterator>()?;
    m.add_class::<game::MeanShiftResult>()?;
    m.add_class::<game::UtilityModel>()?;
    m.add_function(wrap_pyfunction!(scenario::read_scenarios, m)?)?;
    m.add_function(wrap_pyfunction!(scenario::_scenario_from_bytes, m)?)?;
    m.add_function(wrap_pyfunction!(tokens::tokenize, m)?)?;
    m.add_function(wrap_pyfunction!(metrics::womd_metrics, m)?)?;
    m.add_function(wrap_pyfunction!(metrics::womd_metrics_from_files, m)?)?;
    m.add_function(wrap_pyfunction!(game::mean_shift, m)?)?;
    m.add_function(wrap_pyfunction!(game::nearest_lne_labels, m)?)?;
    m.add_function(wrap_pyfunction!(game::target_histogram, m)?)?;
    m.add_function(wrap_pyfunction!(game::predicted_histogram, m)?)?;
    m.add_function(wrap_pyfunction!(game::coverage_loss, m)?)?;
    m.add_function(wrap_pyfunction!(selection::nes_select, m)?)?;
    m.add_function(wrap_pyfunction!(selection::nms_select, m)?)?;
    m.add_function(wrap_pyfunction!(selection::fps_select, m)?)?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
