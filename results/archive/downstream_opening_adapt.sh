#!/bin/bash
# The downstream phase of every Opening run of results/archive/downstream_opening.yaml trained again from its switch with
# adapt.ent_coef=auto and adapt.learning_rate=3e-4 (the grid's: 0.01 and 3e-5), one branch at a time (issue 15;
# results/archive/downstream/README.md). Each branch reuses its source's 30k-step exploration; 30k downstream steps.
# Resumable: run it again and finished branches are returned, part-way ones go on from their checkpoint.
#
#   bash results/archive/downstream_opening_adapt.sh
#   python results/archive/downstream/downstream_table.py results/archive/downstream/opening_adapt \
#       --random results/archive/downstream/random_reference.csv --out results/archive/downstream/opening_adapt
set -euo pipefail
suffix="__adapt.ent_coef=auto__adapt.learning_rate=0.0003"
for run in sac__0 toc__0 icm__0 sac__1 toc__1 icm__1 sac__2 toc__2 icm__2; do
  source=runs/downstream/opening/Opening-v0__$run
  resume=()
  [ -e "runs/downstream/opening_adapt/Opening-v0__$run$suffix/config.json" ] && resume=(--resume)
  sb3-toc branch "$source" --logdir runs/downstream/opening_adapt --set adapt.ent_coef=auto \
    --set adapt.learning_rate=0.0003 --checkpoint-freq 5000 --no-progress-bar "${resume[@]}"
done
