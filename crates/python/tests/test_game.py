"""The game module against `nashformer analyze` (the same samples and scores give the same
equilibria, labels, histograms and NES choice) and against NumPy references written here:
Mean Shift with each window weighting, nearest-LNE labels, NMS, FPS and the coverage
loss (its value from the KL formula, its gradient by central differences)."""

import json

import numpy as np
import pytest

import nashformer

RNG = np.random.default_rng(7)


def clustered_samples(k=24, agents=2, steps=16, centres=3, spread=1.5, rng=RNG):
    """K joint samples whose endpoints lie around `centres` joint endpoint centres
    (20 m apart); straight lines from the origin, float32 [K, I, T, 2]."""
    centre = rng.uniform(-1, 1, (centres, agents, 2)) * 40.0
    which = rng.integers(0, centres, k)
    ends = centre[which] + rng.normal(0, spread, (k, agents, 2))
    ramp = np.linspace(1.0 / steps, 1.0, steps)[None, None, :, None]
    return (ends[:, :, None, :] * ramp).astype(np.float32)


def analyze_input(n_scenes=4, bandwidth=10.0, rho=1.0, n_select=6):
    scenes = []
    for s in range(n_scenes):
        traj = clustered_samples()
        logits = RNG.normal(0, 1, traj.shape[0])
        weights = np.exp(logits) / np.exp(logits).sum()
        scores = RNG.normal(0, 3, traj.shape[0])
        scenes.append({"id": f"s{s}", "trajectories": traj.tolist(), "weights": weights.astype(np.float32).tolist(), "scores": scores.astype(np.float32).tolist()})
    return {"bandwidth": bandwidth, "rho": rho, "n_select": n_select, "scenes": scenes}


def f32(x):
    return np.asarray(x, dtype=np.float32)


@pytest.fixture(scope="module")
def analyzed(cli, tmp_path_factory):
    doc = analyze_input()
    path = tmp_path_factory.mktemp("analyze") / "input.json"
    path.write_text(json.dumps(doc))
    return doc, cli("analyze", "--input", path, parse_json=True)


def test_mean_shift_labels_histograms_and_nes_equal_analyze(analyzed):
    doc, out = analyzed
    for scene, expected in zip(doc["scenes"], out["scenes"]):
        traj, scores, weights = f32(scene["trajectories"]), f32(scene["scores"]), f32(scene["weights"])
        fit = nashformer.mean_shift(traj, scores, bandwidth=doc["bandwidth"])
        assert len(fit) == len(expected["modes"]) >= 2
        np.testing.assert_array_equal(fit.modes, f32([m["trajectory"] for m in expected["modes"]]))
        np.testing.assert_array_equal(fit.scores, f32([m["score"] for m in expected["modes"]]))
        assert [m.tolist() for m in fit.members] == [m["members"] for m in expected["modes"]]
        assert fit.labels.tolist() == expected["labels"]
        np.testing.assert_array_equal(nashformer.target_histogram(fit.scores, rho=doc["rho"]), f32(expected["target_histogram"]))
        q = nashformer.predicted_histogram(fit.labels, weights, len(fit))
        np.testing.assert_array_equal(q, f32(expected["predicted_histogram"]))
        chosen = nashformer.nes_select(traj, weights, fit.labels, threshold=doc["bandwidth"], n_select=doc["n_select"])
        assert chosen.tolist() == expected["nes"]


def endpoint_distance(a, b):
    """Mean over agents of the Euclidean distance between endpoints [..., I, 2]."""
    return np.linalg.norm(a - b, axis=-1).mean(axis=-1)


def reference_mean_shift(ends, scores, bandwidth, tol=1e-6, max_iters=500):
    """Each seed climbs to the weighted mean of the endpoints within the bandwidth
    (weights exp(s_k - max s)), in float64; returns the converged points [K, I, 2]."""
    ends = ends.astype(np.float64)
    w = np.exp(scores - scores.max())
    out = []
    for x in ends:
        for _ in range(max_iters):
            inside = endpoint_distance(ends, x) < bandwidth
            new = (w[inside, None, None] * ends[inside]).sum(0) / w[inside].sum()
            moved = endpoint_distance(new, x)
            x = new
            if moved < tol:
                break
        out.append(x)
    return np.array(out)


