#!/usr/bin/env bash
# candle against PyTorch on the same batch, same weights, same thread count, same machine,
# alternately in one run: forward, training step and peak memory for the `tiny` and
# `small` presets (batch 8), after the cross-check of scripts/torch_reference.py.
#
#   scripts/torch_vs_candle.sh [WORK_DIR] [ROUNDS] [THREADS]
#
# WORK_DIR (default a temporary directory) gets 40 generated scenes, a 3-step run of each
# preset and its exported batch. ROUNDS (default 5) alternations of 5 timed repeats each;
# THREADS (default 2) for both (RAYON_NUM_THREADS for candle, torch.set_num_threads).
# PyTorch: TORCH_PY, the python of a venv with torch, safetensors and numpy (default
# ~/.venvs/nashformer-torch/bin/python; see scripts/torch_reference.py). Not part of CI.
# The last line of output is one JSON object: {"machine", "threads", "tiny": {...},
# "small": {...}} with medians over the rounds and the cross-check's worst relative
# gradient error (candle's step is the one `train` runs: micro-batches of
# `optim.micro_batch` scenes in parallel; `candle_step_whole_ms` is the whole batch at once;
# candle's forward is the one `eval` runs, slices of the batch on the threads, and
# `candle_fwd_whole_ms` the whole batch in one pass). The cost model: each preset's
# `step_gflop` (the training step's matrix products, counted by torch's flop counter on
# the twin, `torch_reference.py flops`), `peak_gflops` (the best square f32 product
# through candle, `examples/matmul_peak`, measured first) and `candle_step_share` /
# `torch_step_share`, the share of that peak each step reaches.
set -euo pipefail
cd "$(dirname "$0")/.."
work="${1:-$(mktemp -d)}"
rounds="${2:-5}"
threads="${3:-2}"
py="${TORCH_PY:-$HOME/.venvs/nashformer-torch/bin/python}"
if ! "$py" -c "import torch, safetensors, numpy" 2>/dev/null; then
    echo "torch_vs_candle.sh: skipped, no python with torch at $py (set TORCH_PY)"
    exit 0
fi
cargo build --release --quiet -p nashformer-cli
cargo build --release --quiet -p nashformer-train --example step_time
cargo build --release --quiet -p nashformer-train --example matmul_peak
bin=target/release/nashformer
mkdir -p "$work"
[ -f "$work/data/manifest.json" ] || "$bin" generate --scenes 40 --seed 11 --out "$work/data" >/dev/null 2>&1
export RAYON_NUM_THREADS="$threads"
target/release/examples/matmul_peak | tail -1 > "$work/peak.json"
for preset in tiny small; do
    if [ ! -f "$work/$preset.safetensors" ]; then
        "$bin" train --preset "$preset" --data "$work/data" --out "$work/$preset" --max-steps 3 --overwrite >/dev/null 2>&1
        "$bin" export-batch --checkpoint "$work/$preset" --data "$work/data" --scenes 8 --out "$work/$preset.safetensors" >/dev/null 2>&1
    fi
    "$py" scripts/torch_reference.py check --run "$work/$preset" --batch "$work/$preset.safetensors" > "$work/$preset.check" || true
    grep -E "^(worst|PASS|FAIL)" "$work/$preset.check" | sed "s/^/$preset check: /"
    "$py" scripts/torch_reference.py flops --run "$work/$preset" --batch "$work/$preset.safetensors" | tail -1 > "$work/$preset.flops"
    for r in $(seq "$rounds"); do
        target/release/examples/step_time "$work/$preset" "$work/$preset.safetensors" 5 >> "$work/$preset.candle"
        "$py" scripts/torch_reference.py time --run "$work/$preset" --batch "$work/$preset.safetensors" \
            --threads "$threads" --repeats 5 | tail -1 >> "$work/$preset.torch"
    done
done
machine="$(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | sed 's/^ *//'), $(nproc) cores"
"$py" - "$work" "$threads" "$machine" <<'PY'
import json, statistics, sys
work, threads, machine = sys.argv[1], int(sys.argv[2]), sys.argv[3]
peak = json.load(open(f"{work}/peak.json"))["peak_gflops"]
out = {"machine": machine, "threads": threads, "peak_gflops": peak}
print(f"{'preset':6} {'torch fwd':>10} {'candle fwd':>10} {'torch step':>10} {'candle step':>11} {'whole':>7} {'torch MB':>8} {'candle MB':>9} {'grad err':>9}")
for preset in ("tiny", "small"):
    rows = lambda kind: [json.loads(l) for l in open(f"{work}/{preset}.{kind}") if l.strip()]
    c, t = rows("candle"), rows("torch")
    med = lambda xs, k: round(statistics.median(x[k] for x in xs), 2)
    worst = next((l for l in open(f"{work}/{preset}.check") if l.startswith("worst:")), "")
    grad = float(worst.split("grad")[1].strip().split()[0]) if "grad" in worst else None
    cell = {"torch_fwd_ms": med(t, "torch_fwd_ms"), "candle_fwd_ms": med(c, "candle_fwd_ms"),
            "torch_step_ms": med(t, "torch_step_ms"), "candle_step_ms": med(c, "candle_step_ms"),
            "candle_step_whole_ms": med(c, "candle_step_whole_ms"),
            **({"candle_fwd_whole_ms": med(c, "candle_fwd_whole_ms")} if all("candle_fwd_whole_ms" in x for x in c) else {}),
            "torch_peak_mb": round(max(x["torch_peak_mb"] for x in t), 1),
            "candle_peak_mb": round(max(x["candle_peak_mb"] for x in c), 1), "max_rel_grad_err": grad}
    gflop = json.load(open(f"{work}/{preset}.flops"))["step_gflop"]
    share = lambda ms: round(gflop / (ms / 1e3) / peak, 3)
    cell.update(step_gflop=gflop, candle_step_share=share(cell["candle_step_ms"]), torch_step_share=share(cell["torch_step_ms"]))
    out[preset] = cell
    print(f"{preset:6} {cell['torch_fwd_ms']:10} {cell['candle_fwd_ms']:10} {cell['torch_step_ms']:10} {cell['candle_step_ms']:11} "
          f"{cell['candle_step_whole_ms']:7} {cell['torch_peak_mb']:8} {cell['candle_peak_mb']:9} {grad!s:>9}")
    print(f"{preset:6} step {gflop} GFLOP of products: candle {cell['candle_step_share']:.1%} and torch "
          f"{cell['torch_step_share']:.1%} of the {peak} GFLOP/s peak")
print(json.dumps(out))
PY
