//! WOMD's other format, `tf.Example` records (the `tf_example/` shards), read into the
//! [`Scenario`] model.
//!
//! An Example is a map from feature names to lists of bytes, floats or int64s. WOMD's
//! motion examples hold fixed-size slots: `state/*` for 128 agents (`[128]` per agent,
//! `[128, 10]` past, `[128, 1]` current, `[128, 80]` future), `roadgraph_samples/*` for
//! 20,000 or 30,000 map points (`xyz [N, 3]`, `type`, `id`, `valid` `[N, 1]`), and
//! `traffic_light_state/*` for 16 signals (`[10, 16]`, `[1, 16]`, `[80, 16]`). Slots whose
//! `state/id` is -1 are padding and dropped; roadgraph samples are grouped by id into one
//! map feature each, its kind from the sample type. The result is validated by the same
//! rules as a `Scenario` record. What the format cannot carry (lane connectivity,
//! boundaries, neighbours, speed limits, stop signs' lanes, driveways) is absent.

use std::collections::HashMap;

use crate::error::{Error, RecordLocation, Result};
use crate::proto;
use crate::scenario::Scenario;
use crate::wire::{expect, for_each_field, repeated_float, repeated_varint, WireResult, LEN};

/// One feature's values.
#[derive(Debug, Clone, PartialEq)]
pub enum FeatureValues {
    /// A `BytesList`.
    Bytes(Vec<Vec<u8>>),
    /// A `FloatList`.
    Floats(Vec<f32>),
    /// An `Int64List`.
    Ints(Vec<i64>),
}

/// Decodes an Example payload into its features by name.
pub fn decode_example(payload: &[u8]) -> std::result::Result<HashMap<String, FeatureValues>, String> {
    let mut features = HashMap::new();
    for_each_field(payload, |w, field, wt| {
        if field != 1 {
            return Ok(false);
        }
        expect(wt, LEN)?;
        for_each_field(w.bytes()?, |w, field, wt| {
            if field != 1 {
                return Ok(false);
            }
            expect(wt, LEN)?;
            let (name, values) = decode_entry(w.bytes()?)?;
            features.insert(name, values);
            Ok(true)
        })?;
        Ok(true)
    })?;
    Ok(features)
}

/// One `map<string, Feature>` entry.
fn decode_entry(bytes: &[u8]) -> WireResult<(String, FeatureValues)> {
    let (mut name, mut values) = (String::new(), FeatureValues::Floats(Vec::new()));
    for_each_field(bytes, |w, field, wt| {
        match field {
            1 => {
                expect(wt, LEN)?;
                name = std::str::from_utf8(w.bytes()?).map_err(|_| "a feature name is not UTF-8".to_string())?.into();
            }
            2 => {
                expect(wt, LEN)?;
                values = decode_feature(w.bytes()?)?;
            }
            _ => return Ok(false),
        }
        Ok(true)
    })?;
    Ok((name, values))
}

/// A `Feature`: one of bytes_list = 1, float_list = 2, int64_list = 3, each a list in field 1.
fn decode_feature(bytes: &[u8]) -> WireResult<FeatureValues> {
    let mut out = FeatureValues::Floats(Vec::new());
    for_each_field(bytes, |w, kind, wt| {
        if !(1..=3).contains(&kind) {
            return Ok(false);
        }
        expect(wt, LEN)?;
        let list = w.bytes()?;
        out = match kind {
            1 => {
                let mut v = Vec::new();
                for_each_field(list, |w, f, wt| {
                    if f != 1 {
                        return Ok(false);
                    }
                    expect(wt, LEN)?;
                    v.push(w.bytes()?.to_vec());
                    Ok(true)
                })?;
                FeatureValues::Bytes(v)
            }
            2 => {
                let mut v = Vec::new();
                for_each_field(list, |w, f, wt| {
                    if f != 1 {
                        return Ok(false);
                    }
                    repeated_float(w, wt, &mut v)?;
                    Ok(true)
                })?;
                FeatureValues::Floats(v)
            }
            _ => {
                let mut v = Vec::new();
                for_each_field(list, |w, f, wt| {
                    if f != 1 {
                        return Ok(false);
                    }
                    repeated_varint(w, wt, &mut v, |x| x as i64)?;
                    Ok(true)
                })?;
                FeatureValues::Ints(v)
            }
        };
        Ok(true)
    })?;
    Ok(out)
}

