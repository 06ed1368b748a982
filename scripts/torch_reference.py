#!/usr/bin/env python3
"""An independent PyTorch implementation of the NashFormer predictor (docs/model.md,
crates/model), its training losses (crates/losses) and its AdamW step
(crates/train/src/optimizer.rs), to cross-check the candle model numerically and to
time it against PyTorch.

Not part of CI and not needed to build or test the repository. Set up a virtual
environment outside the repository:

    python3 -m venv ~/.venvs/nashformer-torch && ~/.venvs/nashformer-torch/bin/pip install torch safetensors numpy

Inputs come from `nashformer export-batch --checkpoint RUN --data FILES --out BATCH`:
RUN/checkpoint/weights.safetensors, RUN/checkpoint/config.json and the batch file
(inputs, targets, candle's outputs, loss terms and gradients; crates/train/src/export.rs).

    torch_reference.py check --run RUN --batch BATCH
        forward, losses and gradients in float32 on the CPU against candle's; every
        tensor must agree to a relative 1e-4 (max|a - b| / max|b|); exit code 1 if not.
    torch_reference.py time --run RUN --batch BATCH --threads T --repeats R
        median forward (no grad) and training step (forward, loss, backward, AdamW) in
        ms, peak RSS; the last line is one JSON object.
    torch_reference.py flops --run RUN --batch BATCH
        floating-point operations of one forward and one training step (forward, loss,
        backward) on the batch, as torch.utils.flop_counter counts them: matrix
        products and attention only (2 per multiply-add), no element-wise work; the
        last line is one JSON object.
    torch_reference.py selftest [--preset tiny|small]
        random weights and inputs of a preset's shapes: shapes, a finite loss, every
        variable's gradient (and a float64 finite-difference probe of a few).

Where candle's derivatives differ from PyTorch's: its ReLU passes the gradient at
exactly 0, and its softmax is composed of differentiable steps (in float32 more accurate
than torch.softmax's fused backward where the scores' gradient nearly cancels). The
polyline encoders' max-pools (the model's fused PointNet op on the CPU,
crates/model/src/pointnet.rs) pass a tie's gradient to the first point holding the
maximum, as torch's max(dim) does; amax would split it. `check` reproduces these
(`CANDLE_OPS`); `time` uses F.relu, amax and torch.softmax unless `--candle-ops`. Gradients that are 0 in exact arithmetic (`structurally_zero`) are
compared against the largest gradient of all, and a gradient whose float32 rounding
error in candle itself (against this model in float64) reaches the tolerance is
reported as at float32's floor rather than failed, provided this model's own float32 error
is of the same order or, where it is ten times smaller, the float64 gradient itself jumps by
as much when every weight moves by 1e-6 of itself, in one of 8 seeded draws (a discrete choice flipping: a ReLU's input
crossing 0, a max-pool's winner); so is one where candle is within the tolerance of the
float64 model and this model's own float32 sum is farther from it.
"""

import argparse
import copy
import json
import math
import os
import resource
import statistics
import sys
import time

try:
    import numpy as np
    import torch
    import torch.nn as nn
    import torch.nn.functional as F
    from safetensors import safe_open
except ImportError as missing:  # pragma: no cover - the environment, not the code
    print(f"torch_reference.py: skipped, {missing.name} is not installed "
          "(python3 -m venv ~/.venvs/nashformer-torch && ~/.venvs/nashformer-torch/bin/pip install torch safetensors numpy)")
    sys.exit(0)

# Large negative bias that masks attention scores and max-pooling (layers.rs NEG).
NEG = -1e9
LN_EPS = 1e-5
TRAJECTORY_CHANNELS = 7
STEP_SECONDS = 0.1  # reference.rs
PATH_STRIDE = 10  # model.rs: path points one second apart choose a query's map segments
PAIR_STRIDE = 2  # pair.rs: the pair features compare path points 0.2 s apart
PAIR_FEATURES = 8
STATE_SPEED_UNIT = 10.0
ANCHOR_MIN_SPEED = 2.0  # m/s: intention points in current_speed units scale by at least this
LOG_SIGMA_RANGE = (-1.6094379124341004, 5.0)  # gmm_nll.rs: [ln 0.2, 5]
RHO_LIMIT = 0.5

# Channel layout (crates/scene/src/token/config.rs).
AC_X, AC_Y, AC_Z, AC_LENGTH, AC_WIDTH, AC_HEIGHT, AC_TIME_ONE_HOT = 0, 1, 2, 3, 4, 5, 11
AT_VX, AT_VY, AT_AX, AT_AY = 3, 4, 5, 6  # after the time one-hot
MC_X, MC_Y, MC_Z, MC_TYPE_ID, MC_PREV_X, MC_PREV_Y, MC_SPEED_LIMIT, MAP_CHANNELS = 0, 1, 2, 8, 9, 10, 12, 13
LEGACY_MAP_CHANNELS = 12  # the channels before the speed limit; a model without `map_speed_limit` reads these
N_MAP_TYPES = 21

# True: candle's derivative conventions where they differ from PyTorch's on a set of
# measure zero (ReLU'(0) = 1; a max-pool's tie passes the gradient to its first point).
CANDLE_OPS = True


# ---------------------------------------------------------------------------
# Configuration (the TrainConfig JSON, with the Rust defaults for missing keys)
# ---------------------------------------------------------------------------

DECODER_DEFAULT = dict(refine_anchors=True, anchor_relative=False, map_along_path=16, output_scale=1.0,
                       state_context=False, pair_features=False)
DECODER_ORIGINAL = dict(refine_anchors=False, anchor_relative=False, map_along_path=0, output_scale=1.0,
                        state_context=False, pair_features=False)
LOSS_DEFAULT = dict(alpha=1.0, beta=1.0, velocity=0.2, dense=1.0, positive="nearest_intention")
OPTIM_DEFAULT = dict(learning_rate=1e-3, weight_decay=0.01, warmup_steps=50, decay_steps=[], decay_factor=0.5,
                     grad_clip=1.0)


def resolve_config(cfg):
    """The model, loss and optimiser settings of a TrainConfig dict, defaults filled in
    as serde does (a missing `decoder` reads as the original recipe, a partial one takes
    the default recipe's missing fields)."""
    m = dict(cfg["model"])
    m["decoder"] = {**DECODER_ORIGINAL} if "decoder" not in m else {**DECODER_DEFAULT, **m["decoder"]}
    m.setdefault("input_scale", 1.0)
    m.setdefault("map_type_one_hot", False)
    att = m["attention"]
    m["local_k"] = None if att == "dense" else int(att["local"]["k"])
    loss = {**LOSS_DEFAULT, **cfg.get("loss", {})}
    optim = {**OPTIM_DEFAULT, **cfg.get("optim", {})}
    return m, loss, optim


def learning_rate_at(optim, step):
    """OptimConfig::learning_rate_at (step 1-based)."""
    warm = min(step / optim["warmup_steps"], 1.0) if optim["warmup_steps"] > 0 else 1.0
    decays = sum(1 for s in optim["decay_steps"] if step > s)
    return optim["learning_rate"] * warm * optim["decay_factor"] ** decays


# ---------------------------------------------------------------------------
# Elementary functions
# ---------------------------------------------------------------------------

def relu(x):
    if CANDLE_OPS:  # candle: d relu / dx = 1 for x >= 0
        return x * (x >= 0).to(x.dtype)
    return F.relu(x)


def softmax(x):
    """Softmax over the last dimension. candle's (candle_nn::ops::softmax) is composed of
    max, subtract, exp, sum and divide, and autograd differentiates each; in float32 its
    gradient is more accurate than PyTorch's fused backward where the scores' gradient
    nearly cancels (the first decoder layer's self-attention: 2e-3 against float64 with
    torch.softmax, 2e-4 composed)."""
    if CANDLE_OPS:
        num = torch.exp(x - x.amax(dim=-1, keepdim=True))
        return num / num.sum(dim=-1, keepdim=True)
    return torch.softmax(x, dim=-1)


