"""Two-phase training: the switch files, the reload, the relabelling, checkpoints and resume."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch as th

import sb3_toc.training as training
from sb3_toc import SharedEncoderSAC
from sb3_toc.envs import PointEnv
from sb3_toc.training import RunSpec, TwoPhaseRun, evaluate_run, explore_then_adapt, set_adapt_hyperparameters

minitouch_envs = pytest.importorskip("minitouch_envs")

#: Tiny networks and buffers: a 200-step run takes a few seconds on 2 cores.
TINY_OVERRIDES = {
    "sac.buffer_size": 400,
    "sac.learning_starts": 40,
    "callback.learning_starts": 40,
    "callback.refresh_freq": 50,
    "policy.cnn_channels": [4, 8],
    "policy.cnn_output_dim": 16,
    "policy.net_arch": [32, 32],
    "curiosity.features_dim": 16,
    "curiosity.hidden_dims": [32, 32],
    "curiosity.cnn_channels": [4, 8],
}


def tiny_spec(method: str = "toc", explore: int = 100, total: int = 160, **kwargs) -> RunSpec:
    return RunSpec(
        env="MiniTouch/Pushing-v0",
        method=method,
        explore_steps=explore,
        total_steps=total,
        overrides=dict(TINY_OVERRIDES),
        env_kwargs={"max_episode_steps": 30},
        env_module="minitouch_envs",
        **kwargs,
    )


def state_of(model: SharedEncoderSAC) -> dict[str, th.Tensor]:
    return {name: value.detach().clone() for name, value in model.policy.state_dict().items()}


def test_two_phases_reload_the_switch_model_and_relabel_the_buffer(tmp_path, monkeypatch) -> None:
    run = TwoPhaseRun(tiny_spec(), tmp_path / "run", checkpoint_freq=1_000)
    run.run_dir.mkdir()
    run.explore()
    at_switch = state_of(run.model)
    assert run.model.num_timesteps == 100
    ledger = run.curiosity_callback.rewards
    extrinsic = ledger.extrinsic[:100, 0].copy()
    intrinsic_rewards = run.model.replay_buffer.rewards[:100, 0].copy()
    for name in ("model.zip", "replay_buffer.pkl", "curiosity.pt", "state.json"):
        assert (run.path("switch", name)).exists(), name

    seen = {}
    relabel = training.relabel_with_task_reward

    def spy(model, curiosity_file):
        seen["reloaded"] = state_of(model)
        seen["timesteps"] = model.num_timesteps
        relabel(model, curiosity_file)
        seen["relabelled"] = model.replay_buffer.rewards[:100, 0].copy()

    monkeypatch.setattr(training, "relabel_with_task_reward", spy)
    model = run.adapt()
    assert seen["timesteps"] == 100
    for name, value in at_switch.items():
        assert th.equal(seen["reloaded"][name], value), name
    # The stored rewards were intrinsic (non-zero, varied); after relabelling they are the task rewards.
    assert np.abs(intrinsic_rewards).sum() > 0
    np.testing.assert_array_equal(seen["relabelled"], extrinsic)
    np.testing.assert_array_equal(model.replay_buffer.extrinsic_rewards[:100, 0], extrinsic)
    assert model.num_timesteps == 160
    assert model.ent_coef == 0.01 and model.ent_coef_optimizer is None
    assert model.lr_schedule(1.0) == pytest.approx(3e-4)
    assert (run.path("final", "model.zip")).exists()
    assert json.loads(run.path("checkpoint", "state.json").read_text()) == {"phase": "adapt", "num_timesteps": 160}


def test_sac_method_trains_both_phases_on_the_task_reward(tmp_path) -> None:
    run = TwoPhaseRun(tiny_spec("sac", explore=60, total=100), tmp_path / "run")
    model = run.train()
    assert model.num_timesteps == 100
    assert not run.path("switch", "curiosity.pt").exists()
    np.testing.assert_array_equal(model.replay_buffer.rewards[:100], model.replay_buffer.extrinsic_rewards[:100])


class Killed(RuntimeError):
    pass


def kill_after_checkpoint_at(monkeypatch, step: int) -> None:
    save = TwoPhaseRun.save_checkpoint

    def save_then_kill(self, phase):
        save(self, phase)
        if self.model.num_timesteps >= step:
            raise Killed(f"killed at {self.model.num_timesteps}")

    monkeypatch.setattr(TwoPhaseRun, "save_checkpoint", save_then_kill)


@pytest.mark.parametrize(("kill_at", "phase"), [(50, "explore"), (130, "adapt")])
def test_resume_continues_from_the_last_checkpoint(tmp_path, monkeypatch, kill_at: int, phase: str) -> None:
    with monkeypatch.context() as patch:
        kill_after_checkpoint_at(patch, kill_at)
        with pytest.raises(Killed):
            TwoPhaseRun(tiny_spec(), tmp_path / "run", checkpoint_freq=10).train()
    run = TwoPhaseRun(tiny_spec(), tmp_path / "run", checkpoint_freq=10)
    state = run.checkpoint_state()
    assert state == {"phase": phase, "num_timesteps": kill_at}
    loaded = []
    load = SharedEncoderSAC.load.__func__

    def spy(cls, path, *args, **kwargs):
        model = load(cls, path, *args, **kwargs)
        loaded.append((path.parent.name, model.num_timesteps))
        return model

    monkeypatch.setattr(SharedEncoderSAC, "load", classmethod(spy))
    model = run.train(resume=True)
    assert loaded[0] == ("checkpoint", kill_at)
    assert model.num_timesteps == 160
    rows = (tmp_path / "run" / "metrics.csv").read_text().splitlines()
    assert rows[0].startswith("phase,timestep")
    assert len([row for row in rows if row.startswith("phase")]) == 1  # one header: the resumed run appended


def test_refuses_an_existing_run_folder_and_a_changed_configuration(tmp_path) -> None:
    spec = tiny_spec("sac", explore=20, total=40)
    TwoPhaseRun(spec, tmp_path / "run").train()
    with pytest.raises(FileExistsError, match="already holds a run"):
        TwoPhaseRun(spec, tmp_path / "run").train()
    with pytest.raises(ValueError, match="differing: \\['seed'\\]"):
        TwoPhaseRun(tiny_spec("sac", explore=20, total=40, seed=3), tmp_path / "run").train(resume=True)
    with pytest.raises(FileNotFoundError, match="nothing to resume"):
        TwoPhaseRun(spec, tmp_path / "other").train(resume=True)
    # Resuming a finished run returns its final model.
    assert TwoPhaseRun(spec, tmp_path / "run").train(resume=True).num_timesteps == 40


def test_evaluate_run(tmp_path) -> None:
    TwoPhaseRun(tiny_spec("sac", explore=20, total=40), tmp_path / "run").train()
    result = evaluate_run(tmp_path / "run", episodes=2)
    assert result["episodes"] == 2
    assert 0.0 <= result["success_rate"] <= 1.0
    assert result["mean_episode_steps"] <= 30
    with pytest.raises(ValueError, match="episodes"):
        evaluate_run(tmp_path / "run", episodes=0)
    with pytest.raises(FileNotFoundError, match=r"config\.json"):
        evaluate_run(tmp_path / "missing")


def test_user_env_function(tmp_path) -> None:
    """Any Gymnasium env: a vision-only method (RND) on a vector env, given as a function."""
    model = explore_then_adapt(
        PointEnv,
        tmp_path / "point",
        method="rnd",
        explore_steps=60,
        total_steps=100,
        overrides={"sac.learning_starts": 20, "callback.learning_starts": 20, "sac.buffer_size": 200},
    )
    assert model.num_timesteps == 100
    assert json.loads((tmp_path / "point" / "config.json").read_text())["env"] == "PointEnv"


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"method": "curious"}, "unknown method 'curious'"),
        ({"explore_steps": 200, "total_steps": 100}, "explore_steps <= total_steps"),
        ({"n_envs": 0}, "n_envs"),
        ({"method": "sac", "features": "random"}, "no curiosity"),
        ({"overrides": {"sac.lr": 1.0}}, "unknown configuration key 'sac.lr'"),
    ],
)
def test_bad_run_arguments(tmp_path, kwargs, match) -> None:
    arguments = {"method": "toc", "explore_steps": 10, "total_steps": 20, **kwargs}
    with pytest.raises(ValueError, match=match):
        TwoPhaseRun(RunSpec(env="MiniTouch/Pushing-v0", **arguments), tmp_path / "run")


def test_set_adapt_hyperparameters_rejects_bad_values(tmp_path) -> None:
    from stable_baselines3.common.env_util import make_vec_env

    model = SharedEncoderSAC("MlpPolicy", make_vec_env(PointEnv), buffer_size=100)
    with pytest.raises(ValueError, match="'auto'"):
        set_adapt_hyperparameters(model, "automatic", 1e-3)
    with pytest.raises(ValueError, match="learning_rate"):
        set_adapt_hyperparameters(model, 0.1, 0.0)
    set_adapt_hyperparameters(model, "auto", 1e-3)
    assert model.ent_coef_optimizer is not None and model.lr_schedule(0.5) == pytest.approx(1e-3)
