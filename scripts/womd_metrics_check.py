#!/usr/bin/env python3
"""The Waymo toolkit's own motion-metrics op against `nashformer metrics`, row by row.

Setup (outside the repository; not part of CI):

    python3.11 -m venv /tmp/venv-tf
    /tmp/venv-tf/bin/pip install "tensorflow-cpu==2.12.0" "numpy<1.24"
    /tmp/venv-tf/bin/pip install --no-deps "waymo-open-dataset-tf-2-12-0==1.6.4"

Run (from the repository root, after `cargo build --release`):

    /tmp/venv-tf/bin/python scripts/womd_metrics_check.py [--bin target/release/nashformer] \
        [--noisy SEED] INPUT.json...

Each INPUT is a `nashformer metrics --input` file (for example `nashformer baseline --kind
cv-braking --data DIR --out INPUT.json`, on generated or real scenes). With `--noisy SEED`
each input is also checked with its predictions replaced by the ground truth plus seeded
noise of several sizes (6 modes, random confidences), so that hits, misses and the
precision curve all occur. For every input the script runs `nashformer metrics`, feeds the
same objects and predictions to `py_metrics_ops.motion_metrics` with the challenge
configuration, and compares every breakdown row (object type x measurement step) of minADE,
minFDE, miss rate, overlap rate and mAP within 1e-3. The op has no soft mAP; soft mAP is
checked against the toolkit's definition by hand-computed cases in
`crates/metrics/tests/womd_metrics.rs`.

A row the op fills with its empty value (no measurement of that type at that step) must
be `null` in nashformer's report. The last line of output is one JSON object with the
inputs, the rows compared and the largest difference; the exit status is 1 on any
mismatch. Without TensorFlow or the toolkit the script says so and exits 0.
"""

import argparse
import json
import math
import os
import random
import subprocess
import sys
import tempfile

TOLERANCE = 1e-3
METRICS = ["min_ade", "min_fde", "miss_rate", "overlap_rate", "map"]
TYPES = {"vehicle": 1, "pedestrian": 2, "cyclist": 3}
TYPE_NAMES = {1: "vehicle", 2: "pedestrian", 3: "cyclist"}
# The interaction challenge's configuration (the toolkit's challenge settings).
CONFIG_TEXT = """
track_steps_per_second: 10
prediction_steps_per_second: 2
track_history_samples: 10
track_future_samples: 80
speed_lower_bound: 1.4
speed_upper_bound: 11.0
speed_scale_lower: 0.5
speed_scale_upper: 1.0
step_configurations { measurement_step: 5 lateral_miss_threshold: 1.0 longitudinal_miss_threshold: 2.0 }
step_configurations { measurement_step: 9 lateral_miss_threshold: 1.8 longitudinal_miss_threshold: 3.6 }
step_configurations { measurement_step: 15 lateral_miss_threshold: 3.0 longitudinal_miss_threshold: 6.0 }
max_predictions: 6
"""
N_PRED_STEPS = 16


def toolkit():
    """The op and the config proto, or None with the reason."""
    try:
        os.environ.setdefault("TF_CPP_MIN_LOG_LEVEL", "2")
        import numpy as np  # noqa: F401
        import tensorflow as tf  # noqa: F401
        from google.protobuf import text_format
        from waymo_open_dataset.metrics.ops import py_metrics_ops
        from waymo_open_dataset.metrics.python import config_util_py
        from waymo_open_dataset.protos import motion_metrics_pb2
    except ImportError as e:
        return None, str(e)
    config = text_format.Parse(CONFIG_TEXT, motion_metrics_pb2.MotionMetricsConfig())
    return (py_metrics_ops, config_util_py, config), None


