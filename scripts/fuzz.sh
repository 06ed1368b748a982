#!/usr/bin/env bash
# Runs each cargo-fuzz target for SECONDS (600 by default), two at a time, and prints the
# executions, corpus size and findings of each. Crashing inputs land in
# crates/fuzz/artifacts/TARGET/; the ones found so far are regression tests in the
# crates' own test suites (docs/reliability.md lists them).
#
# Usage: scripts/fuzz.sh [SECONDS] ; TARGETS="tfrecord scenario" scripts/fuzz.sh 60
# Needs a nightly toolchain (`rustup toolchain install nightly`) and `cargo install cargo-fuzz`.
set -euo pipefail
SECS=${1:-600}
TARGETS=${TARGETS:-"tfrecord scenario metrics_json configs"}
cd "$(dirname "$0")/.."
FUZZ=crates/fuzz
cargo build --release -q
cargo +nightly fuzz build --fuzz-dir "$FUZZ" -O >/dev/null

# Seed corpora: the project's fixture, its records' payloads, a metrics input, configs.
mkdir -p "$FUZZ"/corpus/{tfrecord,scenario,metrics_json,configs} "$FUZZ"/logs
python3 - "$FUZZ" <<'PY'
import json, struct, sys, subprocess, tempfile, os
fuzz = sys.argv[1]

def crc32c(data):
    crc = 0xFFFFFFFF
    for b in data:
        crc ^= b
        for _ in range(8):
            crc = (crc >> 1) ^ (0x82F63B78 if crc & 1 else 0)
    return crc ^ 0xFFFFFFFF

def masked(data):
    c = crc32c(data)
    return ((((c >> 15) | (c << 17)) & 0xFFFFFFFF) + 0xA282EAD8) & 0xFFFFFFFF

def record(payload):
    n = struct.pack("<Q", len(payload))
    return n + struct.pack("<I", masked(n)) + payload + struct.pack("<I", masked(payload))

# Small framed files (the fixture's 66 KB records make each execution slow).
for i, payloads in enumerate([[b""], [b"a" * 10, b"bcd" * 20], [bytes(range(256))] * 3]):
    open(f"{fuzz}/corpus/tfrecord/small{i}", "wb").write(b"".join(record(p) for p in payloads))
data = open("data/fixtures/synthetic_crossing.tfrecord", "rb").read()
pos, i = 0, 0
while pos < len(data):
    (n,) = struct.unpack("<Q", data[pos:pos + 8])
    open(f"{fuzz}/corpus/scenario/record{i}", "wb").write(data[pos + 12:pos + 12 + n])
    pos, i = pos + 16 + n, i + 1
states = [[float(t), 0.5 * t, 4.5, 2.0, 0.0, 5.0, 0.0, 1] for t in range(91)]
traj = [[10.0 + 0.5 * t, 0.0] for t in range(16)]
metrics = {"scenarios": [{"scenario_id": "s", "objects": [
    {"object_id": 1, "object_type": "vehicle", "states": states},
    {"object_id": 2, "object_type": "cyclist", "states": states}],
    "predictions": [{"object_ids": [1, 2], "joint": [{"confidence": 0.6, "trajectories": [traj, traj]}]}]}]}
open(f"{fuzz}/corpus/metrics_json/example.json", "w").write(json.dumps(metrics))
with tempfile.TemporaryDirectory() as d:
    subprocess.run(["target/release/nashformer", "train", "--preset", "tiny", "--max-steps", "1", "--data",
                    "data/fixtures/synthetic_crossing.tfrecord", "--out", d], check=True, capture_output=True)
    cfg = json.load(open(os.path.join(d, "config.json")))
cfg["model"]["intention_points"] = []
open(f"{fuzz}/corpus/configs/model.json", "w").write(json.dumps(cfg["model"]))
open(f"{fuzz}/corpus/configs/loss.json", "w").write(json.dumps(cfg["loss"]))
open(f"{fuzz}/corpus/configs/utility.json", "w").write(json.dumps({"hidden": 16, "grid": 5}))
open(f"{fuzz}/corpus/configs/metrics.json", "w").write(json.dumps({"max_predictions": 6}))
PY

run_one() {
  local t=$1
  local max_len=1048576
  [ "$t" = "configs" ] && max_len=4096
  [ "$t" = "tfrecord" ] && max_len=65536
  cargo +nightly fuzz run --fuzz-dir "$FUZZ" -O "$t" "$FUZZ/corpus/$t" -- \
    -max_total_time="$SECS" -rss_limit_mb=2048 -max_len="$max_len" -print_final_stats=1 \
    >"$FUZZ/logs/$t.log" 2>&1 || true
  local execs corpus crashes
  execs=$(grep -o 'stat::number_of_executed_units: *[0-9]*' "$FUZZ/logs/$t.log" | grep -o '[0-9]*$' || echo "?")
  corpus=$(ls "$FUZZ/corpus/$t" | wc -l)
  crashes=$(ls "$FUZZ/artifacts/$t" 2>/dev/null | wc -l)
  echo "$t: ${SECS} s, $execs executions, corpus $corpus inputs, $crashes crashing inputs (log: $FUZZ/logs/$t.log)"
}

set -- $TARGETS
while [ $# -gt 0 ]; do
  run_one "$1" &
  if [ $# -gt 1 ]; then run_one "$2" & fi
  wait
  shift; [ $# -gt 0 ] && shift
done
