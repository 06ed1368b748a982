#!/usr/bin/env python3
"""Reading speed of WOMD Scenario files: Python's upb protobuf against `nashformer`.

A reference and benchmark script, not part of CI and not needed to build or test the
repository. It reads WOMD Scenario TFRecord files two ways in the same run:

1. The usual Python path: this script's own TFRecord framing, the official generated
   classes (`waymo_open_dataset.protos.scenario_pb2.Scenario.FromString`, run by the upb
   backend of the `protobuf` package), then extraction of each scenario into NumPy arrays
   (the layout is in `extract` below). It is timed twice: parse alone, and parse plus
   extraction.
2. The native path, when `import nashformer` works: `nashformer.read_scenarios(paths)`,
   touching every field of every scenario by the same names (attributes there, dict keys
   here). Skipped, with a line saying so, when the package is not installed.

Then it compares the two paths' arrays for every scenario (np.array_equal, with dtype and
shape; NaN equals NaN in float arrays), prints each difference with the scenario id and
field, and exits 1 on any mismatch. It ends with a table and one JSON line.

Two things to know when reading the numbers and the comparison:
- The timed upb loops check the masked CRC of each record's length (8 bytes, free) but not
  the CRC32C of the payloads: in pure Python that would cost far more than the parse.
  `--check-crc` checks every payload once, before and outside the timing. The Rust reader
  behind `nashformer` checks both CRCs, so its timings include them.
- The native reader folds headings into [-pi, pi) (crates/scene/src/scenario.rs,
  `normalize_angle`); the extraction here keeps the heading as stored. Before comparing,
  the reference headings are folded by the same rule, and the number of headings that
  needed it is printed; `--raw-headings` compares them as stored instead.

Install, in a virtual environment outside the repository (`--no-deps` because the Waymo
wheel pins TensorFlow, JAX and more, none of which the generated `_pb2` modules import):

    python3 -m venv /tmp/venv-upb
    /tmp/venv-upb/bin/pip install numpy==2.4.6 protobuf==7.37.1
    /tmp/venv-upb/bin/pip install --no-deps waymo-open-dataset-tf-2-12-0==1.6.7

Those pins were used for the numbers in the report that came with this script (Python
3.11). The generated modules also load under protobuf 4.21.12, 4.25.8, 5.29.5 and 6.33.6,
all on upb and giving bit-identical arrays; 4.21 is the first release whose default backend
is upb (3.20 loads them too, but on the slow pure-Python backend, which this script warns
about). Later, the native package goes into the same environment:

    /tmp/venv-upb/bin/pip install ./crates/python

Run from the repository root:

    /tmp/venv-upb/bin/python scripts/read_speed_upb.py [FILES...] [--repeats 3] [--check-crc]
        [--raw-headings]

FILES defaults to ../shared/data/womd/real_extra.tfrecord (43 scenarios, 34.2 MB).
"""

import argparse
import itertools
import json
import operator
import os
import platform
import statistics
import struct
import sys
import time

try:
    import numpy as np
    from google.protobuf import __version__ as PROTOBUF_VERSION
    from google.protobuf.internal import api_implementation
    from google.protobuf.message import DecodeError
    from waymo_open_dataset.protos import scenario_pb2
except ImportError as e:
    sys.exit(f"read_speed_upb.py: {e}; set up the environment described at the top of this file")

REPO_ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
DEFAULT_FILE = os.path.join(REPO_ROOT, "..", "shared", "data", "womd", "real_extra.tfrecord")

# Map feature kinds: the names of the MapFeature `feature_data` oneof, in schema order.
MAP_KINDS = ("lane", "road_line", "road_edge", "stop_sign", "crosswalk", "speed_bump", "driveway")
POLYLINE_KINDS = ("lane", "road_line", "road_edge")  # `polyline` and a `type` enum
POLYGON_KINDS = ("crosswalk", "speed_bump", "driveway")  # `polygon`, no type
POLYLINE_FIELDS = ("ids", "types", "offsets", "points")
LIGHT_FIELDS = ("step", "lane", "state", "stop_point")
SCALAR_FIELDS = ("id", "current_time_index", "sdc_track_index")
ARRAY_FIELDS = (
    "timestamps",
    "track_ids",
    "object_types",
    "tracks",
    "valid",
    "tracks_to_predict",
    "predict_difficulty",
    "objects_of_interest",
)
HEADING = 6  # channel of `tracks` that holds the heading
PI32 = float(np.float32(np.pi))  # pi rounded to float32, the bound of the native fold


