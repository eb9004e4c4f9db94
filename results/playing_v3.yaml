# Issue 44, grid 2 (after the Opening grids): the paper's Playing claim on MiniTouch PlayingState-v3, SAC, ToC-Pure
# and ToC x seeds 0-2, exploration only (Playing has no task reward; SAC trains on the zero task reward), 80k steps,
# sized so that every run finishes in about 75 minutes on one core beside a second run; the `state` preset. Plan:
# results/playing_v3/README.md.
#
#   sb3-toc sweep results/playing_v3.yaml --max-concurrent 2 --done results/playing_v3
#   python results/state/collect_runs.py runs/issue44/playing_v3 results/playing_v3 --episodes 10   # as each finishes
name: playing_v3
logdir: runs/issue44
grid:
  env: [MiniTouch/PlayingState-v3]
  seed: [0, 1, 2]
  method: [sac, toc-pure, toc]
explore_steps: 80000
total_steps: 80000
preset: state
checkpoint_freq: 20000
resources: {cpus: 1, gpus: 0}
