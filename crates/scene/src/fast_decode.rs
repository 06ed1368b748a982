//! A direct decoder from `waymo.open_dataset.Scenario` bytes to the model, about twice
//! as fast as decoding prost's structs and converting them (see the `scene_io` bench).
//!
//! It reads the same schema as [`crate::proto`] with the same rules, ends in the same
//! [`RawScenario::finish`], and is tested to agree with the prost path on every real
//! record and on thousands of corrupted ones (`tests/decoders_agree.rs`).

use crate::convert::RawScenario;
use crate::scenario::*;
use crate::wire::{
    expect, for_each_field, repeated_double, repeated_varint, Wire, WireResult, FIXED32, FIXED64, LEN, VARINT,
};

/// Decodes a Scenario payload into its raw form (indices and enum codes unchecked).
pub(crate) fn decode_raw(payload: &[u8]) -> WireResult<RawScenario> {
    let mut raw = RawScenario::default();
    for_each_field(payload, |w, field, wt| {
        match field {
            1 => repeated_double(w, wt, &mut raw.scenario.timestamps)?,
            2 => {
                expect(wt, LEN)?;
                let (track, object_type) = decode_track(w.bytes()?)?;
                raw.scenario.tracks.push(track);
                raw.object_types.push(object_type);
            }
            4 => repeated_varint(w, wt, &mut raw.scenario.objects_of_interest, |v| v as i32)?,
            5 => {
                expect(wt, LEN)?;
                let bytes = w.bytes()?;
                raw.scenario.id = std::str::from_utf8(bytes)
                    .map_err(|_| "invalid string value: data is not UTF-8 encoded".to_string())?
                    .to_string();
            }
            6 => {
                expect(wt, VARINT)?;
                raw.sdc_track_index = Some(w.varint()? as i32);
            }
            7 => {
                expect(wt, LEN)?;
                raw.scenario.dynamic_map_states.push(decode_dynamic_state(w.bytes()?)?);
            }
            8 => {
                expect(wt, LEN)?;
                raw.scenario.map_features.push(decode_feature(w.bytes()?)?);
            }
            10 => {
                expect(wt, VARINT)?;
                raw.current_time_index = w.varint()? as i32;
            }
            11 => {
                expect(wt, LEN)?;
                raw.tracks_to_predict.push(decode_required_prediction(w.bytes()?)?);
            }
            _ => return Ok(false),
        }
        Ok(true)
    })?;
    Ok(raw)
}

fn decode_track(bytes: &[u8]) -> WireResult<(Track, i32)> {
    let mut track = Track::default();
    let mut object_type = 0;
    for_each_field(bytes, |w, field, wt| {
        match field {
            1 => {
                expect(wt, VARINT)?;
                track.id = w.varint()? as i32;
            }
            2 => {
                expect(wt, VARINT)?;
                object_type = w.varint()? as i32;
            }
            3 => {
                expect(wt, LEN)?;
                track.states.push(decode_state(w.bytes()?)?);
            }
            _ => return Ok(false),
        }
        Ok(true)
    })?;
    Ok((track, object_type))
}

/// The hot message: 59 bytes, one per track and step.
#[inline]
fn decode_state(bytes: &[u8]) -> WireResult<ObjectState> {
    if let Some(s) = decode_state_canonical(bytes) {
        return Ok(s);
    }
    decode_state_general(bytes)
}

/// Keys of ObjectState fields 2..=10 in field order, and the offset of each value in
/// a message that has all of them, in order, plus a one-byte `valid` (field 11).
const STATE_KEYS: [(u8, usize); 9] =
    [(0x11, 0), (0x19, 9), (0x21, 18), (0x2d, 27), (0x35, 32), (0x3d, 37), (0x45, 42), (0x4d, 47), (0x55, 52)];
const STATE_CANONICAL_LEN: usize = 59;

/// Reads the layout every writer in field order produces, by fixed offsets; `None` if
/// the message has any other shape (then the general decoder reads it).
#[inline]
fn decode_state_canonical(b: &[u8]) -> Option<ObjectState> {
    if b.len() != STATE_CANONICAL_LEN || b[57] != 0x58 || b[58] > 1 {
        return None;
    }
    if STATE_KEYS.iter().any(|&(key, at)| b[at] != key) {
        return None;
    }
    let f64_at = |at: usize| f64::from_le_bytes(b[at + 1..at + 9].try_into().expect("8 bytes"));
    let f32_at = |at: usize| f32::from_le_bytes(b[at + 1..at + 5].try_into().expect("4 bytes"));
    Some(ObjectState {
        x: f64_at(0),
        y: f64_at(9),
        z: f64_at(18),
        length: f32_at(27),
        width: f32_at(32),
        height: f32_at(37),
        heading: f32_at(42),
        vx: f32_at(47),
        vy: f32_at(52),
        valid: b[58] == 1,
    })
}

