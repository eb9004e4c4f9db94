"""MiniTouch v3: v2 with the reference's touch observation, finger sign and Pick-up shapes (issue 43)."""

from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import minitouch_envs
from minitouch_envs import assets
from minitouch_envs.env import REFERENCE_TABLE_BASE, UNCLIPPED_FORCE_BOUND
from minitouch_envs.scripted import run_episode

TASK_NAMES = ("Playing", "Pushing", "Opening", "Picking")


def _make(env_id: str, **kwargs: object) -> gym.Env:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)  # gym.make says that v2 is out of date
        return gym.make(env_id, **kwargs)


def test_every_v2_id_has_a_v3_id_of_the_same_task_and_variant():
    v2 = [env_id for env_id in minitouch_envs.ENV_IDS if env_id.endswith("-v2")]
    assert len(v2) == 20
    for env_id in v2:
        v3 = env_id[:-1] + "3"
        assert v3 in minitouch_envs.ENV_IDS
        spec2, spec3 = gym.spec(env_id).kwargs, gym.spec(v3).kwargs
        assert (spec2["version"], spec3["version"]) == ("v2", "v3")
        assert {k: v for k, v in spec2.items() if k != "version"} == {k: v for k, v in spec3.items() if k != "version"}
    assert sorted(minitouch_envs.LATEST_IDS) == sorted(
        env_id for env_id in minitouch_envs.ENV_IDS if env_id.endswith("-v3") and "State" not in env_id
    )


@pytest.mark.parametrize("env_id", ["MiniTouch/Opening-v3", "MiniTouch/PickingState-v3"])
def test_v3_passes_both_checkers(env_id: str):
    env = _make(env_id)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # an unbounded space would warn: the bound is finite
        check_env(env.unwrapped, skip_render_check=True)
        sb3_check_env(env.unwrapped, warn=True)
    env.close()


def test_the_observed_touch_is_unclipped_on_v3_and_info_keeps_the_clipped_reading():
    env = _make("MiniTouch/OpeningState-v3")
    inner = env.unwrapped
    space = env.observation_space["touch"]
    assert np.all(space.high[5:] == UNCLIPPED_FORCE_BOUND) and np.all(space.low[5:] == -UNCLIPPED_FORCE_BOUND)
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    largest_observed, largest_info = 0.0, 0.0
    for _ in range(80):
        obs, _, terminated, truncated, info = env.step(rng.uniform(-1, 1, env.action_space.shape).astype(np.float32))
        forces = obs["touch"][5:]
        np.testing.assert_array_equal(forces, inner._forces.astype(np.float32))  # the raw reading
        np.testing.assert_array_equal(info["force_torque"], np.clip(inner._forces, -50, 50).astype(np.float32))
        largest_observed = max(largest_observed, float(np.abs(forces).max()))
        largest_info = max(largest_info, float(np.abs(info["force_torque"]).max()))
        if terminated or truncated:
            env.reset()
    assert largest_observed > 100.0  # the door and the table push back with hundreds of newtons at times
    assert largest_info <= 50.0
    env.close()


@pytest.mark.parametrize(("env_id", "touch_clip", "bound"), [
    ("MiniTouch/OpeningState-v3", True, 50.0),
    ("MiniTouch/PickingState-v3", True, 200.0),
    ("MiniTouch/OpeningState-v2", None, 50.0),
    ("MiniTouch/OpeningState-v2", False, UNCLIPPED_FORCE_BOUND),
])  # fmt: skip
def test_touch_clip_chooses_the_observations_bound(env_id: str, touch_clip: bool | None, bound: float):
    env = _make(env_id, touch_clip=touch_clip)
    assert env.unwrapped.touch_clip is (touch_clip if touch_clip is not None else True)
    assert np.all(env.observation_space["touch"].high[5:] == np.float32(bound))
    env.reset(seed=0)
    inner = env.unwrapped
    inner._forces = np.array([400.0, -3900.0, 0.98, 10.0, -250.0, 60.0])
    observed = inner._observation()["touch"][5:]
    np.testing.assert_array_equal(observed, np.clip(inner._forces, -bound, bound).astype(np.float32))
    env.close()


@pytest.mark.parametrize("bad", ["yes", 1, 0.0])
def test_a_bad_touch_clip_is_refused(bad: object):
    with pytest.raises(ValueError, match="touch_clip"):
        minitouch_envs.MiniTouchEnv(task="playing", version="v3", obs_mode="state", touch_clip=bad)


def _finger_openings(env_id: str, commands: list[float]) -> list[float]:
    env = _make(env_id)
    env.reset(seed=0)
    action = np.zeros(env.action_space.shape, dtype=np.float32)
    openings = []
    for command in commands:
        action[3] = command
        obs, *_ = env.step(action)
        openings.append(float(obs["touch"][3]))
    env.close()
    return openings


def test_opening_v3_closes_its_fingers_on_a_positive_command_as_the_reference_v2_opens_them():
    commands = [1.0] * 4 + [-1.0] * 4
    v2, v3 = (
        _finger_openings("MiniTouch/OpeningState-v2", commands),
        _finger_openings("MiniTouch/OpeningState-v3", commands),
    )
    assert v2[3] > 0.9 and v2[-1] < v2[3] - 0.2  # v2: +1 opens, -1 closes
    assert v3[3] < 0.05 and v3[-1] > 0.3  # v3: +1 closes (they start closed), -1 opens
    # Between the latches (|command| <= 0.6) both hold the last state.
    held = _finger_openings("MiniTouch/OpeningState-v3", [-1.0] * 4 + [0.5] * 3)
    assert held[-1] >= held[3]


