# ToC-Pure on MiniTouch Pushing x seeds 0-2 (issue 15): the fourth method of results/archive/downstream_pushing.yaml, split
# off so that the three-method grid's seeds finish first. Same settings and the same
# folder (runs/downstream/pushing), so the tables read all four methods together:
#
#   sb3-toc sweep results/archive/downstream_pushing_toc_pure.yaml --max-concurrent 2
#   python results/archive/downstream/downstream_table.py results/archive/downstream/pushing --random results/archive/downstream/random_reference.csv \
#       --out results/archive/downstream/pushing
name: pushing
logdir: runs/downstream
grid:
  env: [MiniTouch/Pushing-v0]
  seed: [0, 1, 2]
  method: [toc-pure]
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
