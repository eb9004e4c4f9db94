"""FrameOnceDictReplayBuffer: same samples as DictReplayBuffer, each frame stored once, SAC, pickling, errors."""

from __future__ import annotations

import copy
import pickle
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch as th
from curiosity_cases import TINY
from gymnasium import spaces
from stable_baselines3 import SAC
from stable_baselines3.common.buffers import DictReplayBuffer
from stable_baselines3.common.env_util import make_vec_env

from sb3_toc import CuriosityCallback, CuriosityWrapper, make_curiosity
from sb3_toc.envs import TouchImageEnv
from sb3_toc.replay.buffer import FrameOnceDictReplayBuffer
from sb3_toc.replay.slots import read_transitions, stored_slots

OBS_SPACE = spaces.Dict(
    {
        "image": spaces.Box(0, 255, (1, 12, 12), np.uint8),
        "touch": spaces.Box(-np.inf, np.inf, (3,), np.float32),
    }
)
ACTION_SPACE = spaces.Box(-1, 1, (2,), np.float32)
BUFFER_SIZE = 7


def random_obs(rng: np.random.Generator, values: int = 256) -> dict[str, np.ndarray]:
    """One env's observation; ``values`` < 256 makes repeated frames likely."""
    return {
        "image": rng.integers(0, values, size=(1, 12, 12), dtype=np.uint8),
        "touch": rng.standard_normal(3).astype(np.float32),
    }


def stack(observations: list[dict[str, np.ndarray]]) -> dict[str, np.ndarray]:
    return {key: np.stack([obs[key] for obs in observations]) for key in observations[0]}


def random_steps(
    n_envs: int, n_steps: int, seed: int = 0, consecutive: bool = True, values: int = 256
) -> list[tuple[Any, ...]]:
    """
    ``add()`` arguments as SB3's ``_store_transition`` builds them, over episodes of random lengths that end
    terminated or truncated (``next_obs`` is then the terminal observation, the next ``obs`` a reset one).
    With ``consecutive=False`` an ``obs`` is sometimes not the previous ``next_obs`` (as after ``env.reset()``
    by a new ``learn()``).
    """
    rng = np.random.default_rng(seed)
    current = [random_obs(rng, values) for _ in range(n_envs)]
    remaining = rng.integers(1, 6, size=n_envs)
    steps = []
    for _ in range(n_steps):
        if not consecutive and rng.random() < 0.2:
            current = [random_obs(rng, values) for _ in range(n_envs)]
        obs, next_obs = stack(current), []
        dones, infos = np.zeros(n_envs, dtype=bool), []
        for env in range(n_envs):
            following = random_obs(rng, values)
            remaining[env] -= 1
            info: dict[str, Any] = {}
            if rng.random() < 0.5:
                info["extrinsic_reward"] = float(rng.standard_normal())
            if remaining[env] == 0:
                dones[env] = True
                info["TimeLimit.truncated"] = bool(rng.random() < 0.5)
                info["terminal_observation"] = following
                current[env] = random_obs(rng, values)
                remaining[env] = rng.integers(1, 6)
            else:
                current[env] = following
            next_obs.append(following)
            infos.append(info)
        action = rng.uniform(-1, 1, size=(n_envs, 2)).astype(np.float32)
        reward = rng.standard_normal(n_envs).astype(np.float32)
        steps.append((obs, stack(next_obs), action, reward, dones, infos))
    return steps


def make_pair(n_envs: int, buffer_size: int = BUFFER_SIZE) -> tuple[DictReplayBuffer, FrameOnceDictReplayBuffer]:
    kwargs = dict(device="cpu", n_envs=n_envs, handle_timeout_termination=True)
    return (
        DictReplayBuffer(buffer_size, OBS_SPACE, ACTION_SPACE, **kwargs),
        FrameOnceDictReplayBuffer(buffer_size, OBS_SPACE, ACTION_SPACE, **kwargs),
    )


