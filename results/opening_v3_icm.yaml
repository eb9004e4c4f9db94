# Issue 44, grid 1b, after grid 1 (results/opening_v3.yaml): ICM on the same protocol, the same settings and the
# same results folder, seeds 0-4 (the plan asks for 3 at least; 5 if the budget allows); plan and length:
# results/opening_v3/README.md.
#
#   sb3-toc sweep results/opening_v3_icm.yaml --max-concurrent 2 --done results/opening_v3
#   python results/state/collect_state_grid.py runs/issue44/opening_v3_icm results/opening_v3 --episodes 10
name: opening_v3_icm
logdir: runs/issue44
grid:
  env: [MiniTouch/OpeningState-v3]
  seed: [0, 1, 2, 3, 4]
  method: [icm]
explore_steps: 60000
total_steps: 84000
preset: state
checkpoint_freq: 20000
resources: {cpus: 1, gpus: 0}
