//! What the metrics read: ground-truth tracks and joint predictions of any model, and
//! the JSON form `nashformer metrics --input` takes.

use serde::{Deserialize, Serialize};

use super::config::MotionMetricsConfig;
use crate::error::{Error, Result};

/// Object type of a ground-truth track.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ObjectType {
    /// Not set.
    Unset,
    /// Anything else.
    Other,
    /// Cars, trucks, buses.
    Vehicle,
    /// People on foot.
    Pedestrian,
    /// Cyclists.
    Cyclist,
}

impl ObjectType {
    /// Breakdowns take the rarest type of a joint group: cyclist > pedestrian > vehicle >
    /// other > unset (this enum's order).
    pub fn rarest(types: impl IntoIterator<Item = ObjectType>) -> ObjectType {
        types.into_iter().max().unwrap_or(ObjectType::Unset)
    }

    /// The types the challenge reports, in its order.
    pub const REPORTED: [ObjectType; 3] = [ObjectType::Vehicle, ObjectType::Pedestrian, ObjectType::Cyclist];
}

/// An object's state at one track step.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct TrackState {
    /// Centre x (m).
    pub x: f32,
    /// Centre y (m).
    pub y: f32,
    /// Box length (m).
    pub length: f32,
    /// Box width (m).
    pub width: f32,
    /// Heading (rad).
    pub heading: f32,
    /// Velocity x (m/s).
    pub vx: f32,
    /// Velocity y (m/s).
    pub vy: f32,
    /// Observed at this step.
    pub valid: bool,
}

impl TrackState {
    /// Whether all seven values are finite (without a branch).
    fn is_finite(&self) -> bool {
        [self.x, self.y, self.length, self.width, self.heading, self.vx, self.vy]
            .iter()
            .fold(true, |ok, v| ok & v.is_finite())
    }
}

/// The first index of `ids` whose id an earlier index already has, with that earlier
/// index, if any (by sorting where a pairwise search would cost more).
pub fn first_repeat(ids: &[i64]) -> Option<(usize, usize)> {
    if ids.len() <= 32 {
        return (1..ids.len()).find_map(|i| ids[..i].iter().position(|&p| p == ids[i]).map(|e| (i, e)));
    }
    let mut sorted: Vec<(i64, usize)> = ids.iter().enumerate().map(|(i, &id)| (id, i)).collect();
    sorted.sort_unstable();
    // Within equal ids the indices are ascending: each pair of neighbours is a repeat and
    // the one before it; the repeat with the smallest index is the first (and it has only
    // one earlier occurrence, else an earlier repeat would exist).
    sorted.windows(2).filter(|w| w[0].0 == w[1].0).map(|w| (w[1].1, w[0].1)).min()
}

/// A ground-truth track: history, current and future states at the track rate.
#[derive(Debug, Clone, PartialEq)]
pub struct ObjectTrack {
    /// Its id, unique in the scenario.
    pub object_id: i64,
    /// Its type.
    pub object_type: ObjectType,
    /// `[n_track_states]` (91 by default).
    pub states: Vec<TrackState>,
}

/// One joint mode: a trajectory per object of the group, at the prediction rate.
#[derive(Debug, Clone, PartialEq)]
pub struct JointMode {
    /// The model's confidence (any non-negative scale).
    pub confidence: f32,
    /// `[n_objects][n_prediction_steps]` (x, y) (16 steps by default).
    pub trajectories: Vec<Vec<[f32; 2]>>,
}

/// A model's joint prediction for a group of objects (two in the interactive challenge).
#[derive(Debug, Clone, PartialEq)]
pub struct JointPrediction {
    /// The group's object ids, in the order of each mode's trajectories.
    pub object_ids: Vec<i64>,
    /// The modes; the first `max_predictions` are scored.
    pub modes: Vec<JointMode>,
}

