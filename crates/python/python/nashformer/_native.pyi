"""Type stubs of the `nashformer._native` extension (re-exported by `nashformer`).

Arrays go in as anything NumPy can cast to the stated dtype (lists, float64, ...) and
come out as new NumPy arrays owned by the caller. Shapes: K samples, I agents, T steps,
M equilibria, B scenes, N tracks.
"""

from os import PathLike
from typing import Iterator, Optional, Sequence, Union

import numpy as np
import numpy.typing as npt

__version__: str

Path = Union[str, PathLike]
ArrayLike = npt.ArrayLike
Json = Union[dict, list, str, int, float, bool, None]

class ScenarioError(ValueError):
    """A scenario file or record is unreadable or breaks the format; the message names the
    file, record and byte offset, as do these attributes (None when not in one record)."""

    path: Optional[str]
    record_index: Optional[int]
    byte_offset: Optional[int]

class MapPolylines:
    """One map kind: feature f's points are `points[offsets[f]:offsets[f + 1]]`."""

    ids: npt.NDArray[np.int64]  # [F]
    types: npt.NDArray[np.int32]  # [F] lane / road-line / road-edge type code, else 0
    offsets: npt.NDArray[np.int64]  # [F + 1]
    points: npt.NDArray[np.float64]  # [P, 3] x, y, z

class TrafficLights:
    """One row per controlled lane and step."""

    step: npt.NDArray[np.int32]  # [L]
    lane: npt.NDArray[np.int64]  # [L]
    state: npt.NDArray[np.int32]  # [L] WOMD signal state code
    stop_point: npt.NDArray[np.float64]  # [L, 3]

class Scenario:
    """One WOMD scenario; each attribute read builds a new array."""

    @property
    def id(self) -> str: ...
    @property
    def timestamps(self) -> npt.NDArray[np.float64]:
        """[T] seconds."""
    @property
    def current_time_index(self) -> int: ...
    @property
    def track_ids(self) -> npt.NDArray[np.int64]:
        """[N]."""
    @property
    def object_types(self) -> npt.NDArray[np.int32]:
        """[N] 0 unset, 1 vehicle, 2 pedestrian, 3 cyclist, 4 other."""
    @property
    def tracks(self) -> npt.NDArray[np.float64]:
        """[N, T, 10]: x, y, z, length, width, height, heading, vx, vy, valid."""
    @property
    def valid(self) -> npt.NDArray[np.bool_]:
        """[N, T]."""
    @property
    def sdc_track_index(self) -> Optional[int]: ...
    @property
    def tracks_to_predict(self) -> npt.NDArray[np.int64]:
        """[P] track indices."""
    @property
    def predict_difficulty(self) -> npt.NDArray[np.int32]:
        """[P]."""
    @property
    def objects_of_interest(self) -> npt.NDArray[np.int64]:
        """[Q] track ids."""
    @property
    def target_pair(self) -> Optional[tuple[int, int]]:
        """The interactive pair as track indices, None when there is none."""
    @property
    def map_polylines(self) -> dict[str, MapPolylines]:
        """lane, road_line, road_edge, stop_sign, crosswalk, speed_bump, driveway."""
    @property
    def traffic_lights(self) -> TrafficLights: ...

class ScenarioIterator(Iterator[Scenario]):
    def __next__(self) -> Scenario: ...
    @property
    def n_skipped(self) -> int:
        """Records skipped as corrupt so far (skip_corrupt=True)."""
    @property
    def skip_errors(self) -> list[str]: ...

def read_scenarios(paths: Union[Path, Sequence[Path]], skip_corrupt: bool = False) -> ScenarioIterator:
    """Scenarios of TFRecord files (Scenario or tf.Example records): files, directories
    (their *.tfrecord files and WOMD shards) or patterns. Raises ScenarioError for a bad
    record (unless skip_corrupt), FileNotFoundError / PermissionError / OSError."""

def tokenize(scenario: Scenario, config: Optional[dict] = None, pair: Optional[tuple[int, int]] = None) -> dict:
    """The model's inputs: {"scenario_id", "target_track_indices", "views": [view, view]},
    each view in its target's frame: "frame" (x, y, z, heading), "agent_track_indices" [A],
    "agents" float32 [A, H, 19 + H], "agents_valid" bool [A, H], "map" float32 [S, P, 13],
    "map_valid" bool [S, P], "map_feature_indices" int64 [S], "future" float32 [2, F, 4] (x, y, vx, vy),
    "future_valid" bool [2, F] (and "agents_future" [A, F, 4], "agents_future_valid" with
    config agent_futures). `config` overrides the tokenizer's settings; a bad `pair` is a
    ValueError naming it, a scenario without a pair a ScenarioError."""