# --- TFRecord framing -------------------------------------------------------------------
#
# A record is: uint64 LE payload length, uint32 LE masked CRC32C of those 8 bytes, the
# payload, uint32 LE masked CRC32C of the payload.


# The masked CRC32C of scripts/womd_summary.py (this directory's standard-library reader).
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from womd_summary import masked_crc32c  # noqa: E402


def records(path, check_payload_crc=False):
    """Yields each record's payload (a memoryview into the file's bytes).

    The length CRC is always checked (8 bytes, cheap); the payload CRC only on request.
    """
    with open(path, "rb") as f:
        data = f.read()
    view = memoryview(data)
    pos, index, end = 0, 0, len(data)
    while pos < end:
        if end - pos < 12:
            raise ValueError(f"{path}: record {index}: truncated header at byte {pos}")
        length, length_crc = struct.unpack_from("<QI", data, pos)
        if masked_crc32c(view[pos : pos + 8]) != length_crc:
            raise ValueError(f"{path}: record {index}: bad length CRC at byte {pos}")
        start = pos + 12
        stop = start + length
        if stop + 4 > end:
            raise ValueError(f"{path}: record {index}: truncated payload at byte {pos}")
        payload = view[start:stop]
        if check_payload_crc:
            (payload_crc,) = struct.unpack_from("<I", data, stop)
            if masked_crc32c(payload) != payload_crc:
                raise ValueError(f"{path}: record {index}: bad payload CRC at byte {pos}")
        yield payload
        pos = stop + 4
        index += 1


# --- extraction: one Scenario message -> a dict of NumPy arrays ---------------------------


# Getters that read several fields of a message at once, as one tuple.
STATE_FIELDS = ("center_x", "center_y", "center_z", "length", "width", "height",
                "heading", "velocity_x", "velocity_y", "valid")
STATE = operator.attrgetter(*STATE_FIELDS)
XYZ = operator.attrgetter("x", "y", "z")


def rows_to_array(rows, width):
    """float64[len(rows), width] from a list of equal-length tuples (np.fromiter over the
    flattened values is markedly faster than np.array on a list of tuples)."""
    flat = itertools.chain.from_iterable(rows)
    return np.fromiter(flat, dtype=np.float64, count=width * len(rows)).reshape(len(rows), width)


