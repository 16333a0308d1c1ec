#!/usr/bin/env bash
# The operator x learner-camera table of docs/camera.md: every method of the camera experiment
# on the bundled operator and on each other operator model (docs/bags.md), under every learner
# camera, settings chosen by validation on the training sequences. Writes results/ops/.
#   bash benchmarks/camera_operators.sh            # the three runs side by side (3 processes)
#   bash benchmarks/camera_operators.sh --split forward --folds 1 --rule frames
#                                                  # the validation protocol of the figures in
#                                                  # docs/camera.md (forward split, per frame)
# Extra arguments go to every aioc-camera run.
# Sizes: the first 10 training and 10 test sequences, 240 frames (4 s) each, 25 LP rounds, 30
# MMP steps; MMP/Adv settings chosen on the same camera and reused for the others (the full
# 23 + 23 with validation under all five cameras would take hours on 2 shared cores).
set -euo pipefail
cd "$(dirname "$0")/.."
source tools/venv.sh >/dev/null
OUT=results/ops
COMMON=(--n-train 10 --n-test 10 --max-frames 240 --adv-iter 25 --mmp-iter 30
        --variants same,slow,narrow,lowrate,delay --planners-select-on-same --no-progress)
mkdir -p "$OUT"
for op in ball_watcher anticipator; do
  [ -d "$OUT/$op/basketball_train" ] || aioc-bags simulate "$OUT/$op" --operator "$op"
done
for op in bundled ball_watcher anticipator; do
  if [ "$op" = bundled ]; then bags=bags; else bags="$OUT/$op"; fi
  nice -n 10 python -m aioc_ros.experiments.camera --bag-dir "$bags" --out "$OUT/camera_$op" \
    "${COMMON[@]}" "$@" > "$OUT/camera_$op.log" 2>&1 &
done
wait
python -m aioc_ros.experiments.operator_table bundled="$OUT/camera_bundled" \
  ball_watcher="$OUT/camera_ball_watcher" anticipator="$OUT/camera_anticipator" \
  | tee "$OUT/table.md"
