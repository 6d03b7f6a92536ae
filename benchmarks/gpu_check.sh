#!/usr/bin/env bash
# The GPU numbers of docs/model.md in one run of under 8 minutes on one GPU (benchmarks/gpu_check.py):
# CUDA latency of the paper config at 1 / 2 / 6 iterations (fp32, bf16), bf16 training steps per second
# at its batch of 16, peak memory. Results: $OUT/gpu_check.json and gpu_check.log (OUT default runs/gpu).
#
# The GPU image has torch but not all of holo's needs. Fetch their wheels once, where pip works:
#   python3 -m pip download --no-deps --only-binary=:all: --python-version 3.12 --implementation cp \
#     --platform manylinux_2_28_x86_64 --platform manylinux_2_17_x86_64 --platform manylinux2014_x86_64 \
#     -d .whl omegaconf antlr4-python3-runtime==4.9.3 efficientnet-pytorch kornia kornia-rs pyproj
# and let .whl travel with the working tree; this script installs them into /tmp/site.
set -euo pipefail
cd "$(dirname "$0")/.."
source benchmarks/gpu_env.sh
timeout 450 "$PY" benchmarks/gpu_check.py --device cuda --out "$OUT/gpu_check.json" "$@" 2>&1 | tee "$OUT/gpu_check.log"
