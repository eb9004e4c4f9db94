"""
Curiosity modules: losses fall, ToC's reward tracks cross-modal surprise, reward and touch
normalisation, errors, state_dict restore.
"""

from __future__ import annotations

import copy
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from curiosity_cases import COMBOS, TINY, TOUCH_METHODS, TRAINED_COMBOS
from gymnasium import spaces
from stable_baselines3 import SAC
from stable_baselines3.common.env_util import make_vec_env

from sb3_toc import METHODS, CuriosityCallback, CuriosityWrapper, make_curiosity
from sb3_toc.curiosity import CuriosityModule, ToC, ToCFuture, ToCPure
from sb3_toc.curiosity.features import LatentFeatures
from sb3_toc.curiosity.normalizer import RunningMeanStd, apply_if_finite
from sb3_toc.curiosity.toc import TOUCH_CLIP, TOUCH_NORM_MIN_COUNT
from sb3_toc.envs import PointEnv, TouchImageEnv, touch_force
from sb3_toc.networks import (
    LIGHT_CNN_CHANNELS,
    PAPER_CNN_CHANNELS,
    ConvEncoder,
    MlpEncoder,
    SmallConvEncoder,
    make_encoder,
)

VISION_ONLY_COMBOS = [combo for combo in TRAINED_COMBOS if not METHODS[combo[0]].requires_touch]


def collect_transitions(env: gym.Env, n_transitions: int, seed: int = 0) -> tuple[Any, th.Tensor, Any]:
    """Random-action transitions as batched tensors, with the true next observation where an episode ended."""
    env.action_space.seed(seed)
    observation, _ = env.reset(seed=seed)
    rows: list[tuple[Any, np.ndarray, Any]] = []
    for _ in range(n_transitions):
        action = env.action_space.sample()
        next_observation, _, terminated, truncated, _ = env.step(action)
        rows.append((observation, action, next_observation))
        observation = env.reset()[0] if terminated or truncated else next_observation

    def stack(items: list[Any]) -> Any:
        if isinstance(items[0], dict):
            return {key: th.as_tensor(np.stack([item[key] for item in items])) for key in items[0]}
        return th.as_tensor(np.stack(items))

    observations, actions, next_observations = zip(*rows)
    return stack(list(observations)), th.as_tensor(np.stack(actions)), stack(list(next_observations))


@pytest.fixture(scope="module")
def touch_data() -> tuple[Any, th.Tensor, Any]:
    return collect_transitions(TouchImageEnv(), 256)


@pytest.fixture(scope="module")
def point_data() -> tuple[Any, th.Tensor, Any]:
    return collect_transitions(PointEnv(), 256)


def build(method: str, env: gym.Env, features: str | None = None, seed: int = 0, **kwargs: Any) -> CuriosityModule:
    th.manual_seed(seed)
    return make_curiosity(method, env.observation_space, env.action_space, features=features, **TINY, **kwargs)


def train(module: CuriosityModule, data: tuple[Any, th.Tensor, Any], steps: int, lr: float = 1e-3) -> list[float]:
    parameters = [p for p in module.parameters() if p.requires_grad]
    if not parameters:  # RE3: nothing to train, the statistics only
        return [module.compute_loss(*data)["loss"].item() for _ in range(steps)]
    optimizer = th.optim.Adam(parameters, lr=lr)
    history = []
    for _ in range(steps):
        losses = module.compute_loss(*data)
        optimizer.zero_grad()
        losses["loss"].backward()
        optimizer.step()
        history.append(losses["loss"].item())
    return history


#: Standardised random features have no part common to all images for a forward model to fit first: it has to learn
#: the square's motion itself, which takes the tiny networks about twice as many steps.
SLOW_FORWARD_COMBOS = {("toc", "random"), ("icm", "random"), ("disagreement", "random")}


@pytest.mark.parametrize(("method", "features"), TRAINED_COMBOS)
def test_loss_falls_on_images(method: str, features: str | None, touch_data: tuple) -> None:
    module = build(method, TouchImageEnv(), features)
    history = train(module, touch_data, steps=300 if (method, features) in SLOW_FORWARD_COMBOS else 150)
    assert np.mean(history[-5:]) < 0.6 * history[0]


@pytest.mark.parametrize(("method", "features"), VISION_ONLY_COMBOS)
def test_loss_falls_on_vectors(method: str, features: str | None, point_data: tuple) -> None:
    module = build(method, PointEnv(), features)
    assert any(isinstance(layer, MlpEncoder) for layer in module.modules())
    assert not any(isinstance(layer, ConvEncoder) for layer in module.modules())
    history = train(module, point_data, steps=150)
    assert np.mean(history[-5:]) < 0.6 * history[0]


@pytest.mark.parametrize("method", ["toc", "toc-pure"])
def test_toc_reward_is_larger_when_touch_contradicts_image(method: str, touch_data: tuple) -> None:
    module = build(method, TouchImageEnv())
    train(module, touch_data, steps=200)
    familiar = collect_transitions(TouchImageEnv(), 128, seed=1)
    observations, actions, next_observations = familiar
    # Same images, touch of a square elsewhere: force/torque no longer matches what the image shows.
    contradicting_next = dict(next_observations)
    contradicting_next["touch"] = next_observations["touch"].clone()
    contradicting_next["touch"][:, 5:] = th.as_tensor(
        np.stack([touch_force(1.0 - touch[:2].numpy()) for touch in next_observations["touch"]])
    )
    familiar_reward = module.intrinsic_reward(observations, actions, next_observations)
    surprising_reward = module.intrinsic_reward(observations, actions, contradicting_next)
    assert surprising_reward.mean() > 3 * familiar_reward.mean()
    assert (surprising_reward > familiar_reward).float().mean() > 0.8


