"""NashFormer for Python: native WOMD reading, the official WOMD joint metrics and the
game module (Mean Shift equilibria, nearest-LNE labels, histograms, NES, the coverage
loss, the utility model), all in Rust, without TensorFlow.

    import nashformer
    for scenario in nashformer.read_scenarios("training.tfrecord-00000-of-01000"):
        tracks = scenario.tracks          # float64 [N, 91, 10]
        lanes = scenario.map_polylines["lane"]

`nashformer.torch.CoverageLoss` adds the coverage loss to a PyTorch training loop
(imported only where torch is installed). See docs/python.md.
"""

from typing import Iterable

from ._native import (
    MapPolylines,
    MeanShiftResult,
    Scenario,
    ScenarioError,
    ScenarioIterator,
    TrafficLights,
    UtilityModel,
    __version__,
    coverage_loss,
    fps_select,
    mean_shift,
    nearest_lne_labels,
    nes_select,
    nms_select,
    predicted_histogram,
    read_scenarios,
    target_histogram,
    tokenize,
    womd_metrics,
    womd_metrics_from_files,
)


def ground_truth(scenarios: "Iterable[Scenario]") -> dict:
    """The ground-truth arguments of `womd_metrics` from scenarios (`read_scenarios`):
    `ground_truth_trajectory` float32 [B, A, T, 7] (x, y, length, width, heading, vx, vy),
    `ground_truth_is_valid` bool [B, A, T], `object_type` int64 [B, A], `object_id` int64
    [B, A] and `scenario_id`, every scenario's tracks in their order, padded to the most
    tracks with never-valid rows (ids above every real one). Index a scenario's tracks in
    `prediction_ground_truth_indices` by their position (e.g. `s.target_pair`):

        gt = nashformer.ground_truth(scenarios)
        nashformer.womd_metrics(prediction_trajectory=traj, prediction_score=score,
                                prediction_ground_truth_indices=pairs, **gt)
    """
    import numpy as np

    scenarios = list(scenarios)
    if not scenarios:
        raise ValueError("scenarios: is empty")
    b = len(scenarios)
    a = max(s.track_ids.size for s in scenarios)
    t = scenarios[0].timestamps.size
    for s in scenarios:
        if s.timestamps.size != t:
            raise ValueError(f"scenarios: {s.id!r} has {s.timestamps.size} steps, the first {t}")
    trajectory = np.zeros((b, a, t, 7), np.float32)
    valid = np.zeros((b, a, t), bool)
    object_type = np.zeros((b, a), np.int64)
    object_id = np.zeros((b, a), np.int64)
    for i, s in enumerate(scenarios):
        n = s.track_ids.size
        trajectory[i, :n] = s.tracks[..., [0, 1, 3, 4, 6, 7, 8]]
        valid[i, :n] = s.valid
        object_type[i, :n] = s.object_types
        object_id[i, :n] = s.track_ids
        base = int(s.track_ids.max()) + 1 if n else 0
        object_id[i, n:] = base + np.arange(a - n)
    return {
        "ground_truth_trajectory": trajectory,
        "ground_truth_is_valid": valid,
        "object_type": object_type,
        "object_id": object_id,
        "scenario_id": [s.id for s in scenarios],
    }


__all__ = [
    "MapPolylines",
    "MeanShiftResult",
    "Scenario",
    "ScenarioError",
    "ScenarioIterator",
    "TrafficLights",
    "UtilityModel",
    "__version__",
    "coverage_loss",
    "fps_select",
    "ground_truth",
    "mean_shift",
    "nearest_lne_labels",
    "nes_select",
    "nms_select",
    "predicted_histogram",
    "read_scenarios",
    "target_histogram",
    "tokenize",
    "womd_metrics",
    "womd_metrics_from_files",
]
