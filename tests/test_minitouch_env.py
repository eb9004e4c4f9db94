import os
import shutil
import subprocess
import sys
import time
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env
from stable_baselines3.common.env_util import make_vec_env

import minitouch_envs
from minitouch_envs.scripted import controller_for

BASE_IDS = ["MiniTouch/Playing-v1", "MiniTouch/Pushing-v1", "MiniTouch/Opening-v1", "MiniTouch/Picking-v1"]


def test_env_ids_registered():
    assert {env_id.replace("-v1", "-v3") for env_id in BASE_IDS} <= set(minitouch_envs.LATEST_IDS)
    for version, kwargs in minitouch_envs.VERSIONS.items():
        for name in ("Playing", "Pushing", "Picking"):
            for variant in ("", "Unseen", "UnseenTest"):
                env_id = f"MiniTouch/{name}{variant}-{version}"
                assert env_id in minitouch_envs.ENV_IDS
                assert {key: gym.spec(env_id).kwargs[key] for key in kwargs} == kwargs
    assert len(minitouch_envs.ENV_IDS) - len(minitouch_envs.STATE_IDS) == 4 * len(minitouch_envs.LATEST_IDS) == 40
    for env_id in minitouch_envs.ENV_IDS:
        assert gym.spec(env_id).max_episode_steps == 200


@pytest.mark.parametrize(
    "env_id",
    [
        *minitouch_envs.LATEST_IDS,
        *(env_id.replace("-v1", "-v2") for env_id in BASE_IDS),
        *BASE_IDS,
        *(env_id.replace("-v1", "-v0") for env_id in BASE_IDS),
    ],
)
def test_checkers_pass(env_id):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)  # v0 is out of date, and gym.make says so
        env = gym.make(env_id, render_mode="rgb_array")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # the headless fall-back of render_mode="human"
        check_env(env.unwrapped)
    env.close()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        env = gym.make(env_id)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # SB3's checker only warns: any warning is a failure here
        sb3_check_env(env, warn=True)
    env.close()


@pytest.mark.parametrize("env_id", BASE_IDS)
def test_spaces(env_id):
    env = gym.make(env_id)
    space = env.observation_space
    assert space["image"].shape == (1, 84, 84) and space["image"].dtype == np.uint8
    assert space["touch"].shape == (11,) and space["touch"].dtype == np.float32
    assert env.action_space.shape == ((5,) if "Opening" in env_id else (4,))
    assert np.all(env.action_space.low == -1) and np.all(env.action_space.high == 1)
    obs, info = env.reset(seed=0)
    assert space.contains(obs)
    for key in ("is_success", "force_torque", "ee_position", "contact", "table_contact"):
        assert key in info
    assert ("door_angle" if "Opening" in env_id else "object_position") in info
    np.testing.assert_allclose(obs["touch"][:3], info["ee_position"], atol=1e-6)
    env.close()


@pytest.mark.parametrize("env_id", BASE_IDS)
def test_bad_actions_raise(env_id):
    env = gym.make(env_id)
    env.reset(seed=0)
    n = env.action_space.shape[0]
    with pytest.raises(ValueError, match="shape"):
        env.step(np.zeros(n + 1, dtype=np.float32))
    with pytest.raises(ValueError, match="shape"):
        env.step(np.zeros((1, n), dtype=np.float32))
    bad = np.zeros(n, dtype=np.float32)
    bad[1] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        env.step(bad)
    env.close()


@pytest.mark.parametrize("env_id", BASE_IDS)
def test_the_raw_env_refuses_a_step_before_reset(env_id):
    env = gym.make(env_id).unwrapped
    with pytest.raises(gym.error.ResetNeeded, match="reset"):
        env.step(np.zeros(env.action_space.shape, dtype=np.float32))
    env.reset(seed=0)
    env.step(np.zeros(env.action_space.shape, dtype=np.float32))
    env.close()


def test_actions_are_clipped_and_not_modified():
    envs = [gym.make("MiniTouch/Pushing-v1") for _ in range(2)]
    for env in envs:
        env.reset(seed=3)
    big = np.array([5.0, -3.0, 2.0, 9.0], dtype=np.float32)
    kept = big.copy()
    obs_big = envs[0].step(big)[0]
    obs_clipped = envs[1].step(np.array([1.0, -1.0, 1.0, 1.0], dtype=np.float32))[0]
    np.testing.assert_array_equal(big, kept)
    np.testing.assert_array_equal(obs_big["touch"], obs_clipped["touch"])
    np.testing.assert_array_equal(obs_big["image"], obs_clipped["image"])


