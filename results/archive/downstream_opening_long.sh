#!/bin/bash
# A longer downstream phase on the same explorations (issue 15; results/archive/downstream/README.md, "A longer downstream
# phase"): the Opening grid's runs (results/archive/downstream_opening.yaml) branched at their switch with nothing changed
# but the length, 100k downstream steps instead of 30k (total 130k), the grid's adapt.ent_coef 0.01 and lr 3e-5.
# SAC and ToC seed 0 first, the two at a time (one PyTorch thread each). Resumable: run it again and finished
# branches are returned, part-way ones go on from their checkpoint.
#
#   bash results/archive/downstream_opening_long.sh [RUN ...]      # default: sac__0 toc__0
#   python results/state/collect_runs.py runs/downstream/opening_long results/archive/downstream/opening_long --episodes 50
#   python results/archive/downstream/downstream_table.py results/archive/downstream/opening_long \
#       --random results/archive/downstream/random_reference.csv --out results/archive/downstream/opening_long
set -euo pipefail
runs=("$@")
[ ${#runs[@]} -eq 0 ] && runs=(sac__0 toc__0)
for run in "${runs[@]}"; do
  source=runs/downstream/opening/Opening-v0__$run
  resume=()
  [ -e "runs/downstream/opening_long/Opening-v0__${run}__total_steps=130000/config.json" ] && resume=(--resume)
  OMP_NUM_THREADS=1 sb3-toc branch "$source" --total-steps 130000 --logdir runs/downstream/opening_long \
    --checkpoint-freq 5000 --no-progress-bar "${resume[@]}" &
done
wait
