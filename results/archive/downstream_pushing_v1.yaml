# MiniTouch Pushing-v1 (the controller that holds a zero action; results/archive/README.md, first section), SAC, ToC, ICM and
# ToC-Pure x seeds 0-2 (ICM and ToC-Pure added once SAC and ToC had finished; the sweep skips finished runs, so the
# same command trains only theirs), with the settings of results/archive/downstream_pushing_cpu.yaml (cpu preset, SAC learning
# rate 3e-4 in both phases, reward scale 1, 30k + 30k steps), which ran the same on Pushing-v0, whose hand drifts
# under zero actions. Seed-major, so a sweep stopped part-way leaves whole seeds (issue 15). The tables:
#
#   sb3-toc sweep results/archive/downstream_pushing_v1.yaml --max-concurrent 2
#   python results/state/collect_runs.py runs/downstream/pushing_v1 results/archive/downstream/pushing_v1 --episodes 50
#   python results/archive/downstream/downstream_table.py results/archive/downstream/pushing_v1 \
#       --random results/archive/downstream/random_reference_v1.csv --out results/archive/downstream/pushing_v1
name: pushing_v1
logdir: runs/downstream
grid:
  env: [MiniTouch/Pushing-v1]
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