def log_softmax(x):
    """Log-softmax over the last dimension (candle's: x - max - log sum exp(x - max))."""
    if CANDLE_OPS:
        diff = x - x.amax(dim=-1, keepdim=True)
        return diff - torch.log(torch.exp(diff).sum(dim=-1, keepdim=True))
    return torch.log_softmax(x, dim=-1)


def masked_max(x, mask):
    """Max over the points where mask is 1; rows without a valid point give 0.
    x [..., P, C], mask [..., P] -> [..., C]."""
    xm = x + ((1.0 - mask) * NEG).unsqueeze(-1)
    any_valid = mask.amax(dim=-1, keepdim=True)
    if CANDLE_OPS:  # gradient to the first point holding the maximum (the fused PointNet op)
        pooled = xm.max(dim=-2).values
    else:
        pooled = xm.amax(dim=-2)
    return pooled * any_valid


def layer_norm(x, norm):
    """(x - mean) / sqrt(biased var + 1e-5) * weight + bias over the last dimension."""
    return F.layer_norm(x, (x.shape[-1],), norm.weight, norm.bias, LN_EPS)


def position_embedding(xy, dim):
    """Sinusoidal embedding of 2-D positions, dim / 4 frequencies per coordinate
    (2 pi / 1000^(i / n_freq), wavelengths 1 m to about 1 km), [sin x, cos x, sin y, cos y].
    xy [..., 2] -> [..., dim]."""
    n_freq = dim // 4
    i = np.arange(n_freq, dtype=np.float32)
    freqs = np.float32(2 * math.pi) / np.power(np.float32(1000.0), i / np.float32(max(n_freq, 1)))
    freqs = torch.from_numpy(freqs.astype(np.float32)).to(xy.dtype)
    parts = []
    for c in range(2):
        coord = xy[..., c:c + 1] * freqs
        parts += [torch.sin(coord), torch.cos(coord)]
    return torch.cat(parts, dim=-1)


def key_bias(mask):
    """Additive key-padding bias: [V, N] 0/1 -> [V, 1, 1, N]."""
    return ((1.0 - mask) * NEG)[:, None, None, :]


# ---------------------------------------------------------------------------
# Blocks
# ---------------------------------------------------------------------------

class Mlp(nn.Module):
    """Linear -> ReLU -> ... -> Linear; variables `{i}.weight` [out, in], `{i}.bias`."""

    def __init__(self, dims):
        super().__init__()
        self.n = len(dims) - 1
        for i in range(self.n):
            self.add_module(str(i), nn.Linear(dims[i], dims[i + 1]))

    def forward(self, x):  # [..., dims[0]] -> [..., dims[-1]]
        for i in range(self.n):
            x = getattr(self, str(i))(x)
            if i + 1 < self.n:
                x = relu(x)
        return x


class Attention(nn.Module):
    """Multi-head attention with an additive bias (0 allowed, -1e9 masked); `q k v out`."""

    def __init__(self, dim, n_heads):
        super().__init__()
        self.q, self.k, self.v, self.out = (nn.Linear(dim, dim) for _ in range(4))
        self.n_heads = n_heads

    def forward(self, query, key, value, bias=None):
        # query [b, nq, d], key/value [b, nk, d], bias broadcastable to [b, h, nq, nk] -> [b, nq, d]
        b, nq, d = query.shape
        nk = key.shape[1]
        h = self.n_heads
        dh = d // h
        q = self.q(query).view(b, nq, h, dh).transpose(1, 2)
        k = self.k(key).view(b, nk, h, dh).transpose(1, 2)
        v = self.v(value).view(b, nk, h, dh).transpose(1, 2)
        scores = (q @ k.transpose(-1, -2)) * (1.0 / math.sqrt(dh))
        if bias is not None:
            scores = scores + bias
        attn = softmax(scores)
        return self.out((attn @ v).transpose(1, 2).reshape(b, nq, d))


class TransformerLayer(nn.Module):
    """Pre-norm: x + attn(norm1 x), then + ffn(norm2 x) (ffn d -> 4d -> d, ReLU)."""

    def __init__(self, dim, n_heads):
        super().__init__()
        self.norm1 = nn.LayerNorm(dim, eps=LN_EPS)
        self.attn = Attention(dim, n_heads)
        self.norm2 = nn.LayerNorm(dim, eps=LN_EPS)
        self.ffn = Mlp([dim, 4 * dim, dim])

    def forward(self, x, bias):  # x [V, N, d], bias [V, 1, 1|N, N] -> [V, N, d]
        h = layer_norm(x, self.norm1)
        x = x + self.attn(h, h, h, bias)
        return x + self.ffn(layer_norm(x, self.norm2))


class PolylineEncoder(nn.Module):
    """PointNet-like: MLP per point, masked max, pooled feature concatenated back, MLP,
    masked max, linear; polylines without a valid point encode to 0."""

    def __init__(self, in_dim, hidden, out_dim):
        super().__init__()
        self.pre = Mlp([in_dim, hidden, hidden])
        self.post = Mlp([2 * hidden, hidden, hidden])
        self.out = nn.Linear(hidden, out_dim)

    def forward(self, points, mask):  # points [n, P, C], mask [n, P] -> [n, out_dim]
        p = points.shape[1]
        h = self.pre(points)
        pooled = masked_max(h, mask)
        h = torch.cat([h, pooled.unsqueeze(1).expand(-1, p, -1)], dim=-1)
        pooled = masked_max(self.post(h), mask)
        return self.out(pooled) * mask.amax(dim=-1, keepdim=True)


class SceneEncoder(nn.Module):
    """Agent and map polylines to tokens, + position(embedding(token_xy)), transformer
    layers with key-padding (and k-NN) bias, a final layer norm."""

    def __init__(self, m):
        super().__init__()
        d, h = m["hidden"], m["tokenizer"]["n_history"]
        self.ca = AC_TIME_ONE_HOT + h + 8
        self.cm_in = MAP_CHANNELS if m.get("map_speed_limit", False) else LEGACY_MAP_CHANNELS
        cm = self.cm_in - 1 + N_MAP_TYPES if m["map_type_one_hot"] else self.cm_in
        self.agent_encoder = PolylineEncoder(self.ca, d, d)
        self.map_encoder = PolylineEncoder(cm, m["map_hidden"], m["map_hidden"])
        self.map_projection = nn.Linear(m["map_hidden"], d)
        self.position = nn.Linear(d, d)
        self.layers = nn.ModuleList(TransformerLayer(d, m["n_heads"]) for _ in range(m["encoder_layers"]))
        self.norm = nn.LayerNorm(d, eps=LN_EPS)
        self.map_type_one_hot = m["map_type_one_hot"]
        self.factors = None
        if m["input_scale"] != 1.0:
            inv = float(np.float32(1.0) / np.float32(m["input_scale"]))
            fa = torch.ones(self.ca)
            after = AC_TIME_ONE_HOT + h
            fa[[AC_X, AC_Y, AC_Z, AC_LENGTH, AC_WIDTH, AC_HEIGHT] + [after + c for c in (AT_VX, AT_VY, AT_AX, AT_AY)]] = inv
            fm = torch.ones(MAP_CHANNELS)
            fm[[MC_X, MC_Y, MC_Z, MC_PREV_X, MC_PREV_Y, MC_SPEED_LIMIT]] = inv
            self.factors = (fa, fm)

    def forward(self, inp):  # -> tokens [V, N, d], agents first, then map segments
        agents, amask, mp, mmask = inp["agents"], inp["agents_valid"], inp["map"], inp["map_valid"]
        v, a, h, ca = agents.shape
        _, s, p, _ = mp.shape
        if self.factors is not None:
            agents = agents * self.factors[0].to(agents.dtype)
            mp = mp * self.factors[1].to(mp.dtype)
        mp = mp[..., :self.cm_in]
        if self.map_type_one_hot:  # the type id channel replaced by a one-hot appended at the end
            ids = torch.arange(N_MAP_TYPES, dtype=mp.dtype)
            one_hot = (mp[..., MC_TYPE_ID:MC_TYPE_ID + 1] == ids).to(mp.dtype)
            mp = torch.cat([mp[..., :MC_TYPE_ID], mp[..., MC_TYPE_ID + 1:], one_hot], dim=-1)
        agent_tok = self.agent_encoder(agents.reshape(v * a, h, ca), amask.reshape(v * a, h))
        map_tok = self.map_projection(self.map_encoder(mp.reshape(v * s, p, -1), mmask.reshape(v * s, p)))
        d = agent_tok.shape[-1]
        x = torch.cat([agent_tok.view(v, a, d), map_tok.view(v, s, d)], dim=1)
        x = x + self.position(position_embedding(inp["token_xy"], d))
        bias = key_bias(inp["token_mask"])
        if inp.get("local_bias") is not None:
            bias = inp["local_bias"] + bias
        for layer in self.layers:
            x = layer(x, bias)
        return layer_norm(x, self.norm)


