"""read_scenarios against `nashformer inspect --json` and against an independent
decoding of the same records (scripts/womd_summary.py's standard-library protobuf walk);
tokenize against the scenario's own tracks moved into each target's frame by NumPy."""

import importlib.util
import math
import struct

import numpy as np
import pytest

import nashformer
from conftest import WORKSPACE

REAL_FILES = [
    "womd/motion_data_one_scenario.tfrecord",
    "womd/womd_scenario_input.tfrecord",
    "womd/real_extra.tfrecord",
    "womd/motion_data_one_example.tfrecord",  # the tf.Example format
]
TRACK_TYPES = {0: "unset", 1: "vehicle", 2: "pedestrian", 3: "cyclist", 4: "other"}


def _summary_module():
    spec = importlib.util.spec_from_file_location("womd_summary", WORKSPACE / "scripts" / "womd_summary.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def summary(s: nashformer.Scenario) -> dict:
    """What `inspect --json` prints of a scenario, from the Python objects."""
    types = {name: 0 for name in ["vehicle", "pedestrian", "cyclist", "other", "unset"]}
    for code in s.object_types:
        types[TRACK_TYPES[int(code)]] += 1
    kinds = {kind: int(p.ids.size) for kind, p in s.map_polylines.items()}
    return {
        "scenario_id": s.id,
        "n_steps": int(s.timestamps.size),
        "current_time_index": s.current_time_index,
        "n_tracks": int(s.track_ids.size),
        "track_types": types,
        "n_map_features": sum(kinds.values()),
        "map_feature_kinds": kinds,
        "sdc_track_index": s.sdc_track_index,
        "tracks_to_predict": s.tracks_to_predict.tolist(),
        "objects_of_interest": s.objects_of_interest.tolist(),
        "has_traffic_lights": bool(s.traffic_lights.step.size),
    }


def check_layout(s: nashformer.Scenario):
    n, t = s.track_ids.size, s.timestamps.size
    assert s.tracks.shape == (n, t, 10) and s.tracks.dtype == np.float64
    assert s.valid.shape == (n, t) and s.valid.dtype == np.bool_
    np.testing.assert_array_equal(s.tracks[..., 9], s.valid.astype(np.float64))
    for kind, p in s.map_polylines.items():
        f = p.ids.size
        assert p.types.shape == (f,) and p.offsets.shape == (f + 1,), kind
        assert p.offsets[0] == 0 and p.offsets[-1] == p.points.shape[0] and np.all(np.diff(p.offsets) >= 0), kind
        assert p.points.shape[1:] == (3,) and p.points.dtype == np.float64, kind
    stops = s.map_polylines["stop_sign"]
    assert np.all(np.diff(stops.offsets) == 1), "a stop sign is one point"
    lights = s.traffic_lights
    assert lights.stop_point.shape == (lights.step.size, 3)
    assert np.all((0 <= lights.step) & (lights.step < t))


@pytest.mark.parametrize("relative", REAL_FILES)
def test_real_files_match_inspect(cli, shared_file, relative):
    path = shared_file(relative)
    expected = [line for line in map(__import__("json").loads, cli("inspect", "--json", path).splitlines())]
    got = list(nashformer.read_scenarios(path))
    assert len(got) == len(expected) > 0
    for s, e in zip(got, expected):
        e.pop("file")
        assert summary(s) == e
        check_layout(s)


def test_generated_scenes_match_inspect(cli, shard):
    expected = [__import__("json").loads(line) for line in cli("inspect", "--json", shard).splitlines()]
    got = list(nashformer.read_scenarios([shard]))
    assert [summary(s) for s in got] == [{k: v for k, v in e.items() if k != "file"} for e in expected]
    for s in got:
        check_layout(s)
        assert s.target_pair is not None


def test_a_directory_reads_its_shards(generated, shard):
    by_dir = [s.id for s in nashformer.read_scenarios(generated)]
    assert by_dir == [s.id for s in nashformer.read_scenarios(str(shard))]
    assert len(by_dir) == 12


def _fold(h):
    """An angle into [-pi, pi), as the reader normalises headings."""
    return (h + math.pi) % (2 * math.pi) - math.pi


def test_track_states_equal_an_independent_decoding(shared_file):
    """Every track's states decoded from the raw records with scripts/womd_summary.py's
    protobuf walk (the Scenario schema's field numbers: tracks 2; Track.id 1, states 3;
    ObjectState center_x/y/z 2-4 as doubles, length/width/height/heading/velocity_x/y
    5-10 as floats, valid 11)."""
    walk = _summary_module()
    path = shared_file("womd/motion_data_one_scenario.tfrecord")
    (payload,) = list(walk.records(str(path)))
    (s,) = list(nashformer.read_scenarios(path))
    tracks = [value for number, _, value in walk.fields(payload) if number == 2]
    assert len(tracks) == s.track_ids.size
    for i, track in enumerate(tracks):
        states = []
        for number, wire_type, value in walk.fields(track):
            if number == 1:
                assert walk.int32(value) == s.track_ids[i]
            if number == 3:
                row = [0.0] * 9 + [0.0]
                for n, _, v in walk.fields(value):
                    if n in (2, 3, 4):
                        row[n - 2] = struct.unpack("<d", v)[0]
                    elif 5 <= n <= 10:
                        row[n - 2] = struct.unpack("<f", v)[0]
                    elif n == 11:
                        row[9] = float(v)
                states.append(row)
        reference = np.array(states)
        got = s.tracks[i]
        assert got.shape == reference.shape
        np.testing.assert_array_equal(got[:, 9], reference[:, 9])
        valid = reference[:, 9] == 1.0
        keep = [0, 1, 2, 3, 4, 5, 7, 8]  # every channel but the heading, exactly
        np.testing.assert_array_equal(got[valid][:, keep], reference[valid][:, keep])
        folded = np.array([_fold(h) for h in reference[valid, 6]], dtype=np.float32)
        np.testing.assert_allclose(got[valid, 6], folded, atol=2e-6)


def test_tokenize_matches_the_tracks_in_each_targets_frame(shard):
    s = next(iter(nashformer.read_scenarios(shard)))
    tokens = nashformer.tokenize(s)
    pair = s.target_pair
    assert tokens["scenario_id"] == s.id and tokens["target_track_indices"] == pair
    now, cfg_history, cfg_future = s.current_time_index, 11, 80
    for v, (me, other) in zip(tokens["views"], [pair, pair[::-1]]):
        x0, y0, _, heading = v["frame"]
        state = s.tracks[me, now]
        assert (x0, y0) == (state[0], state[1]) and heading == pytest.approx(state[6], abs=1e-6)
        c, sn = math.cos(heading), math.sin(heading)

        def to_frame(xy):
            d = xy - np.array([x0, y0])
            return np.stack([c * d[..., 0] + sn * d[..., 1], -sn * d[..., 0] + c * d[..., 1]], axis=-1)

        agents = v["agent_track_indices"]
        assert agents[0] == me and agents[1] == other
        a = agents.size
        assert v["agents"].shape == (a, cfg_history, 19 + cfg_history) and v["agents"].dtype == np.float32
        history = s.tracks[agents, now - cfg_history + 1 : now + 1]
        observed = history[..., 9] == 1.0
        np.testing.assert_array_equal(v["agents_valid"], observed)
        np.testing.assert_allclose(v["agents"][..., :2][observed], to_frame(history[..., :2])[observed], atol=2e-3)
        future = s.tracks[[me, other], now + 1 : now + 1 + cfg_future]
        seen = future[..., 9] == 1.0
        assert v["future"].shape == (2, cfg_future, 4)
        np.testing.assert_array_equal(v["future_valid"], seen)
        np.testing.assert_allclose(v["future"][..., :2][seen], to_frame(future[..., :2])[seen], atol=2e-3)
        assert v["map"].shape == (v["map_valid"].shape[0], 20, 13)
        assert v["map_feature_indices"].shape == (v["map"].shape[0],)


def test_tokenize_config_overrides_and_names_unknown_keys(shard):
    s = next(iter(nashformer.read_scenarios(shard)))
    small = nashformer.tokenize(s, {"max_agents": 4, "max_map_segments": 8, "agent_futures": True})
    for v in small["views"]:
        assert v["agents"].shape[0] <= 4 and v["map"].shape[0] <= 8
        assert v["agents_future"].shape == (v["agents"].shape[0], 80, 4)
    with pytest.raises(ValueError, match="max_agent"):
        nashformer.tokenize(s, {"max_agent": 4})
    with pytest.raises(ValueError, match="points_per_segment"):
        nashformer.tokenize(s, {"points_per_segment": 0})
    with pytest.raises(ValueError, match="pair"):
        nashformer.tokenize(s, pair=(0, 10_000))


def test_a_missing_file_is_file_not_found():
    with pytest.raises(FileNotFoundError, match="no_such_file.tfrecord"):
        list(nashformer.read_scenarios("/nonexistent/no_such_file.tfrecord"))


def test_a_directory_without_records_is_named(tmp_path):
    with pytest.raises(ValueError, match="no TFRecord files"):
        nashformer.read_scenarios(tmp_path)


def test_paths_of_the_wrong_type_are_a_type_error():
    with pytest.raises(TypeError, match="paths"):
        nashformer.read_scenarios(42)


def _corrupt_copy(shard, tmp_path, record):
    """A copy of the shard with one byte of record `record`'s payload flipped; returns
    the copy and that record's byte offset."""
    data = bytearray(shard.read_bytes())
    offset = 0
    for _ in range(record):
        (length,) = struct.unpack_from("<Q", data, offset)
        offset += 8 + 4 + length + 4
    data[offset + 12 + 20] ^= 0xFF
    out = tmp_path / "corrupt.tfrecord"
    out.write_bytes(bytes(data))
    return out, offset


def test_a_corrupt_record_names_file_record_and_offset(shard, tmp_path):
    bad, offset = _corrupt_copy(shard, tmp_path, 3)
    it = nashformer.read_scenarios(bad)
    ids = []
    with pytest.raises(nashformer.ScenarioError) as caught:
        for s in it:
            ids.append(s.id)
    assert len(ids) == 3
    e = caught.value
    assert e.path == str(bad) and e.record_index == 3 and e.byte_offset == offset
    assert "record 3" in str(e) and "corrupt.tfrecord" in str(e) and "CRC" in str(e)
    assert isinstance(e, ValueError)


def test_skip_corrupt_reads_the_rest_and_counts(shard, tmp_path):
    bad, _ = _corrupt_copy(shard, tmp_path, 3)
    it = nashformer.read_scenarios(bad, skip_corrupt=True)
    ids = [s.id for s in it]
    clean = [s.id for s in nashformer.read_scenarios(shard)]
    assert ids == clean[:3] + clean[4:]
    assert it.n_skipped == 1 and len(it.skip_errors) == 1 and "record 3" in it.skip_errors[0]


def test_a_truncated_file_is_named(shard, tmp_path):
    cut = tmp_path / "cut.tfrecord"
    data = shard.read_bytes()
    cut.write_bytes(data[: len(data) - 100])
    with pytest.raises(nashformer.ScenarioError, match="truncated") as caught:
        list(nashformer.read_scenarios(cut))
    assert caught.value.record_index == 11


def test_a_file_that_is_not_a_tfrecord_is_named(tmp_path):
    junk = tmp_path / "junk.tfrecord"
    junk.write_bytes(b"this is not a TFRecord file at all, only text" * 3)
    with pytest.raises(nashformer.ScenarioError, match="junk.tfrecord"):
        list(nashformer.read_scenarios(junk))


def test_arrays_are_fresh_and_writable(shard):
    s = next(iter(nashformer.read_scenarios(shard)))
    a = s.tracks
    a[:] = 0
    assert s.tracks.any(), "each read builds a new array"


def _read_safetensors(path):
    """A safetensors file's float32 and uint8 tensors by name, read by hand (an 8-byte
    little-endian header length, a JSON header of dtype / shape / offsets, the data)."""
    import json

    raw = path.read_bytes()
    (n,) = struct.unpack_from("<Q", raw)
    header = json.loads(raw[8 : 8 + n])
    dtypes = {"F32": np.float32, "U8": np.uint8, "I64": np.int64, "U32": np.uint32, "F64": np.float64}
    out = {}
    for name, t in header.items():
        if name == "__metadata__" or t["dtype"] not in dtypes:
            continue
        start, end = t["data_offsets"]
        out[name] = np.frombuffer(raw[8 + n + start : 8 + n + end], dtype=dtypes[t["dtype"]]).reshape(t["shape"])
    return out


def test_tokenize_equals_the_inputs_export_batch_writes(cli, generated, tmp_path):
    """A one-step tiny run's exported batch (`nashformer export-batch`, 2 scenes, two
    views each, padded) holds tokenize's arrays under the run's tokenizer config."""
    import json

    run = tmp_path / "run"
    cli("train", "--preset", "tiny", "--data", generated, "--out", run, "--steps", 1, "--batch-size", 2)
    batch = tmp_path / "batch.safetensors"
    cli("export-batch", "--checkpoint", run, "--data", generated, "--scenes", 2, "--out", batch)
    exported = _read_safetensors(batch)
    config = json.loads((run / "config.json").read_text())["model"]["tokenizer"]
    scenarios = list(nashformer.read_scenarios(generated))[:2]
    for i, s in enumerate(scenarios):
        for v, view in enumerate(nashformer.tokenize(s, config)["views"]):
            row = 2 * i + v
            a, segments = view["agents"].shape[0], view["map"].shape[0]
            np.testing.assert_array_equal(exported["input.agents"][row, :a], view["agents"])
            np.testing.assert_array_equal(exported["input.agents_valid"][row, :a].astype(bool), view["agents_valid"])
            assert not exported["input.agents_valid"][row, a:].any(), "padding after the view's agents"
            np.testing.assert_array_equal(exported["input.map"][row, :segments], view["map"])
            np.testing.assert_array_equal(exported["input.map_valid"][row, :segments].astype(bool), view["map_valid"])


@pytest.mark.parametrize("relative", ["womd/real_extra.tfrecord", "womd/motion_data_one_example.tfrecord"])
def test_tokenize_real_scenes_in_each_targets_frame(shared_file, relative):
    """The frame check above on real scenes (every one with a target pair)."""
    n = 0
    for s in nashformer.read_scenarios(shared_file(relative)):
        if s.target_pair is None:
            continue
        n += 1
        now = s.current_time_index
        for v, (me, other) in zip(nashformer.tokenize(s)["views"], [s.target_pair, s.target_pair[::-1]]):
            x0, y0, _, heading = v["frame"]
            c, sn = math.cos(heading), math.sin(heading)
            future = s.tracks[[me, other], now + 1 : now + 81]
            seen = future[..., 9] == 1.0
            d = future[..., :2] - np.array([x0, y0])
            in_frame = np.stack([c * d[..., 0] + sn * d[..., 1], -sn * d[..., 0] + c * d[..., 1]], axis=-1)
            np.testing.assert_array_equal(v["future_valid"], seen)
            np.testing.assert_allclose(v["future"][..., :2][seen], in_frame[seen], atol=5e-3)
            assert v["agent_track_indices"][0] == me
    assert n > 0


@pytest.mark.parametrize("relative", ["womd/motion_data_one_scenario.tfrecord", "womd/motion_data_one_example.tfrecord"])
def test_scenarios_pickle(shared_file, relative):
    import pickle

    (s,) = list(nashformer.read_scenarios(shared_file(relative)))
    back = pickle.loads(pickle.dumps(s))
    assert back.id == s.id and summary(back) == summary(s)
    np.testing.assert_array_equal(back.tracks, s.tracks)
    for kind in s.map_polylines:
        np.testing.assert_array_equal(back.map_polylines[kind].points, s.map_polylines[kind].points)
    np.testing.assert_array_equal(back.traffic_lights.state, s.traffic_lights.state)


def test_os_errors_carry_errno_and_filename():
    with pytest.raises(FileNotFoundError) as caught:
        list(nashformer.read_scenarios("/nonexistent/no_such_file.tfrecord"))
    assert caught.value.errno == 2 and caught.value.filename == "/nonexistent/no_such_file.tfrecord"


def test_a_given_pair_is_checked(shard):
    s = next(iter(nashformer.read_scenarios(shard)))
    a, _ = s.target_pair
    with pytest.raises(ValueError, match="pair: both targets are track"):
        nashformer.tokenize(s, pair=(a, a))
    with pytest.raises(ValueError, match="out of range"):
        nashformer.tokenize(s, pair=(a, 10_000))


def test_numpy_scalars_in_a_config(shard):
    s = next(iter(nashformer.read_scenarios(shard)))
    tokens = nashformer.tokenize(s, {"max_agents": np.int64(3), "agent_futures": np.bool_(True), "map_center_ahead": np.float32(10.0)})
    assert tokens["views"][0]["agents"].shape[0] <= 3 and "agents_future" in tokens["views"][0]
