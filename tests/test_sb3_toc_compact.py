"""Compact pickles of replay buffers: the filled slots only, a byte-identical round trip, whole-array pickles load."""

from __future__ import annotations

import copyreg
import io
import pickle
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch as th
from gymnasium import spaces
from stable_baselines3 import SAC
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.env_util import make_vec_env

from sb3_toc.envs import PointEnv
from sb3_toc.replay.buffer import FrameOnceDictReplayBuffer
from sb3_toc.replay.compact import CompactReplayBuffer

IMAGE_SPACE = spaces.Dict(
    {"image": spaces.Box(0, 255, (1, 12, 12), np.uint8), "touch": spaces.Box(-1, 1, (3,), np.float32)}
)
#: MiniTouch state observations (``MiniTouch/OpeningState-v2``) and their 5-d actions.
STATE_SPACE = spaces.Dict({"state": spaces.Box(-1, 1, (8,), np.float32), "touch": spaces.Box(-1, 1, (11,), np.float32)})
STATE_ACTIONS = spaces.Box(-1, 1, (5,), np.float32)
BOX_SPACE = spaces.Box(-1, 1, (4,), np.float32)
ACTIONS = spaces.Box(-1, 1, (2,), np.float32)

#: name -> (buffer class, observation space, action space, keyword arguments)
CASES: dict[str, tuple[type[ReplayBuffer], spaces.Space, spaces.Space, dict[str, Any]]] = {
    "frame-once images": (FrameOnceDictReplayBuffer, IMAGE_SPACE, ACTIONS, {"n_envs": 2}),
    "frame-once state": (FrameOnceDictReplayBuffer, STATE_SPACE, STATE_ACTIONS, {}),
    "replay": (CompactReplayBuffer, BOX_SPACE, ACTIONS, {"n_envs": 2}),
    "replay optimize_memory_usage": (
        CompactReplayBuffer,
        BOX_SPACE,
        ACTIONS,
        {"optimize_memory_usage": True, "handle_timeout_termination": False},
    ),
}


def make_buffer(case: str, positions: int) -> ReplayBuffer:
    """:return: the case's buffer of ``positions`` rows (a transition per env in each)"""
    cls, observation_space, action_space, kwargs = CASES[case]
    return cls(positions * kwargs.get("n_envs", 1), observation_space, action_space, device="cpu", **kwargs)


def fill(buffer: ReplayBuffer, n_steps: int, seed: int = 0) -> None:
    """Add ``n_steps`` transitions per env, in episodes of 1 to 4 steps (a terminal observation at each end)."""
    observation_space = buffer.observation_space
    observation_space.seed(seed)
    rng = np.random.default_rng(seed)

    def observations() -> Any:
        samples = [observation_space.sample() for _ in range(buffer.n_envs)]
        if isinstance(observation_space, spaces.Dict):
            return {key: np.stack([sample[key] for sample in samples]) for key in observation_space.spaces}
        return np.stack(samples)

    obs = observations()
    for _ in range(n_steps):
        next_obs = observations()
        dones = rng.random(buffer.n_envs) < 0.3
        infos = [{"TimeLimit.truncated": bool(rng.random() < 0.5)} for _ in range(buffer.n_envs)]
        action = rng.uniform(-1, 1, size=(buffer.n_envs, buffer.action_dim)).astype(np.float32)
        reward = rng.standard_normal(buffer.n_envs).astype(np.float32)
        buffer.add(obs, next_obs, action, reward, dones, infos)
        reset = observations()  # the reset observation after an episode end
        if isinstance(obs, dict):
            obs = {key: np.where(dones.reshape(-1, *[1] * (value.ndim - 1)), reset[key], value)
                   for key, value in next_obs.items()}  # fmt: skip
        else:
            obs = np.where(dones[:, None], reset, next_obs)


def slot_arrays(buffer: ReplayBuffer) -> dict[str, np.ndarray]:
    """:return: every per-slot array of the buffer, by name (``observations['image']`` for a dict)"""
    arrays = {}
    for name in type(buffer).SLOT_ARRAYS:
        value = getattr(buffer, name, None)  # SB3's optimize_memory_usage sets no next_observations
        if isinstance(value, dict):
            arrays.update({f"{name}[{key!r}]": array for key, array in value.items()})
        elif value is not None:
            arrays[name] = value
    return arrays


def assert_same_buffer(loaded: ReplayBuffer, saved: ReplayBuffer) -> None:
    """The loaded buffer is the saved one: its fill state, full-capacity arrays, filled rows byte for byte, samples."""
    assert type(loaded) is type(saved) and loaded.__dict__.keys() == saved.__dict__.keys()
    assert (loaded.pos, loaded.full, loaded.size(), loaded.buffer_size) == (
        saved.pos,
        saved.full,
        saved.size(),
        saved.buffer_size,
    )
    rows = saved.filled_rows()
    expected = slot_arrays(saved)
    assert set(slot_arrays(loaded)) == set(expected)
    for name, array in slot_arrays(loaded).items():
        assert (array.shape, array.dtype) == (expected[name].shape, expected[name].dtype), name
        assert array[:rows].tobytes() == expected[name][:rows].tobytes(), name
        assert not array[rows:].any(), name
        assert array.flags.writeable, name
    if isinstance(saved, FrameOnceDictReplayBuffer):
        assert loaded.next_frames.keys() == saved.next_frames.keys()
        for slot, frames in saved.next_frames.items():
            for key, frame in frames.items():
                assert loaded.next_frames[slot][key].tobytes() == frame.tobytes()
        for key, frames in saved.pending_next.items():
            assert loaded.pending_next[key].tobytes() == frames.tobytes()
    if saved.size() == 0:
        return
    for draw in (lambda buffer: buffer.sample(16), lambda buffer: buffer._get_samples(np.arange(buffer.size()))):
        np.random.seed(3)
        expected_samples = draw(saved)
        np.random.seed(3)
        got = draw(loaded)
        for field, value in got._asdict().items():
            reference = expected_samples._asdict()[field]
            if isinstance(value, dict):
                for key in value:
                    th.testing.assert_close(value[key], reference[key], rtol=0, atol=0)
            elif value is not None:
                th.testing.assert_close(value, reference, rtol=0, atol=0)


