"""Two-phase runs of every algorithm the plugin serves: SAC's phases for TD3, PPO, A2C, DQN and QR-DQN."""

from __future__ import annotations

import json

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from stable_baselines3 import A2C, DQN, PPO, TD3
from test_sb3_toc_stop import request_stop_at

from sb3_toc.lab import RunStopped
from sb3_toc.lab.algorithms import ALGORITHMS, algorithm_names
from sb3_toc.lab.cli import main
from sb3_toc.lab.evaluation import evaluate_run
from sb3_toc.lab.phases import TwoPhaseRun
from sb3_toc.lab.plotting import load_run
from sb3_toc.lab.presets import CPU_PRESET, resolve_config
from sb3_toc.lab.spec import RunSpec, run_name
from sb3_toc.lab.two_phase import explore_then_adapt
from sb3_toc.sac import ImageTouchExtractor

SMALL_NETWORKS = {
    "policy.net_arch": [32, 32],
    "curiosity.features_dim": 16,
    "curiosity.hidden_dims": [32, 32],
    "callback.learning_starts": 40,
    "callback.batch_size": 16,
    "torch.num_threads": 1,
}
#: Each algorithm's settings, sized for a few hundred steps.
TINY = {
    "td3": {"td3.buffer_size": 400, "td3.learning_starts": 40, "td3.batch_size": 16},
    "ppo": {"ppo.n_steps": 32, "ppo.batch_size": 16, "ppo.n_epochs": 2},
    "a2c": {"a2c.n_steps": 8},
    "dqn": {"dqn.buffer_size": 400, "dqn.learning_starts": 40, "dqn.batch_size": 16, "dqn.target_update_interval": 50},
    "qrdqn": {"qrdqn.buffer_size": 400, "qrdqn.learning_starts": 40, "qrdqn.batch_size": 16},
}
CLASSES = {"td3": TD3, "ppo": PPO, "a2c": A2C, "dqn": DQN}
#: A small env each algorithm's actions fit.
ENVS = {"td3": "Pendulum-v1", "ppo": "CartPole-v1", "a2c": "Pendulum-v1", "dqn": "CartPole-v1", "qrdqn": "CartPole-v1"}


def tiny_run(run_dir, algo: str, method: str, explore: int = 128, total: int = 192, **overrides) -> TwoPhaseRun:
    spec = RunSpec(
        env=ENVS[algo],
        algo=algo,
        method=method,
        explore_steps=explore,
        total_steps=total,
        overrides={**SMALL_NETWORKS, **TINY[algo], **overrides},
        env_kwargs={"max_episode_steps": 32} if ENVS[algo] == "Pendulum-v1" else {},
    )
    return TwoPhaseRun(spec, run_dir, checkpoint_freq=1_000, device="cpu")


@pytest.mark.parametrize("algo", ["td3", "ppo", "a2c", "dqn"])
def test_each_algorithm_explores_with_curiosity_then_adapts_with_its_own_learning_rate(tmp_path, algo) -> None:
    run = tiny_run(tmp_path / "run", algo, "icm", **{f"{algo}.learning_rate": 1e-3, "adapt.learning_rate": 2e-4})
    model = run.train()
    assert type(model) is CLASSES[algo] and model.num_timesteps == 192
    # The downstream learning rate is adapt's, in the schedule and in the optimizer the last update used.
    assert model.lr_schedule(1.0) == pytest.approx(2e-4)
    optimizer = model.actor.optimizer if algo == "td3" else model.policy.optimizer
    assert all(group["lr"] == pytest.approx(2e-4) for group in optimizer.param_groups)
    config = json.loads(run.path("config.json").read_text())
    assert config["algo"] == algo and set(config["resolved"]) == {
        algo,
        "policy",
        "curiosity",
        "callback",
        "adapt",
        "torch",
    }
    phases = [line.split(",")[0] for line in run.path("metrics.csv").read_text().splitlines()[1:]]
    assert "explore" in phases and "adapt" in phases
    off_policy = not ALGORITHMS[algo].on_policy
    for folder in ("switch", "checkpoint"):
        assert run.path(folder, "replay_buffer.pkl").exists() == off_policy, folder
    assert run.path("switch", "curiosity.pt").exists()
    # The final model loads and plays: evaluate reads the algorithm from config.json.
    figures = evaluate_run(run.run_dir, episodes=1, device="cpu")
    assert figures["episodes"] == 1 and figures["mean_episode_steps"] >= 1
    assert load_run(run.run_dir).method == f"{algo}-icm"  # reports and plots keep it apart from SAC + ICM