/// One scenario's ground truth and predictions.
#[derive(Debug, Clone, PartialEq)]
pub struct ScenarioPredictions {
    /// The scenario's id.
    pub scenario_id: String,
    /// Every object with a track (others are obstacles for the overlap rate).
    pub objects: Vec<ObjectTrack>,
    /// The joint predictions to score.
    pub predictions: Vec<JointPrediction>,
}

impl ScenarioPredictions {
    /// Checks shapes and values against the config, naming the scenario and field.
    pub fn check(&self, cfg: &MotionMetricsConfig) -> Result<()> {
        let bad = |field: String, reason: String| Error::Input { scenario_id: self.scenario_id.clone(), field, reason };
        let n_states = cfg.n_track_states();
        let ids: Vec<i64> = self.objects.iter().map(|o| o.object_id).collect();
        let repeat = first_repeat(&ids).map(|(later, _)| later);
        for (i, o) in self.objects.iter().enumerate() {
            if o.states.len() != n_states {
                return Err(bad(
                    format!("objects[{i}].states"),
                    format!("has {} rows, expected {n_states}", o.states.len()),
                ));
            }
            if repeat == Some(i) {
                return Err(bad(format!("objects[{i}].object_id"), format!("{} is listed twice", o.object_id)));
            }
            if let Some(t) = o.states.iter().position(|s| s.valid && !s.is_finite()) {
                return Err(bad(format!("objects[{i}].states[{t}]"), "a valid state has a non-finite value".into()));
            }
        }
        let n_steps = cfg.n_prediction_steps();
        for (p, pred) in self.predictions.iter().enumerate() {
            if pred.object_ids.is_empty() {
                return Err(bad(format!("predictions[{p}].object_ids"), "is empty".into()));
            }
            for (j, id) in pred.object_ids.iter().enumerate() {
                if !self.objects.iter().any(|o| o.object_id == *id) {
                    return Err(bad(format!("predictions[{p}].object_ids[{j}]"), format!("no object has id {id}")));
                }
                if pred.object_ids[..j].contains(id) {
                    return Err(bad(
                        format!("predictions[{p}].object_ids[{j}]"),
                        format!("object {id} is listed twice"),
                    ));
                }
            }
            if pred.modes.is_empty() {
                return Err(bad(format!("predictions[{p}].joint"), "has no joint modes".into()));
            }
            for (m, mode) in pred.modes.iter().enumerate() {
                if !(mode.confidence.is_finite() && mode.confidence >= 0.0) {
                    return Err(bad(
                        format!("predictions[{p}].joint[{m}].confidence"),
                        format!("{} is not a finite number >= 0", mode.confidence),
                    ));
                }
                if mode.trajectories.len() != pred.object_ids.len() {
                    return Err(bad(
                        format!("predictions[{p}].joint[{m}].trajectories"),
                        format!("has {} trajectories for {} objects", mode.trajectories.len(), pred.object_ids.len()),
                    ));
                }
                for (k, traj) in mode.trajectories.iter().enumerate() {
                    let field = || format!("predictions[{p}].joint[{m}].trajectories[{k}]");
                    if traj.len() != n_steps {
                        return Err(bad(field(), format!("has {} points, expected {n_steps}", traj.len())));
                    }
                    if traj.iter().flatten().any(|v| !v.is_finite()) {
                        return Err(bad(field(), "has a non-finite coordinate".into()));
                    }
                }
            }
        }
        Ok(())
    }
}

/// The JSON input of `nashformer metrics`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MetricsInput {
    /// Overrides of the challenge config.
    #[serde(default)]
    pub config: MotionMetricsConfig,
    /// The scenarios.
    pub scenarios: Vec<JsonScenario>,
}

/// A scenario in the JSON input.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct JsonScenario {
    /// The scenario's id.
    pub scenario_id: String,
    /// Ground-truth objects.
    pub objects: Vec<JsonObject>,
    /// Joint predictions.
    pub predictions: Vec<JsonPrediction>,
}

