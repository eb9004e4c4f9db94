# MiniTouch Opening with the cpu preset as it is: SAC learning rate 3e-4 in both phases and reward scale 1 (issue 15;
# results/archive/downstream/README.md, "The cpu preset's own learning rate"). SAC, ToC and ICM x seeds 0-2 (ICM added once SAC
# and ToC had finished; the sweep skips finished runs, so the same command trains only ICM's). Every other value is
# that of results/archive/downstream_opening.yaml (30k exploration steps on the intrinsic reward only, SAC on the task reward
# throughout, then 30k downstream steps on the sparse task reward; adapt.ent_coef 0.01; intrinsic rewards refreshed
# every 1k steps; two runs at a time with one CPU and one PyTorch thread each), so the two grids differ in the learning
# rate alone. At lr 3e-5 with reward scale 1 every policy stayed within 0.2 nats of uniform random actions
# (results/archive/downstream/entropy_balance.md); at the preset's 3e-4 the entropy coefficient falls (the Playing SAC pilot:
# 0.73 at 5k steps, 0.018 at 30k), so this grid is the first where the policies are free to follow the rewards at reward
# scale 1. Seed-major, so a sweep stopped part-way leaves whole seeds. The tables:
#
#   sb3-toc sweep results/archive/downstream_opening_cpu.yaml --max-concurrent 2
#   python results/state/collect_runs.py runs/downstream/opening_cpu results/archive/downstream/opening_cpu --episodes 50
#   python results/archive/downstream/downstream_table.py results/archive/downstream/opening_cpu \
#       --random results/archive/downstream/random_reference.csv --out results/archive/downstream/opening_cpu
name: opening_cpu
logdir: runs/downstream
grid:
  env: [MiniTouch/Opening-v0]
  seed: [0, 1, 2]
  method: [sac, toc, icm]
explore_steps: 30000
total_steps: 60000
preset: cpu
set:
  callback.refresh_freq: 1000
  torch.num_threads: 1
checkpoint_freq: 5000
resources: {cpus: 1, gpus: 0}
