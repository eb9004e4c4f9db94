#!/usr/bin/env bash
# Pilot of the Playing puzzle of results/archive/README.md (curiosity policies drift to the workspace bounds): ToC-Pure
# seed 0 with one change at a time against the committed baseline run results/archive/playing/Playing-v0__toc-pure__0
# (cpu preset, 30k steps, refresh every 1,000 steps), and a rerun of that baseline with the current code (its
# --set is the preset's own value). One run at a time, one PyTorch thread (the paper's SAC learning rate, 3e-5,
# was added last and ran beside other jobs). Each finished run's config.json, metrics.csv and
# heatmaps_explore.npz go to results/archive/playing_pilot/<run>/.
#
#   bash results/archive/run_playing_pilot.sh [STEPS] [LOGDIR]
set -euo pipefail
STEPS=${1:-30000}
LOGDIR=${2:-runs/pilot}
mkdir -p "$LOGDIR/logs"
# variant name and its --set overrides
variants=(
  "batch256 sac.batch_size=256"
  "ent0.1 sac.ent_coef=0.1"
  "baseline sac.ent_coef=auto"
  "lr3e-5 sac.learning_rate=3e-5"
)
for variant in "${variants[@]}"; do
  read -r tag sets <<< "$variant"
  name="Playing-v0__toc-pure__0__$tag"; run="$LOGDIR/$name"
  resume=(); [ -f "$run/config.json" ] && resume=(--resume)
  python -m sb3_toc train --env MiniTouch/Playing-v0 --method toc-pure --seed 0 --run-name "$name" \
    --explore-steps "$STEPS" --total-steps "$STEPS" --logdir "$LOGDIR" --checkpoint-freq 5000 --no-progress-bar \
    --set torch.num_threads=1 --set sac.buffer_size="$STEPS" --set callback.refresh_freq=1000 --set "$sets" \
    "${resume[@]}" > "$LOGDIR/logs/$tag.log" 2>&1
  mkdir -p "results/archive/playing_pilot/$name"
  cp "$run/config.json" "$run/metrics.csv" "$run/heatmaps_explore.npz" "results/archive/playing_pilot/$name/"
  echo "$(date +%H:%M:%S) finished $tag: $(tail -1 "$LOGDIR/logs/$tag.log")"
done
