"""womd_metrics against `nashformer metrics`: the same predictions as the official op's
arrays and as the CLI's JSON input (from `nashformer baseline`), and a predictions file
against its scenario files, must give the same dict, number for number."""

import importlib.util
import json
import math

import numpy as np
import pytest

import nashformer
from conftest import WORKSPACE


@pytest.fixture(scope="module")
def baseline_input(cli, generated, tmp_path_factory):
    """The metrics input JSON `nashformer baseline --kind cv-braking` writes, parsed."""
    out = tmp_path_factory.mktemp("baseline") / "cv_braking.json"
    cli("baseline", "--kind", "cv-braking", "--data", generated, "--out", out)
    return out, json.loads(out.read_text())


def _converter():
    """scripts/python_metrics_speed.py's `arrays`: a metrics input as the op's arrays."""
    spec = importlib.util.spec_from_file_location("python_metrics_speed", WORKSPACE / "scripts" / "python_metrics_speed.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.arrays


to_arrays = _converter()


def test_arrays_give_the_cli_report(cli, baseline_input):
    path, doc = baseline_input
    expected = cli("metrics", "--input", path, parse_json=True)
    got = nashformer.womd_metrics(**to_arrays(doc))
    assert got == expected
    assert set(got["mean"]) == {"min_ade", "min_fde", "miss_rate", "overlap_rate", "map", "soft_map"}


def test_float64_inputs_and_a_config_override(cli, baseline_input, tmp_path):
    path, doc = baseline_input
    arrays = to_arrays(doc)
    arrays = {k: (v.astype(np.float64) if isinstance(v, np.ndarray) and v.dtype == np.float32 else v) for k, v in arrays.items()}
    config = {"max_predictions": 3, "step_configurations": [{"measurement_step": 15, "lateral_miss_threshold": 3.0, "longitudinal_miss_threshold": 6.0}]}
    doc = dict(doc, config=config)
    override = tmp_path / "override.json"
    override.write_text(json.dumps(doc))
    expected = cli("metrics", "--input", override, parse_json=True)
    got = nashformer.womd_metrics(**arrays, config=config)
    assert got == expected
    assert len(got["breakdown"]) == 3


def _predictions_file(scenarios, path):
    """A predictions file (predict's JSON lines) of 6 joint modes per scene: both targets
    at their current velocity scaled by 1.0, 0.8, ... (at track steps 11..90)."""
    lines = []
    for s in scenarios:
        pair = s.target_pair
        now = s.current_time_index
        modes = []
        for c, scale in enumerate([1.0, 0.8, 0.6, 0.4, 0.2, 0.0]):
            trajectories = []
            for i in pair:
                x, y, vx, vy = s.tracks[i, now, [0, 1, 7, 8]]
                steps = np.arange(1, 81) * 0.1 * scale
                trajectories.append(np.stack([x + vx * steps, y + vy * steps], -1).astype(np.float32).tolist())
            confidence = [0.3, 0.2, 0.2, 0.1, 0.1, 0.1][c]
            modes.append({"confidence": confidence, "weight": confidence, "sample": c, "trajectories": trajectories})
        ids = [int(s.track_ids[i]) for i in pair]
        lines.append(json.dumps({"scenario_id": s.id, "object_ids": ids, "sampling": "cv", "modes": modes}))
    path.write_text("\n".join(lines) + "\n")


def test_a_predictions_file_gives_the_cli_report(cli, generated, tmp_path):
    scenarios = list(nashformer.read_scenarios(generated))
    predictions = tmp_path / "predictions.jsonl"
    _predictions_file(scenarios, predictions)
    expected = cli("metrics", "--predictions", predictions, "--scenarios", generated, parse_json=True)
    assert nashformer.womd_metrics_from_files(predictions, generated) == expected
    assert nashformer.womd_metrics_from_files(str(predictions), [str(generated)]) == expected


def test_the_array_path_equals_the_file_path(generated, tmp_path):
    """The same predictions through both entry points: scenario tracks as the ground
    truth arrays, the file's 80 steps subsampled to the challenge's 16 (steps 15..90)."""
    scenarios = list(nashformer.read_scenarios(generated))
    predictions = tmp_path / "predictions.jsonl"
    _predictions_file(scenarios, predictions)
    records = [json.loads(line) for line in predictions.read_text().splitlines()]
    a = max(s.track_ids.size for s in scenarios)
    b = len(scenarios)
    gt = np.zeros((b, a, 91, 7), np.float32)
    valid = np.zeros((b, a, 91), bool)
    types = np.zeros((b, a), np.int64)
    ids = np.zeros((b, a), np.int64)
    traj = np.zeros((b, 1, 6, 2, 16, 2), np.float32)
    score = np.zeros((b, 1, 6), np.float32)
    index = np.zeros((b, 1, 2), np.int64)
    for i, (s, r) in enumerate(zip(scenarios, records)):
        n = s.track_ids.size
        gt[i, :n] = s.tracks[..., [0, 1, 3, 4, 6, 7, 8]]
        valid[i, :n] = s.valid
        types[i, :n] = s.object_types
        ids[i, :n] = s.track_ids
        ids[i, n:] = -1 - np.arange(a - n)
        index[i, 0] = s.target_pair
        for c, mode in enumerate(r["modes"]):
            score[i, 0, c] = mode["confidence"]
            traj[i, 0, c] = np.array(mode["trajectories"], np.float32)[:, 4::5]
    got = nashformer.womd_metrics(traj, score, gt, valid, index, types, object_id=ids)
    expected = nashformer.womd_metrics_from_files(predictions, generated)
    assert got == expected


def test_an_all_true_mask_and_default_ids_change_nothing(baseline_input):
    _, doc = baseline_input
    arrays = to_arrays(doc)
    full = nashformer.womd_metrics(**arrays)
    arrays.pop("object_id")
    arrays.pop("scenario_id")
    mask = np.ones(arrays["prediction_ground_truth_indices"].shape, bool)
    assert nashformer.womd_metrics(**arrays, prediction_ground_truth_indices_mask=mask) == full


@pytest.mark.parametrize(
    "field, change, message",
    [
        ("prediction_trajectory", lambda a: a[..., :1], r"prediction_trajectory: has shape .* expected \[B, M, K, N, T, 2\]"),
        ("prediction_score", lambda a: a[:, :, :2], r"prediction_score: has shape"),
        ("ground_truth_trajectory", lambda a: a[..., :6], r"ground_truth_trajectory: has shape"),
        ("ground_truth_is_valid", lambda a: a[:, :, :5], r"ground_truth_is_valid: has shape"),
        ("prediction_ground_truth_indices", lambda a: a + 10_000, r"prediction_ground_truth_indices\[0, 0, 0\]: .* not an agent index"),
        ("object_type", lambda a: a + 7, r"object_type\[0, 0\]: .* not a WOMD type code"),
    ],
)
def test_bad_arrays_are_named(baseline_input, field, change, message):
    arrays = to_arrays(baseline_input[1])
    arrays[field] = change(arrays[field])
    with pytest.raises(ValueError, match=message):
        nashformer.womd_metrics(**arrays)


def test_nan_is_named_where_it_matters(baseline_input):
    arrays = to_arrays(baseline_input[1])
    traj = arrays["prediction_trajectory"].copy()
    traj[1, 0, 2, 1, 3, 0] = math.nan
    with pytest.raises(ValueError, match=r"prediction_trajectory\[1, 0, 2, 1, 3, 0\]: is not a finite number"):
        nashformer.womd_metrics(**dict(arrays, prediction_trajectory=traj))
    gt = arrays["ground_truth_trajectory"].copy()
    gt[~arrays["ground_truth_is_valid"]] = math.nan  # NaN in invalid states carries nothing
    assert nashformer.womd_metrics(**dict(arrays, ground_truth_trajectory=gt)) == nashformer.womd_metrics(**arrays)
    valid_at = np.argwhere(arrays["ground_truth_is_valid"])[0]
    gt[tuple(valid_at)] = math.nan
    with pytest.raises(ValueError, match="non-finite"):
        nashformer.womd_metrics(**dict(arrays, ground_truth_trajectory=gt))


def test_bad_config_and_missing_files_are_named(baseline_input, generated, tmp_path):
    arrays = to_arrays(baseline_input[1])
    with pytest.raises(ValueError, match="max_prediction"):
        nashformer.womd_metrics(**arrays, config={"max_prediction": 3})
    with pytest.raises(FileNotFoundError, match="absent.jsonl"):
        nashformer.womd_metrics_from_files(tmp_path / "absent.jsonl", generated)
    broken = tmp_path / "broken.jsonl"
    broken.write_text('{"scenario_id": "x"\n')
    with pytest.raises(ValueError, match="broken.jsonl"):
        nashformer.womd_metrics_from_files(broken, generated)


def test_several_joint_predictions_per_scene_give_the_cli_report(cli, baseline_input, tmp_path):
    """M = 2 (each scene's joint prediction twice, the second with its modes reversed):
    scored one after the other, as the CLI does."""
    _, doc = baseline_input
    doc = json.loads(json.dumps(doc))
    for s in doc["scenarios"]:
        (p,) = s["predictions"]
        s["predictions"] = [p, {"object_ids": p["object_ids"], "joint": p["joint"][::-1]}]
    path = tmp_path / "two.json"
    path.write_text(json.dumps(doc))
    expected = cli("metrics", "--input", path, parse_json=True)
    arrays = to_arrays(doc)
    assert arrays["prediction_trajectory"].shape[1] == 2
    assert nashformer.womd_metrics(**arrays) == expected


def test_real_scenes_give_the_cli_report(cli, shared_file, tmp_path):
    """The cv-braking baseline on the real scenes of real_extra.tfrecord."""
    out = tmp_path / "real.json"
    cli("baseline", "--kind", "cv-braking", "--data", shared_file("womd/real_extra.tfrecord"), "--out", out)
    doc = json.loads(out.read_text())
    assert len(doc["scenarios"]) > 30
    assert nashformer.womd_metrics(**to_arrays(doc)) == cli("metrics", "--input", out, parse_json=True)


def test_ground_truth_from_scenarios(generated, tmp_path):
    scenarios = list(nashformer.read_scenarios(generated))
    predictions = tmp_path / "predictions.jsonl"
    _predictions_file(scenarios, predictions)
    records = [json.loads(line) for line in predictions.read_text().splitlines()]
    traj = np.array([[[m["trajectories"] for m in r["modes"]]] for r in records], np.float32)[..., 4::5, :]
    score = np.array([[[m["confidence"] for m in r["modes"]]] for r in records], np.float32)
    pairs = np.array([[s.target_pair] for s in scenarios])
    gt = nashformer.ground_truth(scenarios)
    got = nashformer.womd_metrics(prediction_trajectory=traj, prediction_score=score, prediction_ground_truth_indices=pairs, **gt)
    assert got == nashformer.womd_metrics_from_files(predictions, generated)


def test_a_masked_agent_is_a_smaller_joint_prediction(cli, baseline_input, tmp_path):
    """Masking the second agent scores each prediction as its first agent alone: the CLI's
    numbers for the same input with one-agent predictions."""
    _, doc = baseline_input
    arrays = to_arrays(doc)
    mask = np.ones(arrays["prediction_ground_truth_indices"].shape, bool)
    mask[:, :, 1] = False
    single = json.loads(json.dumps(doc))
    for s in single["scenarios"]:
        for p in s["predictions"]:
            p["object_ids"] = p["object_ids"][:1]
            for mode in p["joint"]:
                mode["trajectories"] = mode["trajectories"][:1]
    path = tmp_path / "single.json"
    path.write_text(json.dumps(single))
    expected = cli("metrics", "--input", path, parse_json=True)
    assert nashformer.womd_metrics(**arrays, prediction_ground_truth_indices_mask=mask) == expected


def test_bool_bytes_other_than_one_are_true(baseline_input):
    arrays = to_arrays(baseline_input[1])
    bytes_ = arrays["ground_truth_is_valid"].astype(np.uint8) * 2
    assert nashformer.womd_metrics(**dict(arrays, ground_truth_is_valid=bytes_.view(np.bool_))) == nashformer.womd_metrics(**arrays)


def test_floats_are_not_indices(baseline_input):
    arrays = to_arrays(baseline_input[1])
    with pytest.raises(TypeError, match="(?s)must hold integers, got dtype float64.*prediction_ground_truth_indices"):
        nashformer.womd_metrics(**dict(arrays, prediction_ground_truth_indices=arrays["prediction_ground_truth_indices"] + 0.5))


def test_bad_values_are_named_by_the_arrays_indices(baseline_input):
    arrays = to_arrays(baseline_input[1])
    valid = arrays["ground_truth_is_valid"]
    b, agent, t = np.argwhere(valid[:, 2:, :])[0] + [0, 2, 0]
    gt = arrays["ground_truth_trajectory"].copy()
    gt[b, agent, t, 3] = math.nan
    with pytest.raises(ValueError, match=rf"ground_truth_trajectory\[{b}, {agent}, {t}\]: a valid state has a non-finite value"):
        nashformer.womd_metrics(**dict(arrays, ground_truth_trajectory=gt))
    ids = arrays["object_id"].copy()
    first, second = np.flatnonzero(valid[0].any(axis=1))[:2]
    ids[0, second] = ids[0, first]
    with pytest.raises(ValueError, match=rf"object_id\[0, {second}\]: .* also the id of agent {first}"):
        nashformer.womd_metrics(**dict(arrays, object_id=ids))
