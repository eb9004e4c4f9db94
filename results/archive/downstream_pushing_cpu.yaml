# MiniTouch Pushing with the cpu preset as it is (SAC learning rate 3e-4 in both phases, reward scale 1), SAC, ToC and
# ICM x seeds 0-2 (ICM added once SAC and ToC had finished; the sweep skips finished runs; issue 15;
# results/archive/downstream/README.md, "The cpu preset's own learning rate"): the configuration of
# results/archive/downstream_opening_cpu.yaml on Pushing, and of results/archive/downstream_pushing.yaml with the preset's learning
# rate instead of 3e-5. On Pushing random actions succeed in 31% of episodes, so the sparse reward is frequent and a
# downstream phase that works should learn to push; at lr 3e-5 every method ended below random actions. Seed-major, so
# a sweep stopped part-way leaves whole seeds. The tables:
#
#   sb3-toc sweep results/archive/downstream_pushing_cpu.yaml --max-concurrent 2
#   python results/state/collect_runs.py runs/downstream/pushing_cpu results/archive/downstream/pushing_cpu --episodes 50
#   python results/archive/downstream/downstream_table.py results/archive/downstream/pushing_cpu \
#       --random results/archive/downstream/random_reference.csv --out results/archive/downstream/pushing_cpu
name: pushing_cpu
logdir: runs/downstream
grid:
  env: [MiniTouch/Pushing-v0]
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
