#!/usr/bin/env bash
# GPU benchmarks in one short run (about 5 minutes on one H100/H200), for a lent CUDA machine.
#
#   bash benchmarks/gpu.sh [OUT_DIR]
#
# The machine's image has JAX (CUDA), optax, matplotlib and scipy but no SALib and no network:
# carry wheels for SALib (and its pure-Python dependencies) in ./wheels, e.g. made here with
# `pip download --no-deps -d wheels SALib multiprocess dill`; they are installed if present.
# Writes the three JSON files under OUT_DIR (default benchmarks/results/gpu) and prints tables.
set -euo pipefail
cd "$(dirname "$0")/.."
out=${1:-benchmarks/results/gpu}
mkdir -p "$out"
if ! python3 -c "import SALib" 2>/dev/null && [ -d wheels ]; then
  python3 -m pip install --quiet --no-index --find-links wheels SALib >/dev/null
fi
python3 -c "import jax; print('devices:', jax.devices())"
start=$(date +%s)
# throughput: the automatic layout on an accelerator is the wide queue (1,024 lanes); the loop
# of single runs and the NumPy baseline on a few pairs give the ratios in the same run
timeout 200 python3 -m benchmarks.batch_throughput --N 128 --R 4 --loop 4 --numpy 1 --repeats 2 \
  --out "$out/batch_throughput.json" || echo "batch_throughput: failed or timed out"
timeout 90 python3 -m benchmarks.speed_vs_error --quick --out "$out" || echo "speed_vs_error: failed or timed out"
timeout 90 python3 -m benchmarks.scaling --quick --out "$out/scaling.json" || echo "scaling: failed or timed out"
echo "gpu.sh: $(( $(date +%s) - start )) s; results in $out"