def test_toc_reward_is_the_weighted_sum_of_its_terms(touch_data: tuple) -> None:
    module = build("toc", TouchImageEnv(), forward_weight=0.3, normalize_reward=False)
    losses = module.compute_loss(*touch_data)
    # The losses are the batch means of the per-transition terms the reward mixes.
    expected = 0.7 * losses["touch_loss"] + 0.3 * losses["forward_loss"]
    th.testing.assert_close(module.intrinsic_reward(*touch_data).mean(), expected.detach())
    pure = build("toc-pure", TouchImageEnv(), normalize_reward=False)
    touch_loss = pure.compute_loss(*touch_data)["touch_loss"]
    th.testing.assert_close(pure.intrinsic_reward(*touch_data).mean(), touch_loss.detach())


def test_touch_target_selects_the_decoded_entries(touch_data: tuple) -> None:
    env = TouchImageEnv()
    default = build("toc", env)
    assert isinstance(default, ToC)
    assert default.touch_indices.tolist() == [5, 6, 7, 8, 9, 10]
    custom = build("toc", env, touch_target=[0, 1])
    assert custom.predict_touch(touch_data[0]).shape == (256, 2)
    with pytest.raises(ValueError, match="touch_target"):
        build("toc", env, touch_target=[11])


def test_a_touch_vector_shorter_than_the_default_target_is_refused() -> None:
    space = spaces.Dict(
        {"image": spaces.Box(0, 255, (1, 16, 16), np.uint8), "touch": spaces.Box(-1.0, 1.0, (3,), np.float32)}
    )
    actions = spaces.Box(-1.0, 1.0, (2,), np.float32)
    small = {"features_dim": 8, "hidden_dims": (8,), "cnn_channels": (4,)}
    # Python would clip slice(-6, None) to all 3 entries: the decoder would predict what the user never chose.
    with pytest.raises(ValueError, match=r"touch_target slice\(-6, None, None\) reaches past the 3 entries"):
        make_curiosity("toc", space, actions, **small)
    with pytest.raises(ValueError, match=r"reaches past the 3 entries"):
        make_curiosity("toc-pure", space, actions, touch_target=slice(0, 4), **small)
    chosen = make_curiosity("toc", space, actions, touch_target=slice(None), **small)
    assert chosen.touch_indices.tolist() == [0, 1, 2]


def test_reward_normalisation_and_scale(touch_data: tuple) -> None:
    env = TouchImageEnv()
    raw = build("icm", env, normalize_reward=False).intrinsic_reward(*touch_data)
    scaled_module = build("icm", env, normalize_reward=False, intrinsic_scale=3.0)
    th.testing.assert_close(scaled_module.intrinsic_reward(*touch_data), 3.0 * raw)
    # The name before 0.2.0 still builds the same module, with a warning; both names at once are refused.
    with pytest.warns(DeprecationWarning, match="reward_scale=...\\) is now intrinsic_scale"):
        old_name = build("icm", env, normalize_reward=False, reward_scale=3.0)
    th.testing.assert_close(old_name.intrinsic_reward(*touch_data), 3.0 * raw)
    with pytest.warns(DeprecationWarning, match="reward_scale is now intrinsic_scale"):
        assert old_name.reward_scale == 3.0
    with pytest.raises(ValueError, match="give intrinsic_scale only"):
        build("icm", env, reward_scale=3.0, intrinsic_scale=3.0)
    normalised = build("icm", env)
    first = normalised.intrinsic_reward(*touch_data, update_stats=True)
    th.testing.assert_close(first, raw / raw.double().std(unbiased=False).float(), rtol=1e-4, atol=1e-6)
    assert normalised.reward_rms.count.item() == 256
    # Without update_stats the statistics stay put.
    normalised.intrinsic_reward(*touch_data)
    assert normalised.reward_rms.count.item() == 256


def test_running_mean_std_matches_numpy() -> None:
    rng = np.random.default_rng(0)
    data = rng.normal(3.0, 2.0, size=(300, 4))
    rms = RunningMeanStd((4,))
    for chunk in np.array_split(data, 7):
        rms.update(th.as_tensor(chunk))
    np.testing.assert_allclose(rms.mean.numpy(), data.mean(axis=0), rtol=1e-10)
    np.testing.assert_allclose(rms.var.numpy(), data.var(axis=0), rtol=1e-10)
    assert rms.count.item() == 300


def welford_reference(mean: float, var: float, count: float, batch: th.Tensor) -> tuple[float, float, float]:
    """The parallel Welford update of a scalar statistic, on float64 tensors as RunningMeanStd computed it before."""
    batch_mean, batch_var, batch_count = RunningMeanStd.moments(batch)
    np.testing.assert_allclose(batch_var.item(), batch.to(th.float64).var(unbiased=False).item(), rtol=1e-12)
    if count == 0:
        return batch_mean.item(), batch_var.item(), float(batch_count)
    mean_t, var_t, count_t = (th.tensor(value, dtype=th.float64) for value in (mean, var, count))
    total = count_t + batch_count
    delta = batch_mean - mean_t
    m2 = var_t * count_t + batch_var * batch_count + delta.square() * count_t * batch_count / total
    return (mean_t + delta * batch_count / total).item(), (m2 / total).item(), total.item()


def test_scalar_running_statistics_are_the_float64_welford_update_bit_for_bit() -> None:
    """The rewards' statistics are updated on Python floats: the same float64 operations as on 0-d tensors."""
    rng = np.random.default_rng(1)
    rms, expected = RunningMeanStd(()), (0.0, 1.0, 0.0)
    for size in (1, 5, 1, 64, 3, 1):
        batch = th.as_tensor(rng.normal(2.0, 3.0, size=size).astype(np.float32))
        rms.update(batch)
        expected = welford_reference(*expected, batch)
        assert (rms.mean.item(), rms.var.item(), rms.count.item()) == expected


