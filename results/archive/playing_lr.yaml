# The Playing puzzle's learning-rate pilot repeated on more seeds (results/archive/README.md): ToC-Pure with the paper's
# SAC learning rate 3e-5 instead of the cpu preset's 3e-4, seeds 1 and 2 (seed 0 is
# results/archive/playing_pilot/Playing-v0__toc-pure__0__lr3e-5), otherwise the Playing comparison's command.
#
#   sb3-toc sweep results/archive/playing_lr.yaml --max-concurrent 2
name: playing_lr
logdir: runs/sweeps
grid:
  env: [MiniTouch/Playing-v0]
  method: [toc-pure]
  seed: [1, 2]
explore_steps: 30000
total_steps: 30000
preset: cpu
set:
  callback.refresh_freq: 1000
  sac.buffer_size: 30000
  sac.learning_rate: 3.0e-5
checkpoint_freq: 5000
