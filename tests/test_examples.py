"""The example scripts run and write what they promise."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parent.parent


def _run(script: str, *args: str) -> str:
    result = subprocess.run(
        [sys.executable, str(ROOT / "examples" / script), *args], capture_output=True, text=True, timeout=600
    )
    assert result.returncode == 0, result.stderr[-2000:]
    return result.stdout


def test_rollout_writes_a_png(tmp_path):
    out = tmp_path / "rollout.png"
    stdout = _run("minitouch_rollout.py", "--env", "MiniTouch/Picking-v3", "--out", str(out))
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "success True" in stdout


def test_rollout_refuses_a_state_id_naming_its_camera_twin():
    command = [sys.executable, str(ROOT / "examples" / "minitouch_rollout.py"), "--env", "MiniTouch/PushingState-v3"]
    result = subprocess.run(command, capture_output=True, text=True, timeout=120)
    assert result.returncode == 2 and "MiniTouch/Pushing-v3 has the same task with its camera" in result.stderr


def test_toc_run_learns_and_writes_tensorboard_scalars_a_table_and_a_picture(tmp_path):
    event_accumulator = pytest.importorskip("tensorboard.backend.event_processing.event_accumulator")
    pytest.importorskip("matplotlib")
    stdout = _run("toc_minitouch.py", "--steps", "440", "--logdir", str(tmp_path))
    assert "TensorBoard logs in" in stdout
    (run_dir,) = list(tmp_path.iterdir())
    accumulator = event_accumulator.EventAccumulator(str(run_dir))
    accumulator.Reload()
    tags = set(accumulator.Tags()["scalars"])
    assert {"curiosity/touch_loss", "curiosity/forward_loss", "curiosity/intrinsic_reward_mean"} <= tags
    assert {"explore/contact_rate", "explore/at_bound_rate", "train/critic_loss"} <= tags
    assert accumulator.Scalars("curiosity/n_updates")[-1].value > 0
    # SAC learned from step 110 (a quarter of the run), one update per 2 env steps: (440 - 110) / 2
    updates = stdout.split("SAC updates: ")[1].split(";")[0]
    assert int(updates) == 165
    episodes = (run_dir / "metrics.csv").read_text().splitlines()[1:]
    assert len(episodes) == 2  # two full 200-step episodes of Playing
    table = {line.split(" | ")[0].strip("| "): line.split(" | ")[1:] for line in stdout.splitlines() if " | " in line}
    early, late = (float(cell.strip(" |")) for cell in table["curiosity forward loss"])
    assert np.isfinite(early) and np.isfinite(late) and early > 0 and late > 0
    assert 0 <= float(table["share of steps at a bound"][0]) <= 1
    assert (run_dir / "summary.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    with np.load(run_dir / "heatmaps_explore.npz") as heatmaps:
        assert heatmaps["hand_early"].sum() == 110 and heatmaps["hand_late"].sum() == 110


def test_toc_run_on_a_state_id_takes_the_state_preset(tmp_path):
    stdout = _run("toc_minitouch.py", "--env", "MiniTouch/OpeningState-v3", "--steps", "240", "--logdir", str(tmp_path))
    # The state preset: one SAC and one curiosity update per env step from step 60 (a quarter of the run).
    assert "SAC updates: 180; curiosity updates: 180; episodes: 1" in stdout
    (run_dir,) = list(tmp_path.iterdir())
    assert run_dir.name.startswith("OpeningState-v3__toc__0__")
    assert len((run_dir / "metrics.csv").read_text().splitlines()) == 2  # header and one 200-step episode


@pytest.mark.parametrize(
    ("env_id", "preset", "message"),
    [
        ("MiniTouch/OpeningState-v3", "cpu", "--preset cpu reads images, but MiniTouch/OpeningState-v3 observes"),
        ("MiniTouch/Opening-v3", "state", "--preset state reads the state vector, but MiniTouch/Opening-v3"),
    ],
)
def test_toc_run_refuses_a_preset_that_cannot_read_the_env(env_id, preset, message):
    script = str(ROOT / "examples" / "toc_minitouch.py")
    command = [sys.executable, script, "--env", env_id, "--preset", preset, "--steps", "8"]
    result = subprocess.run(command, capture_output=True, text=True, timeout=120)
    assert result.returncode == 2 and message in result.stderr


def test_two_phase_pushing_writes_a_run_folder(tmp_path):
    run_dir = tmp_path / "pushing"
    stdout = _run("two_phase_pushing.py", "--explore-steps", "200", "--total-steps", "400", "--run-dir", str(run_dir))
    assert "trained 400 env steps" in stdout
    assert "success_rate:" in stdout
    for name in ("switch/model.zip", "switch/replay_buffer.pkl", "switch/curiosity.pt", "final/model.zip"):
        assert (run_dir / name).exists(), name
    phases = [row.split(",")[0] for row in (run_dir / "metrics.csv").read_text().splitlines()[1:]]
    assert phases[0] == "explore" and phases[-1] == "adapt" and set(phases) == {"explore", "adapt"}


def test_custom_env_trains_curiosity_on_a_gymnasium_env(tmp_path):
    stdout = _run("custom_env.py", "--steps", "800", "--logdir", str(tmp_path))
    assert "rnd on Pendulum-v1: 800 steps" in stdout
    updates = int(stdout.split("steps, ")[1].split(" curiosity updates")[0])
    assert updates == 800 - 500


@pytest.mark.parametrize(("env_id", "steps"), [("Pendulum-v1", 300), ("MiniTouch/Playing-v3", 250)])
def test_rl_zoo3_trains_sac_with_curiosity_from_the_yaml_example(tmp_path, env_id, steps):
    """examples/zoo/sac_curiosity.yml, shrunk, through `python -m rl_zoo3.train` (skipped without rl-zoo3)."""
    pytest.importorskip("rl_zoo3")
    yaml = pytest.importorskip("yaml")
    config = yaml.safe_load((ROOT / "examples" / "zoo" / "sac_curiosity.yml").read_text())
    hyperparams = config[env_id]
    hyperparams.update(n_timesteps=steps, learning_starts=100)
    hyperparams["callback"][0]["sb3_toc.CuriosityCallback"].update(learning_starts=100, batch_size=16)
    if env_id == "Pendulum-v1":
        hyperparams["policy_kwargs"] = "dict(net_arch=[32, 32])"
    conf = tmp_path / "zoo.yml"
    conf.write_text(yaml.safe_dump({env_id: hyperparams}))
    command = [sys.executable, "-m", "rl_zoo3.train", "--algo", "sac", "--env", env_id, "--conf-file", str(conf)]
    command += ["-f", str(tmp_path / "logs"), "--eval-freq", "-1", "--seed", "0", "--log-interval", "1"]
    command += ["--gym-packages", "minitouch_envs"]
    result = subprocess.run(command, capture_output=True, text=True, timeout=600, cwd=tmp_path)
    assert result.returncode == 0, result.stderr[-3000:]
    assert "intrinsic_reward_mean" in result.stdout  # the callback labelled transitions with its module
    (saved,) = (tmp_path / "logs" / "sac").glob("*/*/config.yml")
    assert saved.stat().st_size < 5_000  # the module is built from its name: no pickled module in the config


def _measured(stdout: str) -> list[str]:
    """:return: the lines of what a run measured (its table and counts), without timings, bars and paths"""
    return [line for line in stdout.splitlines() if line.startswith("|") or line.startswith("SAC updates")]


def test_the_examples_are_reproducible_from_their_seed(tmp_path):
    runs = [_run("toc_minitouch.py", "--steps", "220", "--logdir", str(tmp_path / name)) for name in ("a", "b")]
    first, second = ((tmp_path / name).iterdir().__next__() / "metrics.csv" for name in ("a", "b"))
    assert first.read_bytes() == second.read_bytes() and len(first.read_text().splitlines()) == 2
    assert _measured(runs[0]) == _measured(runs[1]) and len(_measured(runs[0])) > 5
    custom = [_run("custom_env.py", "--steps", "700", "--logdir", str(tmp_path / name)) for name in ("c", "d")]
    assert custom[0] == custom[1] and "mean task return" in custom[0]


def test_the_readmes_python_snippet_runs(tmp_path, monkeypatch):
    """The first Python block of the README, as written but for its step counts (60 steps, learning from step 20)."""
    text = (ROOT / "README.md").read_text()
    snippet = text.split("```python\n", 1)[1].split("```", 1)[0]
    assert "model.learn(2_000" in snippet and "learning_starts=500" in snippet
    short = snippet.replace("model.learn(2_000", "model.learn(60").replace("learning_starts=500", "learning_starts=20")
    monkeypatch.chdir(tmp_path)
    namespace: dict = {}
    exec(compile(short, "README.md", "exec"), namespace)
    model = namespace["model"]
    assert model.num_timesteps == 60 and model.replay_buffer.size() == 60
    assert namespace["curiosity"].vision_key == "state"
    rewards = model.replay_buffer.rewards[:60, 0]
    assert np.isfinite(rewards).all() and rewards.std() > 0  # the callback added the curiosity reward


@pytest.mark.parametrize(
    ("algo", "env_id", "packages"), [("ppo", "MiniGrid-DoorKey-5x5-v0", "minigrid"), ("dqn", "MountainCar-v0", None)]
)
def test_rl_zoo3_trains_ppo_and_dqn_with_curiosity_from_the_yaml_examples(tmp_path, algo, env_id, packages):
    """examples/zoo/ppo_curiosity.yml and dqn_curiosity.yml, shrunk, through `python -m rl_zoo3.train`."""
    pytest.importorskip("rl_zoo3")
    yaml = pytest.importorskip("yaml")
    if packages:
        pytest.importorskip(packages)
    config = yaml.safe_load((ROOT / "examples" / "zoo" / f"{algo}_curiosity.yml").read_text())
    hyperparams = config[env_id]
    callback = hyperparams["callback"][0]["sb3_toc.CuriosityCallback"]
    if algo == "ppo":
        hyperparams.update(n_timesteps=512, n_envs=2, n_steps=64, batch_size=64)
        callback.update(learning_starts=128, batch_size=64)
    else:
        hyperparams.update(n_timesteps=300, learning_starts=100, train_freq=4, gradient_steps=1)
        callback.update(learning_starts=100, batch_size=16)
        hyperparams["policy_kwargs"] = "dict(net_arch=[32, 32])"
    conf = tmp_path / "zoo.yml"
    conf.write_text(yaml.safe_dump({env_id: hyperparams}))
    command = [sys.executable, "-m", "rl_zoo3.train", "--algo", algo, "--env", env_id, "--conf-file", str(conf)]
    command += ["-f", str(tmp_path / "logs"), "--eval-freq", "-1", "--seed", "0", "--log-interval", "1"]
    if packages:
        command += ["--gym-packages", packages]
    result = subprocess.run(command, capture_output=True, text=True, timeout=600, cwd=tmp_path)
    assert result.returncode == 0, result.stderr[-3000:]
    assert "intrinsic_reward_mean" in result.stdout  # the callback labelled transitions with its module
    if algo == "ppo":  # RND on PPO: two value heads by default, the intrinsic critic logs its loss
        assert "intrinsic_value_loss" in result.stdout
