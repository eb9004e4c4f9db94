# Issue 44, grid 1: the paper's SAC table on MiniTouch OpeningState-v3 (our door), sized so that every run finishes
# in about 75 minutes on one core beside a second run (the plan and the pilot that fixed the length:
# results/opening_v3/README.md). SAC and ToC x seeds 0-4, seed-major (sac and toc of seed 0 first): 60k exploration
# steps (intrinsic reward only; SAC trains on the task reward throughout) then 24k downstream steps on the sparse task
# reward; the `state` preset. Two runs at a time; a fresh machine goes on where the repository stands:
#
#   sb3-toc sweep results/opening_v3.yaml --max-concurrent 2 --done results/opening_v3
#   python results/state/collect_state_grid.py runs/issue44/opening_v3 results/opening_v3 --episodes 10   # as each finishes
name: opening_v3
logdir: runs/issue44
grid:
  env: [MiniTouch/OpeningState-v3]
  seed: [0, 1, 2, 3, 4]
  method: [sac, toc]
explore_steps: 60000
total_steps: 84000
preset: state
checkpoint_freq: 20000
resources: {cpus: 1, gpus: 0}
