# MiniTouch Opening-v1 (the controller that holds a zero action; results/archive/README.md, first section), SAC, ToC and ICM
# x seeds 0-2 (ToC-Pure added once they had finished; the sweep skips finished runs, so the same command trains only
# its runs), with the settings of results/archive/downstream_opening_cpu.yaml (cpu preset, SAC learning rate 3e-4 in both
# phases, reward scale 1, adapt.ent_coef 0.01, 30k + 30k steps), which ran the same on Opening-v0, whose hand drifts
# under zero actions. Seed-major, so a sweep stopped part-way leaves whole seeds (issue 15). The tables:
#
#   sb3-toc sweep results/archive/downstream_opening_v1.yaml --max-concurrent 2
#   python results/state/collect_runs.py runs/downstream/opening_v1 results/archive/downstream/opening_v1 --episodes 50
#   python results/archive/downstream/downstream_table.py results/archive/downstream/opening_v1 \
#       --random results/archive/downstream/random_reference_v1.csv --out results/archive/downstream/opening_v1
name: opening_v1
logdir: runs/downstream
grid:
  env: [MiniTouch/Opening-v1]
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
