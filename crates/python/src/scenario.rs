//! `read_scenarios`: WOMD `Scenario` and `tf.Example` TFRecord files to scenarios whose
//! tracks, map and signals are NumPy arrays.

use std::path::PathBuf;

use nashformer_scene::{
    decode_scenario, encode_scenario, MapFeatureKind, ReadOptions, RecordLocation, Scenario as RustScenario,
    ScenarioReader,
};
use numpy::PyArrayDyn;
use pyo3::prelude::*;
use pyo3::types::{PyBytes, PyDict};

use crate::arrays::to_numpy;
use crate::errors::{app_error, scene_error};

/// The map kinds, in the order `map_polylines` lists them.
pub const MAP_KINDS: [&str; 7] = ["lane", "road_line", "road_edge", "stop_sign", "crosswalk", "speed_bump", "driveway"];

/// The channels of `Scenario.tracks`.
pub const TRACK_CHANNELS: usize = 10;

/// One scenario. Arrays are built when an attribute is read (each read builds a new one).
#[pyclass(module = "nashformer", frozen, name = "Scenario")]
pub struct Scenario {
    /// The scenario as the Rust crates hold it (for `tokenize` and the utility model).
    pub inner: RustScenario,
}

/// One map kind's features as flat arrays: feature `f`'s points are
/// `points[offsets[f]:offsets[f + 1]]`.
#[pyclass(module = "nashformer", frozen, get_all)]
pub struct MapPolylines {
    /// Feature ids, int64 `[F]`.
    pub ids: Py<PyArrayDyn<i64>>,
    /// WOMD type codes (`lane.type`, `road_line.type`, `road_edge.type`; 0 for the others), int32 `[F]`.
    pub types: Py<PyArrayDyn<i32>>,
    /// Where each feature's points start, int64 `[F + 1]`.
    pub offsets: Py<PyArrayDyn<i64>>,
    /// The points (x, y, z), float64 `[P, 3]`; polygons are not closed.
    pub points: Py<PyArrayDyn<f64>>,
}

/// Traffic-signal states: one row per controlled lane and step.
#[pyclass(module = "nashformer", frozen, get_all)]
pub struct TrafficLights {
    /// The step, int32 `[L]`.
    pub step: Py<PyArrayDyn<i32>>,
    /// The controlled lane's feature id, int64 `[L]`.
    pub lane: Py<PyArrayDyn<i64>>,
    /// WOMD's signal state code (0 unknown ... 8 flashing caution), int32 `[L]`.
    pub state: Py<PyArrayDyn<i32>>,
    /// The lane's stop point (x, y, z), float64 `[L, 3]`.
    pub stop_point: Py<PyArrayDyn<f64>>,
}

fn type_code(kind: &MapFeatureKind) -> i32 {
    match kind {
        MapFeatureKind::Lane(l) => l.lane_type,
        MapFeatureKind::RoadLine(l) => l.line_type,
        MapFeatureKind::RoadEdge(e) => e.edge_type,
        _ => 0,
    }
}

#[pymethods]
impl Scenario {
    /// The scenario's id.
    #[getter]
    fn id(&self) -> &str {
        &self.inner.id
    }