/// The features of one Example, read by name with errors that name the feature.
struct Features<'a> {
    map: HashMap<String, FeatureValues>,
    at: &'a RecordLocation,
}

impl Features<'_> {
    fn error(&self, reason: String) -> Error {
        Error::TfExample { at: self.at.clone(), reason }
    }

    /// A feature's values as f64 (floats and int64s alike), of exactly `len` values when given.
    fn numbers(&self, name: &str, len: Option<usize>) -> Result<Vec<f64>> {
        let values: Vec<f64> = match self.map.get(name) {
            Some(FeatureValues::Floats(v)) => v.iter().map(|&x| f64::from(x)).collect(),
            Some(FeatureValues::Ints(v)) => v.iter().map(|&x| x as f64).collect(),
            Some(FeatureValues::Bytes(_)) => return Err(self.error(format!("feature {name}: bytes, expected numbers"))),
            None => return Err(self.error(format!("feature {name}: missing"))),
        };
        match len {
            Some(n) if values.len() != n => {
                Err(self.error(format!("feature {name}: {} values, expected {n}", values.len())))
            }
            _ => Ok(values),
        }
    }

    /// The same, or `None` when the example does not have it.
    fn optional(&self, name: &str, len: usize) -> Result<Option<Vec<f64>>> {
        if self.map.contains_key(name) {
            self.numbers(name, Some(len)).map(Some)
        } else {
            Ok(None)
        }
    }
}

/// The per-agent state fields, `state/{past,current,future}/NAME`.
const STATE_FIELDS: [&str; 10] =
    ["x", "y", "z", "bbox_yaw", "length", "width", "height", "velocity_x", "velocity_y", "valid"];

