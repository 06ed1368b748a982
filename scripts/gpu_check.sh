#!/usr/bin/env bash
# The GPU check of a `--features cuda` build, as one short run for a machine that has a
# GPU. For `tiny` and `small`: the same 30-step run on the CPU and on the GPU must log
# losses within 1 % of each other, and the GPU must evaluate the CPU's checkpoint to the
# same minADE / minFDE (1e-3 relative). Also taken on both sides: the training step time
# (the last 10 of the 30 steps, 8 scenes each), the wall time of `eval` on 16 scenes
# (process start, CUDA's start and model load included), and the GPU memory each run
# used beyond what was in use before it (nvidia-smi, every 0.2 s). Prints a summary and
# writes it to OUT_DIR/gpu_check.json.
#
# Usage: scripts/gpu_check.sh [OUT_DIR (a new temporary one)]
# GPU_DEVICE=cuda:1 picks another GPU; GPU_DEVICE=cpu runs the script's own flow on a
# machine without one (both sides then on the CPU).
# Uses target/release/nashformer or $NASHFORMER_BIN, built with --features cuda
# (docs/model.md, "GPU (CUDA)"). Where CUDA's libraries are not on the loader's path but
# Python's nvidia-* wheels are installed (as on a machine with PyTorch), their lib
# folders are added to LD_LIBRARY_PATH.
set -euo pipefail
BIN=${NASHFORMER_BIN:-target/release/nashformer}
GPU=${GPU_DEVICE:-cuda}
OUT=${1:-$(mktemp -d)}
mkdir -p "$OUT"
[ -x "$BIN" ] || { echo "no $BIN: build it with cargo build --release --features cuda" >&2; exit 2; }

# (grep reads all of ldd's output: with -q, ldd could die of SIGPIPE and, under pipefail,
# the test would read as false.)
if ldd "$BIN" | grep 'not found' >/dev/null; then
  wheels=$(python3 - <<'PY' 2>/dev/null || true
import glob, os, site
dirs = set()
for root in site.getsitepackages():
    for lib in glob.glob(os.path.join(root, "nvidia", "**", "lib", "*.so*"), recursive=True):
        dirs.add(os.path.dirname(lib))
print(":".join(sorted(dirs)))
PY
)
  export LD_LIBRARY_PATH="${wheels}${wheels:+${LD_LIBRARY_PATH:+:}}${LD_LIBRARY_PATH:-}"
fi
if ldd "$BIN" | grep 'not found' >&2; then
  echo "$BIN: the libraries above are missing (CUDA's runtime libraries and the NVIDIA driver)" >&2
  exit 2
fi

# quiet NAME CMD...: runs CMD with its output in OUT/NAME.log, shown if it fails.
quiet() {
  local name=$1; shift
  "$@" >"$OUT/$name.log" 2>&1 || { echo "$name failed:" >&2; cat "$OUT/$name.log" >&2; exit 1; }
}
quiet generate_train "$BIN" generate --out "$OUT/data" --scenes 64 --seed 1
quiet generate_val "$BIN" generate --out "$OUT/val" --scenes 16 --seed 2
for preset in tiny small; do
  quiet "probe_$preset" "$BIN" train --preset "$preset" --data "$OUT/data" --out "$OUT/probe_$preset" --max-steps 1 --device cpu
done
# Each preset's own model with 30 steps of 8 scenes, a log line every 10. The logged
# scenes/s is the mean since the run's start, which holds the GPU's start and its
# kernels' first loads; the rate reported is that of the last 10 steps alone.
python3 - "$OUT" <<'PY'
import json, sys
out = sys.argv[1]
for preset in ["tiny", "small"]:
    cfg = json.load(open(f"{out}/probe_{preset}/config.json"))
    cfg["optim"].update(steps=30, batch_size=8, log_every=10, validate_every=0, checkpoint_every=1000, warmup_steps=10)
    json.dump(cfg, open(f"{out}/{preset}.json", "w"))
PY

