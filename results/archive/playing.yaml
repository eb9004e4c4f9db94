# The Playing comparison of results/archive/README.md as a sweep: SAC, ToC-Pure, ToC and ICM x seeds 0-2, exploration
# only (Playing has no task reward), cpu preset, 30k env steps per run, two runs at a time on a 2-core machine
# (one CPU and one PyTorch thread each). The committed runs in results/archive/playing/ were made with the equivalent
# shell loop results/archive/run_playing.sh (same options) before `sb3-toc sweep` existed.
#
#   sb3-toc sweep results/archive/playing.yaml --max-concurrent 2
#   sb3-toc report results/archive/playing --out results/archive/playing      # the summary, from the committed files
name: playing
logdir: runs/sweeps
grid:
  env: [MiniTouch/Playing-v0]
  method: [sac, toc-pure, toc, icm]
  seed: [0, 1, 2]
explore_steps: 30000
total_steps: 30000
preset: cpu
set:
  callback.refresh_freq: 1000
  sac.buffer_size: 30000
checkpoint_freq: 5000
resources: {cpus: 1, gpus: 0}