def extract(msg):
    """The arrays of one scenario, in the layout the native package shares.

    - `tracks` float64[N, T, 10]: center_x, center_y, center_z, length, width, height,
      heading, velocity_x, velocity_y, valid (1.0 or 0.0); an absent field reads as 0,
      as the schema's default. `valid` is bool[N, T], the last channel.
    - `sdc_track_index`: None when the field is absent or -1, else the index.
    - `map_polylines[kind]`: `ids`, `types` (the lane, road line or road edge type; 0 for
      stop signs and polygons), `offsets` int64[F+1] into `points` float64[P, 3]. A stop
      sign contributes its one position, a polygon its points as stored (not closed).
      Features appear in file order; a feature with none of the seven kinds set is left out.
    - `traffic_lights`: one row per lane state of every dynamic map state; `step` is the
      index of the dynamic map state.
    """
    n_steps = len(msg.timestamps_seconds)

    # Agents: one tuple of ten numbers per state, shaped once at the end.
    rows = []
    for i, track in enumerate(msg.tracks):
        states = track.states
        if len(states) != n_steps:
            raise ValueError(f"{msg.scenario_id}: tracks[{i}] has {len(states)} states, not {n_steps}")
        rows.extend(map(STATE, states))
    tracks = rows_to_array(rows, 10).reshape(len(msg.tracks), n_steps, 10)

    # Map: per kind, the ids, types, point offsets and points, in file order.
    parts = {kind: ([], [], [0], []) for kind in MAP_KINDS}
    for feature in msg.map_features:
        kind = feature.WhichOneof("feature_data")
        if kind is None:
            continue
        ids, types, offsets, points = parts[kind]
        data = getattr(feature, kind)
        if kind in POLYLINE_KINDS:
            points.extend(map(XYZ, data.polyline))
            types.append(data.type)
        elif kind == "stop_sign":
            points.append(XYZ(data.position))
            types.append(0)
        else:
            points.extend(map(XYZ, data.polygon))
            types.append(0)
        ids.append(feature.id)
        offsets.append(len(points))
    map_polylines = {
        kind: {
            "ids": np.array(ids, dtype=np.int64),
            "types": np.array(types, dtype=np.int32),
            "offsets": np.array(offsets, dtype=np.int64),
            "points": rows_to_array(points, 3),
        }
        for kind, (ids, types, offsets, points) in parts.items()
    }

    # Traffic lights: flattened over the dynamic map states.
    steps, lanes, signal_states, stop_points = [], [], [], []
    for step, dynamic in enumerate(msg.dynamic_map_states):
        for lane_state in dynamic.lane_states:
            steps.append(step)
            lanes.append(lane_state.lane)
            signal_states.append(lane_state.state)
            stop_points.append(XYZ(lane_state.stop_point))

    sdc = msg.sdc_track_index if msg.HasField("sdc_track_index") else -1
    required = msg.tracks_to_predict
    return {
        "id": msg.scenario_id,
        "timestamps": np.array(list(msg.timestamps_seconds), dtype=np.float64),
        "current_time_index": msg.current_time_index,
        "track_ids": np.array([t.id for t in msg.tracks], dtype=np.int64),
        "object_types": np.array([t.object_type for t in msg.tracks], dtype=np.int32),
        "tracks": tracks,
        "valid": tracks[:, :, 9] != 0.0,
        "sdc_track_index": None if sdc == -1 else sdc,
        "tracks_to_predict": np.array([r.track_index for r in required], dtype=np.int64),
        "predict_difficulty": np.array([r.difficulty for r in required], dtype=np.int32),
        "objects_of_interest": np.array(list(msg.objects_of_interest), dtype=np.int64),
        "map_polylines": map_polylines,
        "traffic_lights": {
            "step": np.array(steps, dtype=np.int32),
            "lane": np.array(lanes, dtype=np.int64),
            "state": np.array(signal_states, dtype=np.int32),
            "stop_point": rows_to_array(stop_points, 3),
        },
    }


# --- one accessor for both paths ----------------------------------------------------------


def field(obj, name):
    """A field by name: a dict key in the reference scenes, an attribute in the native ones."""
    return obj[name] if isinstance(obj, dict) else getattr(obj, name)


def touch(scene):
    """Reads every field of a scene once (what a consumer of the arrays would do)."""
    for name in SCALAR_FIELDS + ARRAY_FIELDS:
        field(scene, name)
    polylines = field(scene, "map_polylines")
    for kind in MAP_KINDS:
        entry = polylines[kind]
        for name in POLYLINE_FIELDS:
            field(entry, name)
    lights = field(scene, "traffic_lights")
    for name in LIGHT_FIELDS:
        field(lights, name)


# --- the timed paths ----------------------------------------------------------------------


def parse_all(paths, do_extract):
    """Frames and parses every record of `paths`; extracts and touches when asked. Returns
    the number of scenarios."""
    count = 0
    from_string = scenario_pb2.Scenario.FromString
    for path in paths:
        for payload in records(path):
            msg = from_string(payload)
            if do_extract:
                touch(extract(msg))
            count += 1
    return count


def frame_all(paths):
    """Framing alone (file read, headers, length CRCs): the floor under both upb timings."""
    return sum(1 for path in paths for _ in records(path))


def native_all(nashformer, paths):
    """Reads every scenario with the native package and touches every field."""
    count = 0
    for scene in nashformer.read_scenarios(list(paths)):
        touch(scene)
        count += 1
    return count