    /// Time of every step (s), float64 `[T]`.
    #[getter]
    fn timestamps<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
        to_numpy(py, &[self.inner.timestamps.len()], self.inner.timestamps.clone())
    }

    /// The current step: steps `0..=current_time_index` are history.
    #[getter]
    fn current_time_index(&self) -> usize {
        self.inner.current_time_index
    }

    /// Each track's id, int64 `[N]`.
    #[getter]
    fn track_ids<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArrayDyn<i64>>> {
        let ids = self.inner.tracks.iter().map(|t| i64::from(t.id)).collect();
        to_numpy(py, &[self.inner.tracks.len()], ids)
    }

    /// Each track's WOMD object type code (0 unset, 1 vehicle, 2 pedestrian, 3 cyclist,
    /// 4 other), int32 `[N]`.
    #[getter]
    fn object_types<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArrayDyn<i32>>> {
        let types = self.inner.tracks.iter().map(|t| t.object_type.code()).collect();
        to_numpy(py, &[self.inner.tracks.len()], types)
    }

    /// Every track's states, float64 `[N, T, 10]`: center x, y, z (m), length, width,
    /// height (m), heading (rad), velocity x, y (m/s), valid (1.0 or 0.0).
    #[getter]
    fn tracks<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
        let n_steps = self.inner.n_steps();
        let mut out = Vec::with_capacity(self.inner.tracks.len() * n_steps * TRACK_CHANNELS);
        for track in &self.inner.tracks {
            for s in &track.states {
                out.extend_from_slice(&[
                    s.x,
                    s.y,
                    s.z,
                    f64::from(s.length),
                    f64::from(s.width),
                    f64::from(s.height),
                    f64::from(s.heading),
                    f64::from(s.vx),
                    f64::from(s.vy),
                    f64::from(u8::from(s.valid)),
                ]);
            }
        }
        to_numpy(py, &[self.inner.tracks.len(), n_steps, TRACK_CHANNELS], out)
    }

    /// Whether each track was observed at each step, bool `[N, T]`.
    #[getter]
    fn valid<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArrayDyn<bool>>> {
        let valid = self.inner.tracks.iter().flat_map(|t| t.states.iter().map(|s| s.valid)).collect();
        to_numpy(py, &[self.inner.tracks.len(), self.inner.n_steps()], valid)
    }

    /// Index into the tracks of the self-driving car, if known.
    #[getter]
    fn sdc_track_index(&self) -> Option<usize> {
        self.inner.sdc_track_index
    }

    /// The track indices WOMD asks to predict, int64 `[P]`.
    #[getter]
    fn tracks_to_predict<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArrayDyn<i64>>> {
        let t = &self.inner.tracks_to_predict;
        to_numpy(py, &[t.len()], t.iter().map(|r| r.track_index as i64).collect())
    }

    /// The WOMD difficulty of each track to predict, int32 `[P]`.
    #[getter]
    fn predict_difficulty<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArrayDyn<i32>>> {
        let t = &self.inner.tracks_to_predict;
        to_numpy(py, &[t.len()], t.iter().map(|r| r.difficulty).collect())
    }

    /// Track ids of the interacting agents (two in WOMD's interactive split), int64 `[Q]`.
    #[getter]
    fn objects_of_interest<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArrayDyn<i64>>> {
        let ids = &self.inner.objects_of_interest;
        to_numpy(py, &[ids.len()], ids.iter().map(|&i| i64::from(i)).collect())
    }

    /// The interactive pair to predict jointly, as track indices (the objects of interest,
    /// else the two tracks to predict chosen as `nashformer` does); `None` when the
    /// scenario has none.
    #[getter]
    fn target_pair(&self) -> Option<(usize, usize)> {
        nashformer_scene::target_pair(&self.inner).ok().map(|[a, b]| (a, b))
    }

    /// The map by kind: a dict from `lane`, `road_line`, `road_edge`, `stop_sign`,
    /// `crosswalk`, `speed_bump` and `driveway` (always all seven) to [`MapPolylines`];
    /// a stop sign's one point is its position. Features keep the file's order.
    #[getter]
    fn map_polylines<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let dict = PyDict::new(py);
        for kind in MAP_KINDS {
            let (mut ids, mut types, mut offsets, mut points) = (Vec::new(), Vec::new(), vec![0i64], Vec::new());
            for feature in self.inner.map_features.iter().filter(|f| f.kind.name() == kind) {
                ids.push(feature.id);
                types.push(type_code(&feature.kind));
                points.extend(feature.kind.points().iter().flat_map(|p| [p.x, p.y, p.z]));
                offsets.push((points.len() / 3) as i64);
            }
            let n_points = points.len() / 3;
            let polylines = MapPolylines {
                ids: to_numpy(py, &[ids.len()], ids)?.unbind(),
                types: to_numpy(py, &[types.len()], types)?.unbind(),
                offsets: to_numpy(py, &[offsets.len()], offsets)?.unbind(),
                points: to_numpy(py, &[n_points, 3], points)?.unbind(),
            };
            dict.set_item(kind, Py::new(py, polylines)?)?;
        }
        Ok(dict)
    }

    /// The traffic signals of every step.
    #[getter]
    fn traffic_lights(&self, py: Python<'_>) -> PyResult<Py<TrafficLights>> {
        let (mut step, mut lane, mut state, mut stop_point) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
        for (t, dynamic) in self.inner.dynamic_map_states.iter().enumerate() {
            for s in &dynamic.lane_states {
                step.push(t as i32);
                lane.push(s.lane);
                state.push(s.state);
                stop_point.extend_from_slice(&[s.stop_point.x, s.stop_point.y, s.stop_point.z]);
            }
        }
        let n = step.len();
        let lights = TrafficLights {
            step: to_numpy(py, &[n], step)?.unbind(),
            lane: to_numpy(py, &[n], lane)?.unbind(),
            state: to_numpy(py, &[n], state)?.unbind(),
            stop_point: to_numpy(py, &[n, 3], stop_point)?.unbind(),
        };
        Py::new(py, lights)
    }

    /// Pickling: the scenario as `Scenario` proto bytes (for `DataLoader` workers).
    fn __reduce__<'py>(&self, py: Python<'py>) -> PyResult<(Bound<'py, PyAny>, (Bound<'py, PyBytes>,))> {
        let rebuild = py.import("nashformer._native")?.getattr("_scenario_from_bytes")?;
        Ok((rebuild, (PyBytes::new(py, &encode_scenario(&self.inner)),)))
    }

    fn __repr__(&self) -> String {
        format!(
            "Scenario(id={:?}, tracks={}, steps={}, map_features={})",
            self.inner.id,
            self.inner.tracks.len(),
            self.inner.n_steps(),
            self.inner.map_features.len()
        )
    }
}

