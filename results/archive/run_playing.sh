#!/usr/bin/env bash
# The Playing comparison of results/archive/README.md on the corrected env (hand clearance, end-of-step touch,
# vision-only policy): SAC, ToC-Pure, ToC and ICM, 3 seeds each, exploration only (Playing has no task reward),
# cpu preset, 30k env steps per run, two runs at a time with one PyTorch thread each (2-core machine). The stored
# intrinsic rewards are refreshed every 1,000 steps instead of the preset's 10,000 (a 30k-step run would otherwise
# train a third of its length on rewards of an untrained module). Each finished run's config.json and metrics.csv
# are copied to results/archive/playing/<run>/. Re-running the script resumes unfinished runs from their checkpoints and
# skips finished ones; JOBS="toc 0;toc-pure 1" runs only those.
#
#   bash results/archive/run_playing.sh [STEPS] [LOGDIR]
set -euo pipefail
STEPS=${1:-30000}
LOGDIR=${2:-runs/results}
mkdir -p "$LOGDIR/logs"
jobs=()
if [ -n "${JOBS:-}" ]; then
  IFS=';' read -r -a jobs <<< "$JOBS"
else
  for seed in 0 1 2; do
    for method in sac toc-pure toc icm; do
      jobs+=("$method $seed")
    done
  done
fi
export LOGDIR STEPS
printf '%s\n' "${jobs[@]}" | xargs -P 2 -L 1 bash -c '
  method=$1; seed=$2; name="Playing-v0__${method}__${seed}"; run="$LOGDIR/$name"
  resume=(); [ -f "$run/config.json" ] && resume=(--resume)
  python -m sb3_toc train --env MiniTouch/Playing-v0 --method "$method" --seed "$seed" \
    --explore-steps "$STEPS" --total-steps "$STEPS" --logdir "$LOGDIR" --checkpoint-freq 5000 --no-progress-bar \
    --set torch.num_threads=1 --set sac.buffer_size="$STEPS" --set callback.refresh_freq=1000 \
    "${resume[@]}" > "$LOGDIR/logs/${method}__${seed}.log" 2>&1
  mkdir -p "results/archive/playing/$name" && cp "$run/config.json" "$run/metrics.csv" "results/archive/playing/$name/"
  echo "$(date +%H:%M:%S) finished $method $seed: $(tail -1 "$LOGDIR/logs/${method}__${seed}.log")"
' run