def test_an_off_policy_switch_relabels_the_buffer_with_the_task_reward(tmp_path) -> None:
    run = tiny_run(tmp_path / "run", "dqn", "rnd")
    run.run_dir.mkdir()
    run.explore()
    explored = run.model.replay_buffer.rewards[:128, 0].copy()
    task = run.curiosity_callback.rewards.extrinsic[:128, 0].copy()
    assert np.all(task == 1.0) and not np.allclose(explored, task)  # CartPole pays 1 a step; exploration its novelty
    run.adapt()
    assert np.array_equal(run.model.replay_buffer.rewards[:128, 0], task)


@pytest.mark.skipif("qrdqn" not in algorithm_names(), reason="QR-DQN needs sb3-contrib")
def test_qrdqn_trains_both_phases_plain(tmp_path) -> None:
    from sb3_contrib import QRDQN

    model = tiny_run(tmp_path / "run", "qrdqn", "qrdqn").train()
    assert type(model) is QRDQN and model.num_timesteps == 192


def test_an_off_policy_algorithm_resumes_a_stopped_run_to_the_uninterrupted_one(tmp_path, monkeypatch) -> None:
    # A checkpoint is taken where a collection starts: with one step per collection, at the first episode end.
    every_step = {"dqn.train_freq": 1}
    reference = tiny_run(tmp_path / "reference", "dqn", "icm", **every_step).train()
    with monkeypatch.context() as patch:
        request_stop_at(patch, 60)
        with pytest.raises(RunStopped) as stopped:
            tiny_run(tmp_path / "stopped", "dqn", "icm", **every_step).train()
    assert stopped.value.exact  # one env: the checkpoint waited for an episode's end
    model = tiny_run(tmp_path / "stopped", "dqn", "icm", **every_step).train(resume=True)
    assert model.num_timesteps == 192
    expected = (tmp_path / "reference" / "metrics.csv").read_bytes()
    assert (tmp_path / "stopped" / "metrics.csv").read_bytes() == expected
    for name, value in reference.policy.state_dict().items():
        assert th.equal(model.policy.state_dict()[name], value), name


def test_an_on_policy_run_resumes_a_stopped_run_to_its_end(tmp_path, monkeypatch) -> None:
    with monkeypatch.context() as patch:
        request_stop_at(patch, 40)
        with pytest.raises(RunStopped) as stopped:
            tiny_run(tmp_path / "run", "ppo", "rnd").train()
    run = tiny_run(tmp_path / "run", "ppo", "rnd")
    state = run.checkpoint_state()
    # Checkpoints are taken when a rollout starts, after the previous one's update: a whole number of rollouts.
    assert state["num_timesteps"] == stopped.value.num_timesteps and state["num_timesteps"] % 32 == 0
    assert "replay_buffer.pkl" not in state["files"] and "buffer_pos" not in state
    with pytest.warns(UserWarning, match="holds no random_state.json") if not stopped.value.exact else _nothing():
        model = run.train(resume=True)
    assert model.num_timesteps == 192
    steps = [int(line.split(",")[1]) for line in run.path("metrics.csv").read_text().splitlines()[1:]]
    assert steps == sorted(steps) and steps[-1] <= 192


class _nothing:
    def __enter__(self) -> None:
        return None

    def __exit__(self, *exc) -> None:
        return None


def test_on_policy_curiosity_uses_two_value_heads_when_the_callback_is_non_episodic(tmp_path) -> None:
    run = tiny_run(tmp_path / "two", "ppo", "icm")
    run.run_dir.mkdir()
    run.explore()
    assert run.curiosity_callback.critic is not None and not run.curiosity_callback.episodic
    run = tiny_run(tmp_path / "one", "ppo", "icm", **{"callback.episodic": True})
    run.run_dir.mkdir()
    run.explore()
    assert run.curiosity_callback.critic is None and run.curiosity_callback.episodic


