#!/usr/bin/env python3
"""Does the coverage loss's target favour the equilibrium the truth is in?

The coverage loss pulls the predictor's histogram over equilibria, q (its mode
probabilities summed per equilibrium), towards the target q* = softmax(rho z) of the
equilibria's standardized cumulative advantages (docs/game.md). Where q* puts less mass on
the right equilibrium than q does, the loss costs accuracy. This script measures both on
a model's predictions: per scene, Mean Shift over its K joint samples scored by the
utility model (the package's `mean_shift` and `target_histogram`, the same definitions as
training), the equilibrium holding the sample nearest the logged future (joint ADE over
both targets' valid future steps), and the mass q* and q give it.

Input: `nashformer predict --checkpoint RUN --data DIR --out FILE --samples --utility DIR`
(every scene's K samples, probabilities and scores) and the scenario files of DIR. Needs
numpy and the package (`pip install ./crates/python`, or `maturin develop` in
crates/python) in the interpreter that runs it:

    python scripts/target_ranking.py PREDICTIONS.jsonl DIR [--bandwidth 10] [--rho 1]

Not part of CI.
"""

import argparse
import json

import numpy as np

import nashformer


def joint_ade(samples, truth, valid):
    """[K] mean displacement over both targets' valid future steps."""
    d = np.linalg.norm(samples - truth[None], axis=-1)  # [K, 2, 80]
    return (d * valid[None]).sum(axis=(1, 2)) / max(valid.sum(), 1)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("predictions")
    ap.add_argument("data")
    ap.add_argument("--bandwidth", type=float, default=10.0)
    ap.add_argument("--rho", type=float, default=1.0)
    args = ap.parse_args()
    scenes = {s.id: s for s in nashformer.read_scenarios(args.data)}
    rows = []
    with open(args.predictions) as f:
        for line in f:
            p = json.loads(line)
            s = scenes[p["scenario_id"]]
            ids = list(s.track_ids)
            rows_of = [ids.index(i) for i in p["object_ids"]]
            truth, valid = s.tracks[rows_of][:, 11:91, 0:2], s.valid[rows_of][:, 11:91]
            samples = p["samples"]
            if samples.get("scores") is None:
                raise SystemExit(f"{args.predictions}: no scores; run predict with --samples --utility DIR")
            traj = np.asarray(samples["trajectories"], dtype=np.float32)
            scores = np.asarray(samples["scores"], dtype=np.float32)
            prob = np.asarray(samples["probabilities"], dtype=np.float64)
            fit = nashformer.mean_shift(traj, scores, args.bandwidth)
            m = len(fit)
            q_star = nashformer.target_histogram(fit.scores, args.rho, "standardized")
            q = nashformer.predicted_histogram(fit.labels, prob, m)
            right = fit.labels[np.argmin(joint_ade(traj, truth, valid))]
            rows.append((m, q_star[right], q[right], np.argmax(q_star) == right, np.argmax(q) == right))
    a = np.array(rows, dtype=np.float64)
    several = a[a[:, 0] > 1]
    print(f"{len(a)} scenes, {a[:, 0].mean():.2f} equilibria per scene (b = {args.bandwidth} m); "
          f"{len(several)} with more than one")
    print(f"  uniform share of an equilibrium: {np.mean(1 / several[:, 0]):.3f}")
    print(f"  q* of the equilibrium holding the sample nearest the truth: {several[:, 1].mean():.3f} "
          f"(the largest of q* in {several[:, 3].mean():.3f} of the scenes)")
    print(f"  q of it (the predictor's):                                 {several[:, 2].mean():.3f} "
          f"(the largest of q in {several[:, 4].mean():.3f})")


if __name__ == "__main__":
    main()
