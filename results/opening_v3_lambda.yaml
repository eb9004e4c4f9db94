# Issue 44, grid 3, after grids 1 and 2: ToC's lambda (the forward model's share of the intrinsic reward, the
# paper's ablation) on grid 1's protocol: lambda 0 and 1 with seeds 0-2, beside grid 1's ToC (lambda 0.5, the
# method's default) of the same seeds; plan: results/opening_v3_lambda/README.md.
#
#   sb3-toc sweep results/opening_v3_lambda.yaml --max-concurrent 2 --done results/opening_v3_lambda
#   python results/state/collect_state_grid.py runs/issue44/opening_v3_lambda results/opening_v3_lambda --episodes 10
name: opening_v3_lambda
logdir: runs/issue44
grid:
  env: [MiniTouch/OpeningState-v3]
  seed: [0, 1, 2]
  method: [toc]
  forward_weight: [0.0, 1.0]
explore_steps: 60000
total_steps: 84000
preset: state
checkpoint_freq: 20000
resources: {cpus: 1, gpus: 0}