def test_cached_float_statistics_follow_every_change_of_the_buffers() -> None:
    rms = RunningMeanStd((3,), min_count=2)
    assert th.equal(rms.std_as(), th.ones(3)) and th.equal(rms.mean_as(), th.zeros(3))
    rms.update(th.tensor([[1.0, 2.0, 3.0], [3.0, 2.0, 1.0]]))
    assert rms.mean_as() is rms.mean_as()  # kept between changes
    assert th.equal(rms.mean_as(), rms.mean.float()) and th.equal(rms.std_as(), rms.std.float())
    assert rms.std_as(th.float64).dtype == th.float64 and th.equal(rms.rms_as(), rms.rms.float())
    other = RunningMeanStd((3,), min_count=2)
    other.update(th.tensor([[10.0, 0.0, 0.0], [12.0, 0.0, 4.0]]))
    rms.load_state_dict(other.state_dict())  # in-place copies into the buffers
    assert th.equal(rms.mean_as(), other.mean.float()) and th.equal(rms.std_as(), other.std.float())
    rms.mean.fill_(7.0)  # any in-place write
    assert th.equal(rms.mean_as(), th.full((3,), 7.0))
    rms.to(th.device("cpu"), dtype=th.float64)  # a move makes new buffers
    assert th.equal(rms.std_as(), rms.std.float())


def test_statistics_take_a_batch_only_when_every_batch_is_finite() -> None:
    first, second = RunningMeanStd((2,)), RunningMeanStd(())
    assert apply_if_finite([(first, th.ones(4, 2)), (second, th.arange(4.0))])
    assert first.count.item() == 4 and second.count.item() == 4
    for bad in (float("nan"), float("inf")):
        assert not apply_if_finite([(first, th.ones(4, 2)), (second, th.tensor([0.0, bad, 1.0, 2.0]))])
        assert first.count.item() == 4 and second.count.item() == 4  # neither changed
    assert apply_if_finite([(first, th.ones(0, 2)), (second, th.tensor([5.0]))])  # an empty batch changes nothing
    assert first.count.item() == 4 and second.count.item() == 5


def test_rnd_normalises_observations(touch_data: tuple) -> None:
    module = build("rnd", TouchImageEnv())
    module.intrinsic_reward(*touch_data, update_stats=True)
    pixels = touch_data[2]["image"].double() / 255.0
    np.testing.assert_allclose(module.obs_rms.mean.numpy(), pixels.mean(dim=0).numpy(), atol=1e-9)


@pytest.mark.parametrize(("method", "features"), COMBOS)
def test_state_dict_restores_identical_rewards(method: str, features: str | None, touch_data: tuple) -> None:
    env = TouchImageEnv()
    trained = build(method, env, features, seed=0)
    train(trained, touch_data, steps=3)
    trained.intrinsic_reward(*touch_data, update_stats=True)  # the statistics (RE3's memory, E3B's ellipses) too
    expected = trained.intrinsic_reward(*touch_data)
    fresh = build(method, env, features, seed=1)
    other = copy.deepcopy(fresh)
    other.intrinsic_reward(*touch_data, update_stats=True)
    assert not th.allclose(other.intrinsic_reward(*touch_data), expected)
    fresh.load_state_dict(trained.state_dict())
    th.testing.assert_close(fresh.intrinsic_reward(*touch_data), expected)
    # Weights and every running statistic (reward, observation, touch, features) are restored.
    th.testing.assert_close(fresh.state_dict(), trained.state_dict())
    feature_counts = [value.item() for key, value in trained.state_dict().items() if key.endswith("feature_rms.count")]
    assert feature_counts == ([] if method in ("rnd", "re3") else [3 * 256])


def test_load_rejects_another_method() -> None:
    env = TouchImageEnv()
    with pytest.raises(ValueError, match="'icm' module, this module is 'toc'"):
        build("toc", env).load_checkpoint_state("icm", build("icm", env).state_dict())


@pytest.mark.parametrize("method", list(METHODS))
def test_nan_observation_raises(method: str, touch_data: tuple, point_data: tuple) -> None:
    """Touch methods get a NaN touch reading, the vision-only ones a NaN state vector."""
    if METHODS[method].requires_touch:
        module = build(method, TouchImageEnv())
        observations, actions, next_observations = touch_data
        poisoned = [{"image": obs["image"], "touch": obs["touch"].clone()} for obs in (observations, next_observations)]
        for obs in poisoned:
            obs["touch"][0, 5] = float("nan")
    else:
        module = build(method, PointEnv())
        observations, actions, next_observations = point_data
        poisoned = [observations.clone(), next_observations.clone()]
        for obs in poisoned:
            obs[0, 0] = float("nan")
    with pytest.raises(FloatingPointError, match="NaN or inf"):  # E3B's bonus: of new transitions
        module.intrinsic_reward(poisoned[0], actions, poisoned[1], update_stats=not METHODS[method].refreshable)
    with pytest.raises(FloatingPointError, match="non-finite curiosity loss"):
        module.compute_loss(poisoned[0], actions, poisoned[1])


def test_unknown_method_lists_the_accepted_ones() -> None:
    env = TouchImageEnv()
    with pytest.raises(ValueError, match=r"unknown curiosity method 'tok'.*'toc', 'toc-pure'.*'disagreement'"):
        make_curiosity("tok", env.observation_space, env.action_space)


def test_unknown_features_lists_the_accepted_ones() -> None:
    env = TouchImageEnv()
    with pytest.raises(ValueError, match=r"icm accepts features \('idf', 'random'\), got 'learned'"):
        make_curiosity("icm", env.observation_space, env.action_space, features="learned")
    with pytest.raises(ValueError, match="rnd takes no features"):
        make_curiosity("rnd", env.observation_space, env.action_space, features="random")


def test_missing_vision_key_lists_the_observation_keys() -> None:
    env = TouchImageEnv()
    with pytest.raises(ValueError, match=r"vision_key 'rgb' is not in the observation, whose keys are \['image', 't"):
        make_curiosity("icm", env.observation_space, env.action_space, vision_key="rgb")


@pytest.mark.parametrize("method", TOUCH_METHODS)
def test_touch_methods_need_a_touch_signal(method: str) -> None:
    box = PointEnv()
    vision_only = r"method \(disagreement, e3b, icm, re3, rnd\)"
    with pytest.raises(ValueError, match=r"needs a touch signal.*keys are \[\].*" + vision_only):
        make_curiosity(method, box.observation_space, box.action_space)
    image_only = spaces.Dict({"image": TouchImageEnv().observation_space["image"]})
    with pytest.raises(ValueError, match=r"touch_key 'touch'.*keys are \['image'\]"):
        make_curiosity(method, image_only, box.action_space)


