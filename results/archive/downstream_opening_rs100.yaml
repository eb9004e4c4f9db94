# MiniTouch Opening with the paper's SAC reward scale (100) beside its learning rate (3e-5), SAC and ToC x seeds 0-2
# (issue 15; results/archive/downstream/README.md, "The entropy term outweighed every reward"). Otherwise the configuration
# of results/archive/downstream_opening.yaml: 30k exploration steps on the intrinsic reward only (SAC on the task reward
# throughout), then 30k downstream steps on the sparse task reward; cpu preset; adapt.ent_coef 0.01; two runs at a
# time with one CPU and one PyTorch thread each. With the cpu preset's reward scale 1 and lr 3e-5, the entropy
# coefficient stayed at 0.66-1.0 through the whole exploration and every policy at the largest entropy its action
# box allows: the entropy bonus (about 2.7 nats x the coefficient per step) outweighed the normalised intrinsic
# reward (std 0.5-1) and made ending an episode by success (25) a loss for SAC. The paper pairs lr 3e-5 with reward
# scale 100. Seed-major, so a sweep stopped part-way leaves whole seeds. The tables:
#
#   sb3-toc sweep results/archive/downstream_opening_rs100.yaml --max-concurrent 2
#   python results/state/collect_runs.py runs/downstream/opening_rs100 results/archive/downstream/opening_rs100 --episodes 50
#   python results/archive/downstream/downstream_table.py results/archive/downstream/opening_rs100 \
#       --random results/archive/downstream/random_reference.csv --out results/archive/downstream/opening_rs100
name: opening_rs100
logdir: runs/downstream
grid:
  env: [MiniTouch/Opening-v0]
  seed: [0, 1, 2]
  method: [sac, toc]
explore_steps: 30000
total_steps: 60000
preset: cpu
set:
  callback.refresh_freq: 1000
  sac.learning_rate: 3.0e-5
  sac.reward_scale: 100.0
  adapt.learning_rate: 3.0e-5
  torch.num_threads: 1
checkpoint_freq: 5000
resources: {cpus: 1, gpus: 0}