fn decode_state_general(bytes: &[u8]) -> WireResult<ObjectState> {
    let mut s = ObjectState::default();
    for_each_field(bytes, |w, field, wt| {
        let f32_of = |w: &mut Wire| -> WireResult<f32> {
            expect(wt, FIXED32)?;
            Ok(f32::from_bits(w.fixed32()?))
        };
        match field {
            2..=4 => {
                expect(wt, FIXED64)?;
                let v = f64::from_bits(w.fixed64()?);
                match field {
                    2 => s.x = v,
                    3 => s.y = v,
                    _ => s.z = v,
                }
            }
            5 => s.length = f32_of(w)?,
            6 => s.width = f32_of(w)?,
            7 => s.height = f32_of(w)?,
            8 => s.heading = f32_of(w)?,
            9 => s.vx = f32_of(w)?,
            10 => s.vy = f32_of(w)?,
            11 => {
                expect(wt, VARINT)?;
                s.valid = w.varint()? != 0;
            }
            _ => return Ok(false),
        }
        Ok(true)
    })?;
    Ok(s)
}

fn decode_required_prediction(bytes: &[u8]) -> WireResult<(i32, i32)> {
    let (mut track_index, mut difficulty) = (0, 0);
    for_each_field(bytes, |w, field, wt| {
        match field {
            1 | 2 => {
                expect(wt, VARINT)?;
                let v = w.varint()? as i32;
                if field == 1 {
                    track_index = v;
                } else {
                    difficulty = v;
                }
            }
            _ => return Ok(false),
        }
        Ok(true)
    })?;
    Ok((track_index, difficulty))
}

/// Merges a MapPoint's fields into `p` (proto merge semantics for singular messages).
#[inline]
fn merge_point(bytes: &[u8], p: &mut Point3) -> WireResult<()> {
    // The layout of a point with x, y, z in order: read by fixed offsets.
    if bytes.len() == 27 && bytes[0] == 0x09 && bytes[9] == 0x11 && bytes[18] == 0x19 {
        let at = |i: usize| f64::from_le_bytes(bytes[i + 1..i + 9].try_into().expect("8 bytes"));
        *p = Point3 { x: at(0), y: at(9), z: at(18) };
        return Ok(());
    }
    for_each_field(bytes, |w, field, wt| {
        match field {
            1..=3 => {
                expect(wt, FIXED64)?;
                let v = f64::from_bits(w.fixed64()?);
                match field {
                    1 => p.x = v,
                    2 => p.y = v,
                    _ => p.z = v,
                }
            }
            _ => return Ok(false),
        }
        Ok(true)
    })?;
    Ok(())
}

fn push_point(w: &mut Wire, wt: u8, out: &mut Vec<Point3>) -> WireResult<()> {
    expect(wt, LEN)?;
    let mut p = Point3::default();
    merge_point(w.bytes()?, &mut p)?;
    out.push(p);
    Ok(())
}

fn decode_feature(bytes: &[u8]) -> WireResult<MapFeature> {
    let mut feature = MapFeature { id: 0, kind: MapFeatureKind::Unset };
    for_each_field(bytes, |w, field, wt| {
        match field {
            1 => {
                expect(wt, VARINT)?;
                feature.id = w.varint()? as i64;
            }
            3 | 4 | 5 | 7 | 8 | 9 | 10 => {
                expect(wt, LEN)?;
                merge_kind(field, w.bytes()?, &mut feature.kind)?;
            }
            _ => return Ok(false),
        }
        Ok(true)
    })?;
    Ok(feature)
}

/// A oneof member: merges into the current kind when it is the same member, else
/// replaces it (prost's rule).
fn merge_kind(field: u32, bytes: &[u8], kind: &mut MapFeatureKind) -> WireResult<()> {
    use MapFeatureKind as K;
    let same = matches!(
        (field, &*kind),
        (3, K::Lane(_))
            | (4, K::RoadLine(_))
            | (5, K::RoadEdge(_))
            | (7, K::StopSign(_))
            | (8, K::Crosswalk(_))
            | (9, K::SpeedBump(_))
            | (10, K::Driveway(_))
    );
    if !same {
        *kind = match field {
            3 => K::Lane(Lane::default()),
            4 => K::RoadLine(RoadLine::default()),
            5 => K::RoadEdge(RoadEdge::default()),
            7 => K::StopSign(StopSign::default()),
            8 => K::Crosswalk(Vec::new()),
            9 => K::SpeedBump(Vec::new()),
            _ => K::Driveway(Vec::new()),
        };
    }
    match kind {
        K::Lane(lane) => merge_lane(bytes, lane),
        K::RoadLine(l) => merge_typed_polyline(bytes, &mut l.line_type, &mut l.polyline),
        K::RoadEdge(e) => merge_typed_polyline(bytes, &mut e.edge_type, &mut e.polyline),
        K::StopSign(s) => merge_stop_sign(bytes, s),
        K::Crosswalk(p) | K::SpeedBump(p) | K::Driveway(p) => merge_polygon(bytes, p),
        K::Unset => unreachable!("a kind was just set"),
    }
}