@pytest.mark.parametrize("kernel", ["flat", "advantages", "standardized"])
def test_each_window_weighting_matches_a_numpy_climb(kernel):
    rng = np.random.default_rng(11)
    traj = clustered_samples(k=40, centres=3, spread=2.0, rng=rng)
    advantages = rng.normal(0, 1.0, 40).astype(np.float32)
    fit = nashformer.mean_shift(traj, advantages, bandwidth=10.0, kernel=kernel, tol=1e-6, max_iters=500)
    scores = {
        "flat": np.zeros(40),
        "advantages": advantages.astype(np.float64),
        "standardized": (advantages - advantages.mean()) / advantages.std(),
    }[kernel]
    reference = reference_mean_shift(traj[:, :, -1], scores, 10.0)
    np.testing.assert_allclose(fit.converged, reference, atol=1e-3)
    # The modes' scores are the best member's raw advantage, whatever the weighting.
    for j, members in enumerate(fit.members):
        assert fit.scores[j] == advantages[members].max()
    assert np.all(np.diff(fit.scores) <= 0), "modes by score, highest first"


def test_nearest_lne_labels_are_the_nearest_endpoints():
    traj = clustered_samples(k=30)
    modes = clustered_samples(k=4)
    expected = np.argmin(endpoint_distance(traj[:, None, :, -1], modes[None, :, :, -1]), axis=1)
    assert nashformer.nearest_lne_labels(modes, traj).tolist() == expected.tolist()
    fit = nashformer.mean_shift(traj, np.zeros(30, np.float32))
    by_fit = np.argmin(endpoint_distance(traj[:, None, :, -1], fit.endpoints[None]), axis=1)
    assert nashformer.nearest_lne_labels(fit, traj).tolist() == by_fit.tolist()


def test_min_mass_keeps_the_probable_equilibria_and_relabels_the_rest():
    # Three clusters of endpoints 20 and 30 m apart (both agents alike), a 2 m window.
    xs = [0.0, 0.5, -0.5, 20.0, 20.5, 50.0]
    traj = np.zeros((6, 2, 4, 2), np.float32)
    traj[:, :, :, 0] = np.array(xs, np.float32)[:, None, None]
    scores = np.zeros(6, np.float32)
    probabilities = np.array([0.2, 0.2, 0.2, 0.15, 0.15, 0.1], np.float32)
    fit = nashformer.mean_shift(traj, scores, bandwidth=2.0)
    assert len(fit) == 3
    kept = nashformer.mean_shift(traj, scores, bandwidth=2.0, probabilities=probabilities, min_mass=0.2)
    # The reference, from the full fit in NumPy: each mode's share of the probability, the
    # modes at >= 0.2 in the fit's order, every candidate labelled to the nearest of them.
    mass = np.bincount(fit.labels, weights=probabilities, minlength=len(fit)) / probabilities.sum()
    keep = np.flatnonzero(mass >= 0.2)
    assert keep.tolist() == [m for m in range(len(fit)) if mass[m] >= 0.2] and len(keep) == 2
    assert np.allclose(kept.endpoints, fit.endpoints[keep])
    expected = np.argmin(endpoint_distance(traj[:, None, :, -1], kept.endpoints[None]), axis=1)
    assert kept.labels.tolist() == expected.tolist()
    assert kept.labels[5] == kept.labels[3], "the lone candidate joins the nearer kept mode"
    with pytest.raises(ValueError, match="needs the candidates' probabilities"):
        nashformer.mean_shift(traj, scores, bandwidth=2.0, min_mass=0.2)
    with pytest.raises(ValueError, match="min_mass"):
        nashformer.mean_shift(traj, scores, bandwidth=2.0, probabilities=probabilities, min_mass=1.5)
    with pytest.raises(ValueError, match="min_mass"):
        nashformer.mean_shift(traj, scores, bandwidth=2.0, min_mass=-0.5)
    with pytest.raises(ValueError, match="weights"):
        nashformer.mean_shift(traj, scores, bandwidth=2.0, probabilities=-probabilities)


def reference_nms(ends, weights, threshold, n):
    order = sorted(range(len(weights)), key=lambda k: (-weights[k], k))
    chosen = []
    for k in order:
        if len(chosen) < n and all(endpoint_distance(ends[k], ends[c]) >= threshold for c in chosen):
            chosen.append(k)
    for k in order:
        if len(chosen) < n and k not in chosen:
            chosen.append(k)
    return chosen