def timed(fn, repeats):
    """Runs fn() `repeats` times; returns (count, list of seconds)."""
    seconds, count = [], None
    for _ in range(repeats):
        start = time.perf_counter()
        n = fn()
        seconds.append(time.perf_counter() - start)
        if count is not None and n != count:
            raise RuntimeError(f"run counted {n} scenarios after {count}")
        count = n
    return count, seconds


# --- comparison ---------------------------------------------------------------------------


def fold_headings(headings):
    """Headings folded into [-pi, pi) exactly as the native reader folds them: in float32,
    with the wrap computed in float64, and both edges going to -pi."""
    pi32 = np.float32(np.pi)
    h = headings.astype(np.float32)  # exact: the values are float32 on the wire
    keep = ((h >= -pi32) & (h < pi32)) | ~np.isfinite(h)
    a = h.astype(np.float64)
    with np.errstate(invalid="ignore"):
        wrapped = (a - 2.0 * np.pi * np.floor((a + np.pi) / (2.0 * np.pi))).astype(np.float32)
    wrapped = np.where((wrapped >= -pi32) & (wrapped < pi32), wrapped, -pi32)
    return np.where(keep, h, wrapped).astype(np.float64), int(np.count_nonzero(~keep))


def compare_array(ref, got, where):
    """Differences between a reference array and a native value, as strings."""
    if not isinstance(got, np.ndarray):
        return [f"{where}: native gives {type(got).__name__}, not a numpy array"]
    if got.dtype != ref.dtype:
        return [f"{where}: dtype {got.dtype}, expected {ref.dtype}"]
    if got.shape != ref.shape:
        return [f"{where}: shape {got.shape}, expected {ref.shape}"]
    if np.array_equal(ref, got, equal_nan=ref.dtype.kind == "f"):
        return []
    differ = ref != got
    if ref.dtype.kind == "f":
        differ &= ~(np.isnan(ref) & np.isnan(got))
    first = tuple(int(i) for i in np.argwhere(differ)[0])
    return [
        f"{where}: {int(np.count_nonzero(differ))} of {ref.size} values differ; "
        f"first at {first}: native {got[first]!r}, expected {ref[first]!r}"
    ]


def compare_scalar(ref, got, where):
    if type(got) is not type(ref) or got != ref:
        return [f"{where}: native {got!r} ({type(got).__name__}), expected {ref!r} ({type(ref).__name__})"]
    return []


def compare_scene(ref, got):
    """Every difference between one reference scene (dict) and one native scene."""
    out = []
    sid = ref["id"]
    for name in SCALAR_FIELDS:
        out += compare_scalar(ref[name], field(got, name), f"{sid}: {name}")
    for name in ARRAY_FIELDS:
        out += compare_array(ref[name], field(got, name), f"{sid}: {name}")
    polylines = field(got, "map_polylines")
    for kind in MAP_KINDS:
        for name in POLYLINE_FIELDS:
            where = f"{sid}: map_polylines[{kind!r}].{name}"
            out += compare_array(ref["map_polylines"][kind][name], field(polylines[kind], name), where)
    lights = field(got, "traffic_lights")
    for name in LIGHT_FIELDS:
        out += compare_array(ref["traffic_lights"][name], field(lights, name), f"{sid}: traffic_lights.{name}")
    return out


# --- notes on the data --------------------------------------------------------------------


