#!/usr/bin/env bash
# The controls of the Playing puzzle (results/archive/README.md): SAC on Control/PlayingSpikes-v0 (a reward independent
# of state and action with the statistics of ToC-Pure's stored reward; results/archive/control_envs.py) and SAC on
# Playing (reward 0), same command as the Playing runs otherwise (cpu preset, 30k steps). JOBS="spikes 1;sac 0"
# picks runs; two at a time, one PyTorch thread each; LR=3e-5 sets sac.learning_rate and appends __lr<LR> to the
# run names. Each finished run's config.json, metrics.csv and heat maps
# go to results/archive/playing_pilot/<run>/.
#
#   bash results/archive/run_playing_controls.sh [STEPS] [LOGDIR]
set -euo pipefail
STEPS=${1:-30000}
LOGDIR=${2:-runs/pilot}
mkdir -p "$LOGDIR/logs"
LR=${LR:-}
export LOGDIR STEPS LR
printf '%s\n' ${JOBS:+"${JOBS//;/$'\n'}"} | sed '/^$/d' | xargs -P 2 -L 1 bash -c '
  kind=$1; seed=$2
  if [ "$kind" = spikes ]; then env=Control/PlayingSpikes-v0; else env=MiniTouch/Playing-v0; fi
  name="$(basename "$env")__sac__${seed}"; lr=()
  if [ -n "$LR" ]; then name="${name}__lr${LR}"; lr=(--set sac.learning_rate="$LR"); fi
  run="$LOGDIR/$name"
  resume=(); [ -f "$run/config.json" ] && resume=(--resume)
  PYTHONPATH=results python -m sb3_toc train --env "$env" --env-module control_envs --method sac --seed "$seed" \
    --run-name "$name" --explore-steps "$STEPS" --total-steps "$STEPS" --logdir "$LOGDIR" --checkpoint-freq 5000 \
    --no-progress-bar --set torch.num_threads=1 --set sac.buffer_size="$STEPS" --set callback.refresh_freq=1000 \
    "${lr[@]}" "${resume[@]}" > "$LOGDIR/logs/${name}.log" 2>&1
  mkdir -p "results/archive/playing_pilot/$name"
  cp "$run/config.json" "$run/metrics.csv" "$run/heatmaps_explore.npz" "results/archive/playing_pilot/$name/"
  echo "$(date +%H:%M:%S) finished $kind $seed"
' run