def test_action_spaces_other_than_box_and_discrete_are_rejected() -> None:
    with pytest.raises(ValueError, match=r"accepts Box .*, Discrete and MultiDiscrete .* got MultiBinary"):
        make_curiosity("icm", PointEnv().observation_space, spaces.MultiBinary(3))


class DiscreteMoves(gym.ActionWrapper):
    """TouchImageEnv with 5 discrete actions: stay, or one of four unit moves of its square (x, y)."""

    MOVES = np.array([[0, 0, 0, 0], [1, 0, 0, 0], [-1, 0, 0, 0], [0, 1, 0, 0], [0, -1, 0, 0]], dtype=np.float32)

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        self.action_space = spaces.Discrete(len(self.MOVES))

    def action(self, action: int) -> np.ndarray:
        return self.MOVES[int(action)]


def test_discrete_actions_are_one_hot_and_the_inverse_model_classifies() -> None:
    env = DiscreteMoves(TouchImageEnv())
    multi = spaces.MultiDiscrete([3, 2])
    th.manual_seed(0)
    icm = make_curiosity("icm", env.observation_space, env.action_space, features="idf", **TINY)
    assert icm.action_dim == 5 and icm.action_groups == (5,)
    np.testing.assert_array_equal(icm.encode_actions(th.tensor([[3], [0]])).numpy(), np.eye(5)[[3, 0]])
    np.testing.assert_array_equal(icm.encode_actions(th.tensor([3, 0])).numpy(), np.eye(5)[[3, 0]])  # (B,) too
    pair = make_curiosity("rnd", env.observation_space["image"], multi, **TINY)
    np.testing.assert_array_equal(pair.encode_actions(th.tensor([[2, 1]])).numpy(), [[0, 0, 1, 0, 1]])
    # The inverse model's loss is the cross-entropy of its logits against the action taken.
    z, next_z = th.randn(4, icm.features.features_dim), th.randn(4, icm.features.features_dim)
    actions = th.tensor([0, 4, 2, 2])
    logits = icm.features.inverse_model(th.cat([z, next_z], dim=-1))
    th.testing.assert_close(
        icm.features.inverse_loss(z, next_z, icm.encode_actions(actions)),
        th.nn.functional.cross_entropy(logits, actions),
    )


@pytest.mark.parametrize("method", list(METHODS))
def test_every_method_trains_with_dqn_on_discrete_actions(method: str) -> None:
    from stable_baselines3 import DQN

    th.manual_seed(0)
    probe = DiscreteMoves(TouchImageEnv())
    curiosity = make_curiosity(method, probe.observation_space, probe.action_space, **TINY)
    env = make_vec_env(lambda: DiscreteMoves(TouchImageEnv()), wrapper_class=CuriosityWrapper,
                       wrapper_kwargs={"curiosity": curiosity})  # fmt: skip
    model = DQN("MultiInputPolicy", env, buffer_size=200, learning_starts=30, policy_kwargs={"net_arch": [8]}, seed=0)
    callback = CuriosityCallback(curiosity, learning_starts=30, batch_size=16)
    before = [parameter.detach().clone() for parameter in curiosity.parameters() if parameter.requires_grad]
    model.learn(60, callback=callback)
    trains = METHODS[method].trains  # RE3 has nothing to train
    assert callback.n_updates == (30 if trains else 0)  # from the 31st step on: 30 transitions stored
    after = [parameter for parameter in curiosity.parameters() if parameter.requires_grad]
    assert any(not th.equal(old, new) for old, new in zip(before, after)) is trains
    rewards = model.replay_buffer.rewards[:60, 0]
    assert np.isfinite(rewards).all() and rewards.std() > 0  # the intrinsic rewards were stored
    if not METHODS[method].refreshable:
        return  # E3B's bonus is of new transitions only
    batch = model.replay_buffer.sample(8)
    stored = curiosity.intrinsic_reward(batch.observations, batch.actions, batch.next_observations)
    assert stored.shape == (8,) and th.isfinite(stored).all()


def test_qrdqn_from_sb3_contrib_trains_with_rnd_and_icm() -> None:
    """QR-DQN (sb3-contrib) keeps SB3's ReplayBuffer: the callback labels and trains as for DQN."""
    sb3_contrib = pytest.importorskip("sb3_contrib")

    for method in ("rnd", "icm"):
        th.manual_seed(0)
        probe = DiscreteMoves(TouchImageEnv())
        curiosity = make_curiosity(method, probe.observation_space, probe.action_space, **TINY)
        env = make_vec_env(lambda: DiscreteMoves(TouchImageEnv()), wrapper_class=CuriosityWrapper,
                           wrapper_kwargs={"curiosity": curiosity})  # fmt: skip
        model = sb3_contrib.QRDQN(
            "MultiInputPolicy", env, buffer_size=200, learning_starts=30, seed=0,
            policy_kwargs={"net_arch": [8], "n_quantiles": 5},
        )  # fmt: skip
        callback = CuriosityCallback(curiosity, learning_starts=30, batch_size=16)
        model.learn(60, callback=callback)
        assert callback.n_updates == 30, method
        rewards = model.replay_buffer.rewards[:60, 0]
        ledger = callback.rewards
        assert np.isfinite(rewards).all() and rewards.std() > 0, method
        np.testing.assert_allclose(rewards, ledger.intrinsic[:60, 0], rtol=1e-6)  # intrinsic mode: what is stored
        assert (ledger.extrinsic[:60, 0] != rewards).any(), method  # ... is not the env's reward


