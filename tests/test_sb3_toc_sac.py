"""SharedEncoderSAC and its policy: one critic-trained encoder, SB3's SAC losses, save / load."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch as th
from stable_baselines3 import SAC
from stable_baselines3.common.distributions import SquashedDiagGaussianDistribution
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.utils import polyak_update
from stable_baselines3.sac.policies import SACPolicy

from sb3_toc import ImageTouchExtractor, SharedEncoderSAC, SharedEncoderSACPolicy
from sb3_toc.envs import PointEnv, TouchImageEnv
from sb3_toc.networks import fused_adam_kwargs
from sb3_toc.sac.algorithm import _OverlappedVecEnv
from sb3_toc.sac.policies import squashed_gaussian_sample, symlog

POLICY_KWARGS = {"net_arch": [16, 16], "features_extractor_kwargs": {"cnn_output_dim": 8, "cnn_channels": (4, 8)}}


def make_model(**kwargs) -> SharedEncoderSAC:
    env = make_vec_env(TouchImageEnv, n_envs=1, seed=0)
    defaults = {"buffer_size": 200, "batch_size": 16, "learning_starts": 20, "policy_kwargs": POLICY_KWARGS, "seed": 0}
    return SharedEncoderSAC("SharedEncoderPolicy", env, **{**defaults, **kwargs})


def parameter_ids(module_or_optimizer) -> set[int]:
    if isinstance(module_or_optimizer, th.optim.Optimizer):
        return {id(p) for group in module_or_optimizer.param_groups for p in group["params"]}
    return {id(p) for p in module_or_optimizer.parameters()}


def test_one_encoder_shared_by_actor_and_critic_and_trained_by_the_critic() -> None:
    policy = make_model().policy
    assert policy.actor.features_extractor is policy.critic.features_extractor is policy.encoder
    assert policy.critic_target.features_extractor is not policy.encoder
    encoder = parameter_ids(policy.encoder)
    assert encoder <= parameter_ids(policy.critic.optimizer)
    assert not encoder & parameter_ids(policy.actor.optimizer)
    heads = parameter_ids(policy.actor) - encoder
    assert parameter_ids(policy.actor.optimizer) == heads


def test_train_updates_encoder_heads_and_target() -> None:
    model = make_model()
    model.learn(40)
    policy = model.policy
    before = {name: p.detach().clone() for name, p in policy.state_dict().items()}
    model.train(gradient_steps=3, batch_size=16)
    after = policy.state_dict()
    for prefix in ("critic.features_extractor.", "critic.qf0.", "actor.mu.", "critic_target.features_extractor."):
        changed = [not th.equal(before[name], after[name]) for name in after if name.startswith(prefix)]
        assert changed and any(changed), prefix
    # The shared module moved as one: the actor's view of the extractor equals the critic's.
    for name, value in after.items():
        if name.startswith("actor.features_extractor."):
            assert th.equal(value, after[name.replace("actor.", "critic.", 1)])


def losses_of_one_update(
    reference: SAC, other: SAC, keys: tuple[str, ...], batch_size: int
) -> tuple[dict[str, float], dict[str, float]]:
    """
    Give ``other`` the weights, entropy coefficient, replay buffer and logger of ``reference``, then run one update
    of each on the same minibatch (the same seeds).

    :return: the logged ``keys`` of ``reference``'s update and of ``other``'s
    """
    other.policy.load_state_dict(reference.policy.state_dict())
    other.log_ent_coef.data.copy_(reference.log_ent_coef.data)
    other.replay_buffer = reference.replay_buffer
    other.set_logger(reference.logger)
    values = []
    for model in (reference, other):
        np.random.seed(1)
        th.manual_seed(1)
        model.train(gradient_steps=1, batch_size=batch_size)
        values.append({key: model.logger.name_to_value[key] for key in keys})
    return values[0], values[1]


def test_losses_equal_sb3_sac_on_the_same_batch() -> None:
    """Before any update, the critic and entropy losses are those of SB3's SAC with the same weights and batch."""
    ours = make_model(learning_starts=1_000)
    ours.learn(40)
    sb3 = SAC(
        SACPolicy,
        ours.get_env(),
        buffer_size=200,
        learning_starts=1_000,
        policy_kwargs={
            **POLICY_KWARGS,
            "features_extractor_class": ImageTouchExtractor,
            "share_features_extractor": True,
            "activation_fn": th.nn.LeakyReLU,
        },
        seed=0,
    )
    values, sb3_values = losses_of_one_update(ours, sb3, ("train/critic_loss", "train/ent_coef_loss"), batch_size=16)
    for key, value in values.items():
        assert value == pytest.approx(sb3_values[key], rel=1e-5), key


