# The downstream comparison on MiniTouch Pushing (issue 15; results/archive/downstream/README.md): SAC, ToC and ICM x seeds
# 0-2 (ToC-Pure, the fourth method, is results/archive/downstream_pushing_toc_pure.yaml: same folder, same settings), in the
# configuration of results/archive/downstream_opening.yaml (30k exploration steps on the intrinsic reward only, SAC on the
# task reward throughout, then 30k downstream steps on the sparse task reward; cpu preset with the paper's SAC
# learning rate 3e-5 in both phases; two runs at a time with one CPU and one PyTorch thread each), so the two tasks
# are read side by side. seed is the grid's first axis: the runs go seed by seed, so a sweep stopped part-way leaves
# whole seeds of every method rather than every seed of some. The tables:
#
#   sb3-toc sweep results/archive/downstream_pushing.yaml --max-concurrent 2
#   python results/archive/downstream/downstream_table.py results/archive/downstream/pushing --random results/archive/downstream/random_reference.csv \
#       --out results/archive/downstream/pushing
name: pushing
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
  sac.learning_rate: 3.0e-5
  adapt.learning_rate: 3.0e-5
  torch.num_threads: 1
checkpoint_freq: 5000
resources: {cpus: 1, gpus: 0}