def test_refusals_name_the_bad_value_and_what_is_accepted(tmp_path) -> None:
    with pytest.raises(ValueError, match=r"not a whole number of PPO rollouts of 32 env steps.*use 96 or 128"):
        tiny_run(tmp_path / "a", "ppo", "rnd", explore=100)
    with pytest.raises(ValueError, match="Discrete action space, but TD3 takes Box actions: use --algo ppo or a2c"):
        TwoPhaseRun(
            RunSpec(env="CartPole-v1", algo="td3", method="td3", explore_steps=50, total_steps=100), tmp_path / "b"
        ).validate()
    with pytest.raises(ValueError, match="Box action space, but DQN takes Discrete actions"):
        TwoPhaseRun(
            RunSpec(env="Pendulum-v1", algo="dqn", method="dqn", explore_steps=50, total_steps=100), tmp_path / "c"
        ).validate()
    with pytest.raises(ValueError, match="method 'sac' is plain SAC, but the run's algo is 'ppo': give method 'ppo'"):
        RunSpec(env="CartPole-v1", algo="ppo", method="sac").check()
    with pytest.raises(ValueError, match="unknown algo 'ddpg': accepted are \\['sac', 'td3', 'ppo', 'a2c', 'dqn'"):
        RunSpec(env="CartPole-v1", algo="ddpg", method="rnd").check()
    with pytest.raises(ValueError, match=r"'sac.batch_size' is SAC's, but the run's algo is 'ppo'.*'ppo.batch_size'"):
        resolve_config("cpu", {"sac.batch_size": 8}, algo="ppo")
    with pytest.raises(ValueError, match=r"'adapt.ent_coef' is SAC's entropy coefficient; the run's algo is 'dqn'"):
        resolve_config("cpu", {"adapt.ent_coef": 0.1}, algo="dqn")
    with pytest.raises(ValueError, match=r"bad configuration value ppo.n_steps=0"):
        resolve_config("cpu", {"ppo.n_steps": 0}, algo="ppo")
    with pytest.raises(ValueError, match="env wrapper 'nowhere:Wrapper' cannot be imported"):
        RunSpec(env="CartPole-v1", algo="ppo", method="ppo", env_wrappers=["nowhere:Wrapper"]).check()


def test_a_config_written_before_runs_named_an_algorithm_is_read_as_sac(tmp_path) -> None:
    spec = RunSpec(env="CartPole-v1", algo="sac", method="sac", explore_steps=50, total_steps=100)
    run = TwoPhaseRun(spec, tmp_path / "run")
    run.run_dir.mkdir()
    old = {key: value for key, value in run.config.items() if key not in ("algo", "env_wrappers")}
    run.path("config.json").write_text(json.dumps(old))
    assert run.config_differences() == []
    ppo = TwoPhaseRun(
        RunSpec(**{**spec.__dict__, "algo": "ppo", "method": "ppo", "explore_steps": 2048, "total_steps": 4096}),
        run.run_dir,
    )
    assert "algo" in ppo.config_differences()


def test_the_presets_hold_every_algorithm_and_sac_runs_keep_their_configuration() -> None:
    sac = resolve_config("cpu")
    assert list(sac) == ["sac", "policy", "curiosity", "callback", "adapt", "torch"]
    assert sac["adapt"] == {"ent_coef": 0.01, "learning_rate": 3e-4}  # as before runs named an algorithm
    td3 = resolve_config("cpu", algo="td3")["td3"]
    # TD3 takes the preset's SAC values where they mean the same.
    for key in ("learning_rate", "buffer_size", "batch_size", "learning_starts", "train_freq", "gamma", "tau"):
        assert td3[key] == sac["sac"][key], key
    ppo = resolve_config("paper", algo="ppo")
    assert ppo["ppo"]["n_steps"] == 2048 and ppo["adapt"] == {"learning_rate": None}
    assert set(CPU_PRESET.algorithms) == {"td3", "ppo", "a2c", "dqn", "qrdqn"}
    assert run_name("CartPole-v1", "rnd", 3, "ppo") == "CartPole-v1__ppo-rnd__3"
    assert run_name("CartPole-v1", "ppo", 3, "ppo") == "CartPole-v1__ppo__3"
    assert run_name("MiniTouch/Opening-v3", "toc", 0) == "Opening-v3__toc__0"


def test_the_policy_encoder_fits_an_image_too_small_for_the_papers_kernels() -> None:
    space = gym.spaces.Box(0, 255, (3, 7, 7), np.uint8)
    extractor = ImageTouchExtractor(space, cnn_output_dim=24)
    assert extractor(th.rand(2, 3, 7, 7)).shape == (2, 24)


def test_the_command_line_trains_ppo_with_rnd_on_minigrid_images(tmp_path, capsys) -> None:
    pytest.importorskip("minigrid")
    argv = [
        "train", "--algo", "ppo", "--method", "rnd", "--env", "MiniGrid-Empty-5x5-v0", "--env-module", "minigrid",
        "--env-wrapper", "minigrid.wrappers:ImgObsWrapper", "--explore-steps", "64", "--total-steps", "128",
        "--set", "ppo.n_steps=32", "--set", "ppo.batch_size=16", "--set", "callback.learning_starts=32",
        "--set", "policy.net_arch=[32]", "--set", "torch.num_threads=1", "--logdir", str(tmp_path), "--no-progress-bar",
    ]  # fmt: skip
    assert main(argv) == 0
    run_dir = tmp_path / "MiniGrid-Empty-5x5-v0__ppo-rnd__0"
    assert f"run folder: {run_dir}" in capsys.readouterr().out
    config = json.loads((run_dir / "config.json").read_text())
    assert config["env_wrappers"] == ["minigrid.wrappers:ImgObsWrapper"] and config["algo"] == "ppo"
    assert PPO.load(run_dir / "final" / "model.zip", device="cpu").num_timesteps == 128
    assert main(["evaluate", str(run_dir), "--episodes", "1"]) == 0
    assert main(["presets", "cpu", "--algo", "ppo"]) == 0
    printed = capsys.readouterr().out
    assert "[cpu] (algo ppo)" in printed and "ppo.n_steps = 2048" in printed and "sac." not in printed


