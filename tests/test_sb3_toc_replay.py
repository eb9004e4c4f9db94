"""Reading stored transitions by slot, and the reward ledger that sits beside the replay buffer."""

from __future__ import annotations

import numpy as np
import pytest
import torch as th
from gymnasium import spaces
from stable_baselines3.common.buffers import DictReplayBuffer, ReplayBuffer

from sb3_toc import RewardLedger
from sb3_toc.replay.slots import read_transitions, stored_slots

OBS = spaces.Box(-10, 10, (3,), np.float32)
ACTIONS = spaces.Box(-1, 1, (2,), np.float32)


def filled_buffer(n_steps: int, n_envs: int = 2, **kwargs) -> ReplayBuffer:
    # SB3 splits buffer_size over the envs: 8 positions per env.
    buffer = ReplayBuffer(8 * n_envs, OBS, ACTIONS, n_envs=n_envs, **kwargs)
    for step in range(n_steps):
        obs = np.full((n_envs, 3), step, np.float32) + np.arange(n_envs)[:, None] / 10
        buffer.add(
            obs, obs + 1, np.full((n_envs, 2), step / 10, np.float32), np.zeros(n_envs), np.zeros(n_envs), [{}] * n_envs
        )
    return buffer


@pytest.mark.parametrize("optimize_memory_usage", [False, True])
def test_read_transitions_by_slot(optimize_memory_usage: bool) -> None:
    buffer = filled_buffer(5, optimize_memory_usage=optimize_memory_usage, handle_timeout_termination=False)
    observations, actions, next_observations = read_transitions(buffer, np.array([1, 3]), np.array([1, 0]))
    np.testing.assert_allclose(observations, [[1.1] * 3, [3.0] * 3])
    np.testing.assert_allclose(next_observations, [[2.1] * 3, [4.0] * 3])
    np.testing.assert_allclose(actions, [[0.1] * 2, [0.3] * 2])


def test_read_transitions_from_a_dict_buffer_and_a_custom_layout() -> None:
    buffer = DictReplayBuffer(4, spaces.Dict({"x": OBS}), ACTIONS, n_envs=1)
    buffer.add({"x": np.ones((1, 3))}, {"x": np.full((1, 3), 2.0)}, np.zeros((1, 2)), np.zeros(1), np.zeros(1), [{}])
    observations, _, next_observations = read_transitions(buffer, np.array([0]), np.array([0]))
    assert observations["x"][0, 0] == 1.0 and next_observations["x"][0, 0] == 2.0

    class FrameOnceBuffer(ReplayBuffer):
        def transitions(self, batch_inds: np.ndarray, env_inds: np.ndarray) -> tuple:
            return "obs", "actions", "next_obs"

    assert read_transitions(FrameOnceBuffer(4, OBS, ACTIONS), np.array([0]), np.array([0])) == (
        "obs",
        "actions",
        "next_obs",
    )
    with pytest.raises(TypeError, match="give the buffer a transitions"):
        read_transitions(object(), np.array([0]), np.array([0]))  # type: ignore[arg-type]


def test_stored_slots_cover_every_transition_once() -> None:
    batch_inds, env_inds = stored_slots(filled_buffer(3))
    assert list(zip(batch_inds.tolist(), env_inds.tolist())) == [(0, 0), (0, 1), (1, 0), (1, 1), (2, 0), (2, 1)]
    assert len(stored_slots(filled_buffer(11))[0]) == 16  # full: every slot


def test_ledger_records_relabels_and_round_trips() -> None:
    buffer = ReplayBuffer(16, OBS, ACTIONS, n_envs=2)
    ledger = RewardLedger(buffer.buffer_size, buffer.n_envs)
    assert ledger.extrinsic.shape == (8, 2)
    stored = ledger.record(
        buffer, np.array([1.0, 2.0]), np.array([10.0, 20.0]), np.array([0.5, 0.5]), np.array([2.0, 2.0])
    )
    np.testing.assert_allclose(stored, [20.5, 41.0])
    buffer.add(np.zeros((2, 3)), np.zeros((2, 3)), np.zeros((2, 2)), stored, np.zeros(2), [{}, {}])
    ledger.rewrite_intrinsic(buffer, np.array([0]), np.array([1]), np.array([30.0]))
    np.testing.assert_allclose(buffer.rewards[0], [20.5, 61.0])
    ledger.relabel(buffer)
    np.testing.assert_allclose(buffer.rewards[0], [1.0, 2.0])
    restored = RewardLedger.from_state_dict(ledger.state_dict(buffer))
    for name in RewardLedger.ARRAYS:
        np.testing.assert_array_equal(getattr(restored, name), getattr(ledger, name))
    restored.check_aligned(buffer)
    buffer.add(np.zeros((2, 3)), np.zeros((2, 3)), np.zeros((2, 2)), np.zeros(2), np.zeros(2), [{}, {}])
    with pytest.raises(ValueError, match=r"\(8, 2, 1, False\) does not match the replay buffer's \(8, 2, 2, False\)"):
        restored.check_aligned(buffer)
    with pytest.raises(ValueError, match=r"buffer of \(buffer_size, n_envs\) = \(8, 2\), got one of \(4, 1\)"):
        ledger.relabel(ReplayBuffer(4, OBS, ACTIONS))


