# The downstream comparison on MiniTouch Opening (issue 15; results/archive/downstream/README.md): SAC, ToC and ICM x seeds
# 0-2, 30k exploration steps (intrinsic reward only; SAC trains on the task reward throughout) then 30k downstream
# steps on the sparse task reward; cpu preset with the paper's SAC learning rate 3e-5 in both phases (at the
# preset's 3e-4 rare large rewards drive SAC's mean action to the workspace bounds: results/archive/README.md), two runs at
# a time with one CPU and one PyTorch thread each. Seed 0 of SAC and ToC is the pilot (results/archive/downstream_pilot.yaml,
# the same configuration). The tables:
#
#   sb3-toc sweep results/archive/downstream_opening.yaml --max-concurrent 2
#   python results/archive/downstream/downstream_table.py results/archive/downstream/opening --random results/archive/downstream/random_reference.csv \
#       --out results/archive/downstream/opening
name: opening
logdir: runs/downstream
grid:
  env: [MiniTouch/Opening-v0]
  method: [sac, toc, icm]
  seed: [0, 1, 2]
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