def noisy(doc, seed):
    """`doc` with each joint prediction replaced by 6 modes: the ground truth at the 16
    prediction steps (track steps 15, 20, ..., 90) plus a drift that grows along the path
    and Gaussian jitter, one size per mode (0.2 to 12 m times a random scale of the
    prediction), with random confidences."""
    rng = random.Random(seed)
    out = json.loads(json.dumps(doc))
    for scenario in out["scenarios"]:
        by_id = {o["object_id"]: o for o in scenario["objects"]}
        for pred in scenario["predictions"]:
            modes = []
            # Per prediction, a scale from 0.5 to 20, so that some predictions hit and others miss.
            scale = math.exp(rng.uniform(math.log(0.5), math.log(20.0)))
            for size in (0.2 * scale, 0.6 * scale, 1.5 * scale, 3.0 * scale, 6.0 * scale, 12.0 * scale):
                trajectories = []
                for oid in pred["object_ids"]:
                    states = by_id[oid]["states"]
                    last = states[10]
                    heading = rng.uniform(-math.pi, math.pi)
                    drift = [math.cos(heading) * size, math.sin(heading) * size]
                    path = []
                    for s in range(N_PRED_STEPS):
                        row = states[15 + 5 * s]
                        if row[7] > 0.5:
                            last = row
                        f = (s + 1) / N_PRED_STEPS
                        path.append([last[0] + f * drift[0] + rng.gauss(0, 0.1 * size),
                                     last[1] + f * drift[1] + rng.gauss(0, 0.1 * size)])
                    trajectories.append(path)
                modes.append({"confidence": rng.random(), "trajectories": trajectories})
            pred["joint"] = modes
    return out


def ours(binary, path):
    """`nashformer metrics --input path`'s rows by (object type, measurement step)."""
    run = subprocess.run([binary, "metrics", "--input", path], capture_output=True, text=True)
    if run.returncode != 0:
        sys.exit(f"{binary} metrics --input {path} failed:\n{run.stderr}")
    report = json.loads(run.stdout)
    return {(r["object_type"], r["measurement_step"]): r for r in report["breakdown"]}


def official(tk, doc):
    """The toolkit op's rows by (object type, measurement step) for the same input, or
    None with the reason it cannot take it."""
    import numpy as np
    py_metrics_ops, config_util_py, config = tk
    scenarios = doc["scenarios"]
    n_modes = {len(p["joint"]) for s in scenarios for p in s["predictions"]}
    n_groups = {len(s["predictions"]) for s in scenarios}
    if len(n_modes) != 1 or len(n_groups) != 1:
        return None, (f"the op takes the same number of joint predictions and modes in every scenario; "
                      f"this input has {sorted(n_groups)} predictions and {sorted(n_modes)} modes per scenario")
    b, m, k = len(scenarios), n_groups.pop(), n_modes.pop()
    a = max(len(s["objects"]) for s in scenarios)
    t = len(scenarios[0]["objects"][0]["states"])
    pred = np.zeros((b, m, k, 2, N_PRED_STEPS, 2), np.float32)
    score = np.zeros((b, m, k), np.float32)
    gt = np.zeros((b, a, t, 7), np.float32)
    valid = np.zeros((b, a, t), bool)
    index = np.zeros((b, m, 2), np.int64)
    mask = np.zeros((b, m, 2), bool)
    otype = np.zeros((b, a), np.int64)
    oid = np.full((b, a), -1, np.int64)
    for i, s in enumerate(scenarios):
        slot = {}
        for j, o in enumerate(s["objects"]):
            slot[o["object_id"]] = j
            rows = np.asarray(o["states"], np.float64)
            gt[i, j] = rows[:, :7]
            valid[i, j] = rows[:, 7] > 0.5
            otype[i, j] = TYPES.get(o["object_type"], 4)
            oid[i, j] = o["object_id"]
        for g, p in enumerate(s["predictions"]):
            for n, obj in enumerate(p["object_ids"]):
                index[i, g, n] = slot[obj]
                mask[i, g, n] = True
            for q, mode in enumerate(p["joint"]):
                score[i, g, q] = mode["confidence"]
                pred[i, g, q] = np.asarray(mode["trajectories"], np.float32)
    values = py_metrics_ops.motion_metrics(
        prediction_trajectory=pred, prediction_score=score, ground_truth_trajectory=gt,
        ground_truth_is_valid=valid, prediction_ground_truth_indices=index,
        prediction_ground_truth_indices_mask=mask, object_type=otype, object_id=oid,
        scenario_id=np.asarray([s["scenario_id"] for s in scenarios]),
        config=config.SerializeToString())
    names = config_util_py.get_breakdown_names_from_motion_config(config)
    rows = {}
    for r, name in enumerate(names):
        kind, step = name.rsplit("_", 1)
        key = (TYPE_NAMES[{"TYPE_VEHICLE": 1, "TYPE_PEDESTRIAN": 2, "TYPE_CYCLIST": 3}[kind]], int(step))
        rows[key] = {metric: float(values[c][r].numpy()) for c, metric in enumerate(METRICS)}
    return rows, None