def test_optimizers_use_the_fused_adam_kernel_unless_told_otherwise() -> None:
    policy = make_model().policy
    for optimizer in (policy.actor.optimizer, policy.critic.optimizer):
        assert optimizer.param_groups[0]["fused"] is True
    chosen = make_model(policy_kwargs={**POLICY_KWARGS, "optimizer_kwargs": {"foreach": True}}).policy
    assert chosen.critic.optimizer.param_groups[0]["foreach"] is True
    assert not chosen.critic.optimizer.param_groups[0]["fused"]
    sgd = make_model(policy_kwargs={**POLICY_KWARGS, "optimizer_class": th.optim.SGD}).policy
    assert isinstance(sgd.critic.optimizer, th.optim.SGD) and not sgd.critic.optimizer.param_groups[0]["fused"]


def test_fused_adam_kwargs() -> None:
    assert fused_adam_kwargs(th.optim.Adam) == {"fused": True}
    assert fused_adam_kwargs(th.optim.AdamW, {"eps": 1e-5}) == {"eps": 1e-5, "fused": True}
    assert fused_adam_kwargs(th.optim.Adam, {"fused": False}) == {"fused": False}
    assert fused_adam_kwargs(th.optim.Adam, {"foreach": True}) == {"foreach": True}
    assert fused_adam_kwargs(th.optim.SGD, {"momentum": 0.9}) == {"momentum": 0.9}


def test_fused_adam_step_matches_the_loop_to_float_rounding() -> None:
    steps = {}
    for name, kwargs in (("loop", {"foreach": False}), ("fused", {"fused": True})):
        th.manual_seed(0)
        parameters = [th.randn(16, 8, requires_grad=True), th.randn(8, requires_grad=True)]
        optimizer = th.optim.Adam(parameters, lr=1e-3, **kwargs)
        generator = th.Generator().manual_seed(1)
        for _ in range(20):
            for parameter in parameters:
                parameter.grad = th.randn(parameter.shape, generator=generator)
            optimizer.step()
        steps[name] = parameters
    for loop, fused in zip(steps["loop"], steps["fused"]):
        assert th.allclose(loop, fused, rtol=0, atol=1e-6)
        assert not th.equal(loop, th.zeros_like(loop))


def test_polyak_update_equals_sb3s() -> None:
    model = make_model(tau=0.05)
    online = [p.detach() for p in model.critic.parameters()]
    with th.no_grad():
        for parameter in model.critic.parameters():
            parameter.add_(th.randn_like(parameter))
    expected = [p.detach().clone() for p in model.critic_target.parameters()]
    polyak_update(online, expected, 0.05)
    model._polyak_update()
    for value, wanted in zip(model.critic_target.parameters(), expected):
        assert th.equal(value, wanted)
    assert not th.equal(expected[0], online[0])


class CountingEnv(PointEnv):
    """PointEnv counting its steps, to see that overlapped collection steps each action exactly once."""

    def __init__(self) -> None:
        super().__init__(max_steps=7)
        self.n_steps = 0

    def step(self, action: np.ndarray) -> tuple:
        self.n_steps += 1
        return super().step(action)