def ended_buffer(episodic: bool) -> tuple[ReplayBuffer, RewardLedger]:
    """Two stored transitions of one env, the second a true termination with a task reward of 5."""
    buffer = ReplayBuffer(4, OBS, ACTIONS, n_envs=1)
    ledger = RewardLedger(buffer.buffer_size, buffer.n_envs, episodic=episodic)
    for terminated in (False, True):
        flags = np.array([terminated])
        stored = ledger.record(buffer, np.array([5.0 * terminated]), np.array([2.0]), np.zeros(1), np.ones(1), flags)
        timeout = ledger.stores_as_timeout(flags, np.zeros(1))
        buffer.add(np.zeros((1, 3)), np.zeros((1, 3)), np.zeros((1, 2)), stored, flags, [{"TimeLimit.truncated": t}
                   for t in timeout])  # fmt: skip
    return buffer, ledger


def test_the_one_termination_rule_stores_terminations_as_time_outs_only_without_a_task_part() -> None:
    buffer, ledger = ended_buffer(episodic=False)
    np.testing.assert_array_equal(ledger.stores_as_timeout(np.array([True, True, False]), np.array([0.0, 0.5, 0.0])),
                                  [True, False, False])  # fmt: skip
    assert buffer.timeouts[:2, 0].tolist() == [0.0, 1.0]  # the exploration's termination: a time-out
    ledger.relabel(buffer)  # the task reward: a termination again, with its reward
    assert buffer.timeouts[:2, 0].tolist() == [0.0, 0.0] and buffer.rewards[:2, 0].tolist() == [0.0, 5.0]
    ledger.relabel(buffer, extrinsic_coef=0.0, intrinsic_coef=1.0)  # curiosity alone again: a time-out again
    assert buffer.timeouts[:2, 0].tolist() == [0.0, 1.0] and buffer.rewards[:2, 0].tolist() == [2.0, 2.0]
    ledger.relabel(buffer, extrinsic_coef=0.5, intrinsic_coef=1.0)  # a task part: a termination
    assert buffer.timeouts[:2, 0].tolist() == [0.0, 0.0] and buffer.rewards[:2, 0].tolist() == [2.0, 4.5]
    with pytest.raises(ValueError, match="intrinsic_coef must be a finite number, got nan"):
        ledger.relabel(buffer, extrinsic_coef=0.0, intrinsic_coef=float("nan"))
    assert buffer.rewards[:2, 0].tolist() == [2.0, 4.5] and buffer.timeouts[1, 0] == 0.0  # nothing changed

    episodic_buffer, episodic_ledger = ended_buffer(episodic=True)
    assert episodic_buffer.timeouts[1, 0] == 0.0
    episodic_ledger.relabel(episodic_buffer, extrinsic_coef=0.0, intrinsic_coef=1.0)
    assert episodic_buffer.timeouts[1, 0] == 0.0  # episodic: terminations stay terminations


def test_the_ledger_saves_its_rule_and_reads_older_files_as_non_episodic() -> None:
    buffer, ledger = ended_buffer(episodic=True)
    state = ledger.state_dict(buffer)
    assert RewardLedger.from_state_dict(state).episodic is True
    del state["episodic"]  # a ledger saved before the rule was saved: every such ledger was non-episodic
    assert RewardLedger.from_state_dict(state).episodic is False


@pytest.mark.parametrize("n_steps", [0, 2, 5], ids=["empty", "part-filled", "wrapped"])
def test_the_ledger_saves_its_filled_rows_and_reads_whole_arrays(n_steps: int) -> None:
    buffer = ReplayBuffer(4, OBS, ACTIONS, n_envs=1)
    ledger = RewardLedger(buffer.buffer_size, buffer.n_envs)
    for step in range(n_steps):
        stored = ledger.record(buffer, np.array([step]), np.array([2.0 * step]), np.ones(1), np.ones(1), np.ones(1))
        buffer.add(np.zeros((1, 3)), np.zeros((1, 3)), np.zeros((1, 2)), stored, np.zeros(1), [{}])
    state = ledger.state_dict(buffer)
    rows = min(n_steps, 4)
    assert all(len(state[name]) == rows for name in RewardLedger.ARRAYS)
    # A ledger saved before, with the whole arrays, reads the same.
    whole = {**state, **{name: th.from_numpy(getattr(ledger, name).copy()) for name in RewardLedger.ARRAYS}}
    for restored in (RewardLedger.from_state_dict(state), RewardLedger.from_state_dict(whole)):
        for name in RewardLedger.ARRAYS:
            np.testing.assert_array_equal(getattr(restored, name), getattr(ledger, name))
        restored.check_aligned(buffer)
