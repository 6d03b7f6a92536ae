#!/usr/bin/env bash
# Reproduces holo's synthetic benchmark (docs/benchmark.md): data, 7 trainings, evaluations, report.
# JOBS trainings run side by side, one CPU thread each (default 2, for a 2-core machine). A finished
# run (RUN_DIR/eval.json present) is skipped; an interrupted one resumes from its last checkpoint.
# STEPS (default 1500, what docs/benchmark.md reports) overrides the configs' 700 training steps.
set -euo pipefail
cd "$(dirname "$0")/../.."
HOLO=${HOLO:-.venv/bin/holo}
JOBS=${JOBS:-2}
STEPS=${STEPS:-1500}
DATA=data/bench-helsinki
export OMP_NUM_THREADS=1

[ -d "$DATA" ] || "$HOLO" synth --osm src/holo/assets/helsinki.osm.pbf --out "$DATA" --scenes 60 --seed 7 \
  --image-size 352x198 --val-area 0.35 --area-gap 300

run_variant() {
  local v=$1 run=runs/bench/$1
  [ -f "$run/eval.json" ] && return 0
  mkdir -p "$run"
  local resume=()
  [ -f "$run/checkpoints/last.ckpt" ] && resume=(--resume)
  "$HOLO" train "configs/bench/$v.yaml" --run-dir "$run" "${resume[@]}" train.steps="$STEPS" \
    train.val_every=$((STEPS / 3)) train.ckpt_every=$((STEPS / 6)) > "$run/train.log" 2>&1
  "$HOLO" eval "configs/bench/$v.yaml" --checkpoint "$run/checkpoints/last.ckpt" \
    --json "$run/eval.json" > "$run/eval.txt" 2>&1
}
export -f run_variant
export HOLO STEPS

# Claim 1 (homography vs pose head) first, the oracle upper bound last.
printf '%s\n' holo_it1 holo_posehead holo holo_ca holo_it2 holo_no_map_sem holo_oracle |
  xargs -P "$JOBS" -I{} bash -c 'run_variant {}'

"$HOLO" report --out docs/benchmark \
  "HOLO, 6 it.=runs/bench/holo" "HOLO, 2 it.=runs/bench/holo_it2" \
  "HOLO, 1 it. (homography)=runs/bench/holo_it1" "HOLO, 1 it. (pose head)=runs/bench/holo_posehead" \
  "HOLO-CA, 1 it.=runs/bench/holo_ca" "HOLO, 6 it., no map sem. loss=runs/bench/holo_no_map_sem" \
  "HOLO, 6 it., oracle BEV=runs/bench/holo_oracle" \
  --curves "HOLO, 1 it. (homography)" "HOLO, 1 it. (pose head)" \
  --compare "HOLO, 1 it. (homography)" "HOLO, 1 it. (pose head)" \
  --compare "HOLO, 1 it. (homography)" "HOLO-CA, 1 it." \
  --compare "HOLO, 6 it." "HOLO, 1 it. (homography)" \
  --compare "HOLO, 6 it." "HOLO, 2 it." \
  --compare "HOLO, 6 it." "HOLO, 6 it., no map sem. loss" \
  --compare "HOLO, 6 it., oracle BEV" "HOLO, 6 it."