def overlap_model(vec_env_cls=None, **kwargs) -> SharedEncoderSAC:
    env = make_vec_env(CountingEnv, n_envs=1, seed=0, vec_env_cls=vec_env_cls)
    defaults = {"buffer_size": 500, "batch_size": 8, "learning_starts": 10, "train_freq": 2, "seed": 0}
    policy_kwargs = {"net_arch": [8, 8], "features_extractor_kwargs": {"cnn_output_dim": 4}}
    return SharedEncoderSAC("SharedEncoderPolicy", env, policy_kwargs=policy_kwargs, **{**defaults, **kwargs})


@pytest.mark.parametrize("vec_env", ["dummy", "subproc"])
def test_overlapped_env_steps_store_every_step_once_and_leave_none_in_flight(vec_env) -> None:
    from stable_baselines3.common.vec_env import SubprocVecEnv

    model = overlap_model(SubprocVecEnv if vec_env == "subproc" else None, overlap_env_steps=True)
    model.learn(40)
    env = model.get_env()
    assert model.num_timesteps == 40 and env.get_attr("n_steps") == [40]
    assert model.replay_buffer.size() == 40 and model._n_updates == 15
    # Consecutive stored transitions chain: each observation is the previous next observation, unless an episode
    # ended between them; so no step was lost, repeated or stored out of order.
    buffer = model.replay_buffer
    for index in range(39):
        if not buffer.dones[index, 0]:
            np.testing.assert_array_equal(buffer.observations[index + 1], buffer.next_observations[index])
    model.learn(20, reset_num_timesteps=False)
    assert model.num_timesteps == 60 and env.get_attr("n_steps") == [60]
    model.learn(10)  # starts afresh: resets the env
    assert model.num_timesteps == 10 and env.get_attr("n_steps") == [70]
    env.close()


def test_overlap_sends_the_next_step_before_the_updates() -> None:
    model = overlap_model(overlap_env_steps=True)
    order = []
    original_train, original_send = model.train, _OverlappedVecEnv.send_ahead
    model.train = lambda *args, **kwargs: (order.append("train"), original_train(*args, **kwargs))[1]

    def send_ahead(self, actions) -> None:
        order.append("send")
        original_send(self, actions)

    _OverlappedVecEnv.send_ahead = send_ahead
    try:
        model.learn(16)
    finally:
        _OverlappedVecEnv.send_ahead = original_send
    # After learning starts (step 10), each of the 3 rounds of updates follows a step sent ahead, but the last
    # round (step 16): learn() ends after it, so nothing is sent.
    assert order == ["send", "train", "send", "train", "train"]
    assert model._prefetched is None and model._overlapped._in_flight is None


def test_overlap_setting_survives_save_and_load(tmp_path) -> None:
    model = overlap_model(overlap_env_steps=True)
    model.learn(20)
    model.save(tmp_path / "model")
    loaded = SharedEncoderSAC.load(tmp_path / "model", env=model.get_env())
    assert loaded.overlap_env_steps is True and loaded._overlapped is None and loaded._prefetched is None
    loaded.learn(6, reset_num_timesteps=False)
    assert loaded.num_timesteps == 26
    with pytest.raises(ValueError, match="overlap_env_steps"):
        overlap_model(overlap_env_steps="yes")


def test_set_training_mode_switches_every_network() -> None:
    policy = make_model().policy
    policy.set_training_mode(True)
    assert all(module.training for module in policy.actor.modules())
    assert all(module.training for module in policy.critic.modules())
    policy.set_training_mode(False)
    assert not any(module.training for module in policy.actor.modules())
    assert not any(module.training for module in policy.critic.modules())
    assert not policy.critic_target.training


def test_reward_scale_multiplies_the_rewards_in_the_target() -> None:
    losses = []
    for scale in (1.0, 100.0):
        model = make_model(reward_scale=scale, learning_starts=1_000)
        model.learn(40)
        np.random.seed(1)
        th.manual_seed(1)
        model.train(gradient_steps=1, batch_size=16)
        losses.append(model.logger.name_to_value["train/critic_loss"])
    # TouchImageEnv's rewards are in [0, 1]: scaled by 100 the targets, and the squared error, grow.
    assert losses[1] > 10 * losses[0]