/// An object in the JSON input: `states` rows are `[x, y, length, width, heading, vx, vy, valid]`.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct JsonObject {
    /// Its id.
    pub object_id: i64,
    /// `vehicle`, `pedestrian`, `cyclist`, `other` (or `unset`).
    pub object_type: ObjectType,
    /// One row per track step.
    pub states: Vec<Vec<JsonNumber>>,
}

/// A number, or a boolean for the `valid` column.
#[derive(Debug, Clone, Copy, Serialize, Deserialize)]
#[serde(untagged)]
pub enum JsonNumber {
    /// A number.
    Number(f64),
    /// A boolean.
    Bool(bool),
}

/// A joint prediction in the JSON input.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct JsonPrediction {
    /// The group's object ids.
    pub object_ids: Vec<i64>,
    /// The joint modes.
    pub joint: Vec<JsonMode>,
}

/// A joint mode in the JSON input.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct JsonMode {
    /// Confidence.
    pub confidence: f64,
    /// One `[[x, y], ...]` per object.
    pub trajectories: Vec<Vec<[f64; 2]>>,
}

impl JsonScenario {
    /// The JSON form of typed predictions, which [`JsonScenario::into_typed`] reads back
    /// unchanged: numbers written at f32 precision (shortest decimal), `valid` as a boolean,
    /// non-finite values of invalid states (which carry no information) as 0.
    pub fn from_typed(scenario: &ScenarioPredictions) -> Self {
        // The f64 nearest the f32's shortest decimal prints as that decimal and reads
        // back as the same f32.
        let number = |v: f32| v.to_string().parse::<f64>().unwrap_or(0.0);
        let objects = scenario
            .objects
            .iter()
            .map(|o| JsonObject {
                object_id: o.object_id,
                object_type: o.object_type,
                states: o
                    .states
                    .iter()
                    .map(|s| {
                        let values = [s.x, s.y, s.length, s.width, s.heading, s.vx, s.vy];
                        let mut row: Vec<JsonNumber> = values
                            .iter()
                            .map(|&v| JsonNumber::Number(if s.valid || v.is_finite() { number(v) } else { 0.0 }))
                            .collect();
                        row.push(JsonNumber::Bool(s.valid));
                        row
                    })
                    .collect(),
            })
            .collect();
        let predictions = scenario
            .predictions
            .iter()
            .map(|p| JsonPrediction {
                object_ids: p.object_ids.clone(),
                joint: p
                    .modes
                    .iter()
                    .map(|m| JsonMode {
                        confidence: number(m.confidence),
                        trajectories: m
                            .trajectories
                            .iter()
                            .map(|t| t.iter().map(|&[x, y]| [number(x), number(y)]).collect())
                            .collect(),
                    })
                    .collect(),
            })
            .collect();
        JsonScenario { scenario_id: scenario.scenario_id.clone(), objects, predictions }
    }