class DecoderLayer(nn.Module):
    """Self-attention among the K queries (keys with the anchor embedding, values
    without), cross-attention to the tokens, attention between the two agents' queries
    of a mode, a feed-forward (all pre-norm, residual), then the trajectory and logit heads."""

    def __init__(self, m):
        super().__init__()
        d, nh = m["hidden"], m["n_heads"]
        self.norm_self, self.norm_cross, self.norm_pair, self.norm_ffn = (nn.LayerNorm(d, eps=LN_EPS) for _ in range(4))
        self.self_attn, self.cross_attn, self.pair_attn = (Attention(d, nh) for _ in range(3))
        self.ffn = Mlp([d, 4 * d, d])
        self.trajectory_head = Mlp([d, d, m["tokenizer"]["n_future"] * TRAJECTORY_CHANNELS])
        self.logit_head = Mlp([d, d, 1])

    def forward(self, queries, pos, tokens, token_bias):
        # queries [V, K, d]; pos (anchor embedding) [V, K, d] or None; tokens [V, N, d];
        # token_bias [V, 1, 1|K, N] -> queries [V, K, d], head [V, K, F, 7], logits [V, K]
        v, k, d = queries.shape
        add_pos = (lambda t: t + pos) if pos is not None else (lambda t: t)
        h = layer_norm(queries, self.norm_self)
        hp = add_pos(h)
        q = queries + self.self_attn(hp, hp, h)
        h = add_pos(layer_norm(q, self.norm_cross))
        q = q + self.cross_attn(h, tokens, tokens, token_bias)
        h = layer_norm(q, self.norm_pair)
        pairs = h.view(v // 2, 2, k, d).transpose(1, 2).reshape(v // 2 * k, 2, d)
        mixed = self.pair_attn(pairs, pairs, pairs)
        q = q + mixed.view(v // 2, k, 2, d).transpose(1, 2).reshape(v, k, d)
        q = q + self.ffn(layer_norm(q, self.norm_ffn))
        head = self.trajectory_head(q).view(v, k, -1, TRAJECTORY_CHANNELS)
        return q, head, self.logit_head(q).squeeze(-1)


# ---------------------------------------------------------------------------
# Reference paths and the per-query map collection (no gradient; numpy, float32)
# ---------------------------------------------------------------------------

def reference_paths(anchors, speeds, n_future):
    """reference.rs: quadratic Bezier from the agent (origin, heading +x) through
    (max(a_x, 0) / 2, 0) to the anchor, walked with constant acceleration from the current
    speed, or a stop at the anchor where that would reverse. anchors [V, K, 2], speeds [V]
    -> [V, K, F, 2] (float32 throughout, as the Rust)."""
    f32 = np.float32
    ax, ay = anchors[..., 0].astype(f32), anchors[..., 1].astype(f32)  # [V, K]
    v0 = np.maximum(speeds.astype(f32), f32(0))[:, None]  # [V, 1]
    horizon = f32(n_future) * f32(STEP_SECONDS)
    t = (np.arange(1, n_future + 1, dtype=f32) * f32(STEP_SECONDS))[None, None, :]  # [1, 1, F]
    chord = np.hypot(ax, ay)[..., None]
    v0b = v0[..., None]
    with np.errstate(divide="ignore", invalid="ignore"):
        accel = f32(2) * (chord - v0b * horizon) / (horizon * horizon)
        accelerating = np.clip((v0b * t + f32(0.5) * accel * t * t) / chord, f32(0), f32(1))
        stop = f32(2) * chord / v0b
        left = np.maximum(f32(1) - t / stop, f32(0))
        stopping = f32(1) - left * left
    tau = np.where(chord >= f32(0.5) * v0b * horizon, accelerating, stopping)
    tau = np.where(chord <= f32(1e-3), f32(1), tau).astype(f32)
    control = (f32(0.5) * np.maximum(ax, f32(0)))[..., None]
    w1, w2 = f32(2) * (f32(1) - tau) * tau, tau * tau
    return np.stack([w1 * control + w2 * ax[..., None], w2 * ay[..., None]], axis=-1).astype(f32)


def path_bias(token_mask, token_xy, n_agents, path, n_segments):
    """Per-query cross-attention bias (model.rs path_bias): 0 for every valid agent token
    and the n_segments valid map segments nearest the query's path (a segment centroid's
    distance to the agent's position or any path point one second apart; ties by token
    order), -1e9 elsewhere. token_mask [V, N], token_xy [V, N, 2], path [V, K, F, 2]
    -> [V, 1, K, N] (numpy float32)."""
    v, k, f, _ = path.shape
    n = token_mask.shape[1]
    valid = token_mask > 0.5
    walk = path[:, :, PATH_STRIDE - 1::PATH_STRIDE, :]  # [V, K, f // 10, 2]
    seg_xy = token_xy[:, n_agents:, :]  # [V, S, 2]
    dist = np.hypot(walk[:, :, None, :, 0] - seg_xy[:, None, :, None, 0],
                    walk[:, :, None, :, 1] - seg_xy[:, None, :, None, 1])  # [V, K, S, f // 10]
    nearest = np.hypot(seg_xy[..., 0], seg_xy[..., 1])[:, None, :]  # [V, 1, S]
    for j in range(dist.shape[-1]):
        nearest = np.fmin(nearest, dist[..., j])  # f32::min ignores NaN, as fmin
    nearest = np.broadcast_to(nearest, (v, k, n - n_agents))
    seg_valid = np.broadcast_to(valid[:, None, n_agents:], nearest.shape)
    bias = np.full((v, k, n), NEG, dtype=np.float32)
    index = np.arange(n - n_agents)
    for i in range(v):
        for q in range(k):
            ok = seg_valid[i, q]
            order = np.lexsort((index[ok], nearest[i, q][ok]))  # by distance, then token order
            bias[i, q, n_agents + index[ok][order[:n_segments]]] = 0.0
    bias[:, :, :n_agents] = np.where(valid[:, None, :n_agents], np.float32(0), np.float32(NEG))
    return bias[:, None]


def pair_features(path, other_pose):
    """The pair features of each view's joint modes (pair.rs, written from its docs): view
    v's own path P and its partner v ^ 1's path Q of the same mode, moved into v's frame
    by other_pose (x, y, sin, cos), both starting at the agent's current position and
    sampled every PAIR_STRIDE steps ending at the last. Per view and mode: the paths'
    closest approach min_ij |P_i - Q_j| / 10 m (capped at 5), its times on P and on Q
    (over the horizon) and their difference (Q's minus P's), the closest approach at
    equal times / 10 m (capped at 5) and its time, and each path's length to its
    closest-approach point / 50 m. Ties go to the first i, then the first j.
    path [V, K, F, 2], other_pose [V, 4] -> [V, K, 8] (numpy float32)."""
    f32 = np.float32
    v, k, f, _ = path.shape
    steps = np.arange((f - 1) % PAIR_STRIDE, f, PAIR_STRIDE)
    pts = np.concatenate([np.zeros((v, k, 1, 2), f32), path[:, :, steps, :].astype(f32)], axis=2)  # [V, K, n, 2]
    times = np.concatenate([[0.0], (steps + 1) * STEP_SECONDS]).astype(f32) / f32(f * STEP_SECONDS)
    partner = pts[np.arange(v) ^ 1]
    x, y, sn, cs = (other_pose[:, i].astype(f32)[:, None, None] for i in range(4))
    qx = x + cs * partner[..., 0] - sn * partner[..., 1]
    qy = y + sn * partner[..., 0] + cs * partner[..., 1]
    moved = np.stack([qx, qy], axis=-1)
    dx = pts[:, :, :, None, 0] - moved[:, :, None, :, 0]
    dy = pts[:, :, :, None, 1] - moved[:, :, None, :, 1]
    d2 = dx * dx + dy * dy  # [V, K, n, n]
    n = pts.shape[2]
    flat = d2.reshape(v, k, n * n).argmin(-1)  # the first minimum in (i, j) order
    bi, bj = flat // n, flat % n
    best = np.take_along_axis(d2.reshape(v, k, n * n), flat[..., None], -1)[..., 0]
    same = np.einsum("vkii->vki", d2)
    st = same.argmin(-1)
    same_best = np.take_along_axis(same, st[..., None], -1)[..., 0]

    def length_to(p, idx):
        seg = np.hypot(np.diff(p[..., 0], axis=-1), np.diff(p[..., 1], axis=-1))  # [V, K, n - 1]
        upto = np.arange(n - 1)[None, None, :] < idx[..., None]
        return np.where(upto, seg, f32(0)).sum(-1, dtype=f32)

    cap = f32(5)
    out = np.stack([
        np.minimum(np.sqrt(best) / f32(10), cap), times[bi], times[bj], times[bj] - times[bi],
        np.minimum(np.sqrt(same_best) / f32(10), cap), times[st],
        length_to(pts, bi) / f32(50), length_to(moved, bj) / f32(50),
    ], axis=-1)
    return out.astype(f32)


# ---------------------------------------------------------------------------
# The model
# ---------------------------------------------------------------------------

class NashFormer(nn.Module):
    """Scene encoder per view, cross-agent fusion, K joint queries through
    decoder_layers + 1 decoder layers, optional dense future head."""

    def __init__(self, m):
        super().__init__()
        self.m = m
        d = m["hidden"]
        self.encoder = SceneEncoder(m)
        ctx = 2 * d + 4 + (8 if m["decoder"]["state_context"] else 0)
        self.fusion = Mlp([ctx, m["fusion_hidden"], d])
        self.query_embedding = Mlp([d, d, d])
        self.decoder = nn.ModuleList(DecoderLayer(m) for _ in range(m["decoder_layers"] + 1))
        self.dense_head = Mlp([d, d, m["tokenizer"]["n_future"] * 4]) if m["dense_future"] else None
        self.pair_embedding = (nn.ModuleList(Mlp([PAIR_FEATURES, d, d]) for _ in range(m["decoder_layers"] + 1))
                               if m["decoder"]["pair_features"] else None)
        pts = np.asarray(m["intention_points"], dtype=np.float32).reshape(-1, 4)
        # [2, K, 2]: agent slot, mode, endpoint
        self.register_buffer("anchors", torch.from_numpy(np.stack([pts[:, 0:2], pts[:, 2:4]])), persistent=False)
        self.path_override = None  # optional per-layer paths [V, K, F, 2] for the map collection (check --candle-paths)

    def forward(self, inp):
        """inp: the ModelInput tensors (V = 2B views). Returns {"layers": [{trajectories
        [B, 2, K, F, 7], logits [B, K], anchors [B, 2, K, 2]}], "dense_future" [B, 2, A, F, 4]
        or None, "path_biases": the map-collection biases used}."""
        m, rec = self.m, self.m["decoder"]
        d, k, f = m["hidden"], m["n_queries"], m["tokenizer"]["n_future"]
        agents = inp["agents"]
        v, a, h, _ = agents.shape
        b = v // 2
        tokens = self.encoder(inp)  # [V, N, d]
        own = tokens[:, 0]  # [V, d] each view's target token
        other = own[torch.arange(v) ^ 1]  # the other view's
        ctx = [own, other, inp["other_pose"]] + ([inp["target_state"]] if rec["state_context"] else [])
        fused = self.fusion(torch.cat(ctx, dim=-1))  # [V, d]
        anchors = self.anchors.to(tokens.dtype).unsqueeze(0).expand(b, -1, -1, -1).reshape(v, k, 2)
        if self.m.get("intention_unit", "metres") == "current_speed":
            # Intention points in seconds at each view's own agent's current speed (>= 2 m/s).
            own_v = inp["target_state"][:, 0:2].detach().float() * STATE_SPEED_UNIT
            per_view = torch.clamp(torch.hypot(own_v[:, 0], own_v[:, 1]), min=ANCHOR_MIN_SPEED)
            anchors = anchors * per_view.to(tokens.dtype)[:, None, None]
        queries = self.query_embedding(position_embedding(anchors, d)) + fused.unsqueeze(1)  # [V, K, d]
        scale = None
        if rec["output_scale"] != 1.0:
            s = rec["output_scale"]
            scale = torch.tensor([s, s, 1.0, 1.0, 1.0, s, s], dtype=tokens.dtype)
        path = None
        if rec["anchor_relative"] or rec["map_along_path"] > 0 or rec["pair_features"]:
            vx = AC_TIME_ONE_HOT + h + AT_VX
            vel = agents[:, 0, h - 1, vx:vx + 2].detach().float().numpy()
            speeds = np.hypot(vel[:, 0], vel[:, 1])
            path = torch.from_numpy(reference_paths(anchors.detach().float().numpy(), speeds, f)).to(tokens.dtype)
        tbias = key_bias(inp["token_mask"])
        mask_np = inp["token_mask"].detach().float().numpy()
        xy_np = inp["token_xy"].detach().float().numpy()
        layers, biases = [], []
        pose_np = inp["other_pose"].detach().float().numpy()
        for i, layer in enumerate(self.decoder):
            # the path this layer's map collection and pair features come from (candle's with --candle-paths)
            p = path if self.path_override is None or self.path_override[i] is None else self.path_override[i]
            if self.pair_embedding is not None and p is not None:
                pf = pair_features(p.detach().float().numpy(), pose_np)
                queries = queries + self.pair_embedding[i](torch.from_numpy(pf).to(tokens.dtype))
            pos = self.query_embedding(position_embedding(anchors, d)) if rec["refine_anchors"] else None
            if rec["map_along_path"] > 0 and p is not None:
                pb = path_bias(mask_np, xy_np, a, p.detach().float().numpy(), rec["map_along_path"])
                biases.append(pb)
                bias = torch.from_numpy(pb).to(tokens.dtype)
            else:
                bias = tbias
            layer_anchors = anchors.reshape(b, 2, k, 2)
            queries, head, view_logits = layer(queries, pos, tokens, bias)
            if scale is not None:
                head = head * scale
            if path is not None and rec["anchor_relative"]:
                traj = torch.cat([head[..., :2] + path, head[..., 2:]], dim=-1)
            else:
                traj = head
            predicted = traj[..., :2].detach()  # [V, K, F, 2]
            if rec["refine_anchors"]:
                anchors = predicted[:, :, f - 1]
            if rec["refine_anchors"] or not rec["anchor_relative"]:
                path = predicted
            layers.append(dict(trajectories=traj.reshape(b, 2, k, f, TRAJECTORY_CHANNELS),
                               logits=view_logits.reshape(b, 2, k).sum(1), anchors=layer_anchors))
        dense = None
        if self.dense_head is not None:
            dense = self.dense_head(tokens[:, :a]).reshape(b, 2, a, f, 4)
        return dict(layers=layers, dense_future=dense, path_biases=biases)


# ---------------------------------------------------------------------------
# Losses
# ---------------------------------------------------------------------------

def positive_modes(trajectories, future, valid, anchors, mode):
    """The positive joint mode per scene [B] (numpy int64, no gradient): the first layer's
    anchors [B, 2, K, 2] (each view's intention points in metres; or, with
    `nearest_prediction`, the predicted endpoints) nearest the ground-truth
    endpoints at each agent's last observed step, averaged over the two agents; first
    minimum on ties."""
    valid = valid.detach().float().numpy() > 0.5  # [B, 2, F]
    fut = future.detach().float().numpy()
    b, _, f = valid.shape
    steps = np.arange(f)
    last = np.where(valid.any(-1), np.where(valid, steps, -1).max(-1), 0)  # [B, 2]
    gt = np.take_along_axis(fut, last[..., None, None], axis=2)[:, :, 0, :2]  # [B, 2, 2]
    if mode == "nearest_prediction":
        tr = trajectories.detach().float().numpy()  # [B, 2, K, F, 7]
        end = np.take_along_axis(tr, last[:, :, None, None, None], axis=3)[:, :, :, 0, :2]  # [B, 2, K, 2]
        d = np.hypot(end[..., 0] - gt[:, :, None, 0], end[..., 1] - gt[:, :, None, 1])  # [B, 2, K]
        cost = (d[:, 0] + d[:, 1]) / np.float32(2)
    elif mode == "nearest_intention":
        a = anchors.detach().float().numpy()  # [B, 2, K, 2]
        d = np.hypot(a[..., 0] - gt[:, :, None, 0], a[..., 1] - gt[:, :, None, 1])  # [B, 2, K]
        cost = (d[:, 0] + d[:, 1]) / np.float32(2)
    else:
        raise ValueError(f"unknown loss.positive {mode!r}")
    return np.argmin(cost, axis=-1).astype(np.int64)


def gather_positive(trajectories, positive):
    """[B, 2, K, F, 7], [B] -> the positive mode's [B, 2, F, 7]."""
    idx = torch.from_numpy(positive)
    return trajectories[torch.arange(len(idx)), :, idx]


def masked_mean(per_step, valid):
    return (per_step * valid).sum() / valid.sum().clamp(min=1.0)


def gmm_nll(positive, future, valid):
    """Mean over observed steps of the bivariate Gaussian NLL (log sigma in [ln 0.2, 5],
    rho in [-0.5, 0.5]). positive [B, 2, F, 7], future [B, 2, F, 4], valid [B, 2, F]."""
    mx, my = positive[..., 0], positive[..., 1]
    lsx = positive[..., 2].clamp(*LOG_SIGMA_RANGE)
    lsy = positive[..., 3].clamp(*LOG_SIGMA_RANGE)
    rho = positive[..., 4].clamp(-RHO_LIMIT, RHO_LIMIT)
    zx = (future[..., 0] - mx) / torch.exp(lsx)
    zy = (future[..., 1] - my) / torch.exp(lsy)
    one_minus = 1.0 - rho * rho
    quad = zx * zx + zy * zy - 2.0 * rho * zx * zy
    nll = lsx + lsy + 0.5 * torch.log(one_minus) + quad / (2.0 * one_minus) + math.log(2 * math.pi)
    return masked_mean(nll, valid)


def classification_loss(logits, positive):
    """-mean_b log softmax(logits_b)[positive_b]; logits [B, K]."""
    return -log_softmax(logits)[torch.arange(len(positive)), torch.from_numpy(positive)].mean()


def velocity_loss(positive, future, valid):
    """Mean over observed steps of |vx - gvx| + |vy - gvy| (channels 5, 6 against 2, 3)."""
    return masked_mean((positive[..., 5:7] - future[..., 2:4]).abs().sum(-1), valid)


def dense_future_loss(predicted, future, valid):
    """Mean over observed (agent, step) of the L1 of x, y, vx, vy; [B, 2, A, F, 4]."""
    return masked_mean((predicted - future).abs().sum(-1), valid)


def total_loss(out, targets, lc):
    """Per decoder layer alpha NLL + beta CE + w_v velocity, averaged over layers, plus
    w_d dense. Returns (total tensor, {"nll", "classification", "velocity", "dense"} means
    over layers as floats, the last layer's positive modes)."""
    parts = dict(nll=0.0, classification=0.0, velocity=0.0, dense=0.0)
    total = 0.0
    positive = None
    n = len(out["layers"])
    for layer in out["layers"]:
        positive = positive_modes(layer["trajectories"], targets["future"], targets["valid"],
                                  out["layers"][0]["anchors"], lc["positive"])
        chosen = gather_positive(layer["trajectories"], positive)
        nll = gmm_nll(chosen, targets["future"], targets["valid"])
        cls = classification_loss(layer["logits"], positive)
        vel = velocity_loss(chosen, targets["future"], targets["valid"])
        parts["nll"] += nll.item() / n
        parts["classification"] += cls.item() / n
        parts["velocity"] += vel.item() / n
        total = total + (nll * lc["alpha"] + cls * lc["beta"] + vel * lc["velocity"])
    total = total / n
    if out["dense_future"] is not None and targets.get("dense_future") is not None:
        dense = dense_future_loss(out["dense_future"], targets["dense_future"], targets["dense_valid"])
        parts["dense"] = dense.item()
        total = total + dense * lc["dense"]
    return total, parts, positive


# ---------------------------------------------------------------------------
# AdamW (crates/train/src/optimizer.rs)
# ---------------------------------------------------------------------------

class AdamW:
    """Global grad-norm clip (squared sums per variable in float32, added in float64 in
    name order), then m = b1 m + (1 - b1) g, v = b2 v + (1 - b2) g^2, bias-corrected,
    w <- w (1 - lr wd) - lr m_hat / (sqrt(v_hat) + eps), for every variable (biases and
    norms decay too)."""

    def __init__(self, named_params, weight_decay, beta1=0.9, beta2=0.999, eps=1e-8):
        self.params = sorted(named_params, key=lambda kv: kv[0])
        self.m = [torch.zeros_like(p) for _, p in self.params]
        self.v = [torch.zeros_like(p) for _, p in self.params]
        self.step_count = 0
        self.b1, self.b2, self.eps, self.wd = beta1, beta2, eps, weight_decay

    @torch.no_grad()
    def step(self, lr, clip):
        grads = [p.grad for _, p in self.params]
        norm = math.sqrt(sum(float((g * g).sum()) for g in grads if g is not None))
        scale = clip / norm if clip > 0 and norm > clip else 1.0
        self.step_count += 1
        c1, c2 = 1.0 - self.b1 ** self.step_count, 1.0 - self.b2 ** self.step_count
        for i, (_, p) in enumerate(self.params):
            g = grads[i]
            if g is None:
                continue
            g = g * scale
            self.m[i].mul_(self.b1).add_(g, alpha=1.0 - self.b1)
            self.v[i].mul_(self.b2).add_(g * g, alpha=1.0 - self.b2)
            update = (self.m[i] / c1) / ((self.v[i] / c2).sqrt() + self.eps)
            p.mul_(1.0 - lr * self.wd).sub_(update, alpha=lr)
        return norm


# ---------------------------------------------------------------------------
# Loading
# ---------------------------------------------------------------------------

INPUT_NAMES = ["agents", "agents_valid", "map", "map_valid", "token_mask", "token_xy", "other_pose",
               "target_state", "local_bias"]


def load_safetensors(path):
    with safe_open(path, framework="pt") as f:
        return {k: f.get_tensor(k) for k in f.keys()}, (f.metadata() or {})


def load_run(run, batch_path):
    batch, meta = load_safetensors(batch_path)
    if meta.get("format") != "nashformer-export-batch/1":
        sys.exit(f"{batch_path}: not a nashformer-export-batch/1 file (format {meta.get('format')!r})")
    cfg_path = os.path.join(run, "checkpoint", "config.json")
    with open(cfg_path) as f:
        cfg = json.load(f)
    if "config" in meta and resolve_config(json.loads(meta["config"])) != resolve_config(cfg):
        print(f"note: the batch's config differs from {cfg_path}; using the run's")
    m, lc, optim = resolve_config(cfg)
    model = NashFormer(m)
    weights, _ = load_safetensors(os.path.join(run, "checkpoint", "weights.safetensors"))
    missing, unexpected = model.load_state_dict(weights, strict=False)
    if missing or unexpected:
        sys.exit(f"weights do not fit the model: missing {missing[:5]}..., unexpected {unexpected[:5]}...")
    inp = {k: batch[f"input.{k}"].float() for k in INPUT_NAMES if f"input.{k}" in batch}
    targets = {k.split(".", 1)[1]: t.float() for k, t in batch.items() if k.startswith("target.")}
    return model, m, lc, optim, inp, targets, batch, meta


# ---------------------------------------------------------------------------
# check
# ---------------------------------------------------------------------------

def rel_err(a, b):
    a, b = a.detach().double(), b.detach().double()
    if a.shape != b.shape:
        return float("inf")
    scale = b.abs().max().item() if b.numel() else 0.0
    diff = (a - b).abs().max().item() if b.numel() else 0.0
    return diff / scale if scale > 0 else (0.0 if diff == 0 else float("inf"))


def structurally_zero(name):
    """Gradients that are 0 in exact arithmetic, so both sides hold only rounding noise:
    an attention key projection's bias adds q . b_k to every score of a query row, and the
    logit head's output bias the same number to all K logits of a view; the softmax
    cancels both."""
    return name.endswith(".k.bias") or (name.startswith("decoder.") and name.endswith(".logit_head.1.bias"))


def cmd_check(args):
    model, m, lc, _, inp, targets, batch, meta = load_run(args.run, args.batch)
    tol = args.tol
    print(f"check: {args.batch} (step {meta.get('step')}, {inp['agents'].shape[0] // 2} scenes), "
          f"{sum(p.numel() for p in model.parameters())} parameters, float32, CPU, tolerance {tol:g}")
    n_layers = m["decoder_layers"] + 1
    if args.candle_paths:
        # layer i >= 1 collects its map segments along candle's layer i - 1 prediction
        model.path_override = [None] + [batch[f"output.layer.{i - 1}.trajectories"][..., :2].reshape(
            -1, m["n_queries"], m["tokenizer"]["n_future"], 2) for i in range(1, n_layers)]
    failures, rows = [], []

    def record(kind, name, err, limit=tol):
        rows.append((kind, name, err))
        if not err <= limit:
            failures.append(f"{kind} {name}: {err:.3g}")

    out = model(inp)
    # The map collection: the segments each query sees, from our paths and from candle's.
    if m["decoder"]["map_along_path"] > 0 and n_layers > 1 and not args.candle_paths:
        mask_np, xy_np = inp["token_mask"].numpy(), inp["token_xy"].numpy()
        a = inp["agents"].shape[1]
        for i in range(1, n_layers):
            theirs = batch[f"output.layer.{i - 1}.trajectories"][..., :2].reshape(
                -1, m["n_queries"], m["tokenizer"]["n_future"], 2).numpy()
            pb = path_bias(mask_np, xy_np, a, theirs, m["decoder"]["map_along_path"])
            flips = int((pb != out["path_biases"][i]).sum())
            if flips:
                print(f"warning: decoder layer {i}: {flips} map-collection entries differ between our path and "
                      "candle's (a near-tie in the segment ranking); rerun with --candle-paths")
    for i, layer in enumerate(out["layers"]):
        for key in ("trajectories", "logits", "anchors"):
            record("output", f"layer.{i}.{key}", rel_err(layer[key], batch[f"output.layer.{i}.{key}"]))
    if out["dense_future"] is not None:
        record("output", "dense_future", rel_err(out["dense_future"], batch["output.dense_future"]))
    total, parts, positive = total_loss(out, targets, lc)
    theirs_pos = batch["loss.positive"].numpy()
    if not np.array_equal(positive, theirs_pos):
        failures.append(f"loss positive modes: ours {positive.tolist()} candle {theirs_pos.tolist()}")
    record("loss", "total", rel_err(total.reshape(1), batch["loss.total"]))
    for key in ("nll", "classification", "velocity", "dense"):
        record("loss", key, rel_err(torch.tensor([parts[key]]), batch[f"loss.{key}"]))
    model.zero_grad()
    total.backward()
    named = dict(model.named_parameters())
    missing = [n for n in named if f"grad.{n}" not in batch]
    if missing:
        failures.append(f"candle exported no gradient for {missing[:5]}")
    overall = max((batch[f"grad.{n}"].abs().max().item() for n in named if f"grad.{n}" in batch), default=0.0)
    # The float32 rounding floor: the same function in float64. A gradient that nearly
    # cancels (a small difference of large sums) carries a rounding error in float32 of
    # either implementation; where candle's own error against float64 is already near the
    # tolerance, agreement to the tolerance cannot be expected of a second float32 sum.
    exact = float64_gradients(model, inp, targets, m, lc)
    # Where candle is far from float64 and our float32 sum is not, candle's error is put
    # down to float32 only if the float64 gradient itself jumps by as much when every
    # weight moves at float32's rounding scale (a ReLU input crossing 0, a max-pool's
    # winner changing): the largest move over JUMP_DRAWS seeded draws (one draw flips a
    # given choice or not, about half the time in the case that made this rule), computed
    # once, when first needed.
    jumped = {}

    def jump(n):
        if not jumped:
            for seed in range(JUMP_DRAWS):
                gen = torch.Generator().manual_seed(seed)
                moved = copy.deepcopy(model)
                with torch.no_grad():
                    for p in moved.parameters():
                        p.mul_(1 + JUMP_SCALE * torch.randn(p.shape, generator=gen))
                for name, g in float64_gradients(moved, inp, targets, m, lc).items():
                    jumped[name] = max(jumped.get(name, 0.0), rel_err(g, exact[name]))
        return jumped[n]

    grad_rows, limited = [], []
    for n, p in named.items():
        if f"grad.{n}" not in batch:
            continue
        ours = p.grad if p.grad is not None else torch.zeros_like(p)
        theirs = batch[f"grad.{n}"]
        if structurally_zero(n):
            # against the largest gradient of all: both are rounding noise
            err = (ours.double() - theirs.double()).abs().max().item() / overall if overall > 0 else 0.0
            grad_rows.append((err, n + " (structurally 0, vs the largest gradient)"))
            rows.append(("grad", n, err))
            if err > tol:
                failures.append(f"grad {n} (structurally 0): {err:.3g}")
            continue
        err = rel_err(ours, theirs)
        grad_rows.append((err, n))
        rows.append(("grad", n, err))
        if err > tol:
            e_candle, e_ours = rel_err(theirs, exact[n]), rel_err(ours, exact[n])
            size = theirs.abs().max().item() / overall
            if e_candle >= tol / 2 and e_ours <= max(2 * e_candle, tol) and (e_ours >= e_candle / 10
                                                                             or jump(n) >= err / 2):
                limited.append(f"  {n}: {err:.3g} from candle; against float64 candle {e_candle:.3g}, ours "
                               f"{e_ours:.3g}; its largest entry is {size:.2g} of the largest gradient"
                               + (f"; float64 with the weights moved by {JUMP_SCALE:g} moves it by {jump(n):.3g}"
                                  if e_ours < e_candle / 10 else ""))
            elif e_candle <= tol and e_ours > e_candle:
                # candle agrees with the float64 twin; the difference is mostly this float32 sum's rounding
                limited.append(f"  {n}: {err:.3g} from candle; against float64 candle {e_candle:.3g} (within the "
                               f"tolerance), ours {e_ours:.3g}: our float32 sum's rounding; its largest entry is "
                               f"{size:.2g} of the largest gradient")
            else:
                failures.append(f"grad {n}: {err:.3g} (against float64: candle {e_candle:.3g}, ours {e_ours:.3g})")
    for kind in ("output", "loss"):
        print(f"{kind} {'terms' if kind == 'loss' else 'tensors'}:")
        for k2, name, err in rows:
            if k2 == kind:
                print(f"  {name:40s} {err:.3g}{'' if err <= tol else '  FAIL'}")
    print(f"loss: ours total {total.item():.6f} nll {parts['nll']:.6f} cls {parts['classification']:.6f} "
          f"vel {parts['velocity']:.6f} dense {parts['dense']:.6f}; candle total {batch['loss.total'].item():.6f}")
    print(f"positive modes: ours {positive.tolist()}, candle {theirs_pos.tolist()}")
    grad_rows.sort(reverse=True)
    print(f"gradients: {len(grad_rows)} variables, largest entry {overall:.3g}; worst relative errors:")
    floor = {line.split(":")[0].strip() for line in limited}
    for err, n in grad_rows[:args.show]:
        mark = "" if err <= tol else ("  (float32 floor, below)" if n in floor else "  FAIL")
        print(f"  {n:60s} {err:.3g}{mark}")
    if limited:
        print(f"above {tol:g} but at float32's rounding floor (candle's own error against float64 is at the "
              "tolerance and ours no larger than twice it, and where ours is ten times smaller the float64 "
              f"gradient jumps as much when the weights move by {JUMP_SCALE:g}; or candle is within the "
              "tolerance of float64 and ours farther):")
        print("\n".join(limited))
    worst = {k: max((e for kk, _, e in rows if kk == k), default=0.0) for k in ("output", "loss", "grad")}
    print("worst: " + ", ".join(f"{k} {v:.3g}" for k, v in worst.items()))
    if failures:
        print(f"FAIL: {len(failures)} above {tol:g}: " + "; ".join(failures[:20]))
        return 1
    print(f"PASS: every output, loss term and gradient within {tol:g}"
          + (f" ({len(limited)} gradients at float32's rounding floor, listed above)" if limited else ""))
    return 0


# The relative move of every weight (`1 + JUMP_SCALE n`, n standard normal) that tests
# whether a gradient is discontinuous at float32's rounding scale (`check`).
JUMP_SCALE = 1e-6
# How many such moves are tried (the largest jump counts).
JUMP_DRAWS = 8


def float64_gradients(model, inp, targets, m, lc):
    """Every parameter's gradient of the total loss with the same weights and inputs in
    float64 (the map collection chosen from the float64 paths)."""
    exact = copy.deepcopy(model).double()
    exact.zero_grad()
    out = exact({k: t.double() for k, t in inp.items()})
    total, _, _ = total_loss(out, {k: t.double() for k, t in targets.items()}, lc)
    total.backward()
    return {n: (p.grad if p.grad is not None else torch.zeros_like(p)).detach() for n, p in exact.named_parameters()}


# ---------------------------------------------------------------------------
# time
# ---------------------------------------------------------------------------

def backward(model, inp, targets, lc):
    """Forward, the total loss and its backward pass, the parameters' gradients set afresh."""
    out = model(inp)
    total, _, _ = total_loss(out, targets, lc)
    for p in model.parameters():
        p.grad = None
    total.backward()


def cmd_time(args):
    global CANDLE_OPS
    CANDLE_OPS = args.candle_ops
    torch.set_num_threads(args.threads)
    model, m, lc, optim, inp, targets, _, meta = load_run(args.run, args.batch)
    opt = AdamW(list(model.named_parameters()), optim["weight_decay"])
    step0 = int(meta.get("step", 0))

    def forward():
        with torch.no_grad():
            model(inp)

    def train_step():
        backward(model, inp, targets, lc)
        opt.step(learning_rate_at(optim, step0 + opt.step_count + 1), optim["grad_clip"])

    results = {}
    for name, fn in (("fwd", forward), ("step", train_step)):
        for _ in range(args.warmup):
            fn()
        times = []
        for _ in range(args.repeats):
            t0 = time.perf_counter()
            fn()
            times.append((time.perf_counter() - t0) * 1e3)
        results[name] = statistics.median(times)
        print(f"{name}: median {results[name]:.1f} ms over {args.repeats} (min {min(times):.1f}, max {max(times):.1f})")
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    print(f"torch {torch.__version__}, {args.threads} threads, {inp['agents'].shape[0] // 2} scenes, "
          f"{'candle' if CANDLE_OPS else 'native'} relu/max, peak RSS {peak:.0f} MB")
    print(json.dumps({"torch_fwd_ms": round(results["fwd"], 2), "torch_step_ms": round(results["step"], 2),
                      "torch_peak_mb": round(peak, 1), "threads": args.threads}))
    return 0


def cmd_flops(args):
    from torch.utils.flop_counter import FlopCounterMode
    model, m, lc, optim, inp, targets, _, meta = load_run(args.run, args.batch)

    def counted(fn):
        counter = FlopCounterMode(display=False)
        with counter:
            fn()
        return counter.get_total_flops()

    def forward():
        with torch.no_grad():
            model(inp)

    fwd, step = counted(forward), counted(lambda: backward(model, inp, targets, lc))
    scenes = inp["agents"].shape[0] // 2
    print(f"{scenes} scenes: forward {fwd / 1e9:.3f} GFLOP, training step (forward, loss, backward) {step / 1e9:.3f} GFLOP")
    print(json.dumps({"fwd_gflop": round(fwd / 1e9, 4), "step_gflop": round(step / 1e9, 4), "scenes": scenes}))
    return 0


# ---------------------------------------------------------------------------
# selftest (random weights and inputs; no Rust files needed)
# ---------------------------------------------------------------------------

PRESETS = {
    "tiny": dict(agents=16, segments=48, hidden=64, map_hidden=64, n_heads=4, encoder_layers=2, attention="dense",
                 fusion_hidden=128, decoder_layers=2, n_queries=16, dense_future=False),
    "small": dict(agents=32, segments=128, hidden=128, map_hidden=128, n_heads=4, encoder_layers=4,
                  attention={"local": {"k": 16}}, fusion_hidden=256, decoder_layers=2, n_queries=32, dense_future=True),
}


def random_case(preset, b, seed, dtype, decoder=DECODER_DEFAULT):
    g = np.random.default_rng(seed)
    p = PRESETS[preset]
    h, f, pts = 11, 80, 20
    model_cfg = {k: v for k, v in p.items() if k not in ("agents", "segments")}
    model_cfg.update(tokenizer=dict(max_agents=p["agents"], n_history=h, n_future=f, max_map_segments=p["segments"],
                                    points_per_segment=pts, agent_futures=p["dense_future"]),
                     decoder=decoder, input_scale=1.0, map_type_one_hot=False,
                     intention_points=(g.normal(size=(p["n_queries"], 4)) * 20).tolist())
    m, lc, optim = resolve_config({"model": model_cfg})
    v, a, s = 2 * b, p["agents"], p["segments"]
    ca = AC_TIME_ONE_HOT + h + 8
    agents_valid = (g.random((v, a, h)) < 0.8).astype(np.float32)
    agents_valid[:, a // 2:] = 0  # empty slots
    agents_valid[:, :2] = 1
    map_valid = (g.random((v, s, pts)) < 0.9).astype(np.float32)
    map_valid[:, s - 5:] = 0
    agents = (g.normal(size=(v, a, h, ca)) * 5).astype(np.float32) * agents_valid[..., None]
    mp = (g.normal(size=(v, s, pts, MAP_CHANNELS)) * 20).astype(np.float32)
    mp[..., MC_TYPE_ID] = g.integers(0, N_MAP_TYPES, size=(v, s, pts))
    mp *= map_valid[..., None]
    n = a + s
    token_mask = np.concatenate([agents_valid.max(-1), map_valid.max(-1)], axis=1)
    token_xy = (g.normal(size=(v, n, 2)) * 30).astype(np.float32) * token_mask[..., None]
    inp = dict(agents=agents, agents_valid=agents_valid, map=mp, map_valid=map_valid, token_mask=token_mask,
               token_xy=token_xy, other_pose=g.normal(size=(v, 4)).astype(np.float32),
               target_state=g.normal(size=(v, 8)).astype(np.float32))
    if m["local_k"]:
        d2 = ((token_xy[:, :, None] - token_xy[:, None]) ** 2).sum(-1)
        d2 = np.where(token_mask[:, None, :] > 0, d2, np.inf)
        rank = np.argsort(np.argsort(d2, axis=-1, kind="stable"), axis=-1, kind="stable")
        lb = np.where(rank < m["local_k"], 0.0, NEG).astype(np.float32)
        idx = np.arange(n)
        lb[:, idx, idx] = np.where(token_mask > 0, lb[:, idx, idx], 0.0)
        lb = np.where(token_mask[:, :, None] > 0, lb, np.where(np.eye(n, dtype=bool)[None], 0.0, NEG))
        inp["local_bias"] = lb[:, None].astype(np.float32)
    fut_valid = (g.random((b, 2, f)) < 0.9).astype(np.float32)
    targets = dict(future=(g.normal(size=(b, 2, f, 4)) * 10).astype(np.float32), valid=fut_valid)
    if p["dense_future"]:
        targets.update(dense_future=(g.normal(size=(b, 2, a, f, 4)) * 10).astype(np.float32),
                       dense_valid=((g.random((b, 2, a, f)) < 0.5)
                                    * token_mask[:, :a].reshape(b, 2, a, 1)).astype(np.float32))
    torch.manual_seed(seed)
    model = NashFormer(m)
    with torch.no_grad():  # uniform +-1/sqrt(fan_in) (candle's default) and perturbed norms
        for name, prm in model.named_parameters():
            if ".norm" in name or name.split(".")[-2].startswith("norm"):
                prm.copy_((1.0 if name.endswith("weight") else 0.0) + 0.1 * torch.randn_like(prm))
            else:
                fan_in = prm.shape[-1] if prm.dim() == 2 else dict(model.named_parameters())[name[:-4] + "weight"].shape[1]
                prm.uniform_(-1 / math.sqrt(fan_in), 1 / math.sqrt(fan_in))
    model = model.to(dtype)
    conv = lambda d: {k: torch.from_numpy(x).to(dtype) for k, x in d.items()}  # noqa: E731
    return model, m, lc, optim, conv(inp), conv(targets)


def cmd_selftest(args):
    torch.set_num_threads(args.threads)
    model, m, lc, optim, inp, targets = random_case(args.preset, args.scenes, args.seed, torch.float32)
    b, k, f = args.scenes, m["n_queries"], m["tokenizer"]["n_future"]
    out = model(inp)
    assert len(out["layers"]) == m["decoder_layers"] + 1
    for layer in out["layers"]:
        assert layer["trajectories"].shape == (b, 2, k, f, 7), layer["trajectories"].shape
        assert layer["logits"].shape == (b, k) and layer["anchors"].shape == (b, 2, k, 2)
    if m["dense_future"]:
        assert out["dense_future"].shape == (b, 2, m["tokenizer"]["max_agents"], f, 4)
    total, parts, positive = total_loss(out, targets, lc)
    assert torch.isfinite(total), total
    total.backward()
    none = [n for n, p in model.named_parameters()
            if not structurally_zero(n) and (p.grad is None or not torch.any(p.grad != 0))]
    print(f"selftest {args.preset}: {sum(p.numel() for p in model.parameters())} parameters, loss {total.item():.4f} "
          f"{ {k2: round(v, 4) for k2, v in parts.items()} }, positive {positive.tolist()}")
    print(f"variables without a gradient: {none or 'none'}")
    # Our conventions against PyTorch's own relu / amax: the same away from ties.
    global CANDLE_OPS
    grads = {n: p.grad.clone() for n, p in model.named_parameters()}
    CANDLE_OPS = False
    model.zero_grad()
    total2, _, _ = total_loss(model(inp), targets, lc)
    total2.backward()
    worst = max(rel_err(p.grad, grads[n]) for n, p in model.named_parameters() if not structurally_zero(n))
    print(f"native relu/amax against candle's conventions: loss {abs(total2.item() - total.item()):.3g}, "
          f"worst gradient {worst:.3g}")
    CANDLE_OPS = True
    # Finite differences in float64 on a few variables (autograd against the function),
    # with fixed anchors and every token: the refined anchors and the map collection are
    # detached functions of the weights, which a finite difference would see.
    model64, m, lc, _, inp64, tg64 = random_case(args.preset, args.scenes, args.seed, torch.float64,
                                                 decoder={**DECODER_ORIGINAL, "output_scale": 2.0})
    loss = total_loss(model64(inp64), tg64, lc)[0]
    loss.backward()
    named = dict(model64.named_parameters())
    rng = np.random.default_rng(1)
    probes = ["encoder.agent_encoder.pre.0.weight", "encoder.layers.0.norm1.weight", "fusion.0.bias",
              f"decoder.{m['decoder_layers']}.cross_attn.v.weight", "decoder.0.logit_head.1.weight", "query_embedding.0.bias",
              "encoder.map_encoder.out.weight"]
    worst_fd = 0.0
    with torch.no_grad():
        for name in probes:
            prm = named[name]
            flat = prm.view(-1)
            j = int(rng.integers(flat.numel()))
            eps = args.fd_eps
            old = flat[j].item()
            flat[j] = old + eps
            up = total_loss(model64(inp64), tg64, lc)[0].item()
            flat[j] = old - eps
            down = total_loss(model64(inp64), tg64, lc)[0].item()
            flat[j] = old
            fd, ad = (up - down) / (2 * eps), prm.grad.view(-1)[j].item()
            err = abs(fd - ad) / max(abs(fd), abs(ad), 1e-8)
            worst_fd = max(worst_fd, err)
            print(f"  finite difference {name}[{j}]: autograd {ad:.6g}, central {fd:.6g}, relative {err:.2g}")
    ok = torch.isfinite(total) and not none and worst_fd < 1e-4
    print("selftest " + ("PASS" if ok else "FAIL"))
    return 0 if ok else 1


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], formatter_class=argparse.RawTextHelpFormatter)
    sub = ap.add_subparsers(dest="cmd", required=True)
    c = sub.add_parser("check", help="compare forward, losses and gradients with candle's")
    c.add_argument("--run", required=True)
    c.add_argument("--batch", required=True)
    c.add_argument("--tol", type=float, default=1e-4)
    c.add_argument("--show", type=int, default=8, help="worst gradients to list")
    c.add_argument("--candle-paths", action="store_true",
                   help="choose later layers' map segments from candle's predicted paths (for near-ties)")
    t = sub.add_parser("time", help="time forward and training step")
    t.add_argument("--run", required=True)
    t.add_argument("--batch", required=True)
    t.add_argument("--threads", type=int, default=2)
    t.add_argument("--repeats", type=int, default=20)
    t.add_argument("--warmup", type=int, default=3)
    t.add_argument("--candle-ops", action="store_true", help="time candle's relu / max conventions (as check)")
    f = sub.add_parser("flops", help="count the matrix products' floating-point operations")
    f.add_argument("--run", required=True)
    f.add_argument("--batch", required=True)
    s = sub.add_parser("selftest", help="random weights and inputs of a preset's shapes")
    s.add_argument("--preset", choices=sorted(PRESETS), default="tiny")
    s.add_argument("--scenes", type=int, default=2)
    s.add_argument("--seed", type=int, default=0)
    s.add_argument("--threads", type=int, default=2)
    s.add_argument("--fd-eps", type=float, default=1e-6, help="finite-difference step (float64)")
    args = ap.parse_args()
    torch.set_default_dtype(torch.float32)
    sys.exit({"check": cmd_check, "time": cmd_time, "flops": cmd_flops, "selftest": cmd_selftest}[args.cmd](args))


if __name__ == "__main__":
    main()