def test_save_load_round_trip_keeps_the_shared_encoder(tmp_path) -> None:
    model = make_model(reward_scale=3.0)
    model.learn(40)
    model.save(tmp_path / "model")
    loaded = SharedEncoderSAC.load(tmp_path / "model", env=model.get_env())
    assert loaded.reward_scale == 3.0
    assert loaded.policy.actor.features_extractor is loaded.policy.critic.features_extractor
    for name, value in model.policy.state_dict().items():
        assert th.equal(value, loaded.policy.state_dict()[name]), name
    observation = model.get_env().reset()
    np.testing.assert_array_equal(
        model.predict(observation, deterministic=True)[0], loaded.predict(observation, deterministic=True)[0]
    )
    loaded.learn(30, reset_num_timesteps=False)
    assert loaded.num_timesteps == 70


def test_vector_observations() -> None:
    env = make_vec_env(PointEnv, n_envs=2, seed=0)
    model = SharedEncoderSAC("SharedEncoderPolicy", env, buffer_size=100, batch_size=8, learning_starts=10, seed=0)
    assert model.policy.encoder.features_dim == 4
    model.learn(40)
    assert model._n_updates > 0


def test_symlog_features_of_the_touch_vector() -> None:
    env = TouchImageEnv()
    extractor = ImageTouchExtractor(env.observation_space, cnn_output_dim=8, cnn_channels=(4,))
    assert extractor.features_dim == 8 + 11
    observation = {key: th.as_tensor(value[None]) for key, value in env.reset(seed=0)[0].items()}
    observation["touch"] = th.full((1, 11), -200.0)
    features = extractor(observation)
    np.testing.assert_allclose(features[0, 8:].detach().numpy(), np.full(11, -np.log1p(200.0)), rtol=1e-6)
    assert symlog(th.tensor(0.0)) == 0.0


def test_nan_reward_raises() -> None:
    model = make_model()
    model.learn(40)
    model.replay_buffer.rewards[:] = np.nan
    with pytest.raises(FloatingPointError, match="critic loss"):
        model.train(gradient_steps=1, batch_size=16)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"reward_scale": 0.0}, "reward_scale"),
        ({"reward_scale": float("nan")}, "reward_scale"),
        ({"use_sde": True}, "gSDE"),
        ({"policy_kwargs": {"share_features_extractor": False}}, "always shares"),
    ],
)
def test_bad_arguments(kwargs, match) -> None:
    with pytest.raises(ValueError, match=match):
        make_model(**kwargs)


def test_rejects_other_policies() -> None:
    with pytest.raises(ValueError, match="SharedEncoderSACPolicy"):
        SharedEncoderSAC(SACPolicy, make_vec_env(PointEnv, n_envs=1))
    for name in ("MultiInputPolicy", "CnnPolicy", "MlpPolicy"):
        with pytest.raises(ValueError, match=f"one policy, 'SharedEncoderPolicy'.*got '{name}'"):
            SharedEncoderSAC(name, make_vec_env(PointEnv, n_envs=1))


def test_policy_class_is_an_sb3_sac_policy() -> None:
    assert issubclass(SharedEncoderSACPolicy, SACPolicy)


def test_train_logs_the_policy_entropy_that_the_entropy_loss_reads() -> None:
    """``train/entropy`` is the minibatch's mean -log pi, which SB3's loss -log(alpha) * (log pi + target) holds."""
    model = make_model(learning_starts=1_000)
    model.learn(40)
    model.log_ent_coef.data.fill_(math.log(0.5))  # at alpha = 1 the loss is 0 whatever log pi is
    model.train(gradient_steps=1, batch_size=16)
    logged = model.logger.name_to_value
    from_loss = logged["train/ent_coef_loss"] / math.log(0.5) + model.target_entropy
    assert logged["train/entropy"] == pytest.approx(from_loss, rel=1e-5, abs=1e-5)
    action_dim = model.action_space.shape[0]
    # An untrained policy (unit std before the tanh) is near uniform random actions: entropy just under dim * log 2.
    assert 0.5 * action_dim * math.log(2) < logged["train/entropy"] < action_dim * math.log(2) + 0.3


