# The state-observation comparison at the paper's settings and step count (issue 30; protocol and the one finished
# run: results/state/README.md): MiniTouch OpeningState-v2, SAC, ToC and ICM x seeds 0-2, 1M env steps in total:
# 500k exploration steps (intrinsic reward only; SAC trains on the task reward throughout; the paper does not give
# the split, so half) then 500k downstream steps on the sparse task reward. The `state` preset: the paper's SAC table
# exactly (lr 3e-5, minibatch 128, reward scale 100, buffer 1M, 2 x 128 LeakyReLU, one update per step). One core
# and one PyTorch thread per run; 6.5-14 core-hours per run: a job for a cluster, with `logdir` on a filesystem
# every node mounts (SAC seed 0's files are committed, and --done skips it):
#
#   sb3-toc sweep results/state_opening.yaml --address HEAD:6379 --done results/state/opening
#   python results/state/collect_state_grid.py runs/state/state_opening results/state/opening --episodes 20
name: state_opening
logdir: runs/state
grid:                          # seed-major: sac and toc of seed 0 first
  env: [MiniTouch/OpeningState-v2]
  seed: [0, 1, 2]
  method: [sac, toc, icm]
explore_steps: 500000
total_steps: 1000000
preset: state
checkpoint_freq: 25000
resources: {cpus: 1, gpus: 0}