def data_notes(msg, notes):
    """Counts what is unusual in one scenario message into `notes` (a dict of counters)."""

    def add(key, n=1):
        notes[key] = notes.get(key, 0) + n

    n_steps = len(msg.timestamps_seconds)
    add("scenarios")
    add(f"scenarios with {n_steps} steps")
    if not msg.HasField("sdc_track_index"):
        add("scenarios without sdc_track_index")
    elif msg.sdc_track_index == -1:
        add("scenarios with sdc_track_index -1")
    for track in msg.tracks:
        if len(track.states) != n_steps:
            add("tracks whose state count differs from the step count")
        for s in track.states:
            add("states")
            if not s.valid:
                add("invalid states")
                if s.ByteSize() == 0:
                    add("invalid states that are empty messages")
            if not (-PI32 <= s.heading < PI32):
                add("valid headings outside [-pi, pi)" if s.valid else "invalid headings outside [-pi, pi)")
    for feature in msg.map_features:
        kind = feature.WhichOneof("feature_data")
        add(f"map features: {kind or 'none set (left out)'}")
        if kind == "stop_sign" and not feature.stop_sign.HasField("position"):
            add("stop signs without a position (read as 0, 0, 0)")
        if kind in POLYGON_KINDS:
            polygon = getattr(feature, kind).polygon
            if len(polygon) > 1 and polygon[0] == polygon[-1]:
                add("polygons stored closed (first point repeated last)")
        if kind in POLYLINE_KINDS and len(getattr(feature, kind).polyline) == 0:
            add(f"{kind} features with no points")
    ids = [f.id for f in msg.map_features]
    if len(set(ids)) != len(ids):
        add("scenarios with repeated map feature ids")
    track_ids = [t.id for t in msg.tracks]
    if len(set(track_ids)) != len(track_ids):
        add("scenarios with repeated track ids")
    if len(msg.dynamic_map_states) != n_steps:
        add("scenarios whose dynamic map state count differs from the step count")
    for dynamic in msg.dynamic_map_states:
        for lane_state in dynamic.lane_states:
            add("traffic light lane states")
            if not lane_state.HasField("stop_point"):
                add("lane states without a stop point (read as 0, 0, 0)")
    for name in ("compressed_frame_laser_data", "frame_camera_tokens"):
        if len(getattr(msg, name)):
            add(f"scenarios carrying {name} (not extracted)")


# --- reporting ----------------------------------------------------------------------------


