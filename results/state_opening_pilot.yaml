# Pilot of the state-observation comparison at the paper's settings (issue 30; results/state/README.md):
# MiniTouch OpeningState-v2 (the reference's Opening task, the scene as numbers instead of the camera), ToC against
# SAC, seed 0, 50k exploration steps (intrinsic reward only; SAC trains on the task reward throughout) then 50k
# downstream steps on the sparse task reward, the `state` preset (the paper's SAC table exactly), one run per core.
# It checks the settings (the entropy balance, results/state/entropy_balance.py) before the grid
# (results/state_opening.yaml); it is not part of the grid's outcome.
#
#   sb3-toc sweep results/state_opening_pilot.yaml --max-concurrent 2
name: state_opening_pilot
logdir: runs/state
grid:
  env: [MiniTouch/OpeningState-v2]
  method: [toc, sac]
  seed: [0]
explore_steps: 50000
total_steps: 100000
preset: state
checkpoint_freq: 10000
resources: {cpus: 1, gpus: 0}