def test_encoders_fit_the_space() -> None:
    image = spaces.Box(0, 255, (1, 84, 84), np.uint8)
    encoder = make_encoder(image)
    assert isinstance(encoder, ConvEncoder)
    assert [layer.out_channels for layer in encoder.cnn if isinstance(layer, th.nn.Conv2d)] == [32, 64, 128, 256]
    batch = th.full((2, 1, 84, 84), 255, dtype=th.uint8)
    # uint8 images are scaled by 1/255 inside.
    th.testing.assert_close(encoder(batch), encoder.linear(encoder.cnn(th.ones(2, 1, 84, 84))))
    assert encoder(batch).shape == (2, 256)
    assert isinstance(make_encoder(spaces.Box(-1, 1, (4,))), MlpEncoder)
    # Too small for the paper's four convolutions: the small encoder (tests/test_sb3_toc_encoders.py); the paper's
    # encoder built by hand says why it does not fit, naming the convolutions given.
    assert isinstance(make_encoder(spaces.Box(0, 255, (1, 36, 36), np.uint8)), SmallConvEncoder)
    with pytest.raises(ValueError, match="at least 44 x 44"):
        ConvEncoder(spaces.Box(0, 255, (1, 36, 36), np.uint8))
    with pytest.raises(ValueError, match=r"kernels \(8, 4\) and strides \(4, 2\) \(2 convolutions\)"):
        ConvEncoder(spaces.Box(0, 255, (1, 12, 12), np.uint8), channels=(4, 8))
    assert isinstance(make_encoder(spaces.Box(0, 255, (1, 12, 12), np.uint8), cnn_channels=(4, 8)), SmallConvEncoder)
    # Widths a caller chose are kept where they fit, small images included.
    assert isinstance(make_encoder(spaces.Box(0, 255, (1, 36, 36), np.uint8), cnn_channels=(4, 8)), ConvEncoder)


def test_a_channel_last_image_for_an_encoder_is_diagnosed_as_such() -> None:
    with pytest.raises(ValueError, match=r"channel-last \(H, W, C\).*\(C, H, W\) = \(3, 96, 96\)"):
        make_encoder(spaces.Box(0, 255, (96, 96, 3), np.uint8), cnn_channels=(4, 8))


def channel_last(env: gym.Env) -> gym.Env:
    """``env`` with its image key given channel-last, (H, W, C), as Gymnasium's image envs give images."""
    image = env.observation_space["image"]
    space = spaces.Dict({**env.observation_space.spaces, "image": spaces.Box(0, 255, (*image.shape[1:], 1), np.uint8)})
    return gym.wrappers.TransformObservation(env, lambda obs: {**obs, "image": obs["image"].transpose(1, 2, 0)}, space)


@pytest.mark.parametrize("method", list(METHODS))
def test_channel_last_images_are_read_as_sb3_transposes_them(method: str) -> None:
    first, last = TouchImageEnv(), channel_last(TouchImageEnv())
    kwargs = {"features_dim": 16, "hidden_dims": (16,), "cnn_channels": (4, 8)}
    th.manual_seed(0)
    reference = make_curiosity(method, first.observation_space, first.action_space, **kwargs)
    th.manual_seed(0)
    module = make_curiosity(method, last.observation_space, last.action_space, **kwargs)
    assert module.observation_space == last.observation_space  # what CuriosityWrapper checks the env against
    assert module.model_observation_space == first.observation_space  # what the SB3 model sees (transposed)
    for (name, value), other in zip(reference.state_dict().items(), module.state_dict().values()):
        if isinstance(value, th.Tensor):  # E3B's extra state (the envs' ellipses) is None before any transition
            assert th.equal(value, other), name  # the same networks: built on the channel-first image
    # SAC with the channel-last env: SB3 transposes it, the callback accepts the module, and the module rewards
    # the model's (channel-first) observations exactly as the channel-first module does.
    env = make_vec_env(lambda: channel_last(TouchImageEnv()), wrapper_class=CuriosityWrapper,
                       wrapper_kwargs={"curiosity": module})  # fmt: skip
    model = SAC("MultiInputPolicy", env, buffer_size=200, learning_starts=30, policy_kwargs={"net_arch": [8]}, seed=0)
    assert model.observation_space == first.observation_space
    callback = CuriosityCallback(module, learning_starts=30, batch_size=16)
    model.learn(40, callback=callback)
    assert (callback.n_updates > 0) is METHODS[method].trains
    reference.load_state_dict(module.state_dict())
    if not METHODS[method].refreshable:
        return  # E3B's bonus is of new transitions only
    batch = model.replay_buffer.sample(8)
    args = (batch.observations, batch.actions, batch.next_observations)
    th.testing.assert_close(module.intrinsic_reward(*args), reference.intrinsic_reward(*args))


# Feature standardisation (every method with latent features).


@pytest.mark.parametrize("method", ["toc", "toc-pure", "icm", "disagreement"])
def test_random_features_are_standardised_by_the_training_batches(method: str, touch_data: tuple) -> None:
    module = build(method, TouchImageEnv(), "random")
    features = module.features
    assert isinstance(features, LatentFeatures)
    images = touch_data[2]["image"]
    assert len(th.unique(images.flatten(1), dim=0)) > 200
    raw = features.encoder(images)
    # The frozen random encoder barely tells the images apart; before any training batch z is its output as it is.
    assert raw.std(dim=0).max() < 0.05 * raw.abs().mean()
    th.testing.assert_close(features(images), raw)
    # Rewards and evaluated losses leave the statistics as they are.
    module.intrinsic_reward(*touch_data, update_stats=True)
    module.compute_loss(*touch_data, update_stats=False)
    assert features.feature_rms.count.item() == 0
    module.compute_loss(*touch_data)
    assert features.feature_rms.count.item() == 256
    z = features(images)
    assert ((z.std(dim=0, unbiased=False) - 1).abs() < 1e-2).all()
    assert (z.mean(dim=0).abs() < 1e-3).all()
    # A batch with a non-finite image folds nothing in.
    poisoned = {**touch_data[2], "image": touch_data[2]["image"].float()}
    poisoned["image"][0, 0, 0, 0] = float("nan")
    with pytest.raises(FloatingPointError, match="non-finite curiosity loss"):
        module.compute_loss(touch_data[0], touch_data[1], poisoned)
    assert features.feature_rms.count.item() == 256


