#!/usr/bin/env python3
"""Reference values for crates/game/tests/mean_shift.rs: flat-kernel Mean Shift by
scikit-learn (pip install scikit-learn; 1.9.1 made the values in the test).

Prints, for each point of the test's datasets, the point its seed converges to
(`_mean_shift_single_seed`, the library's own per-seed climb), and the cluster centres
and labels of `MeanShift(bandwidth=2.5)`.
"""

import numpy as np
from sklearn.cluster import MeanShift
from sklearn.cluster._mean_shift import _mean_shift_single_seed
from sklearn.neighbors import NearestNeighbors

DATASETS = {
    "chain": [[0.0, 0.0], [1.2, 0.3], [2.6, -0.2], [3.5, 0.4], [5.5, 0.1], [6.1, -0.3], [7.9, 0.2],
              [2.0, 3.1], [3.1, 3.9], [0.4, 4.4], [12.0, 1.0], [13.3, 1.6], [14.1, 0.2], [-4.0, -4.0]],
    "separated": [[0.0, 0.0], [0.8, 0.3], [-0.5, 0.9], [0.4, -0.7], [1.1, 1.0], [10.0, 0.0], [10.9, 0.5],
                  [9.4, -0.6], [10.2, 1.2], [4.0, 9.0], [4.7, 9.9], [3.3, 8.6], [20.0, 20.0], [6.1, 4.4],
                  [2.9, 4.7]],
}
BANDWIDTH = 2.5

for name, points in DATASETS.items():
    pts = np.array(points)
    nbrs = NearestNeighbors(radius=BANDWIDTH).fit(pts)
    print(f"# {name}")
    for i, seed in enumerate(pts):
        centre = _mean_shift_single_seed(seed, pts, nbrs, 300)[0]
        print(f"seed {i}: [{centre[0]:.6f}, {centre[1]:.6f}]")
    ms = MeanShift(bandwidth=BANDWIDTH, bin_seeding=False).fit(pts)
    print("centres", [[round(float(v), 6) for v in c] for c in ms.cluster_centers_])
    print("labels", ms.labels_.tolist())