fn merge_lane(bytes: &[u8], lane: &mut Lane) -> WireResult<()> {
    for_each_field(bytes, |w, field, wt| {
        match field {
            1 => {
                expect(wt, FIXED64)?;
                lane.speed_limit_mph = f64::from_bits(w.fixed64()?);
            }
            2 => {
                expect(wt, VARINT)?;
                lane.lane_type = w.varint()? as i32;
            }
            3 => {
                expect(wt, VARINT)?;
                lane.interpolating = w.varint()? != 0;
            }
            8 => push_point(w, wt, &mut lane.polyline)?,
            9 => repeated_varint(w, wt, &mut lane.entry_lanes, |v| v as i64)?,
            10 => repeated_varint(w, wt, &mut lane.exit_lanes, |v| v as i64)?,
            11 | 12 => {
                expect(wt, LEN)?;
                let n = decode_neighbor(w.bytes()?)?;
                if field == 11 { &mut lane.left_neighbors } else { &mut lane.right_neighbors }.push(n);
            }
            13 | 14 => {
                expect(wt, LEN)?;
                let b = decode_boundary(w.bytes()?)?;
                if field == 13 { &mut lane.left_boundaries } else { &mut lane.right_boundaries }.push(b);
            }
            _ => return Ok(false),
        }
        Ok(true)
    })?;
    Ok(())
}

fn decode_boundary(bytes: &[u8]) -> WireResult<BoundarySegment> {
    let mut b = BoundarySegment::default();
    for_each_field(bytes, |w, field, wt| {
        match field {
            1..=4 => {
                expect(wt, VARINT)?;
                let v = w.varint()?;
                match field {
                    1 => b.lane_start_index = v as i32,
                    2 => b.lane_end_index = v as i32,
                    3 => b.boundary_feature_id = v as i64,
                    _ => b.boundary_type = v as i32,
                }
            }
            _ => return Ok(false),
        }
        Ok(true)
    })?;
    Ok(b)
}

fn decode_neighbor(bytes: &[u8]) -> WireResult<LaneNeighbor> {
    let mut n = LaneNeighbor::default();
    for_each_field(bytes, |w, field, wt| {
        match field {
            1..=5 => {
                expect(wt, VARINT)?;
                let v = w.varint()?;
                match field {
                    1 => n.feature_id = v as i64,
                    2 => n.self_start_index = v as i32,
                    3 => n.self_end_index = v as i32,
                    4 => n.neighbor_start_index = v as i32,
                    _ => n.neighbor_end_index = v as i32,
                }
            }
            6 => {
                expect(wt, LEN)?;
                n.boundaries.push(decode_boundary(w.bytes()?)?);
            }
            _ => return Ok(false),
        }
        Ok(true)
    })?;
    Ok(n)
}

fn merge_typed_polyline(bytes: &[u8], type_code: &mut i32, polyline: &mut Vec<Point3>) -> WireResult<()> {
    for_each_field(bytes, |w, field, wt| {
        match field {
            1 => {
                expect(wt, VARINT)?;
                *type_code = w.varint()? as i32;
            }
            2 => push_point(w, wt, polyline)?,
            _ => return Ok(false),
        }
        Ok(true)
    })?;
    Ok(())
}

fn merge_stop_sign(bytes: &[u8], s: &mut StopSign) -> WireResult<()> {
    for_each_field(bytes, |w, field, wt| {
        match field {
            1 => repeated_varint(w, wt, &mut s.lanes, |v| v as i64)?,
            2 => {
                expect(wt, LEN)?;
                merge_point(w.bytes()?, &mut s.position)?;
            }
            _ => return Ok(false),
        }
        Ok(true)
    })?;
    Ok(())
}

fn merge_polygon(bytes: &[u8], polygon: &mut Vec<Point3>) -> WireResult<()> {
    for_each_field(bytes, |w, field, wt| {
        match field {
            1 => push_point(w, wt, polygon)?,
            _ => return Ok(false),
        }
        Ok(true)
    })?;
    Ok(())
}

fn decode_dynamic_state(bytes: &[u8]) -> WireResult<DynamicMapState> {
    let mut d = DynamicMapState::default();
    for_each_field(bytes, |w, field, wt| {
        match field {
            1 => {
                expect(wt, LEN)?;
                d.lane_states.push(decode_signal(w.bytes()?)?);
            }
            _ => return Ok(false),
        }
        Ok(true)
    })?;
    Ok(d)
}

fn decode_signal(bytes: &[u8]) -> WireResult<SignalLaneState> {
    let mut s = SignalLaneState::default();
    for_each_field(bytes, |w, field, wt| {
        match field {
            1 => {
                expect(wt, VARINT)?;
                s.lane = w.varint()? as i64;
            }
            2 => {
                expect(wt, VARINT)?;
                s.state = w.varint()? as i32;
            }
            3 => {
                expect(wt, LEN)?;
                merge_point(w.bytes()?, &mut s.stop_point)?;
            }
            _ => return Ok(false),
        }
        Ok(true)
    })?;
    Ok(s)
}