def compare(name, ours_rows, op_rows):
    """The rows compared, the largest difference and the mismatches."""
    compared, worst, bad = 0, 0.0, []
    for key, op in sorted(op_rows.items()):
        mine = ours_rows.get(key, {})
        for metric in METRICS:
            theirs, value = op[metric], mine.get(metric)
            if value is None:
                # The op's empty rows: nothing measured of that type at that step.
                if theirs not in (0.0, -1.0) and not math.isnan(theirs):
                    bad.append(f"{name} {key} {metric}: op {theirs}, ours null")
                continue
            compared += 1
            diff = abs(value - theirs)
            worst = max(worst, diff)
            if not diff <= TOLERANCE:
                bad.append(f"{name} {key} {metric}: op {theirs:.6f}, ours {value:.6f}")
    return compared, worst, bad


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("inputs", nargs="+")
    parser.add_argument("--bin", default="target/release/nashformer")
    parser.add_argument("--noisy", type=int, default=None, help="also check noisy ground truth with this seed")
    args = parser.parse_args()
    tk, missing = toolkit()
    if tk is None:
        print(f"skipped: TensorFlow or the Waymo toolkit is not installed ({missing}); see the top of this script")
        return 0
    total, worst, mismatches, checked = 0, 0.0, [], []
    with tempfile.TemporaryDirectory() as tmp:
        for path in args.inputs:
            with open(path) as f:
                doc = json.load(f)
            cases = [(path, path, doc)]
            if args.noisy is not None:
                variant = os.path.join(tmp, f"noisy_{len(checked)}.json")
                noisy_doc = noisy(doc, args.noisy)
                with open(variant, "w") as f:
                    json.dump(noisy_doc, f)
                cases.append((f"{path} (noisy ground truth, seed {args.noisy})", variant, noisy_doc))
            for name, file, d in cases:
                op_rows, why = official(tk, d)
                if op_rows is None:
                    print(f"{name}: not compared: {why}")
                    continue
                mine = ours(args.bin, file)
                n, w, bad = compare(name, mine, op_rows)
                mean = lambda m: sum(r[m] for r in mine.values() if r[m] is not None) / max(
                    1, sum(r[m] is not None for r in mine.values()))
                print(f"{name}: {len(d['scenarios'])} scenarios, {n} values compared, largest difference {w:.2e} "
                      f"(rows' mean minADE {mean('min_ade'):.3f}, miss rate {mean('miss_rate'):.3f}, "
                      f"overlap {mean('overlap_rate'):.3f}, mAP {mean('map'):.3f})")
                total, worst = total + n, max(worst, w)
                mismatches += bad
                checked.append(name)
    for line in mismatches:
        print("MISMATCH", line)
    print(json.dumps({"inputs": checked, "values_compared": total, "largest_difference": worst,
                      "tolerance": TOLERANCE, "mismatches": len(mismatches)}))
    return 1 if mismatches else 0


if __name__ == "__main__":
    sys.exit(main())