    /// Converts to the typed form, naming the field of any malformed row.
    pub fn into_typed(self) -> Result<ScenarioPredictions> {
        let id = self.scenario_id;
        let mut objects = Vec::with_capacity(self.objects.len());
        for (i, o) in self.objects.into_iter().enumerate() {
            let mut states = Vec::with_capacity(o.states.len());
            for (t, row) in o.states.iter().enumerate() {
                let field = || format!("objects[{i}].states[{t}]");
                if row.len() != 8 {
                    return Err(Error::Input {
                        scenario_id: id.clone(),
                        field: field(),
                        reason: format!(
                            "has {} values, expected 8 (x, y, length, width, heading, vx, vy, valid)",
                            row.len()
                        ),
                    });
                }
                let mut v = [0f32; 7];
                for (c, cell) in row[..7].iter().enumerate() {
                    v[c] = match cell {
                        JsonNumber::Number(n) => *n as f32,
                        JsonNumber::Bool(_) => {
                            return Err(Error::Input {
                                scenario_id: id.clone(),
                                field: format!("{}[{c}]", field()),
                                reason: "is a boolean, expected a number".into(),
                            })
                        }
                    };
                }
                let valid = match row[7] {
                    JsonNumber::Bool(b) => b,
                    JsonNumber::Number(n) if n == 0.0 || n == 1.0 => n == 1.0,
                    JsonNumber::Number(n) => {
                        return Err(Error::Input {
                            scenario_id: id.clone(),
                            field: format!("{}[7]", field()),
                            reason: format!("valid must be 0, 1, true or false, got {n}"),
                        })
                    }
                };
                states.push(TrackState {
                    x: v[0],
                    y: v[1],
                    length: v[2],
                    width: v[3],
                    heading: v[4],
                    vx: v[5],
                    vy: v[6],
                    valid,
                });
            }
            objects.push(ObjectTrack { object_id: o.object_id, object_type: o.object_type, states });
        }
        let predictions = self
            .predictions
            .into_iter()
            .map(|p| JointPrediction {
                object_ids: p.object_ids,
                modes: p
                    .joint
                    .into_iter()
                    .map(|m| JointMode {
                        confidence: m.confidence as f32,
                        trajectories: m
                            .trajectories
                            .into_iter()
                            .map(|t| t.into_iter().map(|[x, y]| [x as f32, y as f32]).collect())
                            .collect(),
                    })
                    .collect(),
            })
            .collect();
        Ok(ScenarioPredictions { scenario_id: id, objects, predictions })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn typed_predictions_round_trip_through_json() {
        let state = |x: f32, valid: bool| TrackState {
            x,
            y: -2.5e3 + 0.1,
            length: 4.6,
            width: 1.9,
            heading: -3.1,
            vx: 0.3,
            vy: f32::MIN_POSITIVE,
            valid,
        };
        let scenario = ScenarioPredictions {
            scenario_id: "round_trip".into(),
            objects: vec![ObjectTrack {
                object_id: 7,
                object_type: ObjectType::Cyclist,
                states: vec![state(1234.567, true), state(0.1, false)],
            }],
            predictions: vec![JointPrediction {
                object_ids: vec![7],
                modes: vec![JointMode { confidence: 0.3, trajectories: vec![vec![[1.0e-7, 2999.999]]] }],
            }],
        };
        let text = serde_json::to_string(&JsonScenario::from_typed(&scenario)).unwrap();
        let back: JsonScenario = serde_json::from_str(&text).unwrap();
        assert_eq!(back.into_typed().unwrap(), scenario);
        // Invalid states' non-finite values are written as 0, which JSON can hold.
        let mut gap = scenario.clone();
        gap.objects[0].states[1].x = f32::NAN;
        let text = serde_json::to_string(&JsonScenario::from_typed(&gap)).unwrap();
        let back: JsonScenario = serde_json::from_str(&text).unwrap();
        assert_eq!(back.into_typed().unwrap().objects[0].states[1].x, 0.0);
    }

    /// The sorted search names the object the pairwise definition names (the first whose
    /// id an earlier object has), on 200 objects with repeats planted at known places.
    #[test]
    fn the_first_repeated_id_is_the_pairwise_one() {
        let pairwise = |ids: &[i64]| (1..ids.len()).find_map(|i| (0..i).find(|&e| ids[e] == ids[i]).map(|e| (i, e)));
        let unique: Vec<i64> = (0..200).map(|i| 1000 - 3 * i).collect();
        assert_eq!(first_repeat(&unique), None);
        for (earlier, later, also) in [(5, 150, 120), (150, 151, 30), (0, 199, 198), (40, 41, 42)] {
            let mut ids = unique.clone();
            ids[later] = ids[earlier];
            // A second repeat whose first occurrence is later but that repeats earlier.
            ids[also] = ids[(also + 7) % 200];
            assert_eq!(first_repeat(&ids), pairwise(&ids), "repeat at {later} of {earlier}");
            assert_eq!(first_repeat(&ids[..30]), pairwise(&ids[..30]), "the pairwise path");
        }
    }
}
