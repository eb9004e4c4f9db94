# rl-zoo3 hyper-parameters for SAC with curiosity (sb3_toc), run with:
#
#   python -m rl_zoo3.train --algo sac --env Pendulum-v1 --conf-file examples/zoo/sac_curiosity.yml -f runs/zoo
#   python -m rl_zoo3.train --algo sac --env MiniTouch/Playing-v3 --gym-packages minitouch_envs \
#       --conf-file examples/zoo/sac_curiosity.yml -f runs/zoo
#
# CuriosityWrapper builds the curiosity module from its name (curiosity: rnd) on each env's spaces, and
# CuriosityCallback, given no module, trains the first env's. The sizes below are small, for a quick look.

# RND on Pendulum, mixed with the task reward (intrinsic_coef weighs the normalised intrinsic reward).
Pendulum-v1:
  n_timesteps: 5000
  policy: MlpPolicy
  learning_starts: 500
  env_wrapper:
    - sb3_toc.CuriosityWrapper:
        curiosity: rnd
        curiosity_kwargs: {features_dim: 64, hidden_dims: [64, 64]}
        reward_mode: mixed
        intrinsic_coef: 0.1
  callback:
    - sb3_toc.CuriosityCallback:
        learning_starts: 500
        batch_size: 64

# ToC on MiniTouch Playing: exploration on the intrinsic reward alone, light encoders (as the cpu preset); the same
# for the older Playing-v1 (the alias below).
MiniTouch/Playing-v3: &playing
  n_timesteps: 5000
  policy: MultiInputPolicy
  buffer_size: 20000
  batch_size: 64
  learning_starts: 1000
  train_freq: 2
  env_wrapper:
    - sb3_toc.CuriosityWrapper:
        curiosity: toc
        curiosity_kwargs: {features_dim: 128, cnn_channels: [16, 32]}
  callback:
    - sb3_toc.CuriosityCallback:
        learning_starts: 1000
        batch_size: 64
        train_freq: 4

MiniTouch/Playing-v1: *playing
