# rl-zoo3 hyper-parameters for PPO with curiosity (sb3_toc), run with (pip install -e ".[zoo,minigrid]"):
#
#   python -m rl_zoo3.train --algo ppo --env MiniGrid-DoorKey-5x5-v0 --gym-packages minigrid \
#       --conf-file examples/zoo/ppo_curiosity.yml -f runs/zoo
#
# MiniGrid's image view alone (ImgObsWrapper: 7 x 7 x 3), RND built from its name: the small convolution fits the
# view, and CuriosityCallback gives RND two value heads by default (a non-episodic intrinsic return beside the task's,
# advantages 2 A_E + A_I with the weights below, as RND's authors train PPO). The sizes below are small, for a look.
MiniGrid-DoorKey-5x5-v0: &doorkey
  n_timesteps: 200000
  policy: MlpPolicy
  n_envs: 8
  n_steps: 128
  batch_size: 256
  n_epochs: 4
  learning_rate: 2.5e-4
  ent_coef: 0.01
  env_wrapper:
    - minigrid.wrappers.ImgObsWrapper
    - sb3_toc.CuriosityWrapper:
        curiosity: rnd
        reward_mode: mixed
        extrinsic_coef: 2.0
        intrinsic_coef: 1.0
  callback:
    - sb3_toc.CuriosityCallback:
        learning_starts: 1024
        batch_size: 256

MiniGrid-DoorKey-8x8-v0:
  <<: *doorkey
  n_timesteps: 1000000
