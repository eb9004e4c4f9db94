# MiniTouch Picking-v1 (Pick-up; the controller that holds a zero action), SAC, ToC, ICM and ToC-Pure x seeds 0-2,
# with the settings of results/archive/downstream_opening_v1.yaml and downstream_pushing_v1.yaml (cpu preset, SAC learning
# rate 3e-4 in both phases, reward scale 1, adapt.ent_coef 0.01, 30k + 30k steps), so the three tasks compare at one
# scale.
# Random actions succeed in 4 of 300 episodes on Picking-v1 (results/archive/downstream/random_reference_v1.csv). Run
# (all twelve, the same sb3_toc and env code): SAC seeds 0-1 and ToC seeds 0-2 at 78acd9d-b02d494 (21 min a SAC
# run, 24-27 min a ToC run, two at a time on 2 cores of an AMD EPYC), SAC seed 2 and ICM seeds 0-2 at ba280a3 (on a
# Xeon without AMX: 48 min a SAC run, 59-60 min an ICM run), ToC-Pure seeds 0-2 at 29be882 (the same Xeon, three at
# a time on 2 cores and the test suite beside them for 22 min: 89-96 min a run). The same file again trains only
# the runs its folder lacks.
# Seed-major, so a sweep stopped part-way leaves whole seeds (issue 15). The tables:
#
#   sb3-toc sweep results/archive/downstream_picking_v1.yaml --max-concurrent 2
#   python results/state/collect_runs.py runs/downstream/picking_v1 results/archive/downstream/picking_v1 --episodes 50 --sampled
#   python results/archive/downstream/regenerate_downstream.py picking_v1
name: picking_v1
logdir: runs/downstream
grid:
  env: [MiniTouch/Picking-v1]
  seed: [0, 1, 2]
  method: [sac, toc, icm, toc-pure]
explore_steps: 30000
total_steps: 60000
preset: cpu
set:
  callback.refresh_freq: 1000
  torch.num_threads: 1
checkpoint_freq: 5000
keep_checkpoint: false  # a finished run's checkpoint/ is 0.7 GB that nothing reads (switch/ stays)
resources: {cpus: 1, gpus: 0}
