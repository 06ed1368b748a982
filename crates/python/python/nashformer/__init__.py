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