def test_v3_is_v2_but_for_the_touch_clip_and_the_fingers_sign():
    # Same seed, v3's finger command the negative of v2's and its touch clipped: every observation, reward and
    # info value equal, on the task whose fingers are discretised.
    v2 = _make("MiniTouch/OpeningState-v2")
    v3 = _make("MiniTouch/OpeningState-v3", touch_clip=True)
    obs2, _ = v2.reset(seed=3)
    obs3, _ = v3.reset(seed=3)
    rng = np.random.default_rng(1)
    for _ in range(60):
        action = rng.uniform(-1, 1, v2.action_space.shape).astype(np.float32)
        flipped = action.copy()
        flipped[3] = -action[3]
        obs2, reward2, terminated2, _, info2 = v2.step(action)
        obs3, reward3, terminated3, _, info3 = v3.step(flipped)
        for key in obs2:
            np.testing.assert_array_equal(obs2[key], obs3[key])
        assert (reward2, terminated2) == (reward3, terminated3)
        np.testing.assert_array_equal(info2["force_torque"], info3["force_torque"])
    v2.close()
    v3.close()


def test_pick_up_v3_draws_the_references_100_shapes():
    reference = assets.object_indices("reference")
    assert reference == list(range(0, 1000, 10))  # the folders whose name ends in 0 (grasp.py, test=True)
    env = _make("MiniTouch/PickingState-v3")
    assert env.unwrapped.task.object_set == "reference"
    drawn = set()
    for seed in range(12):
        _, info = env.reset(seed=seed)
        drawn.add(info["object_index"])
    assert drawn <= set(reference) and len(drawn) > 6
    env.close()
    v2 = _make("MiniTouch/PickingState-v2")
    assert v2.unwrapped.task.object_set == "all" and len(v2.unwrapped.task.object.indices) == 999
    v2.close()


def test_the_v3_unseen_split_is_800_and_200_on_the_references_folders():
    train, test = assets.object_indices("train", "reference"), assets.object_indices("test", "reference")
    assert len(train) == 799 and len(test) == 200 and not set(train) & set(test)  # 168 is in the training folders
    assert set(assets.object_indices("reference")) <= set(test)  # never trained on what the reference tests on
    assert test[:3] == [0, 5, 10] and all(index % 5 == 0 for index in test)
    assert sorted(train + test) == assets.object_indices("all")
    # v1's split is unchanged (the -v0 to -v2 ids).
    assert assets.object_indices("test") == [i for i in range(1000) if i % 5 == 4]
    for variant, indices in (("Unseen", train), ("UnseenTest", test)):
        env = _make(f"MiniTouch/Picking{variant}State-v3")
        assert env.unwrapped.task.object.indices == indices
        env.close()
    with pytest.raises(ValueError, match="split"):
        assets.object_indices("test", "v3")


def test_the_scripted_opening_solver_follows_the_sign():
    result = run_episode("MiniTouch/Opening-v3", seed=0)
    assert result["success"], result["info"]


@pytest.mark.parametrize("env_id", ["MiniTouch/Playing-v3", "MiniTouch/Opening-v3"])
def test_the_textured_table_backdrop_renders_the_same_pixels_as_the_table_itself(env_id: str):
    env = _make(env_id)
    env.reset(seed=4)
    inner = env.unwrapped
    sim = inner.sim
    frames = {size: sim.render(size, size, inner._view, inner._projection) for size in (84, 128)}
    # The reference's table itself in the scene (collisions off, so nothing else changes), the backdrop off.
    table = sim.client.loadURDF(
        str(assets.data_path() / "table" / "table.urdf"), basePosition=list(REFERENCE_TABLE_BASE), useFixedBase=True
    )
    sim.client.setCollisionFilterGroupMask(table, -1, 0, 0)
    sim._textured = None
    for size, with_backdrop in frames.items():
        np.testing.assert_array_equal(sim.render(size, size, inner._view, inner._projection), with_backdrop)
    env.close()


def test_v3_frames_show_the_textured_table_and_v2s_do_not():
    frames = {}
    for version in ("v2", "v3"):
        env = _make(f"MiniTouch/Playing-{version}")
        obs, _ = env.reset(seed=0)
        frames[version] = obs["image"][0].astype(float)
        env.close()
    corner = (slice(60, 84), slice(0, 30))  # table only, away from the arm and the cube
    assert frames["v2"][corner].std() == 0.0  # v2: a flat grey table
    assert frames["v3"][corner].std() > 1.0  # v3: the wood texture
    assert frames["v3"][corner].mean() > frames["v2"][corner].mean() + 20  # and about 30 grey levels lighter


def test_the_v3_state_ids_render_no_camera(monkeypatch: pytest.MonkeyPatch):
    env = _make("MiniTouch/OpeningState-v3")
    inner = env.unwrapped

    def no_camera(*args: object, **kwargs: object) -> None:
        raise AssertionError("obs_mode='state' rendered a camera image")

    monkeypatch.setattr(inner.sim, "render", no_camera)
    env.reset(seed=0)
    env.step(env.action_space.sample())
    env.close()