def test_explore_then_adapt_takes_the_algorithm(tmp_path) -> None:
    model = explore_then_adapt(
        "CartPole-v1", tmp_path / "run", algo="a2c", method="a2c", explore_steps=16, total_steps=32, preset="cpu",
        overrides={"a2c.n_steps": 8, "policy.net_arch": [16]}, device="cpu",
    )  # fmt: skip
    assert type(model) is A2C and model.num_timesteps == 32


def test_a_sweep_grid_takes_the_algorithm_as_a_key() -> None:
    from sb3_toc.lab.sweep import load_sweep

    plan = load_sweep(
        {
            "name": "algos",
            "grid": {"env": ["CartPole-v1"], "algo": ["ppo", "dqn"], "method": ["rnd"], "seed": [0]},
            "explore_steps": 2048,
            "total_steps": 4096,
        }
    )
    assert [(run.name, run.spec.algo) for run in plan.runs] == [
        ("CartPole-v1__ppo-rnd__0", "ppo"),
        ("CartPole-v1__dqn-rnd__0", "dqn"),
    ]


def test_the_memory_check_names_the_algorithms_own_buffer() -> None:
    from sb3_toc.lab.memory import check_memory, run_memory

    observations, actions = gym.spaces.Box(-1, 1, (4,), np.float32), gym.spaces.Discrete(2)
    machine = (2 * 10**9, 4 * 10**9)  # available, largest allocation
    config = resolve_config("cpu", {"dqn.buffer_size": 900_000_000}, algo="dqn")
    memory = run_memory(observations, actions, config, 200, 1, 0)
    with pytest.raises(
        ValueError, match=r"dqn.buffer_size allocates .* GB for its replay buffer.*lower dqn.buffer_size"
    ):
        check_memory(memory, 200, 1, machine)
    config = resolve_config("cpu", {"policy.net_arch": [60_000, 60_000]}, algo="ppo")
    memory = run_memory(observations, actions, config, 4096, 1, 0)
    assert memory.buffer_filled == memory.buffer_capacity  # the rollout buffer: n_steps x n_envs, whatever the steps
    with pytest.raises(ValueError, match=r"rollout buffer \(ppo.n_steps x --n-envs\).*make the networks smaller"):
        check_memory(memory, 4096, 1, machine)


@pytest.mark.parametrize("algo", algorithm_names())
def test_every_setting_has_a_line_of_help_that_presets_prints(algo, capsys) -> None:
    from sb3_toc.lab.presets import GROUPS

    assert main(["presets", "state", "--algo", algo]) == 0
    printed = capsys.readouterr().out.splitlines()
    config = resolve_config("state", algo=algo)
    for group, values in config.items():
        help_lines = GROUPS[group].help()
        assert set(values) <= set(help_lines), group  # adapt.ent_coef is SAC's alone
        for key, value in values.items():
            assert help_lines[key].strip(), f"{group}.{key}"
            assert f"{group}.{key} = {json.dumps(value)}  # {help_lines[key]}" in printed
    with pytest.raises(ValueError, match=r"in \[0, 1\] \(ppo.gae_lambda: GAE.s lambda \(1: plain returns\)\)"):
        resolve_config("state", {"ppo.gae_lambda": 2.0}, algo="ppo")


def test_train_help_lists_every_setting_of_the_schema(capsys) -> None:
    """``train --help`` names every group's keys, and its curiosity options take their help from the schema."""
    from sb3_toc.lab.schema import GROUPS, CuriositySettings

    with pytest.raises(SystemExit) as stop:
        main(["train", "--help"])
    assert stop.value.code == 0
    text = " ".join(capsys.readouterr().out.split())  # argparse wraps the options' help
    settings = text[text.index("settings (--set GROUP.KEY=VALUE") :]
    for name, group in GROUPS.items():
        keys = settings[settings.index(f" {name}: ") + len(name) + 3 :].split(": ")[0]
        for key in group.help():
            assert key in keys.replace(",", " ").split(), f"{name}.{key}"
    assert " ".join(CuriositySettings.help()["forward_weight"].split()) in text
    assert " ".join(CuriositySettings.help()["features"].split()) in text