@pytest.mark.parametrize(("method", "features"), [("toc", "learned"), ("toc", "idf"), ("icm", "idf")])
def test_trained_encoders_get_gradients_through_the_standardisation(
    method: str, features: str, touch_data: tuple
) -> None:
    module = build(method, TouchImageEnv(), features)
    train(module, touch_data, steps=1)
    losses = module.compute_loss(*touch_data)
    encoder = module.features.encoder

    def encoder_gradient(loss: th.Tensor) -> float:
        encoder.zero_grad()
        loss.backward(retain_graph=True)
        return sum(float(p.grad.abs().sum()) for p in encoder.parameters() if p.grad is not None)

    trained_by = "touch_loss" if features == "learned" else "inverse_loss"
    assert encoder_gradient(losses[trained_by]) > 0
    # The forward targets and inputs stay detached.
    assert encoder_gradient(losses["forward_loss"]) == 0


# Touch normalisation (ToC, ToC-Pure, ToC-future).

#: Force/torque entries of :class:`TouchImageEnv`'s touch vector.
FORCES = slice(5, None)


def with_forces_scaled(
    data: tuple[Any, th.Tensor, Any], factor: float, rows: slice = slice(None)
) -> tuple[Any, th.Tensor, Any]:
    """A copy of the transitions, the force/torque of the touch vectors in ``rows`` multiplied by ``factor``."""
    observations, actions, next_observations = data
    scaled = []
    for obs in (observations, next_observations):
        touch = obs["touch"].clone()
        touch[rows, FORCES] *= factor
        scaled.append({**obs, "touch": touch})
    return scaled[0], actions, scaled[1]


def touch_rms_state(module: CuriosityModule) -> dict[str, th.Tensor]:
    """A copy of the module's touch statistics."""
    return {key: value.clone() for key, value in module.state_dict().items() if "touch" in key and "rms" in key}


@pytest.mark.parametrize("method", TOUCH_METHODS)
def test_normalised_touch_loss_does_not_depend_on_the_force_units(method: str, touch_data: tuple) -> None:
    """Forces in centinewtons instead of newtons: the raw loss grows 10^4 times, the normalised one does not."""
    losses: dict[tuple[bool, float], float] = {}
    for normalize_touch in (True, False):
        for factor in (1.0, 100.0):
            data = with_forces_scaled(touch_data, factor)
            module = build(method, TouchImageEnv(), normalize_touch=normalize_touch)
            train(module, data, steps=10)
            losses[normalize_touch, factor] = module.compute_loss(*data, update_stats=False)[
                module.touch_loss_name
            ].item()
    assert 0.1 < losses[True, 1.0] < 10.0
    assert 0.5 < losses[True, 100.0] / losses[True, 1.0] < 2.0
    assert 3e3 < losses[False, 100.0] / losses[False, 1.0] < 3e4


def test_normalised_touch_term_is_of_the_order_of_the_forward_term(touch_data: tuple) -> None:
    newtons = with_forces_scaled(touch_data, 100.0)
    ratios = {}
    for normalize_touch in (True, False):
        module = build("toc", TouchImageEnv(), normalize_touch=normalize_touch)
        losses = module.compute_loss(*newtons)
        ratios[normalize_touch] = (losses["touch_loss"] / losses["forward_loss"]).item()
    assert 0.1 < ratios[True] < 10.0
    assert ratios[False] > 1e3


@pytest.mark.parametrize("method", TOUCH_METHODS)
def test_without_normalisation_the_touch_loss_is_the_raw_mse(method: str, touch_data: tuple) -> None:
    observations, actions, next_observations = touch_data
    module = build(method, TouchImageEnv(), normalize_touch=False)
    train(module, touch_data, steps=2)
    assert not touch_rms_state(module)
    target = next_observations["touch"][:, FORCES]
    if isinstance(module, ToCFuture):
        predicted = module.touch_forward_model(th.cat([observations["touch"], actions], dim=-1))
    else:
        assert isinstance(module, ToC)
        predicted = module.predict_touch(next_observations)
    expected = (predicted - target).square().mean()
    # update_stats=False: a training batch would move the feature statistics the prediction above was made with.
    th.testing.assert_close(module.compute_loss(*touch_data, update_stats=False)[module.touch_loss_name], expected)