def cpu_model():
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def load_native():
    """The `nashformer` module, or (None, reason)."""
    try:
        import nashformer
    except ImportError as e:
        return None, f"import nashformer failed ({e})"
    if not hasattr(nashformer, "read_scenarios"):
        return None, "nashformer has no read_scenarios"
    return nashformer, None


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("files", nargs="*", default=[DEFAULT_FILE], help="WOMD Scenario TFRecord files")
    parser.add_argument("--repeats", type=int, default=3, help="timed runs of each path (default 3)")
    parser.add_argument("--check-crc", action="store_true", help="check every payload CRC once, untimed")
    parser.add_argument("--raw-headings", action="store_true", help="compare headings as stored, unfolded")
    args = parser.parse_args()
    paths = [os.path.normpath(p) for p in args.files]
    if args.repeats < 1:
        parser.error("--repeats must be at least 1")

    impl = api_implementation.Type()
    if impl != "upb":
        print(f"warning: protobuf runs its {impl!r} backend, not upb; the upb numbers are not upb's",
              file=sys.stderr)
    total_bytes = sum(os.path.getsize(p) for p in paths)

    # One untimed pass: checks the files (and their CRCs on request), keeps the reference
    # arrays for the comparison and counts what is unusual in the data.
    reference, notes = [], {}
    try:
        for path in paths:
            for index, payload in enumerate(records(path, check_payload_crc=args.check_crc)):
                try:
                    msg = scenario_pb2.Scenario.FromString(payload)
                except DecodeError as e:
                    raise ValueError(f"{path}: record {index} is not a Scenario ({e})") from None
                data_notes(msg, notes)
                reference.append(extract(msg))
    except (OSError, ValueError) as e:
        sys.exit(f"read_speed_upb.py: {e}")

    # Timings: framing alone, upb parse, upb parse + extraction, native.
    results = {}
    results["framing"] = timed(lambda: frame_all(paths), args.repeats)
    results["upb_parse"] = timed(lambda: parse_all(paths, False), args.repeats)
    results["upb_extract"] = timed(lambda: parse_all(paths, True), args.repeats)

    nashformer, skipped = load_native()
    mismatches, native_scenes, native_error = [], None, None
    if nashformer is not None:
        try:
            results["native"] = timed(lambda: native_all(nashformer, paths), args.repeats)
            native_scenes = list(nashformer.read_scenarios(list(paths)))
        except Exception as e:  # a reader error is a result to report, not a crash
            native_error = f"{type(e).__name__}: {e}"
            mismatches.append(f"native reader failed: {native_error}")

    # Comparison, scenario by scenario.
    folded = 0
    if native_scenes is not None:
        if len(native_scenes) != len(reference):
            mismatches.append(f"native reads {len(native_scenes)} scenarios, upb {len(reference)}")
        for ref, got in zip(reference, native_scenes):
            if not args.raw_headings:
                tracks = ref["tracks"].copy()
                tracks[:, :, HEADING], n = fold_headings(tracks[:, :, HEADING])
                folded += n
                ref = dict(ref, tracks=tracks)
            mismatches += compare_scene(ref, got)

    # Report.
    n = len(reference)
    print(f"files: {', '.join(paths)} ({n} scenarios, {total_bytes / 1e6:.1f} MB)")
    print(f"python {platform.python_version()}, protobuf {PROTOBUF_VERSION} ({impl}), numpy {np.__version__}")
    print(f"cpu: {cpu_model()} ({os.cpu_count()} logical cores)")
    print(f"CRC: length CRCs checked in every run; payload CRCs "
          + ("checked once, untimed" if args.check_crc else "not checked (--check-crc checks them once, untimed)")
          + " on the upb side")
    print("data:")
    for key, value in notes.items():
        print(f"  {key}: {value}")
    print()
    labels = {
        "framing": "framing only (read, split)",
        "upb_parse": "upb parse",
        "upb_extract": "upb parse + extract",
        "native": "nashformer.read_scenarios",
    }
    print(f"{'path':<28} {'best s':>8} {'median s':>9} {'scenes/s':>9} {'MB/s':>8}")
    rates = {}
    for key, (count, seconds) in results.items():
        best = min(seconds)
        rates[key] = count / best
        print(f"{labels[key]:<28} {best:>8.3f} {statistics.median(seconds):>9.3f} "
              f"{rates[key]:>9.1f} {total_bytes / best / 1e6:>8.1f}")
    if nashformer is None:
        print(f"{labels['native']:<28} skipped: {skipped}")
    print(f"(best of {args.repeats} runs; scenes/s and MB/s from the best)")
    native_rate = rates.get("native")
    if native_rate is not None:
        print(f"native / upb parse + extract: {native_rate / rates['upb_extract']:.2f}x; "
              f"native / upb parse: {native_rate / rates['upb_parse']:.2f}x")

    if native_scenes is not None or native_error is not None:
        if not args.raw_headings:
            print(f"headings folded into [-pi, pi) in the reference before comparing: {folded}")
        if mismatches:
            print(f"MISMATCH: {len(mismatches)} difference(s)")
            for line in mismatches:
                print(f"  {line}")
        else:
            print(f"all {n} scenarios equal on every field")

    summary = {
        "files": paths,
        "scenarios": n,
        "bytes": total_bytes,
        "repeats": args.repeats,
        "upb_payload_crc_in_timing": False,
        "upb_payload_crc_checked_untimed": args.check_crc,
        "framing_scenes_per_s": round(rates["framing"], 2),
        "upb_parse_scenes_per_s": round(rates["upb_parse"], 2),
        "upb_parse_extract_scenes_per_s": round(rates["upb_extract"], 2),
        "native_scenes_per_s": None if native_rate is None else round(native_rate, 2),
        "native_over_upb_parse_extract": None if native_rate is None else round(native_rate / rates["upb_extract"], 3),
        "native_over_upb_parse": None if native_rate is None else round(native_rate / rates["upb_parse"], 3),
        "native_skipped": skipped,
        "arrays_equal": None if native_scenes is None and native_error is None else not mismatches,
        "headings_folded": None if native_scenes is None or args.raw_headings else folded,
        "python": platform.python_version(),
        "protobuf": PROTOBUF_VERSION,
        "protobuf_impl": impl,
        "numpy": np.__version__,
        "nashformer": getattr(nashformer, "__version__", None) if nashformer else None,
        "cpu": cpu_model(),
        "cpus": os.cpu_count(),
    }
    print(json.dumps(summary))
    return 1 if mismatches else 0


if __name__ == "__main__":
    sys.exit(main())
