#!/usr/bin/env bash
# One short GPU benchmark for a machine with a CUDA device: the full 400 mm tube
# (~3.4e5 beads, wall monolayer at 3.6 Hz, Brenner drag) with --arch gpu, plus a 10x smaller
# tube, 2000 timed steps each, kernel-profiler breakdown.  Prints and writes
# docs/figures/scaling_gpu.json (+ .png) and docs/figures/gpu_device.txt.  Needs ~1-3 minutes.
#
#   bash scripts/bench_gpu.sh                  # python3 with dem_drum + taichi importable
#   PYTHON=/path/to/python bash scripts/bench_gpu.sh
#   WHEELS=/path/to/wheelhouse bash scripts/bench_gpu.sh   # offline install first (no network)
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-python3}
OUT=${OUT_DIR:-docs/figures}
mkdir -p "$OUT"
if [ -n "${WHEELS:-}" ]; then
  "$PY" -m pip install -q --no-index --find-links "$WHEELS" -e .
fi
if ! "$PY" -c "import taichi, dem_drum" 2>/dev/null; then
  echo '{"error": "python cannot import taichi and dem_drum (set PYTHON or WHEELS)"}'
  exit 1
fi
(nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv,noheader || echo "nvidia-smi unavailable") \
  > "$OUT/gpu_device.txt" 2>&1
cat "$OUT/gpu_device.txt"
exec "$PY" scripts/bench_scaling.py --arch gpu --n 34300 343000 --min-steps 2000 --max-steps 2000 \
  --warmup 100 --profile --tag gpu --out-dir "$OUT" --timeout 500
