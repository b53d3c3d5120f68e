#!/usr/bin/env bash
# The fluid's GPU path (fluid.grid.backend: torch) on a machine with a CUDA device and PyTorch, in
# one short run (about 3-5 minutes):
#   1. the GPU tests: one step on 56 x 96 x 64 against the reference solver, the spin-up on CUDA;
#   2. the time per fluid step on the ring runs' grids, numpy and torch in one invocation;
#   3. the coupled 42.2 mm section (the ring runs' thin kernel, 3.5 Hz) with the numba DEM on the
#      CPU and the water with each backend: wall time per step and the water's share; where taichi
#      imports (carry its wheel), also the Taichi DEM on the GPU with the water on the GPU.
# Writes OUT_DIR (default docs/results/fluid_torch): gpu_device.txt, fluid_cost_gpu.json,
# coupled_bench_gpu.json.  Needs python3 with numpy, scipy, numba, pyyaml, h5py, torch; the
# package is used from this checkout (no install).
#
#   bash scripts/gpu_fluid_check.sh                    # DEVICE=cuda
#   DEVICE=cpu STEPS=2 BENCH_STEPS=20 bash scripts/gpu_fluid_check.sh     # a dry run on the CPU build
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-python3}
OUT=${OUT_DIR:-docs/results/fluid_torch}
DEVICE=${DEVICE:-cuda}
STEPS=${STEPS:-20}
BENCH_STEPS=${BENCH_STEPS:-2000}
mkdir -p "$OUT"
export PYTHONPATH="$PWD${PYTHONPATH:+:$PYTHONPATH}" OPENBLAS_NUM_THREADS=1
(nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv,noheader 2>/dev/null || echo "no nvidia-smi") \
  > "$OUT/gpu_device.txt"
"$PY" -c "import torch; print('torch', torch.__version__, 'cuda', torch.cuda.is_available())" >> "$OUT/gpu_device.txt"
cat "$OUT/gpu_device.txt"
if [ "$DEVICE" != "cpu" ]; then
  "$PY" -m pytest -q -p no:cacheprovider --rungpu -m gpu tests/test_fluid_torch.py
fi
"$PY" scripts/fluid_cost.py --grid 40,96,64 --grid 56,96,64 --steps "$STEPS" --backend both --device "$DEVICE" \
  --threads 1 --json > "$OUT/fluid_cost_gpu.json"
cat "$OUT/fluid_cost_gpu.json"
echo
sec=(configs/dispersion_section.yaml --set fluid.model=navier_stokes --set fluid.coupling.kernel_width_radial=1.5e-4
     --set fluid.grid.nr=56 --set rotation.frequency=3.5 --steps "$BENCH_STEPS" --warmup 200 --json)
{
  echo "["
  "$PY" -m dem_drum.cli bench "${sec[@]}" --set fluid.grid.backend=numpy
  echo ","
  "$PY" -m dem_drum.cli bench "${sec[@]}" --set fluid.grid.backend=torch --set fluid.grid.device="$DEVICE"
  if [ "$DEVICE" != "cpu" ] && "$PY" -c "import taichi" 2>/dev/null; then     # the DEM on the GPU too
    echo ","
    "$PY" -m dem_drum.cli bench "${sec[@]}" --arch gpu --set fluid.grid.backend=torch --set fluid.grid.device="$DEVICE"
  fi
  echo "]"
} > "$OUT/coupled_bench_gpu.json"
"$PY" - "$OUT/coupled_bench_gpu.json" <<'EOF'
import json, sys
rows = json.load(open(sys.argv[1]))
for r in rows:
    print(f"{r['engine'] + '/' + r['arch'] + ', water ' + r['fluid_backend'] + ' ' + r['fluid_device']:>30s}  {r['seconds'] / r['steps'] * 1e3:8.2f} ms/step  fluid share {r.get('fluid_share', 0):.3f}  "
          f"{r['simulated_seconds_per_hour']:.1f} simulated s per wall hour")
print(f"torch/numpy wall time per step: {rows[1]['seconds'] / rows[1]['steps'] / (rows[0]['seconds'] / rows[0]['steps']):.3f}")
EOF