@pytest.mark.parametrize("case", list(CASES))
@pytest.mark.parametrize("n_steps", [0, 5, 11, 23], ids=["empty", "part-filled", "just-full", "wrapped"])
def test_round_trip_keeps_the_buffer(case: str, n_steps: int) -> None:
    buffer = make_buffer(case, positions=11)
    fill(buffer, n_steps)
    assert buffer.full == (n_steps >= 11)
    if case == "frame-once images" and n_steps:
        assert buffer.next_frames  # the terminal frames of the episode ends, kept aside
    loaded = pickle.loads(pickle.dumps(buffer, protocol=pickle.HIGHEST_PROTOCOL))
    assert_same_buffer(loaded, buffer)
    # Both go on alike: the next adds, then the samples.
    fill(buffer, 3, seed=1)
    fill(loaded, 3, seed=1)
    assert_same_buffer(loaded, buffer)


@pytest.mark.parametrize("case", list(CASES))
def test_pickle_size_scales_with_filled_slots_not_capacity(case: str) -> None:
    sizes = {}
    for n_steps in (0, 400, 800):
        buffer = make_buffer(case, positions=1_000_000)
        fill(buffer, n_steps)
        sizes[n_steps] = len(pickle.dumps(buffer, protocol=pickle.HIGHEST_PROTOCOL))
    assert sizes[800] < 5e6
    per_slot = (sizes[800] - sizes[400]) / 400 / buffer.n_envs
    assert per_slot == pytest.approx((sizes[400] - sizes[0]) / 400 / buffer.n_envs, rel=0.05)
    # The bytes of a filled slot are those of its arrays' rows at their own dtype (no widening), plus the frames kept.
    row_bytes = sum(array[0, 0].nbytes for array in slot_arrays(buffer).values())
    assert row_bytes <= per_slot < row_bytes + (1_000 if case == "frame-once images" else 1)


def test_a_150k_slot_state_checkpoint_is_under_40_mb() -> None:
    """The ``state`` preset's buffer (1M slots) after 150k steps, filled directly (as ``add`` would)."""
    buffer = make_buffer("frame-once state", positions=1_000_000)
    rng = np.random.default_rng(0)
    for name, array in slot_arrays(buffer).items():
        if name != "has_next_frame":  # no next frames kept: there are no image keys
            array[:150_000] = rng.random(array[:150_000].shape)
    buffer.pos = 150_000
    data = pickle.dumps(buffer, protocol=pickle.HIGHEST_PROTOCOL)
    assert len(data) < 40e6
    loaded = pickle.loads(data)
    assert_same_buffer(loaded, buffer)


def whole_array_pickle(buffer: ReplayBuffer) -> bytes:
    """:return: the buffer pickled as before the compact format (SB3's ``save_to_pkl``): its whole ``__dict__``"""

    class WholeArrayPickler(pickle.Pickler):
        def reducer_override(self, obj: Any) -> Any:
            # What object.__reduce_ex__ gives a class without __getstate__.
            return (copyreg.__newobj__, (type(obj),), obj.__dict__) if obj is buffer else NotImplemented

    file = io.BytesIO()
    WholeArrayPickler(file, protocol=pickle.HIGHEST_PROTOCOL).dump(buffer)
    return file.getvalue()


@pytest.mark.parametrize("case", list(CASES))
def test_whole_array_pickles_still_load(case: str) -> None:
    buffer = make_buffer(case, positions=1_000)
    fill(buffer, 7)
    old = whole_array_pickle(buffer)
    assert len(old) > len(pickle.dumps(buffer, protocol=pickle.HIGHEST_PROTOCOL)) + 1_000  # really the whole arrays
    assert_same_buffer(pickle.loads(old), buffer)


def test_model_loads_its_compact_and_its_old_replay_buffer(tmp_path: Path) -> None:
    env = make_vec_env(PointEnv, n_envs=1, seed=0)
    model = SAC("MlpPolicy", env, buffer_size=100_000, learning_starts=1_000, replay_buffer_class=CompactReplayBuffer,
                policy_kwargs={"net_arch": [8]}, seed=0, device="cpu")  # fmt: skip
    model.learn(60)
    saved = model.replay_buffer
    assert isinstance(saved, CompactReplayBuffer) and saved.size() == 60
    model.save_replay_buffer(tmp_path / "buffer.pkl")
    assert (tmp_path / "buffer.pkl").stat().st_size < 20_000  # 60 slots, not 100k (4 MB)
    (tmp_path / "old.pkl").write_bytes(whole_array_pickle(saved))
    for name in ("buffer.pkl", "old.pkl"):
        model.replay_buffer = None
        model.load_replay_buffer(tmp_path / name)
        assert_same_buffer(model.replay_buffer, saved)


def test_a_damaged_compact_pickle_is_refused() -> None:
    buffer = make_buffer("frame-once state", positions=10)
    fill(buffer, 4)
    state = buffer.__getstate__()
    state["rewards"] = state["rewards"][:3]
    with pytest.raises(ValueError, match=r"records 4 filled rows of a buffer_size of 10, but holds an array of 3 rows"):
        FrameOnceDictReplayBuffer.__new__(FrameOnceDictReplayBuffer).__setstate__(state)
