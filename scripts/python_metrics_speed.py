#!/usr/bin/env python3
"""Throughput of `nashformer.womd_metrics` on arrays in the official metrics op's layout.

Generates a split of the built-in benchmark (or reads `--data` files), predicts it with the `cv-braking` baseline
(6 joint modes of both targets), turns the baseline's metrics input into the op's arrays
(B scenes, every scene's tracks as ground truth) and times womd_metrics over all of them:
the best time of runs repeated for at least a second and at least 5 times (the same rule
for the TF op with `--tf-op`, so the faster call is not judged on fewer chances). Checks that the result equals `nashformer metrics --input` on the same input.

Needs numpy and the package (`pip install ./crates/python`) in the interpreter that runs
it, and the `nashformer` command (`cargo build --release`):

    python scripts/python_metrics_speed.py [--scenes 500] [--bin target/release/nashformer]

With `--tf-op`, also times the Waymo toolkit's TensorFlow op (`motion_metrics`) on the
same arrays in the same run: run it with the interpreter of scripts/womd_metrics_check.py's
virtual environment (its top says how to make it) with the package installed there too.
"""

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

import nashformer

TYPE_CODES = {"unset": 0, "vehicle": 1, "pedestrian": 2, "cyclist": 3, "other": 4}


def arrays(doc):
    """A `nashformer metrics --input` document as the op's arrays: B scenarios, M joint
    predictions of N agents with K modes of T steps, every scenario's objects padded to
    the most (A) with never-valid rows and unique negative ids. The tests use it too."""
    scenes = doc["scenarios"]
    b = len(scenes)
    a = max(len(s["objects"]) for s in scenes)
    t_gt = len(scenes[0]["objects"][0]["states"])
    m = max(len(s["predictions"]) for s in scenes)
    k = max(len(p["joint"]) for s in scenes for p in s["predictions"])
    n = len(scenes[0]["predictions"][0]["object_ids"])
    t = len(scenes[0]["predictions"][0]["joint"][0]["trajectories"][0])
    gt = np.zeros((b, a, t_gt, 7), np.float32)
    valid = np.zeros((b, a, t_gt), bool)
    types = np.zeros((b, a), np.int64)
    ids = np.zeros((b, a), np.int64)
    traj = np.zeros((b, m, k, n, t, 2), np.float32)
    score = np.zeros((b, m, k), np.float32)
    index = np.zeros((b, m, n), np.int64)
    for i, s in enumerate(scenes):
        for j, o in enumerate(s["objects"]):
            rows = np.array([[float(v) for v in row] for row in o["states"]])
            gt[i, j], valid[i, j] = rows[:, :7], rows[:, 7] == 1.0
            types[i, j], ids[i, j] = TYPE_CODES[o["object_type"]], o["object_id"]
        ids[i, len(s["objects"]):] = -1 - np.arange(a - len(s["objects"]))
        for p, pred in enumerate(s["predictions"]):
            index[i, p] = [list(ids[i]).index(o) for o in pred["object_ids"]]
            for c, mode in enumerate(pred["joint"]):
                score[i, p, c] = mode["confidence"]
                traj[i, p, c] = np.array(mode["trajectories"], np.float32)
    return dict(prediction_trajectory=traj, prediction_score=score, ground_truth_trajectory=gt,
                ground_truth_is_valid=valid, prediction_ground_truth_indices=index, object_type=types,
                object_id=ids, scenario_id=[s["scenario_id"] for s in scenes])


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenes", type=int, default=500)
    parser.add_argument("--bin", default="target/release/nashformer")
    parser.add_argument("--data", help="score these scenario files (e.g. real WOMD) instead of generated scenes")
    parser.add_argument("--repeat", type=int, default=1, help="score the scenes this many times in one call")
    parser.add_argument("--tf-op", action="store_true", help="also time the toolkit's TF op on the same arrays")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        data, predictions = Path(tmp) / "data", Path(tmp) / "cv.json"
        if args.data:
            data = Path(args.data)
        else:
            subprocess.run([args.bin, "generate", "--scenes", str(args.scenes), "--seed", "3", "--out", str(data)], check=True, capture_output=True)
        subprocess.run([args.bin, "baseline", "--kind", "cv-braking", "--data", str(data), "--out", str(predictions)], check=True, capture_output=True)
        doc = json.loads(predictions.read_text())
        start = time.perf_counter()
        expected = json.loads(subprocess.run([args.bin, "metrics", "--input", str(predictions)], check=True, capture_output=True, text=True).stdout)
        cli_s = time.perf_counter() - start
    inputs = arrays(doc)
    if args.repeat > 1:  # the same scenes again, under new ids: a larger batch
        inputs = {k: (v * args.repeat if k == "scenario_id" else np.concatenate([v] * args.repeat)) for k, v in inputs.items()}
        inputs["scenario_id"] = [f"{i}" for i in range(len(inputs["scenario_id"]))]
    b = inputs["prediction_trajectory"].shape[0]
    got = nashformer.womd_metrics(**inputs)
    if args.repeat == 1 and got != expected:
        sys.exit("womd_metrics differs from `nashformer metrics --input` on the same input")
    best, runs = best_time(lambda: nashformer.womd_metrics(**inputs))
    print(f"{b} scenes, {inputs['ground_truth_trajectory'].shape[1]} agent slots each: "
          f"womd_metrics {best * 1e3:.2f} ms = {b / best:,.0f} scenes/s (best of {runs}); "
          f"`nashformer metrics --input` {cli_s:.2f} s with its JSON parse; equal results")
    line = {"scenes": b, "womd_metrics_scenes_per_s": round(b / best), "cli_seconds": round(cli_s, 3)}
    if args.tf_op:
        op_best, op_runs = time_tf_op(inputs)
        print(f"the toolkit's TF op on the same arrays: {op_best * 1e3:.1f} ms = {b / op_best:,.0f} scenes/s "
              f"(best of {op_runs}); womd_metrics is {op_best / best:.0f}x faster")
        line.update({"tf_op_scenes_per_s": round(b / op_best, 1), "speedup": round(op_best / best, 1)})
    print(json.dumps(line))


