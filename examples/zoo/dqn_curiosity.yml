# rl-zoo3 hyper-parameters for DQN with curiosity (sb3_toc), run with:
#
#   python -m rl_zoo3.train --algo dqn --env MountainCar-v0 --conf-file examples/zoo/dqn_curiosity.yml -f runs/zoo
#
# Discrete actions: the curiosity modules read them one-hot (ICM's inverse model classifies them). ICM built from
# its name on the 2-d state, mixed with the task reward; CuriosityCallback, given no module, trains the first env's
# and keeps the replay buffer's rewards those of the current module. The sizes below are small, for a quick look.
MountainCar-v0:
  n_timesteps: 100000
  policy: MlpPolicy
  learning_rate: 4.0e-3
  batch_size: 128
  buffer_size: 10000
  learning_starts: 1000
  gamma: 0.98
  target_update_interval: 600
  train_freq: 16
  gradient_steps: 8
  exploration_fraction: 0.2
  exploration_final_eps: 0.07
  policy_kwargs: "dict(net_arch=[256, 256])"
  env_wrapper:
    - sb3_toc.CuriosityWrapper:
        curiosity: icm
        curiosity_kwargs: {features_dim: 32, hidden_dims: [64, 64]}
        reward_mode: mixed
        intrinsic_coef: 0.1
  callback:
    - sb3_toc.CuriosityCallback:
        learning_starts: 1000
        batch_size: 128