def _rollout(env, seed, n_steps, scripted=False):
    obs, _ = env.reset(seed=seed)
    frames, touches = [obs["image"]], [obs["touch"]]
    rng = np.random.default_rng(seed)
    ctrl = controller_for(env.unwrapped) if scripted else None
    for _ in range(n_steps):
        action = ctrl(env.unwrapped) if ctrl else rng.uniform(-1, 1, env.action_space.shape).astype(np.float32)
        obs, _, terminated, truncated, _ = env.step(action)
        frames.append(obs["image"])
        touches.append(obs["touch"])
        if terminated or truncated:
            break
    return np.array(frames), np.array(touches)


@pytest.mark.parametrize("version", ["v1", "v2"])
@pytest.mark.parametrize("task", ["playing", "pushing", "opening", "picking"])
def test_seeded_replay_is_identical_whatever_came_before(task, version):
    env_id = BASE_IDS[["playing", "pushing", "opening", "picking"].index(task)].replace("-v1", f"-{version}")
    fresh, used = gym.make(env_id), gym.make(env_id)
    _rollout(used, seed=11, n_steps=25, scripted=True)  # a contact-rich history
    for scripted in (False, True):
        frames_a, touch_a = _rollout(fresh, seed=5, n_steps=30, scripted=scripted)
        frames_b, touch_b = _rollout(used, seed=5, n_steps=30, scripted=scripted)
        np.testing.assert_array_equal(frames_a, frames_b)
        np.testing.assert_array_equal(touch_a, touch_b)


def test_different_seeds_give_different_scenes():
    env = gym.make("MiniTouch/Pushing-v1")
    a, _ = env.reset(seed=0)
    b, _ = env.reset(seed=1)
    assert not np.array_equal(a["image"], b["image"])


def test_two_envs_in_one_process_do_not_interfere():
    a, b, reference = (gym.make("MiniTouch/Pushing-v1") for _ in range(3))
    b.reset(seed=2)
    reference.reset(seed=2)
    a.reset(seed=7)
    for _ in range(20):
        a.step(np.array([1.0, 1.0, -1.0, -1.0], dtype=np.float32))
    action = np.array([0.5, -0.5, 0.0, 0.0], dtype=np.float32)
    step_b, step_ref = b.step(action)[0], reference.step(action)[0]
    np.testing.assert_array_equal(step_b["image"], step_ref["image"])
    np.testing.assert_array_equal(step_b["touch"], step_ref["touch"])
    a.close()
    assert b.step(action)[0]["touch"].shape == (11,)  # closing one leaves the others running


def test_dummy_vec_env_with_four_envs():
    vec = make_vec_env("MiniTouch/Picking-v1", n_envs=4, seed=0)
    obs = vec.reset()
    assert obs["image"].shape == (4, 1, 84, 84) and obs["touch"].shape == (4, 11)
    assert len({obs["touch"][i, 0] for i in range(4)}) == 4  # four different scenes
    for _ in range(5):
        obs, rewards, dones, infos = vec.step(np.stack([vec.action_space.sample() for _ in range(4)]))
    assert rewards.shape == (4,) and dones.shape == (4,) and len(infos) == 4
    vec.close()


def test_reset_observation_shows_the_placed_scene():
    env = gym.make("MiniTouch/Playing-v1")
    for seed in (0, 1):
        obs, _ = env.reset(seed=seed)
        inner = env.unwrapped
        now = inner.sim.render(84, 84, inner._view, inner._projection, gray=True)
        np.testing.assert_array_equal(obs["image"][0], now)
        inner.sim.park(inner.task.object_body)
        without_cube = inner.sim.render(84, 84, inner._view, inner._projection, gray=True)
        assert np.sum(now != without_cube) > 5  # the cube is in the returned image


@pytest.mark.parametrize(
    "env_id", ["MiniTouch/Pushing-v1", "MiniTouch/Opening-v1", "MiniTouch/Playing-v2", "MiniTouch/Opening-v2"]
)
def test_table_backdrop_renders_the_same_pixels_as_the_table(env_id):
    env = gym.make(env_id)
    obs, _ = env.reset(seed=4)
    inner = env.unwrapped
    sim = inner.sim
    frames = {size: sim.render(size, size, inner._view, inner._projection) for size in (84, 128)}
    sim._backdrop = None  # draw the real table again
    rgba = sim.client.getVisualShapeData(inner.table)[0][7]
    sim.client.changeVisualShape(inner.table, -1, rgbaColor=[*rgba[:3], 1.0])
    for size, with_backdrop in frames.items():
        with_table = sim.render(size, size, inner._view, inner._projection)
        np.testing.assert_array_equal(with_table, with_backdrop)
    np.testing.assert_array_equal(obs["image"][0], sim.render(84, 84, inner._view, inner._projection, gray=True))
    if inner.version == "v2":  # and the same as with the reference's far plane at 100 m
        camera = inner.task.camera
        view, projection = sim.camera_matrices(
            camera.target, camera.distance, camera.yaw, camera.pitch, camera.fov, camera.near, 100.0
        )
        np.testing.assert_array_equal(obs["image"][0], sim.render(84, 84, view, projection, gray=True))