def womd_metrics(
    prediction_trajectory: ArrayLike,
    prediction_score: ArrayLike,
    ground_truth_trajectory: ArrayLike,
    ground_truth_is_valid: ArrayLike,
    prediction_ground_truth_indices: ArrayLike,
    object_type: ArrayLike,
    *,
    prediction_ground_truth_indices_mask: Optional[ArrayLike] = None,
    object_id: Optional[ArrayLike] = None,
    scenario_id: Optional[Sequence[str]] = None,
    config: Optional[dict] = None,
) -> dict:
    """WOMD joint metrics in the official op's layout: prediction_trajectory [B, M, K, N,
    T, 2] (T = 16 at 2 Hz), prediction_score [B, M, K], ground_truth_trajectory [B, A, 91,
    7] (x, y, length, width, heading, vx, vy), ground_truth_is_valid [B, A, 91],
    prediction_ground_truth_indices [B, M, N], object_type [B, A] (WOMD codes). Returns
    {"breakdown": [...], "mean": {min_ade, min_fde, miss_rate, overlap_rate, map, soft_map}},
    as `nashformer metrics` prints it."""

def womd_metrics_from_files(predictions: Path, scenarios: Union[Path, Sequence[Path]], config: Optional[dict] = None) -> dict:
    """`nashformer metrics --predictions FILE --scenarios PATH...`."""

class MeanShiftResult:
    @property
    def modes(self) -> npt.NDArray[np.float32]:
        """[M, I, T, 2], highest score first."""
    @property
    def endpoints(self) -> npt.NDArray[np.float32]:
        """[M, I, 2] converged points."""
    @property
    def scores(self) -> npt.NDArray[np.float32]:
        """[M] best member's advantage."""
    @property
    def members(self) -> list[npt.NDArray[np.int64]]: ...
    @property
    def labels(self) -> npt.NDArray[np.int64]:
        """[K] each candidate's equilibrium."""
    @property
    def converged(self) -> npt.NDArray[np.float32]:
        """[K, I, 2]."""
    def __len__(self) -> int: ...

def mean_shift(
    trajectories: ArrayLike,
    scores: ArrayLike,
    bandwidth: float = 10.0,
    *,
    kernel: str = "advantages",
    max_iters: int = 50,
    tol: float = 1e-3,
    merge_radius: Optional[float] = None,
    probabilities: Optional[ArrayLike] = None,
    min_mass: float = 0.0,
) -> MeanShiftResult:
    """Mean Shift (paper eq. 12) over [K, I, T, 2] candidates with scores [K]; kernel
    "advantages" (eq. 12), "standardized" or "flat". min_mass > 0 keeps only the
    equilibria holding that share of probabilities [K] (the rest relabelled to the
    nearest kept one)."""

def nearest_lne_labels(modes: Union[MeanShiftResult, ArrayLike], trajectories: ArrayLike) -> npt.NDArray[np.int64]:
    """[K] nearest equilibrium by endpoint distance (eq. 13)."""

def target_histogram(mode_scores: ArrayLike, rho: float = 1.0, scale: str = "raw") -> npt.NDArray[np.float32]:
    """softmax(rho * A_m) (eq. 14); scale "raw" or "standardized"."""

def predicted_histogram(labels: ArrayLike, weights: ArrayLike, n_modes: int) -> npt.NDArray[np.float32]:
    """Weights summed per label, normalised: [n_modes]."""

def coverage_loss(
    logits: ArrayLike, labels: ArrayLike, q_star: Sequence[ArrayLike], variant: str = "summed_probabilities"
) -> tuple[float, npt.NDArray[np.float64]]:
    """(mean_b KL(q_b || q*_b), d/d logits [B, K]) in float64 (eq. 17)."""

def nes_select(trajectories: ArrayLike, weights: ArrayLike, labels: ArrayLike, threshold: float = 10.0, n_select: int = 6) -> npt.NDArray[np.int64]:
    """Non-Equilibrium Suppression: one sample per equilibrium first, then NMS, then weight."""

def nms_select(trajectories: ArrayLike, weights: ArrayLike, threshold: float = 2.5, n_select: int = 6) -> npt.NDArray[np.int64]:
    """Non-maximum suppression on endpoint distance."""

def fps_select(trajectories: ArrayLike, weights: ArrayLike, top_k: int = 64, n_select: int = 6) -> npt.NDArray[np.int64]:
    """Farthest point sampling over the top_k samples by weight."""

class UtilityModel:
    @staticmethod
    def load(dir: Path) -> UtilityModel:
        """A `train-utility` output (or run) directory."""
    def cumulative_advantages(
        self,
        scenario: Scenario,
        candidates: ArrayLike,
        dt: float = 0.1,
        pair: Optional[tuple[int, int]] = None,
        every: int = 1,
    ) -> npt.NDArray[np.float32]:
        """A(tau) (eq. 11) of candidates [K, 2, T, 2] (world positions after now): [K].

        every > 1 sums the steps 0, every, 2 every, ... only, each standing for `every` steps."""
    @property
    def config(self) -> dict: ...

def _scenario_from_bytes(data: bytes) -> Scenario:
    """A scenario from Scenario proto bytes (what pickling a Scenario stores)."""
