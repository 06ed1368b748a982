#!/usr/bin/env python3
"""Checks a `nashformer predict --format submission` archive with the Waymo Open Dataset's
own `motion_submission_pb2` (the official protobuf classes), so that a submission is known
to parse as the server parses it before it is uploaded.

Not part of CI and not needed to build or test the repository. Set up a virtual
environment outside the repository (the wheel's TensorFlow dependency is not needed for
the protobuf classes, hence --no-deps):

    python3 -m venv ~/.venvs/wod && ~/.venvs/wod/bin/pip install --no-deps waymo-open-dataset-tf-2-12-0==1.6.4 \
        && ~/.venvs/wod/bin/pip install "protobuf>=3.20,<4.22"

    check_submission.py DIR/submission.tar.gz [--scenarios N] [--predictions FILE.jsonl]

Every shard must parse as a MotionChallengeSubmission with submission_type
INTERACTION_PREDICTION, the same metadata in each (account_name, unique_method_name,
uses_lidar_data, uses_camera_data, uses_public_model_pretraining, num_model_parameters
set); every scenario once, with 1 to 6 ScoredJointTrajectory of exactly 2
ObjectTrajectory of 16 points each. With --scenarios, that many scenarios in all; with
--predictions (`predict`'s JSON lines of the same run), every point equals the
prediction's world-frame position at track steps 15, 20, ..., 90 and every confidence
its mode's. Prints a JSON summary as its last line; exit code 1 on any violation.
"""

import argparse
import json
import sys
import tarfile

try:
    from waymo_open_dataset.protos import motion_submission_pb2
except ImportError:
    print("check_submission.py needs the waymo-open-dataset protobuf classes; see the top of this file", file=sys.stderr)
    sys.exit(0)

REQUIRED = ["account_name", "unique_method_name", "uses_lidar_data", "uses_camera_data",
            "uses_public_model_pretraining", "num_model_parameters"]
METADATA = REQUIRED + ["authors", "affiliation", "description", "method_link", "public_model_names"]


def fail(problems, text):
    problems.append(text)


def check(archive, n_expected, predictions):
    problems = []
    seen = {}
    metadata = None
    n_shards = 0
    with tarfile.open(archive, "r:gz") as tar:
        for member in tar.getmembers():
            data = tar.extractfile(member).read()
            shard = motion_submission_pb2.MotionChallengeSubmission()
            shard.ParseFromString(data)
            n_shards += 1
            if shard.submission_type != motion_submission_pb2.MotionChallengeSubmission.INTERACTION_PREDICTION:
                fail(problems, f"{member.name}: submission_type {shard.submission_type}")
            for field in REQUIRED:
                if not shard.HasField(field):
                    fail(problems, f"{member.name}: {field} is not set")
            this = {f: (list(getattr(shard, f)) if f in ("authors", "public_model_names") else getattr(shard, f))
                    for f in METADATA}
            if metadata is None:
                metadata = this
            elif this != metadata:
                fail(problems, f"{member.name}: metadata differs from the first shard's")
            for sp in shard.scenario_predictions:
                sid = sp.scenario_id
                if sid in seen:
                    fail(problems, f"{member.name}: scenario {sid} appears twice")
                if sp.WhichOneof("prediction_set") != "joint_prediction":
                    fail(problems, f"{sid}: no joint_prediction")
                joint = sp.joint_prediction.joint_trajectories
                if not 1 <= len(joint) <= 6:
                    fail(problems, f"{sid}: {len(joint)} joint trajectories")
                modes = []
                for m, jt in enumerate(joint):
                    if len(jt.trajectories) != 2:
                        fail(problems, f"{sid}: mode {m} has {len(jt.trajectories)} objects")
                    objs = []
                    for ot in jt.trajectories:
                        t = ot.trajectory
                        if len(t.center_x) != 16 or len(t.center_y) != 16:
                            fail(problems, f"{sid}: mode {m}, object {ot.object_id}: {len(t.center_x)} points")
                        objs.append((ot.object_id, list(zip(t.center_x, t.center_y))))
                    modes.append((jt.confidence, objs))
                seen[sid] = modes
    if n_expected is not None and len(seen) != n_expected:
        fail(problems, f"{len(seen)} scenarios, expected {n_expected}")
    n_compared = 0
    if predictions:
        with open(predictions) as f:
            for line in f:
                if not line.strip():
                    continue
                rec = json.loads(line)
                modes = seen.get(rec["scenario_id"])
                if modes is None:
                    fail(problems, f"{rec['scenario_id']}: in the predictions, not in the submission")
                    continue
                for m, (mode, (conf, objs)) in enumerate(zip(rec["modes"], modes)):
                    if abs(mode["confidence"] - conf) > 1e-6 * max(1.0, abs(conf)):
                        fail(problems, f"{rec['scenario_id']}: mode {m} confidence {conf} != {mode['confidence']}")
                    for a, (oid, points) in enumerate(objs):
                        if oid != rec["object_ids"][a]:
                            fail(problems, f"{rec['scenario_id']}: mode {m} object {a} id {oid} != {rec['object_ids'][a]}")
                        want = [mode["trajectories"][a][5 * s + 4] for s in range(16)]
                        if any(abs(p[0] - w[0]) > 1e-3 or abs(p[1] - w[1]) > 1e-3 for p, w in zip(points, want)):
                            fail(problems, f"{rec['scenario_id']}: mode {m} object {a}: points differ")
                n_compared += 1
    summary = {"archive": archive, "shards": n_shards, "scenarios": len(seen),
               "compared_with_predictions": n_compared, "metadata": metadata,
               "problems": problems[:20], "n_problems": len(problems)}
    for p in problems[:20]:
        print("problem:", p, file=sys.stderr)
    print(json.dumps(summary))
    return 1 if problems else 0


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("archive")
    ap.add_argument("--scenarios", type=int)
    ap.add_argument("--predictions")
    args = ap.parse_args()
    sys.exit(check(args.archive, args.scenarios, args.predictions))


if __name__ == "__main__":
    main()