/// A scenario from `Scenario` proto bytes (what pickling a `Scenario` stores).
#[pyfunction]
pub fn _scenario_from_bytes(py: Python<'_>, data: &[u8]) -> PyResult<Scenario> {
    let at = RecordLocation { path: "<pickle>".into(), record_index: 0, byte_offset: 0 };
    decode_scenario(data, &at).map(|inner| Scenario { inner }).map_err(|e| scene_error(py, &e))
}

/// The scenarios of TFRecord files, one at a time, file after file.
#[pyclass(module = "nashformer", name = "ScenarioIterator")]
pub struct ScenarioIterator {
    files: std::vec::IntoIter<PathBuf>,
    current: Option<ScenarioReader>,
    options: ReadOptions,
    n_skipped: u64,
    skip_messages: Vec<String>,
}

#[pymethods]
impl ScenarioIterator {
    fn __iter__(slf: PyRef<'_, Self>) -> PyRef<'_, Self> {
        slf
    }

    fn __next__(&mut self, py: Python<'_>) -> PyResult<Option<Scenario>> {
        loop {
            if self.current.is_none() {
                let Some(file) = self.files.next() else { return Ok(None) };
                match ScenarioReader::open(&file, self.options) {
                    Ok(reader) => self.current = Some(reader),
                    Err(e) => {
                        // An error ends the iteration, whichever file it is in.
                        self.files = Vec::new().into_iter();
                        return Err(scene_error(py, &e));
                    }
                }
            }
            let reader = self.current.as_mut().expect("a reader");
            // Decoding needs no interpreter: other Python threads run meanwhile.
            let next = py.detach(|| reader.next());
            match next {
                Some(Ok(inner)) => return Ok(Some(Scenario { inner })),
                Some(Err(e)) => {
                    self.finish_file();
                    self.files = Vec::new().into_iter();
                    return Err(scene_error(py, &e));
                }
                None => self.finish_file(),
            }
        }
    }

    /// Records skipped as corrupt so far (with `skip_corrupt=True`).
    #[getter]
    fn n_skipped(&self) -> u64 {
        self.n_skipped + self.current.as_ref().map_or(0, ScenarioReader::n_skipped)
    }

    /// Why the first skipped records of each file read so far were skipped (at most 64 per file).
    #[getter]
    fn skip_errors(&self) -> Vec<String> {
        let mut all = self.skip_messages.clone();
        if let Some(r) = &self.current {
            all.extend(r.skip_errors().iter().map(ToString::to_string));
        }
        all
    }
}

impl ScenarioIterator {
    /// Keeps the current file's skip counts and closes it.
    fn finish_file(&mut self) {
        if let Some(reader) = self.current.take() {
            self.n_skipped += reader.n_skipped();
            self.skip_messages.extend(reader.skip_errors().iter().map(ToString::to_string));
        }
    }
}

/// Reads WOMD scenarios: `paths` is a file, a directory (its `*.tfrecord` files and
/// WOMD shards) or a pattern, or a list of them. Each record may be a `Scenario` or a
/// WOMD motion `tf.Example`. With `skip_corrupt`, bad records are skipped and counted
/// (`n_skipped`, `skip_errors`) instead of raising `ScenarioError`.
#[pyfunction]
#[pyo3(signature = (paths, skip_corrupt = false))]
pub fn read_scenarios(py: Python<'_>, paths: PathsArg, skip_corrupt: bool) -> PyResult<ScenarioIterator> {
    let files = nashformer_train::data::tfrecord_files(&paths.0).map_err(|e| app_error(py, &e))?;
    Ok(ScenarioIterator {
        files: files.into_iter(),
        current: None,
        options: ReadOptions { skip_corrupt, ..ReadOptions::default() },
        n_skipped: 0,
        skip_messages: Vec::new(),
    })
}

/// One path or a sequence of paths (`str` or `os.PathLike`).
pub struct PathsArg(pub Vec<PathBuf>);

impl<'a, 'py> FromPyObject<'a, 'py> for PathsArg {
    type Error = PyErr;

    fn extract(object: pyo3::Borrowed<'a, 'py, PyAny>) -> PyResult<Self> {
        if let Ok(one) = object.extract::<PathBuf>() {
            return Ok(PathsArg(vec![one]));
        }
        let many: Vec<PathBuf> = object.extract().map_err(|_| {
            pyo3::exceptions::PyTypeError::new_err("paths: expected a path (str or os.PathLike) or a list of them")
        })?;
        Ok(PathsArg(many))
    }
}