/// Decodes a WOMD motion tf.Example payload into a validated [`Scenario`].
pub fn decode_tf_example(payload: &[u8], at: &RecordLocation) -> Result<Scenario> {
    let map = decode_example(payload).map_err(|reason| Error::Decode { at: at.clone(), reason })?;
    let f = Features { map, at };
    let id = match f.map.get("scenario/id") {
        Some(FeatureValues::Bytes(v)) if v.len() == 1 => {
            String::from_utf8(v[0].clone()).map_err(|_| f.error("feature scenario/id: not UTF-8".into()))?
        }
        _ => return Err(f.error("feature scenario/id: missing, or not one string".into())),
    };
    let ids = f.numbers("state/id", None)?;
    let n = ids.len();
    if n == 0 {
        return Err(f.error("feature state/id: no agent slots".into()));
    }
    let steps_of = |part: &str| -> Result<usize> {
        let len = f.numbers(&format!("state/{part}/x"), None)?.len();
        if len % n != 0 {
            return Err(f.error(format!("feature state/{part}/x: {len} values for {n} agents")));
        }
        Ok(len / n)
    };
    let parts = [("past", steps_of("past")?), ("current", steps_of("current")?), ("future", steps_of("future")?)];
    let n_steps: usize = parts.iter().map(|p| p.1).sum();
    // Per field, per agent: its values at every step.
    let mut columns: HashMap<&str, Vec<f64>> = HashMap::new();
    for field in STATE_FIELDS {
        let all = state_columns(&f, &parts, n, field, true)?.expect("a required field is there or an error");
        columns.insert(field, all);
    }
    let types = f.numbers("state/type", Some(n))?;
    let is_sdc = f.optional("state/is_sdc", n)?.unwrap_or_else(|| vec![0.0; n]);
    let predict = f.optional("state/tracks_to_predict", n)?.unwrap_or_else(|| vec![0.0; n]);
    let interest = f.optional("state/objects_of_interest", n)?.unwrap_or_else(|| vec![0.0; n]);
    let whole = |name: &str, v: f64| -> Result<i32> {
        if v.fract() == 0.0 && v >= f64::from(i32::MIN) && v <= f64::from(i32::MAX) {
            Ok(v as i32)
        } else {
            Err(f.error(format!("feature {name}: {v} is not a whole number")))
        }
    };
    let mut wire =
        proto::Scenario { scenario_id: Some(id), current_time_index: Some(parts[0].1 as i32), ..Default::default() };
    let mut timestamps: Vec<Option<f64>> = vec![None; n_steps];
    let stamps = state_columns(&f, &parts, n, "timestamp_micros", false)?;
    for agent in (0..n).filter(|&a| ids[a] != -1.0) {
        let col = |field: &str, t: usize| columns[field][agent * n_steps + t];
        let states = (0..n_steps)
            .map(|t| {
                let valid = col("valid", t) > 0.0;
                if valid {
                    if let Some(s) = stamps.as_ref().map(|s| s[agent * n_steps + t]) {
                        timestamps[t].get_or_insert(s / 1e6);
                    }
                }
                proto::ObjectState {
                    center_x: Some(col("x", t)),
                    center_y: Some(col("y", t)),
                    center_z: Some(col("z", t)),
                    length: Some(col("length", t) as f32),
                    width: Some(col("width", t) as f32),
                    height: Some(col("height", t) as f32),
                    heading: Some(col("bbox_yaw", t) as f32),
                    velocity_x: Some(col("velocity_x", t) as f32),
                    velocity_y: Some(col("velocity_y", t) as f32),
                    valid: Some(valid),
                }
            })
            .collect();
        let index = wire.tracks.len() as i32;
        if is_sdc[agent] > 0.0 {
            wire.sdc_track_index = Some(index);
        }
        if predict[agent] > 0.0 {
            wire.tracks_to_predict.push(proto::RequiredPrediction { track_index: Some(index), difficulty: Some(0) });
        }
        let track_id = whole("state/id", ids[agent])?;
        if interest[agent] > 0.0 {
            wire.objects_of_interest.push(track_id);
        }
        wire.tracks.push(proto::Track {
            id: Some(track_id),
            object_type: Some(whole("state/type", types[agent])?),
            states,
        });
    }
    wire.timestamps_seconds = fill_timestamps(&timestamps, parts[0].1);
    wire.map_features = roadgraph(&f)?;
    wire.dynamic_map_states = traffic_lights(&f, &parts)?;
    crate::convert::scenario_from_proto(wire, at)
}

/// `state/{past,current,future}/FIELD` joined per agent, `[n, steps]` (each agent's values
/// at every step). A missing part is an error naming it when `required`, else `None`.
fn state_columns(
    f: &Features,
    parts: &[(&str, usize); 3],
    n: usize,
    field: &str,
    required: bool,
) -> Result<Option<Vec<f64>>> {
    let n_steps: usize = parts.iter().map(|p| p.1).sum();
    let mut all = vec![0.0; n * n_steps];
    let mut offset = 0;
    for &(part, len) in parts {
        let name = format!("state/{part}/{field}");
        let v = if required {
            f.numbers(&name, Some(n * len))?
        } else {
            let Some(v) = f.optional(&name, n * len)? else { return Ok(None) };
            v
        };
        for agent in 0..n {
            all[agent * n_steps + offset..agent * n_steps + offset + len]
                .copy_from_slice(&v[agent * len..(agent + 1) * len]);
        }
        offset += len;
    }
    Ok(Some(all))
}

