#!/usr/bin/env bash
# Kill -9 loop: runs `nashformer train` and `nashformer train-utility`, kills each with
# SIGKILL at random moments (checkpoints are written often, so many kills land inside a
# write), resumes until the run completes, and checks that the final weights equal an
# uninterrupted run's byte for byte. A resume that fails (a corrupt "latest" checkpoint)
# or a run that exits with an error ends the script with status 1.
#
# Usage: scripts/kill_resume.sh [KILLS_PER_RUN (20)] [WORK_DIR (a new temporary one)]
# Uses target/release/nashformer (build it first) or $NASHFORMER_BIN.
set -euo pipefail
BIN=${NASHFORMER_BIN:-target/release/nashformer}
KILLS=${1:-20}
WORK=${2:-$(mktemp -d)}
mkdir -p "$WORK"
[ -x "$BIN" ] || { echo "no $BIN: run cargo build --release first" >&2; exit 2; }

"$BIN" generate --out "$WORK/data" --scenes 40 --seed 4 >/dev/null 2>&1
# A tiny model, 120 steps of 4 scenes, a checkpoint every 3 steps.
"$BIN" train --preset tiny --data "$WORK/data" --out "$WORK/probe" --max-steps 1 >/dev/null 2>&1
python3 - "$WORK" <<'PY'
import json, sys
work = sys.argv[1]
cfg = json.load(open(f"{work}/probe/config.json"))
cfg["optim"].update(steps=120, batch_size=4, log_every=5, validate_every=0, checkpoint_every=3, warmup_steps=10)
cfg["model"]["intention_points"] = []
json.dump(cfg, open(f"{work}/train.json", "w"))
PY

# kill_loop NAME OUT CMD...: starts CMD (with --resume once a checkpoint exists), kills it
# -9 after a random 0.05-1.2 s, KILLS times, then lets it finish.
kill_loop() {
  local name=$1 out=$2; shift 2
  local kills=0 resumes=0 attempts=0
  rm -rf "$out"
  while :; do
    attempts=$((attempts + 1))
    [ $attempts -le 400 ] || { echo "$name: did not finish in 400 attempts" >&2; exit 1; }
    local extra=()
    if [ -f "$out/checkpoint/state.json" ] || [ -f "$out/checkpoint.old/state.json" ]; then
      extra=(--resume); resumes=$((resumes + 1))
    fi
    "$@" --out "$out" "${extra[@]}" >"$WORK/$name.log" 2>&1 &
    local pid=$!
    if [ $kills -lt "$KILLS" ]; then
      sleep "$(python3 -c 'import random; print(round(random.uniform(0.05, 1.2), 3))')"
      if kill -9 "$pid" 2>/dev/null; then
        wait "$pid" 2>/dev/null || true
        kills=$((kills + 1))
        continue
      fi
    fi
    if wait "$pid"; then break; fi
    echo "$name: a run failed by itself (attempt $attempts):" >&2; cat "$WORK/$name.log" >&2; exit 1
  done
  echo "$name: $kills kills, $resumes resumes"
}

"$BIN" train --config "$WORK/train.json" --data "$WORK/data" --out "$WORK/train_whole" >/dev/null 2>&1
kill_loop train "$WORK/train_killed" "$BIN" train --config "$WORK/train.json" --data "$WORK/data"
cmp "$WORK/train_whole/checkpoint/weights.safetensors" "$WORK/train_killed/checkpoint/weights.safetensors"
cmp "$WORK/train_whole/checkpoint/optimizer.safetensors" "$WORK/train_killed/checkpoint/optimizer.safetensors"
echo "train: final weights and optimizer state identical to the uninterrupted run"

U=(train-utility --data "$WORK/data" --steps 200 --batch-size 512 --checkpoint-every 5)
"$BIN" "${U[@]}" --out "$WORK/utility_whole" >/dev/null 2>&1
kill_loop train-utility "$WORK/utility_killed" "$BIN" "${U[@]}"
cmp "$WORK/utility_whole/utility/weights.safetensors" "$WORK/utility_killed/utility/weights.safetensors"
echo "train-utility: final weights identical to the uninterrupted run"