@pytest.mark.parametrize("method", TOUCH_METHODS)
def test_normalised_touch_loss_uses_the_running_statistics(method: str, touch_data: tuple) -> None:
    # A few large forces, so that some standardised readings are clipped.
    data = with_forces_scaled(touch_data, 200.0, rows=slice(8))
    observations, actions, next_observations = data
    module = build(method, TouchImageEnv())
    module.compute_loss(*data)

    def moments(touch: th.Tensor) -> tuple[th.Tensor, th.Tensor]:
        return touch.double().mean(dim=0), th.sqrt(touch.double().var(dim=0, unbiased=False) + 1e-8)

    def standardised(touch: th.Tensor) -> th.Tensor:
        mean, std = moments(touch)
        return ((touch.double() - mean) / std).clamp(-TOUCH_CLIP, TOUCH_CLIP).float()

    assert module.touch_rms is not None
    mean, std = moments(next_observations["touch"][:, FORCES])
    np.testing.assert_allclose(module.touch_rms.mean.numpy(), mean.numpy(), rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(module.touch_rms.std.numpy(), std.numpy(), rtol=1e-10, atol=1e-12)
    target = standardised(next_observations["touch"][:, FORCES])
    assert (target.abs() == TOUCH_CLIP).any()
    if isinstance(module, ToCFuture):
        predicted = module.touch_forward_model(th.cat([standardised(observations["touch"]), actions], dim=-1))
    else:
        assert isinstance(module, ToC)
        predicted = module.touch_decoder(module.features(next_observations["image"]))
        # predict_touch answers in the touch vector's units.
        th.testing.assert_close(module.predict_touch(next_observations), predicted * std.float() + mean.float())
    expected = (predicted - target).square().mean()
    losses = module.compute_loss(*data, update_stats=False)
    th.testing.assert_close(losses[module.touch_loss_name], expected, rtol=1e-5, atol=1e-6)


@pytest.mark.parametrize("method", TOUCH_METHODS)
def test_touch_statistics_are_fitted_to_training_batches_only(method: str, touch_data: tuple) -> None:
    module = build(method, TouchImageEnv())
    untouched = touch_rms_state(module)
    assert untouched and all(key.endswith(("mean", "var", "count")) for key in untouched)
    # Rewards, new or recomputed, and evaluated losses leave the statistics as they are.
    module.intrinsic_reward(*touch_data, update_stats=True)
    module.intrinsic_reward(*touch_data)
    module.compute_loss(*touch_data, update_stats=False)
    th.testing.assert_close(touch_rms_state(module), untouched)
    # Before TOUCH_NORM_MIN_COUNT readings the std is 1: the target is only centred.
    few = tuple(
        {key: value[:8] for key, value in obs.items()} if isinstance(obs, dict) else obs[:8] for obs in touch_data
    )
    module.compute_loss(*few)
    assert module.touch_rms is not None
    assert module.touch_rms.count.item() == 8 < TOUCH_NORM_MIN_COUNT
    assert (module.touch_rms.std == 1).all()
    train(module, touch_data, steps=2)
    counts = [value.item() for key, value in touch_rms_state(module).items() if key.endswith("count")]
    assert counts == [8 + 2 * 256] * (2 if method == "toc-future" else 1)


@pytest.mark.parametrize("method", TOUCH_METHODS)
def test_inf_touch_raises_and_leaves_the_statistics_clean(method: str, touch_data: tuple) -> None:
    module = build(method, TouchImageEnv())
    train(module, touch_data, steps=1)
    state = touch_rms_state(module)
    observations, actions, next_observations = touch_data
    poisoned = [{**obs, "touch": obs["touch"].clone()} for obs in (observations, next_observations)]
    for obs in poisoned:
        obs["touch"][3, 7] = float("inf")
    # The clip of the standardised touch does not turn the inf into a finite value.
    with pytest.raises(FloatingPointError, match="non-finite curiosity loss"):
        module.compute_loss(poisoned[0], actions, poisoned[1])
    th.testing.assert_close(touch_rms_state(module), state)
    with pytest.raises(FloatingPointError, match="NaN or inf"):
        module.intrinsic_reward(poisoned[0], actions, poisoned[1], update_stats=True)


def test_load_rejects_another_touch_normalisation() -> None:
    normalised, raw = (build("toc", TouchImageEnv(), normalize_touch=flag) for flag in (True, False))
    with pytest.raises(ValueError, match="normalize_touch=True, this module has normalize_touch=False"):
        raw.load_checkpoint_state("toc", normalised.state_dict())
    with pytest.raises(ValueError, match="build it with normalize_touch=False"):
        normalised.load_checkpoint_state("toc", raw.state_dict())


def sac_with_curiosity(method: str, seed: int) -> tuple[SAC, CuriosityModule]:
    """SAC (not training itself) on two wrapped synthetic envs, with a tiny curiosity module."""
    th.manual_seed(seed)
    probe = TouchImageEnv()
    curiosity = make_curiosity(method, probe.observation_space, probe.action_space, **TINY)
    env = make_vec_env(lambda: CuriosityWrapper(TouchImageEnv(), curiosity), n_envs=2, seed=seed)
    policy_kwargs = {"net_arch": [32, 32], "features_extractor_kwargs": {"cnn_output_dim": 16}}
    model = SAC(
        "MultiInputPolicy", env, buffer_size=500, batch_size=16, learning_starts=10_000, policy_kwargs=policy_kwargs
    )
    return model, curiosity


def test_callback_fits_the_statistics_to_its_training_batches_and_saves_them(tmp_path) -> None:
    model, curiosity = sac_with_curiosity("toc-future", seed=0)
    callback = CuriosityCallback(curiosity, batch_size=16, learning_starts=16, learning_rate=1e-3, refresh_freq=10)
    model.learn(40, callback=callback)
    # Only the training batches count: not the new transitions, nor the refreshed rewards.
    counts = [value.item() for key, value in touch_rms_state(curiosity).items() if key.endswith("count")]
    assert callback.n_updates > 0
    assert counts == [16 * callback.n_updates] * 2
    path = str(tmp_path / "model_curiosity.pt")
    callback.save(path)
    _, fresh = sac_with_curiosity("toc-future", seed=1)
    CuriosityCallback(fresh).load(path)
    th.testing.assert_close(touch_rms_state(fresh), touch_rms_state(curiosity))
    observations, actions, next_observations = collect_transitions(TouchImageEnv(), 32, seed=2)
    th.testing.assert_close(
        fresh.intrinsic_reward(observations, actions, next_observations),
        curiosity.intrinsic_reward(observations, actions, next_observations),
    )


@pytest.mark.skipif(not th.cuda.is_available(), reason="needs CUDA")
@pytest.mark.parametrize("method", TOUCH_METHODS)
def test_touch_statistics_stay_on_the_module_device(method: str, touch_data: tuple) -> None:
    module = build(method, TouchImageEnv()).to("cuda")
    data = [
        {key: value.cuda() for key, value in obs.items()} if isinstance(obs, dict) else obs.cuda() for obs in touch_data
    ]
    losses = module.compute_loss(*data)
    rewards = module.intrinsic_reward(*data, update_stats=True)
    assert losses["loss"].is_cuda and rewards.is_cuda
    state = touch_rms_state(module)
    assert state and all(value.is_cuda for value in state.values())
    assert next(iter(state.values())).dtype == th.float64
    assert module.features.feature_rms.mean.is_cuda and module.features.feature_rms.count.item() == 256


@pytest.mark.parametrize("method", list(METHODS))
def test_every_method_accepts_the_observation_keys(method: str) -> None:
    """A method sweep shares vision_key and touch_key; a parameter a method lacks stays a clear ValueError."""
    space = spaces.Dict(
        {"cam": spaces.Box(0, 255, (1, 44, 44), np.uint8), "tactile": spaces.Box(-np.inf, np.inf, (11,))}
    )
    curiosity = make_curiosity(
        method, space, spaces.Box(-1, 1, (4,)), vision_key="cam", touch_key="tactile", cnn_channels=(4, 8)
    )
    assert curiosity.vision_key == "cam" and curiosity.touch_key == "tactile"


def test_a_parameter_a_method_lacks_is_a_value_error() -> None:
    space = spaces.Box(-1, 1, (4,))
    with pytest.raises(ValueError, match=r"icm takes no parameter \['forward_weight'\]: it accepts \["):
        make_curiosity("icm", space, space, forward_weight=0.5)
    touch_space = spaces.Dict({"image": space, "touch": spaces.Box(-1, 1, (6,))})  # the default target: 6 entries
    with pytest.raises(ValueError, match="toc-pure takes no parameter"):
        make_curiosity("toc-pure", touch_space, space, forward_weight=0.5)
    # ToC-Pure fixes forward_weight at 0 (a class attribute); built directly, it refuses one too.
    assert make_curiosity("toc-pure", touch_space, space).forward_weight == 0.0
    with pytest.raises(ValueError, match=r"toc-pure fixes forward_weight at 0\.0"):
        ToCPure(touch_space, space, forward_weight=0.0)


@pytest.mark.parametrize("method", list(METHODS))
def test_constructor_parameters_after_the_spaces_are_keyword_only(method: str) -> None:
    env = TouchImageEnv()
    with pytest.raises(TypeError, match="takes 3 positional arguments but 4 were given"):
        METHODS[method](env.observation_space, env.action_space, "random")


@pytest.mark.parametrize(("channels", "atol"), [(LIGHT_CNN_CHANNELS, 1e-6), (PAPER_CNN_CHANNELS, 1e-6)])
def test_channels_last_encoder_computes_the_channel_first_encoder(channels, atol) -> None:
    """
    The encoder's channels-last convolutions give the outputs and gradients of the same weights channel-first, to
    float rounding: the two layouts sum in different orders (bit-identical on an Intel Xeon, 8.6e-8 apart on an AMD
    EPYC for the light channels).
    """
    th.manual_seed(0)
    encoder = ConvEncoder(spaces.Box(0, 255, (1, 84, 84), np.uint8), 32, channels)
    assert encoder.cnn[0].weight.is_contiguous(memory_format=th.channels_last)
    reference = copy.deepcopy(encoder)
    reference.cnn.to(memory_format=th.contiguous_format)
    images = th.randint(0, 256, (8, 1, 84, 84), dtype=th.uint8)
    ours = encoder(images)
    theirs = reference.linear(reference.cnn(images.float() / 255.0))
    assert ours.shape == (8, 32) and ours.is_contiguous()
    assert th.allclose(ours, theirs, rtol=0, atol=atol)
    ours.square().sum().backward()
    theirs.square().sum().backward()
    for mine, other in zip(encoder.parameters(), reference.parameters()):
        assert mine.grad is not None and th.allclose(mine.grad, other.grad, rtol=1e-5, atol=atol)


def test_running_rms_is_the_root_mean_square_once_enough_samples_are_seen() -> None:
    rms = RunningMeanStd((), min_count=4)
    rms.update(th.tensor([5.0, 5.02]))
    assert rms.rms.item() == 1.0 and rms.std.item() == 1.0  # fewer than min_count samples: no scaling yet
    values = th.tensor([5.0, 5.02, 4.98, 5.01, 4.99, 5.0], dtype=th.float64)
    rms.update(values[2:])
    np.testing.assert_allclose(rms.rms.item(), values.square().mean().sqrt().item(), rtol=1e-7)
    np.testing.assert_allclose(rms.std.item(), values.std(unbiased=False).item(), rtol=1e-4)


@pytest.mark.parametrize(
    "normalize, low, high", [(True, 300.0, 2000.0), ("std", 300.0, 2000.0), ("rms", 0.99, 1.01), (False, 4.99, 5.01)]
)
def test_near_constant_errors_are_large_rewards_by_std_and_unit_by_rms(normalize, low, high, monkeypatch) -> None:
    """The std normaliser is not centred: raw errors 5 +- 0.01 become rewards of ~500; by the rms they stay ~1."""
    module = build("rnd", PointEnv(), normalize_reward=normalize)
    raw = th.full((256,), 5.0) + 0.01 * th.randn(256, generator=th.Generator().manual_seed(0))
    monkeypatch.setattr(module, "_surprise", lambda *args: raw)
    obs = th.zeros((256, *module.observation_space.shape))
    rewards = module.intrinsic_reward(obs, th.zeros((256, 1)), obs, update_stats=True)
    assert low < rewards.mean().item() < high


def test_centred_rewards_have_mean_zero_and_unit_std(monkeypatch) -> None:
    """The same near-constant errors, centred: the bonus for merely being there is gone."""
    module = build("rnd", PointEnv(), normalize_reward="centred")
    raw = th.full((256,), 5.0) + 0.01 * th.randn(256, generator=th.Generator().manual_seed(0))
    monkeypatch.setattr(module, "_surprise", lambda *args: raw)
    obs = th.zeros((256, *module.observation_space.shape))
    rewards = module.intrinsic_reward(obs, th.zeros((256, 1)), obs, update_stats=True)
    assert abs(rewards.mean().item()) < 1e-3 and 0.99 < rewards.std(unbiased=False).item() < 1.01
    assert (rewards < 0).sum() > 50  # below-average surprise is now a cost


def test_unknown_reward_normaliser_is_refused() -> None:
    with pytest.raises(
        ValueError, match=r"normalize_reward must be one of \[True, 'std', 'rms', 'centred', False\].*'median'"
    ):
        build("rnd", PointEnv(), normalize_reward="median")