/// The scenario's timestamps (s): each step's from its first valid agent, steps without
/// one at 10 Hz from the nearest known step (or from 0 at step 0 when none is known).
fn fill_timestamps(known: &[Option<f64>], current: usize) -> Vec<f64> {
    let anchor = known.iter().enumerate().find_map(|(t, s)| s.map(|s| (t, s)));
    let (t0, s0) = anchor.unwrap_or((current, current as f64 * 0.1));
    let mut out: Vec<f64> = (0..known.len()).map(|t| s0 + (t as f64 - t0 as f64) * 0.1).collect();
    let mut last: Option<(usize, f64)> = None;
    for (t, s) in known.iter().enumerate() {
        match s {
            Some(s) => {
                out[t] = *s;
                last = Some((t, *s));
            }
            None => {
                if let Some((lt, ls)) = last {
                    out[t] = ls + (t - lt) as f64 * 0.1;
                }
            }
        }
    }
    out
}

/// Roadgraph samples grouped by id into map features, in order of first appearance.
fn roadgraph(f: &Features) -> Result<Vec<proto::MapFeature>> {
    let Some(ids) = f.map.get("roadgraph_samples/id").map(|_| f.numbers("roadgraph_samples/id", None)).transpose()?
    else {
        return Ok(Vec::new());
    };
    let n = ids.len();
    let xyz = f.numbers("roadgraph_samples/xyz", Some(n * 3))?;
    let types = f.numbers("roadgraph_samples/type", Some(n))?;
    let valid = f.numbers("roadgraph_samples/valid", Some(n))?;
    let mut order: Vec<i64> = Vec::new();
    let mut features: HashMap<i64, (i64, Vec<proto::MapPoint>)> = HashMap::new();
    for i in (0..n).filter(|&i| valid[i] > 0.0) {
        let id = ids[i] as i64;
        let point = proto::MapPoint { x: Some(xyz[3 * i]), y: Some(xyz[3 * i + 1]), z: Some(xyz[3 * i + 2]) };
        let entry = features.entry(id).or_insert_with(|| {
            order.push(id);
            (types[i] as i64, Vec::new())
        });
        entry.1.push(point);
    }
    order
        .into_iter()
        .map(|id| {
            let (kind, points) = features.remove(&id).expect("every id in order has its points");
            use proto::FeatureData as D;
            let data = match kind {
                1..=3 => D::Lane(proto::LaneCenter { r#type: Some(kind as i32), polyline: points, ..Default::default() }),
                6..=13 => D::RoadLine(proto::RoadLine { r#type: Some(kind as i32 - 5), polyline: points }),
                15 | 16 => D::RoadEdge(proto::RoadEdge { r#type: Some(kind as i32 - 14), polyline: points }),
                17 => D::StopSign(proto::StopSign { lane: Vec::new(), position: points.first().copied() }),
                18 => D::Crosswalk(proto::Polygon { polygon: points }),
                19 => D::SpeedBump(proto::Polygon { polygon: points }),
                other => {
                    return Err(f.error(format!(
                        "feature roadgraph_samples/type: map feature {id} has type {other}, not a WOMD roadgraph type \
                         (lane centres 1-3, road lines 6-13, road edges 15-16, stop sign 17, crosswalk 18, speed bump 19)"
                    )))
                }
            };
            Ok(proto::MapFeature { id: Some(id), feature_data: Some(data) })
        })
        .collect()
}

/// Each step's valid signals, `traffic_light_state/{past,current,future}/{state,x,y,z,id,valid}`.
fn traffic_lights(f: &Features, parts: &[(&str, usize); 3]) -> Result<Vec<proto::DynamicMapState>> {
    let n_steps: usize = parts.iter().map(|p| p.1).sum();
    if !f.map.contains_key("traffic_light_state/current/state") {
        return Ok(vec![proto::DynamicMapState { lane_states: Vec::new() }; n_steps]);
    }
    let n_lights = f.numbers("traffic_light_state/current/state", None)?.len();
    let mut out = Vec::with_capacity(n_steps);
    for &(part, len) in parts {
        let get = |field: &str| f.numbers(&format!("traffic_light_state/{part}/{field}"), Some(len * n_lights));
        let (state, x, y, z, id, valid) = (get("state")?, get("x")?, get("y")?, get("z")?, get("id")?, get("valid")?);
        for t in 0..len {
            let lane_states = (0..n_lights)
                .map(|j| t * n_lights + j)
                .filter(|&i| valid[i] > 0.0)
                .map(|i| proto::TrafficSignalLaneState {
                    lane: Some(id[i] as i64),
                    state: Some(state[i] as i32),
                    stop_point: Some(proto::MapPoint { x: Some(x[i]), y: Some(y[i]), z: Some(z[i]) }),
                })
                .collect();
            out.push(proto::DynamicMapState { lane_states });
        }
    }
    Ok(out)
}

/// Agent slots a written example has at least (WOMD's 128).
pub const AGENT_SLOTS: usize = 128;

/// Traffic-signal slots a written example has at least (WOMD's 16).
pub const SIGNAL_SLOTS: usize = 16;

/// Encodes a scenario as a WOMD motion tf.Example payload (the inverse of
/// [`decode_tf_example`] for what the format carries): agents padded to [`AGENT_SLOTS`]
/// with id -1, every map point a roadgraph sample, signals in [`SIGNAL_SLOTS`] slots
/// (one per controlled lane, in order of first appearance). Returns the payload and what
/// the format could not carry (e.g. lane connectivity, driveways), said once per kind.
pub fn encode_tf_example(scenario: &Scenario) -> (Vec<u8>, Vec<String>) {
    use crate::scenario::MapFeatureKind as K;
    let mut dropped: Vec<String> = Vec::new();
    let mut drop = |what: &str| {
        if !dropped.iter().any(|d| d == what) {
            dropped.push(what.to_string());
        }
    };
    let mut features: Vec<(String, FeatureValues)> = Vec::new();
    let mut put = |name: &str, v: FeatureValues| features.push((name.to_string(), v));
    put("scenario/id", FeatureValues::Bytes(vec![scenario.id.clone().into_bytes()]));
    let n = scenario.tracks.len().max(AGENT_SLOTS);
    let slot = |f: &dyn Fn(usize) -> f32, pad: f32| {
        (0..n).map(|i| if i < scenario.tracks.len() { f(i) } else { pad }).collect()
    };
    put("state/id", FeatureValues::Floats(slot(&|i| scenario.tracks[i].id as f32, -1.0)));
    put("state/type", FeatureValues::Floats(slot(&|i| scenario.tracks[i].object_type.code() as f32, -1.0)));
    let flags = |pick: &dyn Fn(usize) -> bool| {
        FeatureValues::Ints((0..n).map(|i| i64::from(i < scenario.tracks.len() && pick(i))).collect())
    };
    put("state/is_sdc", flags(&|i| scenario.sdc_track_index == Some(i)));
    put("state/tracks_to_predict", flags(&|i| scenario.tracks_to_predict.iter().any(|r| r.track_index == i)));
    put("state/objects_of_interest", flags(&|i| scenario.objects_of_interest.contains(&scenario.tracks[i].id)));
    let now = scenario.current_time_index;
    let n_steps = scenario.n_steps();
    let parts = [("past", 0..now), ("current", now..now + 1), ("future", now + 1..n_steps)];
    type Field = (&'static str, fn(&crate::scenario::ObjectState) -> f32);
    let fields: [Field; 9] = [
        ("x", |s| s.x as f32),
        ("y", |s| s.y as f32),
        ("z", |s| s.z as f32),
        ("bbox_yaw", |s| s.heading),
        ("length", |s| s.length),
        ("width", |s| s.width),
        ("height", |s| s.height),
        ("velocity_x", |s| s.vx),
        ("velocity_y", |s| s.vy),
    ];
    for (part, steps) in &parts {
        let at = |i: usize, t: usize| scenario.tracks.get(i).and_then(|tr| tr.states.get(t));
        for (name, get) in fields {
            let v = (0..n).flat_map(|i| steps.clone().map(move |t| (i, t))).map(|(i, t)| match at(i, t) {
                Some(s) if s.valid => get(s),
                _ => -1.0,
            });
            put(&format!("state/{part}/{name}"), FeatureValues::Floats(v.collect()));
        }
        let valid = (0..n)
            .flat_map(|i| steps.clone().map(move |t| (i, t)))
            .map(|(i, t)| i64::from(at(i, t).is_some_and(|s| s.valid)));
        put(&format!("state/{part}/valid"), FeatureValues::Ints(valid.collect()));
        let stamps = (0..n).flat_map(|i| steps.clone().map(move |t| (i, t))).map(|(i, t)| match at(i, t) {
            Some(s) if s.valid => (scenario.timestamps[t] * 1e6).round() as i64,
            _ => -1,
        });
        put(&format!("state/{part}/timestamp_micros"), FeatureValues::Ints(stamps.collect()));
    }
    let (mut xyz, mut dir, mut ids, mut types) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    for feature in &scenario.map_features {
        let code = match &feature.kind {
            K::Lane(l) if (1..=3).contains(&l.lane_type) => l.lane_type,
            K::RoadLine(l) if (1..=8).contains(&l.line_type) => l.line_type + 5,
            K::RoadEdge(e) if (1..=2).contains(&e.edge_type) => e.edge_type + 14,
            K::StopSign(_) => 17,
            K::Crosswalk(_) => 18,
            K::SpeedBump(_) => 19,
            K::Lane(_) => {
                drop("lanes of undefined type (no tf.Example code)");
                continue;
            }
            K::RoadLine(_) | K::RoadEdge(_) => {
                drop("road lines and edges of unknown type (no tf.Example code)");
                continue;
            }
            K::Driveway(_) => {
                drop("driveways");
                continue;
            }
            K::Unset => continue,
        };
        if let K::Lane(l) = &feature.kind {
            if !(l.entry_lanes.is_empty()
                && l.exit_lanes.is_empty()
                && l.left_neighbors.is_empty()
                && l.right_neighbors.is_empty())
            {
                drop("lane connectivity (entry and exit lanes, neighbours)");
            }
            if !(l.left_boundaries.is_empty() && l.right_boundaries.is_empty()) {
                drop("lane boundaries");
            }
            if l.speed_limit_mph != 0.0 {
                drop("speed limits");
            }
        }
        if let K::StopSign(s) = &feature.kind {
            if !s.lanes.is_empty() {
                drop("the lanes stop signs control");
            }
        }
        let points = feature.kind.points();
        for (i, p) in points.iter().enumerate() {
            xyz.extend([p.x as f32, p.y as f32, p.z as f32]);
            let q = points.get(i + 1).unwrap_or(p);
            let (dx, dy, dz) = (q.x - p.x, q.y - p.y, q.z - p.z);
            let norm = (dx * dx + dy * dy + dz * dz).sqrt();
            let unit = if norm > 0.0 { [dx / norm, dy / norm, dz / norm] } else { [0.0; 3] };
            dir.extend(unit.map(|v| v as f32));
            ids.push(feature.id);
            types.push(i64::from(code));
        }
    }
    let n_samples = ids.len();
    put("roadgraph_samples/xyz", FeatureValues::Floats(xyz));
    put("roadgraph_samples/dir", FeatureValues::Floats(dir));
    put("roadgraph_samples/id", FeatureValues::Ints(ids));
    put("roadgraph_samples/type", FeatureValues::Ints(types));
    put("roadgraph_samples/valid", FeatureValues::Ints(vec![1; n_samples]));
    // One slot per controlled lane.
    let mut lanes: Vec<i64> = Vec::new();
    for step in &scenario.dynamic_map_states {
        for s in &step.lane_states {
            if !lanes.contains(&s.lane) {
                lanes.push(s.lane);
            }
        }
    }
    let n_lights = lanes.len().max(SIGNAL_SLOTS);
    for (part, steps) in &parts {
        let (mut state, mut x, mut y, mut z, mut id, mut valid) = (vec![], vec![], vec![], vec![], vec![], vec![]);
        for t in steps.clone() {
            let step = scenario.dynamic_map_states.get(t);
            for j in 0..n_lights {
                let s = lanes.get(j).and_then(|lane| step.and_then(|d| d.lane_states.iter().find(|s| s.lane == *lane)));
                match s {
                    Some(s) => {
                        state.push(i64::from(s.state));
                        x.push(s.stop_point.x as f32);
                        y.push(s.stop_point.y as f32);
                        z.push(s.stop_point.z as f32);
                        id.push(s.lane);
                        valid.push(1);
                    }
                    None => {
                        state.push(-1);
                        x.extend([-1.0]);
                        y.extend([-1.0]);
                        z.extend([-1.0]);
                        id.push(-1);
                        valid.push(0);
                    }
                }
            }
        }
        put(&format!("traffic_light_state/{part}/state"), FeatureValues::Ints(state));
        put(&format!("traffic_light_state/{part}/x"), FeatureValues::Floats(x));
        put(&format!("traffic_light_state/{part}/y"), FeatureValues::Floats(y));
        put(&format!("traffic_light_state/{part}/z"), FeatureValues::Floats(z));
        put(&format!("traffic_light_state/{part}/id"), FeatureValues::Ints(id));
        put(&format!("traffic_light_state/{part}/valid"), FeatureValues::Ints(valid));
    }
    (encode_example(&features), dropped)
}

/// An Example payload from named features (in the given order).
pub fn encode_example(features: &[(String, FeatureValues)]) -> Vec<u8> {
    let mut map = Vec::new();
    for (name, values) in features {
        let mut list = Vec::new();
        let kind = match values {
            FeatureValues::Bytes(v) => {
                for b in v {
                    put_len(&mut list, 1, b);
                }
                1
            }
            FeatureValues::Floats(v) => {
                let packed: Vec<u8> = v.iter().flat_map(|x| x.to_le_bytes()).collect();
                put_len(&mut list, 1, &packed);
                2
            }
            FeatureValues::Ints(v) => {
                let mut packed = Vec::new();
                for &x in v {
                    put_varint(&mut packed, x as u64);
                }
                put_len(&mut list, 1, &packed);
                3
            }
        };
        let mut feature = Vec::new();
        put_len(&mut feature, kind, &list);
        let mut entry = Vec::new();
        put_len(&mut entry, 1, name.as_bytes());
        put_len(&mut entry, 2, &feature);
        put_len(&mut map, 1, &entry);
    }
    let mut out = Vec::new();
    put_len(&mut out, 1, &map);
    out
}

fn put_varint(out: &mut Vec<u8>, mut v: u64) {
    while v >= 0x80 {
        out.push((v as u8) | 0x80);
        v >>= 7;
    }
    out.push(v as u8);
}

/// A length-delimited field.
fn put_len(out: &mut Vec<u8>, field: u32, bytes: &[u8]) {
    put_varint(out, u64::from(field) << 3 | u64::from(LEN));
    put_varint(out, bytes.len() as u64);
    out.extend_from_slice(bytes);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn timestamps_fill_gaps_at_ten_hertz() {
        let t = fill_timestamps(&[None, Some(0.1), None, Some(0.31), None], 1);
        let want = [0.0, 0.1, 0.2, 0.31, 0.41];
        assert!(t.iter().zip(want).all(|(a, b)| (a - b).abs() < 1e-12), "{t:?}");
        assert_eq!(fill_timestamps(&[None, None], 1), vec![0.0, 0.1]);
    }
}
