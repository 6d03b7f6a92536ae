#!/usr/bin/env bash
# HOLO with the local-search readout trained for TRAIN_S seconds (default 480) on one GPU, on ground-truth
# BEV masks (configs/bench/holo_oracle_search.yaml) at batch 16, then evaluated on the 615 held-out
# Helsinki keyframes. Results: $OUT/train (the run, its CSV learning curve) and $OUT/eval.json.
#
# The benchmark's dataroot (docs/benchmark.md) is rendered first where it is missing; the oracle BEV
# reads no image, so it is rendered at 64x36 px (its maps, BEV targets and poses are those of the
# benchmark). PYTHON=.venv/bin/python DEVICE=cpu TRAIN_S=40 BATCH=2 WORKERS=0 LIMIT=4 is its smoke run.
set -euo pipefail
cd "$(dirname "$0")/.."
source benchmarks/gpu_env.sh
DATA=${DATA:-data/bench-helsinki}
TRAIN_S=${TRAIN_S:-480}
DEVICE=${DEVICE:-cuda}
BATCH=${BATCH:-16}
if [ ! -d "$DATA" ]; then
  "$PY" -m holo.cli.main synth --osm src/holo/assets/helsinki.osm.pbf --out "$DATA" --scenes 60 --seed 7 \
    --image-size 64x36 --val-area 0.35 --area-gap 300 --no-progress
fi
accel=gpu; [ "$DEVICE" = cpu ] && accel=cpu
# OneCycle is scheduled over train.steps; SIGTERM at TRAIN_S saves last.ckpt and exits 143.
rc=0
timeout -s TERM "$TRAIN_S" "$PY" -m holo.cli.main train configs/bench/holo_oracle_search.yaml \
  --run-dir "$OUT/train" data.dataroot="$DATA" train.accelerator=$accel train.batch_size="$BATCH" \
  train.steps="${STEPS:-4000}" train.num_workers="${WORKERS:-6}" train.threads=null train.val_every=500 \
  train.ckpt_every=200 2>&1 | tee "$OUT/train.log" || rc=$?
[ "$rc" -eq 0 ] || [ "$rc" -eq 143 ] || [ "$rc" -eq 124 ] || exit "$rc"
"$PY" -m holo.cli.main eval --checkpoint "$OUT/train/checkpoints/last.ckpt" --device "$DEVICE" \
  --json "$OUT/eval.json" data.dataroot="$DATA" ${LIMIT:+--limit "$LIMIT"} 2>&1 | tee "$OUT/eval.log"
