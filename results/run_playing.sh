#!/usr/bin/env bash
# The Playing comparison of results/README.md: SAC, ToC-Pure and ToC, 3 seeds each, exploration only
# (Playing has no task reward), cpu preset, 20k env steps per run, two runs at a time with one PyTorch
# thread each (2-core machine). Re-running the script resumes unfinished runs from their checkpoints.
#
#   bash results/run_playing.sh [STEPS] [LOGDIR]
set -euo pipefail
STEPS=${1:-20000}
LOGDIR=${2:-runs/results}
mkdir -p "$LOGDIR/logs"
jobs=()
for seed in 0 1 2; do
  for method in sac toc-pure toc; do
    jobs+=("$method $seed")
  done
done
export LOGDIR STEPS
printf '%s\n' "${jobs[@]}" | xargs -P 2 -L 1 bash -c '
  method=$1; seed=$2; run="$LOGDIR/Playing-v0__${method}__${seed}"
  resume=(); [ -f "$run/config.json" ] && resume=(--resume)
  python -m sb3_toc train --env MiniTouch/Playing-v0 --method "$method" --seed "$seed" \
    --explore-steps "$STEPS" --total-steps "$STEPS" --logdir "$LOGDIR" --checkpoint-freq 5000 --no-progress-bar \
    --set torch.num_threads=1 --set sac.buffer_size="$STEPS" "${resume[@]}" > "$LOGDIR/logs/${method}__${seed}.log" 2>&1
  echo "$(date +%H:%M:%S) finished $method $seed: $(tail -1 "$LOGDIR/logs/${method}__${seed}.log")"
' run