class ScalingNormalizer:
    """Stands in for VecNormalize: the buffers only call its ``normalize_obs`` and ``normalize_reward``."""

    def normalize_obs(self, obs: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        return {key: value / 2 for key, value in obs.items()}

    def normalize_reward(self, reward: np.ndarray) -> np.ndarray:
        return reward * 3


def assert_same_samples(
    reference: DictReplayBuffer, buffer: FrameOnceDictReplayBuffer, seed: int = 0, env: Any = None
) -> None:
    """``sample`` and ``_get_samples`` of every stored position give equal tensors for the same RNG state."""
    assert (buffer.pos, buffer.full, buffer.size()) == (reference.pos, reference.full, reference.size())
    batch_inds = np.repeat(np.arange(reference.size()), 4 * reference.n_envs)
    for draw in (lambda b: b._get_samples(batch_inds, env=env), lambda b: b.sample(32, env=env)):
        np.random.seed(seed)
        expected = draw(reference)
        np.random.seed(seed)
        got = draw(buffer)
        for name in ("observations", "next_observations"):
            for key in OBS_SPACE.spaces:
                th.testing.assert_close(getattr(got, name)[key], getattr(expected, name)[key], rtol=0, atol=0)
        for name in ("actions", "dones", "rewards"):
            th.testing.assert_close(getattr(got, name), getattr(expected, name), rtol=0, atol=0)
        assert got.discounts is None and expected.discounts is None


def assert_same_transitions(reference: DictReplayBuffer, buffer: FrameOnceDictReplayBuffer) -> None:
    """Every stored slot, every env, read through ``read_transitions``, is the reference's."""
    slots = stored_slots(reference)
    for got, expected in zip(read_transitions(buffer, *slots), read_transitions(reference, *slots)):
        if isinstance(expected, dict):
            assert got.keys() == expected.keys()
            for key in expected:
                np.testing.assert_array_equal(got[key], expected[key])
        else:
            np.testing.assert_array_equal(got, expected)


@pytest.mark.parametrize("n_envs", [1, 2])
@pytest.mark.parametrize(("consecutive", "values"), [(True, 256), (False, 256), (True, 1)])
def test_samples_match_dict_replay_buffer(n_envs: int, consecutive: bool, values: int) -> None:
    reference, buffer = make_pair(n_envs)
    steps = random_steps(n_envs, 5 * BUFFER_SIZE, seed=n_envs, consecutive=consecutive, values=values)
    for step, args in enumerate(steps):
        reference.add(*copy.deepcopy(args))
        buffer.add(*copy.deepcopy(args))
        assert_same_samples(reference, buffer, seed=step)
        assert_same_transitions(reference, buffer)
    assert buffer.full
    assert "image" not in buffer.next_observations
    # Kept next frames belong to stored slots only, and only where the following slot's frame is not the next one.
    assert set(buffer.next_frames) == {tuple(slot) for slot in np.argwhere(buffer.has_next_frame)}


def test_normalisation_through_env() -> None:
    reference, buffer = make_pair(n_envs=2)
    for args in random_steps(2, 8):
        reference.add(*copy.deepcopy(args))
        buffer.add(*copy.deepcopy(args))
    assert_same_samples(reference, buffer, env=ScalingNormalizer())
    np.random.seed(0)
    plain = buffer.sample(8)
    np.random.seed(0)
    scaled = buffer.sample(8, env=ScalingNormalizer())
    th.testing.assert_close(scaled.next_observations["image"], plain.next_observations["image"].double() / 2)
    th.testing.assert_close(scaled.rewards, plain.rewards * 3)


def test_buffer_size_one() -> None:
    reference, buffer = make_pair(n_envs=2, buffer_size=2)
    for args in random_steps(2, 6):
        reference.add(*copy.deepcopy(args))
        buffer.add(*copy.deepcopy(args))
        assert_same_samples(reference, buffer)
    assert buffer.buffer_size == 1


def test_pickle_round_trip_samples_identically() -> None:
    reference, buffer = make_pair(n_envs=2)
    steps = random_steps(2, 3 * BUFFER_SIZE + 2)
    for args in steps[:-2]:
        reference.add(*copy.deepcopy(args))
        buffer.add(*copy.deepcopy(args))
    loaded = pickle.loads(pickle.dumps(buffer))
    assert isinstance(loaded, FrameOnceDictReplayBuffer)
    assert_same_samples(reference, loaded)
    for args in steps[-2:]:  # adding after loading continues correctly (pending frames were saved)
        reference.add(*copy.deepcopy(args))
        loaded.add(*copy.deepcopy(args))
        assert_same_samples(reference, loaded)


def test_reset_forgets_kept_frames() -> None:
    reference, buffer = make_pair(n_envs=2)
    for args in random_steps(2, 10):
        buffer.add(*copy.deepcopy(args))
    assert buffer.next_frames
    buffer.reset()
    assert buffer.size() == 0 and not buffer.next_frames and not buffer.has_next_frame.any()
    for args in random_steps(2, 3, seed=5):
        reference.add(*copy.deepcopy(args))
        buffer.add(*copy.deepcopy(args))
    assert_same_samples(reference, buffer)


def test_old_module_path_of_pickled_buffers_still_loads() -> None:
    """Run folders from before the package layout pickle ``sb3_toc.buffers.FrameOnceDictReplayBuffer``."""
    assert pickle.loads(b"csb3_toc.buffers\nFrameOnceDictReplayBuffer\n.") is FrameOnceDictReplayBuffer


def dict_buffer_nbytes(buffer: DictReplayBuffer) -> int:
    arrays = [*buffer.observations.values(), *buffer.next_observations.values()]
    arrays += [buffer.actions, buffer.rewards, buffer.dones, buffer.timeouts]
    return sum(array.nbytes for array in arrays)


def test_memory_is_about_half() -> None:
    space = spaces.Dict(
        {
            "image": spaces.Box(0, 255, (1, 84, 84), np.uint8),
            "touch": spaces.Box(-np.inf, np.inf, (11,), np.float32),
        }
    )
    reference = DictReplayBuffer(1_000, space, spaces.Box(-1, 1, (4,)), device="cpu")
    buffer = FrameOnceDictReplayBuffer(1_000, space, spaces.Box(-1, 1, (4,)), device="cpu")
    ratio = buffer.nbytes() / dict_buffer_nbytes(reference)
    assert 0.49 < ratio < 0.52
    # 1M transitions stay under 8 GB.
    assert buffer.nbytes() / 1_000 * 1_000_000 < 8e9


class MirroredBuffer(FrameOnceDictReplayBuffer):
    """Feeds a DictReplayBuffer with every transition it is given."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.mirror = DictReplayBuffer(*args, **kwargs)

    def add(self, *args: Any, **kwargs: Any) -> None:
        self.mirror.add(*copy.deepcopy(args), **copy.deepcopy(kwargs))
        super().add(*args, **kwargs)


def test_sac_learns_with_the_buffer(tmp_path: Path) -> None:
    env = make_vec_env(lambda: TouchImageEnv(size=36, max_steps=7), n_envs=2, seed=0)
    model = SAC(
        "MultiInputPolicy",
        env,
        buffer_size=40,
        learning_starts=20,
        batch_size=16,
        replay_buffer_class=MirroredBuffer,
        policy_kwargs={"net_arch": [16], "features_extractor_kwargs": {"cnn_output_dim": 8}},
        seed=0,
        device="cpu",
    )
    model.learn(200)
    buffer = model.replay_buffer
    assert isinstance(buffer, FrameOnceDictReplayBuffer) and buffer.full
    assert model._n_updates > 0
    assert buffer.next_frames  # episode ends were kept
    assert_same_transitions(buffer.mirror, buffer)
    np.testing.assert_array_equal(buffer.dones, buffer.mirror.dones)
    np.testing.assert_array_equal(buffer.timeouts, buffer.mirror.timeouts)
    assert buffer.timeouts.any()
    assert_same_samples(buffer.mirror, buffer)
    model.save_replay_buffer(tmp_path / "buffer.pkl")
    model.replay_buffer = None
    model.load_replay_buffer(tmp_path / "buffer.pkl")
    assert isinstance(model.replay_buffer, MirroredBuffer)
    assert_same_samples(buffer.mirror, model.replay_buffer)


def test_curiosity_callback_reads_the_buffer() -> None:
    curiosity = make_curiosity("toc", TouchImageEnv().observation_space, TouchImageEnv().action_space, **TINY)
    env = make_vec_env(lambda: CuriosityWrapper(TouchImageEnv(max_steps=7), curiosity), n_envs=1, seed=0)
    model = SAC(
        "MultiInputPolicy",
        env,
        buffer_size=30,
        learning_starts=10_000,
        replay_buffer_class=MirroredBuffer,
        policy_kwargs={"net_arch": [16], "features_extractor_kwargs": {"cnn_output_dim": 8}},
        seed=0,
        device="cpu",
    )
    callback = CuriosityCallback(curiosity, batch_size=8, learning_starts=8, refresh_freq=20)
    model.learn(50, callback=callback)
    buffer = model.replay_buffer
    assert_same_transitions(buffer.mirror, buffer)
    # The callback rewrote the rewards from its ledger; relabelling from the ledger gives the task rewards.
    assert not np.allclose(buffer.rewards, callback.rewards.extrinsic)
    callback.rewards.relabel(buffer)
    np.testing.assert_array_equal(buffer.rewards, callback.rewards.extrinsic)


def test_image_keys() -> None:
    assert FrameOnceDictReplayBuffer(4, OBS_SPACE, ACTION_SPACE).image_keys == ("image",)
    assert FrameOnceDictReplayBuffer(4, OBS_SPACE, ACTION_SPACE, image_keys=[]).image_keys == ()
    with pytest.raises(ValueError, match=r"'camera'.*\['image', 'touch'\]"):
        FrameOnceDictReplayBuffer(4, OBS_SPACE, ACTION_SPACE, image_keys=["camera"])
    with pytest.raises(ValueError, match=r"'touch' is Box.*not an image.*\['image'\]"):
        FrameOnceDictReplayBuffer(4, OBS_SPACE, ACTION_SPACE, image_keys=["touch"])


def test_unsupported_arguments() -> None:
    with pytest.raises(ValueError, match="optimize_memory_usage"):
        FrameOnceDictReplayBuffer(4, OBS_SPACE, ACTION_SPACE, optimize_memory_usage=True)
    with pytest.raises(ValueError, match=r"spaces\.Dict"):
        FrameOnceDictReplayBuffer(4, OBS_SPACE["touch"], ACTION_SPACE)  # type: ignore[arg-type]