def best_time(call, min_runs=5, min_seconds=1.0):
    """The shortest of `call`'s times over runs repeated until there are at least
    `min_runs` and they took at least `min_seconds` in all, and how many runs that was."""
    times = []
    while len(times) < min_runs or sum(times) < min_seconds:
        start = time.perf_counter()
        call()
        times.append(time.perf_counter() - start)
    return min(times), len(times)


def time_tf_op(inputs):
    """The best time of the toolkit's `motion_metrics` op on the same arrays (`best_time`'s
    rule), and the number of runs."""
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from womd_metrics_check import toolkit

    tk, why = toolkit()
    if tk is None:
        sys.exit(f"--tf-op: the toolkit is not importable here ({why}); see scripts/womd_metrics_check.py")
    py_metrics_ops, _, config = tk
    arguments = dict(
        prediction_trajectory=inputs["prediction_trajectory"], prediction_score=inputs["prediction_score"],
        ground_truth_trajectory=inputs["ground_truth_trajectory"], ground_truth_is_valid=inputs["ground_truth_is_valid"],
        prediction_ground_truth_indices=inputs["prediction_ground_truth_indices"],
        prediction_ground_truth_indices_mask=np.ones(inputs["prediction_ground_truth_indices"].shape, bool),
        object_type=inputs["object_type"], object_id=inputs["object_id"],
        scenario_id=np.asarray(inputs["scenario_id"]), config=config.SerializeToString())
    return best_time(lambda: [v.numpy() for v in py_metrics_ops.motion_metrics(**arguments)])


if __name__ == "__main__":
    main()