def reference_fps(ends, weights, top_k, n):
    order = sorted(range(len(weights)), key=lambda k: (-weights[k], k))[:top_k]
    chosen = [order[0]]
    while len(chosen) < min(n, len(order)):
        left = [k for k in order if k not in chosen]
        far = {k: min(endpoint_distance(ends[k], ends[c]) for c in chosen) for k in left}
        chosen.append(max(left, key=lambda k: (far[k], weights[k], -k)))
    return chosen


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_nms_and_fps_match_numpy_greedy_choices(seed):
    rng = np.random.default_rng(seed)
    traj = clustered_samples(k=32, centres=5, spread=3.0, rng=rng)
    weights = rng.dirichlet(np.ones(32)).astype(np.float32)
    ends = traj[:, :, -1].astype(np.float64)
    assert nashformer.nms_select(traj, weights, threshold=2.5, n_select=6).tolist() == reference_nms(ends, weights, 2.5, 6)
    assert nashformer.fps_select(traj, weights, top_k=16, n_select=6).tolist() == reference_fps(ends, weights, 16, 6)


def reference_coverage(logits, labels, q_star, variant):
    total = 0.0
    for z, l, target in zip(logits, labels, q_star):
        m = len(target)
        onehot = np.eye(m)[l]
        if variant == "summed_probabilities":
            p = np.exp(z - z.max())
            q = (p / p.sum()) @ onehot
        else:
            s = z @ onehot
            q = np.exp(s - s.max())
            q = q / q.sum()
        q = np.clip(q, 1e-12, 1.0)
        total += float((q * (np.log(q) - np.log(np.clip(target, 1e-12, 1.0)))).sum())
    return total / len(logits)


@pytest.mark.parametrize("variant", ["summed_probabilities", "summed_logits"])
def test_coverage_loss_value_and_gradient(variant):
    rng = np.random.default_rng(3)
    b, k = 3, 10
    logits = rng.normal(0, 1, (b, k))
    labels = np.stack([rng.permutation(np.arange(k) % m) for m in (2, 3, 4)])
    q_star = [rng.dirichlet(np.ones(m)) for m in (2, 3, 4)]
    value, grad = nashformer.coverage_loss(logits, labels, q_star, variant=variant)
    q_star32 = [q.astype(np.float32).astype(np.float64) for q in q_star]
    assert value == pytest.approx(reference_coverage(logits, labels, q_star32, variant), rel=1e-9, abs=1e-12)
    assert grad.shape == (b, k) and grad.dtype == np.float64
    h = 1e-6
    numeric = np.zeros_like(logits)
    for i in range(b):
        for j in range(k):
            up, down = logits.copy(), logits.copy()
            up[i, j] += h
            down[i, j] -= h
            numeric[i, j] = (reference_coverage(up, labels, q_star32, variant) - reference_coverage(down, labels, q_star32, variant)) / (2 * h)
    np.testing.assert_allclose(grad, numeric, atol=1e-7)


