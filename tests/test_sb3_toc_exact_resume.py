"""Exact resumes in the middle of a phase: checkpoints at episode ends, the random state, the env's replayed reset."""

from __future__ import annotations

import json
import random
from dataclasses import replace

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from test_sb3_toc_training import (
    TOUCH_OVERRIDES,
    Killed,
    kill_after_checkpoint_at,
    rewrite_state,
    state_of,
    tiny_spec,
)

from sb3_toc.envs import TouchImageEnv
from sb3_toc.lab import RunSpec, TwoPhaseRun
from sb3_toc.lab.exact_resume import ResetRecorder, jsonable, observation_digest
from sb3_toc.lab.run_folder import RunFolderError

minitouch_envs = pytest.importorskip("minitouch_envs")


def run_on(run_dir, env_fn, n_envs: int = 1, checkpoint_freq: int = 20) -> TwoPhaseRun:
    spec = RunSpec(
        env="TouchImageEnv", method="toc", explore_steps=60, total_steps=100, overrides=TOUCH_OVERRIDES, n_envs=n_envs
    )
    return TwoPhaseRun(spec, run_dir, env_fn=env_fn, checkpoint_freq=checkpoint_freq)


def killed_after_checkpoint(run_dir, env_fn, step: int, monkeypatch, **kwargs) -> TwoPhaseRun:
    with monkeypatch.context() as patch:
        kill_after_checkpoint_at(patch, step)
        with pytest.raises(Killed):
            run_on(run_dir, env_fn, **kwargs).train()
    return run_on(run_dir, env_fn, **kwargs)


@pytest.mark.parametrize("env_id", ["MiniTouch/OpeningState-v2", "MiniTouch/Pushing-v2", "MiniTouch/Pushing-v1"])
def test_minitouch_resets_replay_from_the_recorded_generator(env_id) -> None:
    original = ResetRecorder(gym.make(env_id, max_episode_steps=4))
    original.reset(seed=3)
    for _ in range(9):  # through two episode ends: the last reset continues the generator
        _, _, terminated, truncated, _ = original.step(original.action_space.sample())
        if terminated or truncated:
            expected, _ = original.reset()
    record = json.loads(json.dumps(original.last_reset))  # as random_state.json holds it
    assert record["seed"] is None and record["generator"] is not None
    fresh = ResetRecorder(gym.make(env_id, max_episode_steps=4))
    fresh.reset(seed=11)  # another history before the replay
    fresh.step(fresh.action_space.sample())
    assert fresh.replay_reset(record) is None
    replayed, _ = fresh.reset()
    assert observation_digest(replayed) == observation_digest(expected)
    original.close()
    fresh.close()


def test_a_minitouch_v2_run_resumed_inside_its_exploration_is_the_uninterrupted_run(tmp_path, monkeypatch) -> None:
    spec = replace(tiny_spec(), env="MiniTouch/Pushing-v2")
    reference = TwoPhaseRun(spec, tmp_path / "reference", checkpoint_freq=10)
    reference_model = reference.train()
    with monkeypatch.context() as patch:
        kill_after_checkpoint_at(patch, 40)
        with pytest.raises(Killed):
            TwoPhaseRun(spec, tmp_path / "killed", checkpoint_freq=10).train()
    run = TwoPhaseRun(spec, tmp_path / "killed", checkpoint_freq=10)
    state = run.checkpoint_state()
    assert state["phase"] == "explore" and 40 <= state["num_timesteps"] < 100
    assert "random_state.json" in state["files"]
    model = run.train(resume=True)
    assert run.path("metrics.csv").read_bytes() == reference.path("metrics.csv").read_bytes()
    for name, value in state_of(reference_model).items():
        assert th.equal(state_of(model)[name], value), name


class PythonRandomStart(TouchImageEnv):
    """Starts its episodes from Python's ``random``, which the recorded generator does not replay."""

    def reset(self, *, seed=None, options=None):
        _, info = super().reset(seed=seed, options=options)
        self._position = np.array([random.random(), random.random()]) * 0.8 + 0.1
        return self.render_observation(self._position, self._fingers), info


def test_an_env_whose_reset_is_not_replayed_resumes_with_a_warning(tmp_path, monkeypatch) -> None:
    run = killed_after_checkpoint(tmp_path / "run", PythonRandomStart, 40, monkeypatch)
    assert "random_state.json" in run.checkpoint_state()["files"]
    random.seed(999)  # another process, another state of Python's generator
    with pytest.warns(RuntimeWarning, match="reproducible but not the uninterrupted run's"):
        model = run.train(resume=True)
    assert model.num_timesteps == 100


def test_several_envs_checkpoint_where_due_without_the_random_state(tmp_path, monkeypatch) -> None:
    run = killed_after_checkpoint(tmp_path / "run", TouchImageEnv, 20, monkeypatch, n_envs=2)
    state = run.checkpoint_state()
    assert state["num_timesteps"] == 20 and "random_state.json" not in state["files"]
    with pytest.warns(UserWarning, match="holds no random_state.json .* reproducible but not the uninterrupted"):
        assert run.train(resume=True).num_timesteps == 100


def test_a_checkpoint_waits_for_an_episode_end_at_most_one_interval(tmp_path, monkeypatch) -> None:
    def endless():  # no episode ends before the phase does
        return TouchImageEnv(max_steps=1_000)

    run = killed_after_checkpoint(tmp_path / "run", endless, 20, monkeypatch)
    state = run.checkpoint_state()
    assert state["num_timesteps"] == 40 and "random_state.json" not in state["files"]
    with pytest.warns(UserWarning, match="holds no random_state.json .* reproducible but not the uninterrupted"):
        assert run.train(resume=True).num_timesteps == 100


def test_a_random_state_of_another_version_is_refused_before_anything_is_written(tmp_path, monkeypatch) -> None:
    run = killed_after_checkpoint(tmp_path / "run", TouchImageEnv, 40, monkeypatch)
    checkpoint = run.path("checkpoint")
    (checkpoint / "random_state.json").write_text(json.dumps({"format_version": 99}))
    rewrite_state(checkpoint)  # its size and checksum recorded as they are now: only the content is wrong
    rows = run.path("metrics.csv").read_bytes()
    with pytest.raises(RunFolderError, match=r"random_state\.json has random-state format 99, this version reads 1"):
        run.train(resume=True)
    assert run.path("metrics.csv").read_bytes() == rows


def test_jsonable_and_the_observation_digest() -> None:
    state = np.random.MT19937(5).state
    assert json.loads(json.dumps(jsonable(state)))["state"]["key"] == state["state"]["key"].tolist()
    observation = {"touch": np.zeros((1, 3), np.float32), "image": np.zeros((1, 2), np.uint8)}
    same = {"image": np.zeros((1, 2), np.uint8), "touch": np.zeros((1, 3), np.float32)}
    assert observation_digest(observation) == observation_digest(same)  # the keys' order does not count
    assert observation_digest(observation) != observation_digest({**same, "touch": np.zeros((1, 3), np.float64)})
    assert observation_digest(observation) != observation_digest({**same, "image": np.ones((1, 2), np.uint8)})
