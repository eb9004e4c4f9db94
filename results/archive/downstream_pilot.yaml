# Pilot of the downstream comparison (issue 15; results/archive/downstream/README.md): MiniTouch Opening, ToC against SAC,
# seed 0, 30k exploration steps then 30k downstream steps on the sparse task reward (cpu preset with the paper's
# SAC learning rate 3e-5: at the preset's 3e-4 rare large rewards drive SAC's mean action to the workspace bounds,
# results/archive/README.md). It chooses the explore / adapt split and the budget of the grid.
#
#   sb3-toc sweep results/archive/downstream_pilot.yaml --max-concurrent 2
name: downstream_pilot
logdir: runs/downstream
grid:
  env: [MiniTouch/Opening-v0]
  method: [toc, sac]
  seed: [0]
explore_steps: 30000
total_steps: 60000
preset: cpu
set:
  callback.refresh_freq: 1000
  sac.learning_rate: 3.0e-5
  adapt.learning_rate: 3.0e-5
  torch.num_threads: 1
checkpoint_freq: 5000