# The GPU's memory in use (MiB), by the index `--device` names; 0 without nvidia-smi.
GPU_INDEX=0
case $GPU in cuda:*) GPU_INDEX=${GPU#cuda:} ;; esac
used_mib() {
  local v
  v=$(nvidia-smi --id="$GPU_INDEX" --query-gpu=memory.used --format=csv,noheader,nounits 2>/dev/null | awk 'NR == 1 && /^[0-9]+$/') || true
  echo "${v:-0}"
}
# run NAME CMD...: runs CMD, recording its own wall time (timed inside the job, so the
# polling below adds nothing) and the most GPU memory in use meanwhile above what was in
# use before it started.
run() {
  local name=$1; shift
  local base peak=0 now
  base=$(used_mib)
  { s=$(date +%s.%N); "$@"; rc=$?; echo "$s $(date +%s.%N)" >"$OUT/$name.t"; exit $rc; } >"$OUT/$name.log" 2>&1 &
  local pid=$!
  while kill -0 "$pid" 2>/dev/null; do
    now=$(used_mib); [ "$now" -gt "$peak" ] && peak=$now
    sleep 0.2
  done
  wait "$pid" || { echo "$name failed:" >&2; cat "$OUT/$name.log" >&2; exit 1; }
  [ "$peak" -gt "$base" ] && peak=$((peak - base)) || peak=0
  echo "$name $(awk '{print $2 - $1}' "$OUT/$name.t") $peak" >>"$OUT/times.txt"
}

rm -f "$OUT/times.txt"
for preset in tiny small; do
  for side in cpu gpu; do
    device=cpu; [ "$side" = gpu ] && device=$GPU
    run "train_${preset}_$side" "$BIN" train --config "$OUT/$preset.json" --data "$OUT/data" --out "$OUT/${preset}_$side" --device "$device"
    run "eval_${preset}_$side" "$BIN" eval --checkpoint "$OUT/${preset}_cpu" --data "$OUT/val" --sampling fps:12 \
      --device "$device" --out "$OUT/eval_${preset}_$side.json"
  done
done

python3 - "$OUT" <<'PY'
import json, sys
out = sys.argv[1]
times = {l.split()[0]: (float(l.split()[1]), int(l.split()[2])) for l in open(f"{out}/times.txt")}
def logged(run):
    return [json.loads(l) for l in open(f"{out}/{run}/metrics.jsonl") if '"loss"' in l]
def last_window_rate(lines, batch=8):
    # t(step) = step * batch / (mean rate since the start): the last window's own rate.
    (a, b) = lines[-2], lines[-1]
    t = lambda l: l["step"] * batch / l["scenes_per_s"]
    return (b["step"] - a["step"]) * batch / (t(b) - t(a))
summary, ok = {}, True
for preset in ["tiny", "small"]:
    cpu, gpu = logged(f"{preset}_cpu"), logged(f"{preset}_gpu")
    worst = max(abs(g["loss"] - c["loss"]) / abs(c["loss"]) for c, g in zip(cpu, gpu))
    ev = {d: json.load(open(f"{out}/eval_{preset}_{d}.json"))["results"]["FPS top 12"]["womd"] for d in ["cpu", "gpu"]}
    eval_diff = max(abs(ev["gpu"][k] - ev["cpu"][k]) / abs(ev["cpu"][k]) for k in ["min_ade", "min_fde"])
    ok &= worst <= 1e-2 and eval_diff <= 1e-3 and len(cpu) == len(gpu)
    summary[preset] = {
        "losses_cpu": [c["loss"] for c in cpu], "losses_gpu": [g["loss"] for g in gpu],
        "worst_loss_rel_diff": worst, "eval_rel_diff": eval_diff,
        "train_scenes_per_s_cpu": last_window_rate(cpu), "train_scenes_per_s_gpu": last_window_rate(gpu),
        "train_step_ms_cpu": 8000 / last_window_rate(cpu), "train_step_ms_gpu": 8000 / last_window_rate(gpu),
        "first_10_steps_s_gpu": 10 * 8 / gpu[0]["scenes_per_s"],
        "eval_wall_s_cpu": times[f"eval_{preset}_cpu"][0], "eval_wall_s_gpu": times[f"eval_{preset}_gpu"][0],
        "peak_gpu_mib_train": times[f"train_{preset}_gpu"][1], "peak_gpu_mib_eval": times[f"eval_{preset}_gpu"][1],
    }
summary["passed"] = bool(ok)
json.dump(summary, open(f"{out}/gpu_check.json", "w"), indent=1)
print(json.dumps(summary, indent=1))
sys.exit(0 if ok else 1)
PY