def test_time_limit_truncates_at_200_steps():
    env = gym.make("MiniTouch/Playing-v1")
    env.reset(seed=0)
    zero = np.zeros(4, dtype=np.float32)
    for step in range(1, 201):
        _, reward, terminated, truncated, _ = env.step(zero)
        assert reward == 0.0 and not terminated
        assert truncated == (step == 200)


def test_render_modes():
    env = gym.make("MiniTouch/Opening-v1", render_mode="rgb_array", render_size=128)
    env.reset(seed=0)
    frame = env.render()
    assert frame.shape == (128, 128, 3) and frame.dtype == np.uint8 and frame.std() > 1
    headless = gym.make("MiniTouch/Pushing-v1")
    headless.reset(seed=0)
    assert headless.render() is None
    with pytest.raises(ValueError, match="render_mode"):
        gym.make("MiniTouch/Pushing-v1", render_mode="Debug")


def test_close_is_idempotent_and_final():
    env = gym.make("MiniTouch/Pushing-v1")
    env.reset(seed=0)
    env.close()
    env.close()
    with pytest.raises(RuntimeError, match="closed"):
        env.unwrapped.step(np.zeros(4, dtype=np.float32))


def test_bad_constructor_arguments():
    with pytest.raises(ValueError, match="accepted"):
        gym.make("MiniTouch/Pushing-v1", task="stacking")
    with pytest.raises(ValueError, match="object_set"):
        gym.make("MiniTouch/Pushing-v1", object_set="validation")
    with pytest.raises(ValueError, match="single cabinet"):
        gym.make("MiniTouch/Opening-v1", object_set="train")


@pytest.mark.parametrize("object_set", ["train", "test"])
def test_unseen_variants_sample_only_their_split(object_set):
    env = gym.make("MiniTouch/PickingUnseen-v1", object_set=object_set)
    allowed = set(minitouch_envs.assets.object_indices(object_set))
    seen = {env.reset(seed=seed)[1]["object_index"] for seed in range(12)}
    assert seen <= allowed and len(seen) > 5


def test_human_mode_without_a_display_warns_and_runs_headless(monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    with pytest.warns(UserWarning, match="needs a display"):
        env = gym.make("MiniTouch/Pushing-v1", render_mode="human")
    obs, _ = env.reset(seed=0)
    assert not env.unwrapped.sim.gui and env.render() is None
    reference, _ = gym.make("MiniTouch/Pushing-v1").reset(seed=0)
    np.testing.assert_array_equal(obs["image"], reference["image"])


_GUI_CHECK = """
import gymnasium as gym, numpy as np, minitouch_envs
env = gym.make("MiniTouch/Pushing-v1", render_mode="human")
obs, _ = env.reset(seed=0)
assert env.unwrapped.sim.gui and env.render() is None
reference, _ = gym.make("MiniTouch/Pushing-v1").reset(seed=0)
assert np.array_equal(obs["image"], reference["image"])  # the GUI draws the real table, not the backdrop
env.close()
env.close()
print("GUI OK")
"""


@pytest.mark.skipif(shutil.which("Xvfb") is None, reason="needs Xvfb for a virtual display")
def test_human_mode_opens_the_gui_and_observes_the_same():
    display = ":87"
    server = subprocess.Popen(["Xvfb", display, "-screen", "0", "640x480x24"], stderr=subprocess.DEVNULL)
    try:
        time.sleep(1.0)
        # In a child process: a GUI that cannot start aborts its process.
        result = subprocess.run(
            [sys.executable, "-c", _GUI_CHECK], env={**os.environ, "DISPLAY": display}, capture_output=True, text=True
        )
        assert result.returncode == 0 and "GUI OK" in result.stdout, result.stderr[-2000:]
    finally:
        server.terminate()
        server.wait()


def test_importing_and_making_an_env_prints_nothing():
    """PyBullet's build banner (stderr) and its "argv[0]=" at each connect (stdout) are silenced."""
    code = (
        "import gymnasium as gym, minitouch_envs\n"
        "env = gym.make('MiniTouch/Playing-v3'); env.reset(seed=0); env.close()\n"
        "print('done')"
    )
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    assert (result.stdout, result.stderr) == ("done\n", "")