def test_the_utility_model_scores_as_analyze_does(cli, generated, tmp_path):
    utility = tmp_path / "utility"
    cli("train-utility", "--data", generated, "--out", utility, "--steps", 20, "--batch-size", 256)
    model = nashformer.UtilityModel.load(utility)
    assert model.config["grid"] > 0
    (shard,) = sorted(generated.glob("*.tfrecord"))
    scenes, candidates = [], {}
    for s in list(nashformer.read_scenarios(shard))[:3]:
        now = s.current_time_index
        rows = []
        for scale in (1.0, 0.7, 0.3, 0.0):
            steps = np.arange(1, 81) * 0.1 * scale
            rows.append([np.stack([s.tracks[i, now, 0] + s.tracks[i, now, 7] * steps, s.tracks[i, now, 1] + s.tracks[i, now, 8] * steps], -1) for i in s.target_pair])
        candidates[s.id] = (s, np.array(rows, np.float32))
        scenes.append({"id": s.id, "trajectories": candidates[s.id][1].tolist(), "scenario_file": str(shard), "scenario_id": s.id})
    path = tmp_path / "input.json"
    path.write_text(json.dumps({"scenes": scenes}))
    out = cli("analyze", "--input", path, "--utility", utility, parse_json=True)
    for expected in out["scenes"]:
        s, rows = candidates[expected["id"]]
        got = model.cumulative_advantages(s, rows)
        np.testing.assert_array_equal(got, f32(expected["scores"]))
    with pytest.raises(FileNotFoundError, match="config.json"):
        nashformer.UtilityModel.load(tmp_path / "nothing_here")
    # Candidates a thousand kilometres off the map are scored, at once.
    import time

    start = time.perf_counter()
    far = model.cumulative_advantages(s, rows + np.float32(1e6))
    assert far.shape == (4,) and time.perf_counter() - start < 10.0
    a, _ = s.target_pair
    with pytest.raises(ValueError, match="pair: both targets"):
        model.cumulative_advantages(s, rows, pair=(a, a))
    # Every step by default. Scored every 80th step, 80 steps are the first step's
    # advantages times 80; so are 2 steps scored every 2nd step times 40 (the first step's
    # state and action are the same in both: its action reads points 1 and 2).
    np.testing.assert_array_equal(model.cumulative_advantages(s, rows, every=1), model.cumulative_advantages(s, rows))
    sparse = model.cumulative_advantages(s, rows, every=80)
    first = model.cumulative_advantages(s, rows[:, :, :2], every=2)
    np.testing.assert_allclose(sparse, 40 * first, rtol=1e-5)
    assert not np.allclose(sparse, model.cumulative_advantages(s, rows), rtol=1e-3)
    with pytest.raises(ValueError, match="every = 0: must be at least 1 step"):
        model.cumulative_advantages(s, rows, every=0)


@pytest.mark.parametrize(
    "call, message",
    [
        (lambda: nashformer.mean_shift(np.zeros((4, 2, 8)), np.zeros(4)), r"trajectories: has shape \(4, 2, 8\)|trajectories: has shape \[4, 2, 8\]"),
        (lambda: nashformer.mean_shift(np.zeros((4, 2, 8, 2)), np.zeros(3)), "scores: has 3 values for K = 4"),
        (lambda: nashformer.mean_shift(np.full((4, 2, 8, 2), np.nan), np.zeros(4)), r"trajectories\[0, 0, 0, 0\]: is not a finite number"),
        (lambda: nashformer.mean_shift(np.zeros((4, 2, 8, 2)), np.zeros(4), bandwidth=-1.0), "bandwidth"),
        (lambda: nashformer.mean_shift(np.zeros((4, 2, 8, 2)), np.zeros(4), kernel="gauss"), "kernel"),
        (lambda: nashformer.nes_select(np.zeros((4, 2, 8, 2)), np.ones(4), [0, 1, -1, 0]), r"labels\[2\]"),
        (lambda: nashformer.nms_select(np.zeros((4, 2, 8, 2)), [1.0, -1.0, 0.0, 0.0]), "weights"),
        (lambda: nashformer.predicted_histogram([0, 5], [0.5, 0.5], 2), r"labels\[1\]: 5 is not a mode index"),
        (lambda: nashformer.target_histogram([]), "mode_scores: is empty"),
        (lambda: nashformer.coverage_loss(np.zeros((2, 3)), np.zeros((2, 3), int), [np.ones(1)]), "q_star: has 1 histograms for B = 2"),
        (lambda: nashformer.coverage_loss(np.zeros((1, 3)), [[0, 1, 2]], [np.ones(2) / 2]), r"labels\[0, 2\]: 2 is not an index into q_star\[0\]"),
        (lambda: nashformer.nearest_lne_labels(np.zeros((0, 2, 8, 2)), np.zeros((3, 2, 8, 2))), "no equilibria"),
    ],
)
def test_bad_input_is_named(call, message):
    with pytest.raises(ValueError, match=message):
        call()


def test_histogram_inputs_are_checked():
    with pytest.raises(ValueError, match=r"q_star\[0\]: sums to"):
        nashformer.coverage_loss(np.zeros((1, 2)), [[0, 1]], [np.array([0.2, 0.2])])
    with pytest.raises(ValueError, match="n_modes: must be at least 1"):
        nashformer.predicted_histogram([], [], 0)
    with pytest.raises(TypeError, match="(?s)must hold integers.*labels"):
        nashformer.nes_select(np.zeros((2, 2, 4, 2)), np.ones(2), [0.0, 1.5])