def test_squashed_gaussian_sample_is_sb3s_distribution_bit_for_bit() -> None:
    """The same actions, log-probabilities and gradients as SquashedDiagGaussianDistribution on the same draw."""
    layer = th.nn.Linear(5, 6)
    inputs = th.randn(32, 5, generator=th.Generator().manual_seed(0))

    def sample(function) -> tuple[th.Tensor, ...]:
        out = layer(inputs)
        th.manual_seed(7)
        actions, log_prob = function(out[:, :3], out[:, 3:].clamp(-20, 2))
        gradients = th.autograd.grad(log_prob.sum() + actions.square().sum(), list(layer.parameters()))
        return actions, log_prob, *gradients

    sb3 = sample(SquashedDiagGaussianDistribution(3).log_prob_from_params)
    ours = sample(squashed_gaussian_sample)
    assert all(th.equal(a, b) for a, b in zip(sb3, ours))


@pytest.mark.parametrize("deterministic", [True, False])
def test_predict_is_sb3s_actor_bit_for_bit(deterministic: bool) -> None:
    model = make_model()
    observation, _ = model.policy.obs_to_tensor(model.get_env().reset())
    th.manual_seed(3)
    ours = model.policy._predict(observation, deterministic=deterministic)
    th.manual_seed(3)
    assert th.equal(ours, model.policy.actor(observation, deterministic=deterministic))


def test_updates_equal_sb3s_sac_train_bit_for_bit_on_vector_observations() -> None:
    """
    With a parameter-free extractor, SB3's SAC.train and SharedEncoderSAC.train are the same algorithm: after three
    updates on the same batches every weight, the entropy coefficient and the logged losses are the same bits
    (the actor's backward pass stopping at the actor, the entropy loss back-propagated with it, the lean Adam
    steps and the one pass of the next observations for both critics change nothing).
    """
    env = make_vec_env(PointEnv, n_envs=1, seed=0)
    kwargs = {"buffer_size": 300, "learning_starts": 1_000, "policy_kwargs": {"net_arch": [16, 16]}, "seed": 0}
    ours = SharedEncoderSAC("SharedEncoderPolicy", env, **kwargs)
    assert ours.policy.extractors_are_functions()
    ours.learn(200)
    sb3 = SAC(SharedEncoderSACPolicy, env, **kwargs)
    sb3.policy.load_state_dict(ours.policy.state_dict())
    sb3.log_ent_coef.data.copy_(ours.log_ent_coef.data)
    sb3.replay_buffer = ours.replay_buffer
    sb3.set_logger(ours.logger)
    keys = ("train/critic_loss", "train/actor_loss", "train/ent_coef_loss", "train/ent_coef")
    logged = []
    for model in (sb3, ours):
        np.random.seed(1)
        th.manual_seed(1)
        model.train(gradient_steps=3, batch_size=32)
        logged.append({key: model.logger.name_to_value[key] for key in keys})
    assert logged[0] == logged[1]
    for (name, theirs), mine in zip(sb3.policy.state_dict().items(), ours.policy.state_dict().values()):
        assert th.equal(theirs, mine), name
    assert th.equal(sb3.log_ent_coef, ours.log_ent_coef) and not th.equal(ours.log_ent_coef, th.zeros(1))


def test_only_image_free_extractors_share_the_next_features() -> None:
    assert not make_model().policy.extractors_are_functions()  # images: the target has its own encoder
    env = make_vec_env(PointEnv, n_envs=1, seed=0)
    assert SharedEncoderSAC("SharedEncoderPolicy", env, buffer_size=100).policy.extractors_are_functions()
