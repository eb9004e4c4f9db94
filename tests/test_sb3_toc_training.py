"""Two-phase training: the switch files, the reload, the relabelling, checkpoints and resume."""

from __future__ import annotations

import csv
import json
import os
import warnings
from dataclasses import replace

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

import sb3_toc.lab as training
import sb3_toc.lab.phases as phases
import sb3_toc.lab.run_folder as run_folder
from sb3_toc import SharedEncoderSAC, load_reward_ledger
from sb3_toc.envs import PointEnv, TouchImageEnv
from sb3_toc.lab import (
    CSV_COLUMNS,
    RunSpec,
    TwoPhaseRun,
    evaluate_run,
    explore_then_adapt,
    run_config,
    set_adapt_hyperparameters,
)
from sb3_toc.lab.provenance import read_versions
from sb3_toc.lab.run_folder import RunFolderError, RunLock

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
        env="MiniTouch/Pushing-v1",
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

    monkeypatch.setattr(phases, "relabel_with_task_reward", spy)
    model = run.adapt()
    assert seen["timesteps"] == 100
    for name, value in at_switch.items():
        assert th.equal(seen["reloaded"][name], value), name
    # The stored rewards were intrinsic (non-zero, varied); after relabelling they are the task rewards.
    assert np.abs(intrinsic_rewards).sum() > 0
    np.testing.assert_array_equal(seen["relabelled"], extrinsic)
    assert model.num_timesteps == 160
    assert model.ent_coef == 0.01 and model.ent_coef_optimizer is None
    assert model.lr_schedule(1.0) == pytest.approx(3e-4)
    assert (run.path("final", "model.zip")).exists()
    state = json.loads(run.path("checkpoint", "state.json").read_text())
    episodes = len(run.path("metrics.csv").read_text().splitlines()) - 1  # below the header
    assert (state["phase"], state["num_timesteps"], state["metrics_rows"]) == ("adapt", 160, episodes)
    assert episodes >= 160 // 30  # episodes of at most 30 steps, which may end early on success
    assert set(state["files"]) == {"model.zip", "replay_buffer.pkl", "heatmaps_adapt.npz"}


def test_sac_method_trains_both_phases_on_the_task_reward(tmp_path) -> None:
    run = TwoPhaseRun(tiny_spec("sac", explore=60, total=100), tmp_path / "run")
    model = run.train()
    assert model.num_timesteps == 100
    assert not run.path("switch", "curiosity.pt").exists()
    # Both phases store the task reward: per episode, what SAC trained on is the task return.
    with run.path("metrics.csv").open() as file:
        episodes = list(csv.DictReader(file))
    assert len(episodes) == 3  # 30-step episodes
    for row in episodes:
        assert float(row["trained_return"]) == pytest.approx(float(row["task_return"]))
    stored = model.replay_buffer.rewards[:90, 0].reshape(3, 30).sum(axis=1)
    np.testing.assert_allclose(stored, [float(row["task_return"]) for row in episodes], rtol=1e-5, atol=1e-6)


def test_keep_checkpoint_false_removes_the_finished_runs_checkpoint(tmp_path) -> None:
    run = TwoPhaseRun(tiny_spec("sac", explore=60, total=100), tmp_path / "run", keep_checkpoint=False)
    assert run.train().num_timesteps == 100
    assert run.path("final", "model.zip").is_file() and not run.path("checkpoint").exists()
    assert run.path("switch", "replay_buffer.pkl").is_file()  # what branches start from stays
    assert evaluate_run(run.run_dir, episodes=1)["episodes"] == 1  # from final/model.zip
    again = TwoPhaseRun(tiny_spec("sac", explore=60, total=100), run.run_dir, keep_checkpoint=False)
    assert again.train(resume=True).num_timesteps == 100  # a finished run resumes to its final model
    assert [line["event"] for line in read_versions(run.run_dir)] == ["start"]


def test_resuming_a_finished_run_without_keep_checkpoint_removes_what_it_kept(tmp_path) -> None:
    kept = TwoPhaseRun(tiny_spec("sac", explore=60, total=100), tmp_path / "run")
    kept.train()
    assert kept.path("checkpoint", "replay_buffer.pkl").is_file()  # kept by default
    kept.path("checkpoint.old").mkdir()  # as a kill between a checkpoint's renames leaves it
    TwoPhaseRun(kept.spec, kept.run_dir, keep_checkpoint=False).train(resume=True)
    assert not kept.path("checkpoint").exists() and not kept.path("checkpoint.old").exists()
    assert kept.path("final", "model.zip").is_file()


def test_keep_checkpoint_must_be_a_bool(tmp_path) -> None:
    with pytest.raises(ValueError, match="keep_checkpoint must be True or False, got 'no'"):
        TwoPhaseRun(tiny_spec(), tmp_path / "run", keep_checkpoint="no")
    assert not (tmp_path / "run").exists()


class Killed(RuntimeError):
    pass


def kill_after_checkpoint_at(monkeypatch, step: int) -> None:
    save = TwoPhaseRun.save_checkpoint

    def save_then_kill(self, phase, exact=False):
        save(self, phase, exact)
        if self.model.num_timesteps >= step:
            raise Killed(f"killed at {self.model.num_timesteps}")

    monkeypatch.setattr(TwoPhaseRun, "save_checkpoint", save_then_kill)


@pytest.mark.parametrize(("kill_from", "phase"), [(50, "explore"), (130, "adapt")])
def test_resume_continues_from_the_last_checkpoint(tmp_path, monkeypatch, kill_from: int, phase: str) -> None:
    with monkeypatch.context() as patch:
        kill_after_checkpoint_at(patch, kill_from)
        with pytest.raises(Killed):
            TwoPhaseRun(tiny_spec(), tmp_path / "run", checkpoint_freq=10).train()
    run = TwoPhaseRun(tiny_spec(), tmp_path / "run", checkpoint_freq=10)
    state = run.checkpoint_state()
    # The first checkpoint from that step on (at an episode's end: the episodes may end early, on success).
    kill_at = state["num_timesteps"]
    assert state["phase"] == phase and kill_from <= kill_at < (100 if phase == "explore" else 160)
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
    # Each process that trained the run left a line naming its code, with the step it went on from.
    versions = read_versions(tmp_path / "run")
    assert [(line["event"], line["num_timesteps"]) for line in versions] == [("start", 0), ("resume", kill_at)]
    assert all(line["packages"]["torch"] == th.__version__ for line in versions)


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
    assert 0.0 <= result["success_rate_low"] <= result["success_rate"] <= result["success_rate_high"] <= 1.0
    assert result["success_rate_high"] - result["success_rate_low"] > 0.3  # two episodes say little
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
        TwoPhaseRun(RunSpec(env="MiniTouch/Pushing-v1", **arguments), tmp_path / "run")


def test_set_adapt_hyperparameters_rejects_bad_values(tmp_path) -> None:
    from stable_baselines3.common.env_util import make_vec_env

    model = SharedEncoderSAC("SharedEncoderPolicy", make_vec_env(PointEnv), buffer_size=100)
    with pytest.raises(ValueError, match="'auto'"):
        set_adapt_hyperparameters(model, "automatic", 1e-3)
    with pytest.raises(ValueError, match="learning_rate"):
        set_adapt_hyperparameters(model, 0.1, 0.0)
    set_adapt_hyperparameters(model, "auto", 1e-3)
    assert model.ent_coef_optimizer is not None and model.lr_schedule(0.5) == pytest.approx(1e-3)


# -- trustworthy runs: kills, resume, seeds, NaN, validation, locking -----------------------------------------------

TOUCH_OVERRIDES = {**TINY_OVERRIDES, "sac.learning_starts": 20, "callback.learning_starts": 20}


def touch_run(run_dir, method: str = "toc", checkpoint_freq: int = 1_000, env_fn=None) -> TwoPhaseRun:
    """A run on TouchImageEnv, whose task reward (the square's x position) is rarely 0."""
    spec = RunSpec(env="TouchImageEnv", method=method, explore_steps=60, total_steps=100, overrides=TOUCH_OVERRIDES)
    return TwoPhaseRun(spec, run_dir, env_fn=env_fn or TouchImageEnv, checkpoint_freq=checkpoint_freq)


def kill_at_step(monkeypatch, step: int) -> None:
    """Raise Killed once training reaches ``step``, after the step's metrics rows are written."""
    on_step = training.PhaseCheckpointCallback._on_step

    def killing(self):
        result = on_step(self)
        if self.num_timesteps >= step:
            raise Killed(f"killed at {self.num_timesteps}")
        return result

    monkeypatch.setattr(training.PhaseCheckpointCallback, "_on_step", killing)


def kill_at_switch(monkeypatch) -> None:
    def killed(self, *args, **kwargs):
        raise Killed("killed right after the switch files were written")

    monkeypatch.setattr(TwoPhaseRun, "adapt", killed)


@pytest.mark.parametrize("kill", ["at_switch", "in_adapt_before_its_first_checkpoint"])
def test_resume_after_the_switch_trains_on_the_task_reward_as_an_uninterrupted_run(tmp_path, monkeypatch, kill) -> None:
    reference = touch_run(tmp_path / "reference")
    reference_model = reference.train()
    with monkeypatch.context() as patch:
        kill_at_switch(patch) if kill == "at_switch" else kill_at_step(patch, 80)
        with pytest.raises(Killed):
            touch_run(tmp_path / "killed").train()
    run = touch_run(tmp_path / "killed")
    assert run.checkpoint_state()["phase"] == "explore"
    model = run.train(resume=True)
    ledger = load_reward_ledger(str(run.path("switch", "curiosity.pt")))
    # The exploration's transitions carry their task rewards (rarely 0 here), not the intrinsic ones.
    task_rewards = ledger.extrinsic[:60, 0]
    assert np.count_nonzero(task_rewards) > 50
    np.testing.assert_array_equal(model.replay_buffer.rewards[:60, 0], task_rewards)
    assert not np.allclose(ledger.intrinsic[:60, 0], task_rewards)
    # metrics.csv tells the two rewards apart: exploration trains on curiosity, the downstream phase on the task.
    with open(run.path("metrics.csv"), newline="") as file:
        rows = list(csv.DictReader(file))
    explore = [row for row in rows if row["phase"] == "explore"]
    adapt = [row for row in rows if row["phase"] == "adapt"]
    assert explore and adapt
    assert all(float(row["task_return"]) > 0 and row["trained_return"] != row["task_return"] for row in explore)
    assert all(float(row["trained_return"]) == pytest.approx(float(row["task_return"])) for row in adapt)
    # And the resumed run is the uninterrupted one: same rows, same rewards, same weights.
    assert run.path("metrics.csv").read_bytes() == reference.path("metrics.csv").read_bytes()
    np.testing.assert_array_equal(model.replay_buffer.rewards[:100], reference_model.replay_buffer.rewards[:100])
    for name, value in state_of(reference_model).items():
        assert th.equal(state_of(model)[name], value), name


def test_same_seed_curiosity_runs_are_identical(tmp_path) -> None:
    first = TwoPhaseRun(tiny_spec(explore=80, total=100), tmp_path / "a").train()
    th.manual_seed(12345)  # whatever the global state before the run, the run is the same
    np.random.seed(54321)
    second = TwoPhaseRun(tiny_spec(explore=80, total=100), tmp_path / "b").train()
    assert (tmp_path / "a" / "metrics.csv").read_bytes() == (tmp_path / "b" / "metrics.csv").read_bytes()
    for name, value in state_of(first).items():
        assert th.equal(state_of(second)[name], value), name
    curiosity = [th.load(tmp_path / run / "switch" / "curiosity.pt", weights_only=True) for run in ("a", "b")]
    for name, value in curiosity[0]["curiosity"].items():
        assert th.equal(curiosity[1]["curiosity"][name], value), name


class NanRewardAt(gym.Wrapper):
    def __init__(self, env: gym.Env, step: int, value: float) -> None:
        super().__init__(env)
        self.at, self.value, self.count = step, value, 0

    def step(self, action):
        observation, reward, terminated, truncated, info = self.env.step(action)
        self.count += 1
        return observation, self.value if self.count == self.at else reward, terminated, truncated, info


@pytest.mark.parametrize(("method", "error"), [("toc", FloatingPointError), ("sac", ValueError)])
@pytest.mark.parametrize("value", [float("nan"), float("inf")])
def test_a_non_finite_task_reward_stops_training(tmp_path, method, error, value) -> None:
    run = touch_run(tmp_path / "run", method=method, env_fn=lambda: NanRewardAt(TouchImageEnv(), 25, value))
    with pytest.raises(error, match=r"inf|nan"):
        run.train()
    buffer = run.model.replay_buffer
    assert np.isfinite(buffer.rewards[: buffer.pos]).all()


def metrics_rows(path) -> list[list[str]]:
    with open(path, newline="") as file:
        return list(csv.reader(file))[1:]


def assert_one_timeline(rows: list[list[str]]) -> None:
    assert all(len(row) == len(CSV_COLUMNS) for row in rows), [row for row in rows if len(row) != len(CSV_COLUMNS)]
    assert [row[0] for row in rows] == sorted((row[0] for row in rows), key=["explore", "adapt"].index)
    for phase in ("explore", "adapt"):
        steps = [int(row[1]) for row in rows if row[0] == phase]
        assert steps == sorted(set(steps)), steps  # strictly increasing: no step counted twice
        assert [int(row[2]) for row in rows if row[0] == phase] == list(range(len(steps)))


def scalar_events(run_dir, tag: str) -> list[tuple[int, float]]:
    accumulator = EventAccumulator(str(run_dir / "tb"), size_guidance={"scalars": 0})
    accumulator.Reload()
    return [(event.step, event.value) for event in accumulator.Scalars(tag)]


@pytest.mark.parametrize("truncated_row", [False, True])
def test_resume_after_a_kill_keeps_metrics_one_timeline(tmp_path, monkeypatch, truncated_row) -> None:
    spec = tiny_spec(explore=150, total=160)
    spec.env_kwargs = {"max_episode_steps": 10}  # SB3 dumps the logs every 4 episodes
    run_dir = tmp_path / "run"
    with monkeypatch.context() as patch:
        kill_at_step(patch, 125)  # checkpoints at 50 and 100
        with pytest.raises(Killed):
            TwoPhaseRun(spec, run_dir, checkpoint_freq=50).train()
    before = metrics_rows(run_dir / "metrics.csv")
    kept = [row for row in before if int(row[1]) <= 100]
    assert len(kept) < len(before)  # the killed run wrote rows after its last checkpoint
    assert any(step > 100 for step, _ in scalar_events(run_dir, "explore/episodes"))  # and TensorBoard events
    if truncated_row:
        with (run_dir / "metrics.csv").open("a") as file:
            file.write("explore,124,13,0")  # a kill in the middle of writing a row
    with pytest.warns(UserWarning, match="dropped"):
        TwoPhaseRun(spec, run_dir, checkpoint_freq=50).train(resume=True)
    rows = metrics_rows(run_dir / "metrics.csv")
    assert_one_timeline(rows)
    assert rows[: len(kept)] == kept
    # TensorBoard dropped the killed segment's events: each logged episode count is the final timeline's.
    events = scalar_events(run_dir, "explore/episodes")
    assert [step for step, _ in events] == sorted({step for step, _ in events})
    for step, episodes in events:
        assert episodes == sum(row[0] == "explore" and int(row[1]) <= step for row in rows), (step, episodes)


def test_a_checkpoint_lost_between_its_renames_is_recovered(tmp_path, monkeypatch) -> None:
    with monkeypatch.context() as patch:
        kill_after_checkpoint_at(patch, 50)
        with pytest.raises(Killed):
            TwoPhaseRun(tiny_spec(), tmp_path / "run", checkpoint_freq=10).train()
    run_dir = tmp_path / "run"
    kill_at = json.loads((run_dir / "checkpoint" / "state.json").read_text())["num_timesteps"]
    assert 50 <= kill_at < 100
    (run_dir / "checkpoint").rename(run_dir / "checkpoint.old")  # the kill fell between the two renames
    run = TwoPhaseRun(tiny_spec(), run_dir, checkpoint_freq=10)
    loads = []
    load = training.TwoPhaseRun._load_model

    def spy(self, source, state):
        loads.append((source.name, state["num_timesteps"]))
        return load(self, source, state)

    monkeypatch.setattr(training.TwoPhaseRun, "_load_model", spy)
    assert run.train(resume=True).num_timesteps == 160
    assert loads[0] == ("checkpoint", kill_at)


def truncate(path) -> None:
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])


def set_phase_adapt(path) -> None:
    state = {**json.loads(path.read_text()), "phase": "adapt"}
    path.write_text(json.dumps({**state, "state_sha256": run_folder.state_checksum(state)}))


@pytest.mark.parametrize(
    ("damage", "match"),
    [
        (lambda run: truncate(run / "checkpoint" / "model.zip"), r"model\.zip has \d+ bytes where"),
        (lambda run: truncate(run / "checkpoint" / "replay_buffer.pkl"), r"replay_buffer\.pkl has"),
        (lambda run: (run / "checkpoint" / "curiosity.pt").write_bytes(b"junk"), r"curiosity\.pt has 4 bytes"),
        (lambda run: (run / "checkpoint" / "state.json").write_text("{"), r"state\.json is unreadable"),
        (lambda run: (run / "config.json").write_text('{"env": '), r"config\.json is unreadable"),
        (lambda run: set_phase_adapt(run / "checkpoint" / "state.json"), "says phase 'adapt'"),
        (lambda run: (run / "metrics.csv").write_text("phase,timestep\n"), r"metrics\.csv holds 0 complete rows"),
        # Damage the sizes do not show: garbled in place, an empty metrics.csv, NaN in the buffer, counters that
        # differ from the files (recorded as they are now, so that only the later checks can see them).
        (lambda run: (run / "metrics.csv").write_bytes(b""), r"metrics\.csv holds 0 complete rows but the checkpoint"),
        (lambda run: garble_in_place(run / "checkpoint" / "replay_buffer.pkl"), r"replay_buffer\.pkl does not match"),
        (lambda run: garble_in_place(run / "checkpoint" / "model.zip"), r"model\.zip does not match the SHA-256"),
        (lambda run: nan_reward(run / "checkpoint"), r"holds NaN or inf in rewards"),
        (lambda run: rewrite_state(run / "checkpoint", buffer_pos=1), r"buffer_pos \d+ \(state: 1\)"),
        (lambda run: rewrite_state(run / "checkpoint", n_updates=3), r"n_updates \d+ \(state: 3\)"),
    ],
)
def test_damaged_run_files_are_refused_with_their_name(tmp_path, monkeypatch, damage, match) -> None:
    with monkeypatch.context() as patch:
        kill_after_checkpoint_at(patch, 50)  # the first checkpoint at an episode's end from step 50 on
        with pytest.raises(Killed):
            TwoPhaseRun(tiny_spec(), tmp_path / "run", checkpoint_freq=10).train()
    assert TwoPhaseRun(tiny_spec(), tmp_path / "run").checkpoint_state()["phase"] == "explore"
    damage(tmp_path / "run")
    with pytest.raises(RunFolderError, match=match):
        TwoPhaseRun(tiny_spec(), tmp_path / "run", checkpoint_freq=10).train(resume=True)


def test_one_process_per_run_folder(tmp_path) -> None:
    with RunLock(tmp_path / "run"), pytest.raises(RunFolderError, match="another process"):
        TwoPhaseRun(tiny_spec("sac", explore=20, total=40), tmp_path / "run").train()
    assert not (tmp_path / "run" / "config.json").exists()


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"seed": -1}, r"seed must be an integer in \[0"),
        ({"forward_weight": 2.0}, r"curiosity.forward_weight=2.0: accepted is a number in \[0, 1\]"),
        ({"method": "icm", "features": "learned"}, "takes features \\['idf', 'random'\\]"),
        ({"method": "icm", "forward_weight": 0.5}, "takes no forward_weight"),
        ({"method": "toc-pure", "forward_weight": 0.5}, "takes no forward_weight"),
        ({"overrides": {"adapt.ent_coef": -1}}, "adapt.ent_coef=-1"),
        ({"overrides": {"sac.gamma": 2}}, r"sac\.gamma=2: accepted is a number in \[0, 1\]"),
        ({"env": "MiniTouch/Missing-v0"}, "cannot make env 'MiniTouch/Missing-v0'"),
        ({"env_module": "no_such_module"}, "env_module 'no_such_module' cannot be imported"),
        (
            {"env": "MiniTouch/OpeningState-v2"},
            r"the preset 'cpu' reads policy.input='image' and curiosity.vision_key='image', but the env "
            r"'MiniTouch/OpeningState-v2' observes the keys \['state', 'touch'\]: .* use the preset 'state'",
        ),
        ({"env": "MiniTouch/OpeningState-v2", "method": "sac"}, r"reads policy.input='image', but .*preset 'state'"),
        ({"env": "MiniTouch/Opening-v2", "preset": "state"}, r"observes images \(\['image'\]\): use the preset 'cpu'"),
        (
            {"env": "MiniTouch/Opening-v2", "overrides": {"curiosity.vision_key": "rgb"}},
            r"reads curiosity.vision_key='rgb', but .*set curiosity.vision_key \(and policy.input\)",
        ),
    ],
)
def test_bad_runs_are_refused_before_anything_is_written(tmp_path, kwargs, match) -> None:
    spec = {"env": "MiniTouch/Pushing-v1", "explore_steps": 10, "total_steps": 20, "env_module": "minitouch_envs"}
    with pytest.raises(ValueError, match=match):
        TwoPhaseRun(RunSpec(**{**spec, **kwargs}), tmp_path / "run").train()
    assert not (tmp_path / "run").exists()


@pytest.mark.parametrize(
    ("device", "match"),
    [("bogus", "unknown device 'bogus'"), ("cuda", "not available"), ("cuda:0", "not available")],
)
def test_bad_devices_are_refused(tmp_path, device, match) -> None:
    if device.startswith("cuda") and th.cuda.is_available():
        pytest.skip("this machine has CUDA")
    with pytest.raises(ValueError, match=match):
        TwoPhaseRun(tiny_spec(), tmp_path / "run", device=device)


class SucceedsAtStep3(TouchImageEnv):
    def step(self, action):
        observation, _, _, _, info = super().step(action)
        ended = self._steps == 3
        return observation, 25.0 if ended else 0.0, ended, False, {**info, "is_success": ended}


def test_exploration_is_non_episodic_and_the_switch_restores_the_terminations(tmp_path) -> None:
    run = touch_run(tmp_path / "run", env_fn=SucceedsAtStep3)
    run.run_dir.mkdir()
    run.explore()
    explored = run.model.replay_buffer
    ends = np.flatnonzero(explored.dones[:60, 0])
    assert len(ends) == 20 and np.all(explored.timeouts[ends, 0] == 1.0)  # bootstrapped through during exploration
    model = run.adapt()
    assert np.all(model.replay_buffer.timeouts[ends, 0] == 0.0)  # terminations again, with the task reward
    assert np.all(model.replay_buffer.rewards[ends, 0] == 25.0)


# -- silent faults (issue 31): checkpoints of complete steps, once per step; an atomic final model; checksums -------


def spy_checkpoints(monkeypatch) -> list[tuple[str, int, int, int]]:
    """Record (phase, step, buffer position, SAC updates) at each checkpoint write."""
    saved: list[tuple[str, int, int, int]] = []
    save = TwoPhaseRun.save_checkpoint

    def spy(self, phase, exact=False):
        model = self.model
        saved.append((phase, model.num_timesteps, model.replay_buffer.pos, model._n_updates))
        save(self, phase, exact)

    monkeypatch.setattr(TwoPhaseRun, "save_checkpoint", spy)
    return saved


def test_checkpoints_hold_complete_steps_once_each(tmp_path, monkeypatch) -> None:
    # Phases of 60 and 40 steps with checkpoints every 20: each phase ends on a checkpoint step.
    saved = spy_checkpoints(monkeypatch)
    model = touch_run(tmp_path / "run", checkpoint_freq=20).train()
    steps = [(phase, step) for phase, step, _, _ in saved]
    assert steps == [("explore", 20), ("explore", 40), ("explore", 60), ("adapt", 80), ("adapt", 100)]
    # Each step's transition is in the buffer (one env: the position is the step count) and its update taken.
    assert all(position == step for _, step, position, _ in saved), saved
    updates = [n for *_, n in saved]
    assert updates == sorted(updates) and updates[-1] == model._n_updates
    state = json.loads((tmp_path / "run" / "checkpoint" / "state.json").read_text())
    assert (state["buffer_pos"], state["buffer_full"], state["n_updates"]) == (100, False, model._n_updates)


def test_a_mid_phase_resume_keeps_the_checkpoint_steps_transition(tmp_path, monkeypatch) -> None:
    with monkeypatch.context() as patch:
        kill_at_step(patch, 30)
        with pytest.raises(Killed):
            touch_run(tmp_path / "run", checkpoint_freq=20).train()
    saved = spy_checkpoints(monkeypatch)
    touch_run(tmp_path / "run", checkpoint_freq=20).train(resume=True)
    # The resume goes on from step 20 with 20 transitions, and the buffer then holds one per step.
    assert saved[0][:3] == ("explore", 40, 40)


@pytest.mark.parametrize("kill", ["after_the_explorations_last_checkpoint", "in_the_switch_copy", "in_the_final_model"])
def test_kills_at_the_phase_ends_resume_to_the_uninterrupted_run(tmp_path, monkeypatch, kill) -> None:
    reference = touch_run(tmp_path / "reference", checkpoint_freq=20)
    reference_model = reference.train()
    with monkeypatch.context() as patch:
        if kill == "after_the_explorations_last_checkpoint":
            kill_after_checkpoint_at(patch, 60)
        elif kill == "in_the_switch_copy":

            def killed_copy(source, destination):
                (destination.with_name(destination.name + ".partial")).mkdir()
                raise Killed("killed while the switch files were copied")

            patch.setattr(run_folder, "copy_checkpoint", killed_copy)  # RunFolder.save_switch copies with it
        else:

            def killed_save(model, path):
                path.parent.mkdir(exist_ok=True)
                model.save(path.with_name(path.name + ".partial"))
                raise Killed("killed while the final model was written")

            patch.setattr(phases, "save_model_atomic", killed_save)
        with pytest.raises(Killed):
            touch_run(tmp_path / "killed", checkpoint_freq=20).train()
    run = touch_run(tmp_path / "killed", checkpoint_freq=20)
    assert not training.is_finished(run.run_dir)
    model = run.train(resume=True)
    assert run.path("metrics.csv").read_bytes() == reference.path("metrics.csv").read_bytes()
    np.testing.assert_array_equal(model.replay_buffer.rewards[:100], reference_model.replay_buffer.rewards[:100])
    final = SharedEncoderSAC.load(run.path("final", "model.zip"), device="cpu")
    for name, value in state_of(reference_model).items():
        assert th.equal(state_of(final)[name], value), name


@pytest.mark.parametrize(
    ("method", "kill_at", "phase", "freq"),
    [
        ("toc", 40, "explore", 20),
        ("sac", 20, "explore", 20),
        ("toc", 80, "adapt", 20),
        ("icm", 40, "explore", 20),
        ("toc", 30, "explore", 10),  # not a multiple of the curiosity update's train_freq, 4
    ],
)
def test_a_resume_in_the_middle_of_a_phase_trains_the_uninterrupted_run(
    tmp_path, monkeypatch, method, kill_at, phase, freq
) -> None:
    # 10-step episodes: a checkpoint every 10 or 20 steps falls at an episode's end, and records the random state.
    reference = touch_run(tmp_path / "reference", method=method, checkpoint_freq=1_000)
    reference_model = reference.train()
    with monkeypatch.context() as patch:
        kill_after_checkpoint_at(patch, kill_at)
        with pytest.raises(Killed):
            touch_run(tmp_path / "killed", method=method, checkpoint_freq=freq).train()
    run = touch_run(tmp_path / "killed", method=method, checkpoint_freq=freq)
    state = run.checkpoint_state()
    assert (state["phase"], state["num_timesteps"]) == (phase, kill_at)
    assert "random_state.json" in state["files"]
    reference_rows = reference.path("metrics.csv").read_bytes()
    assert run.path("metrics.csv").read_bytes() != reference_rows  # the killed run stopped part-way
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)  # no warning that the resume is not exact
        model = run.train(resume=True)
    assert run.path("metrics.csv").read_bytes() == reference_rows
    np.testing.assert_array_equal(model.replay_buffer.rewards[:100], reference_model.replay_buffer.rewards[:100])
    np.testing.assert_array_equal(model.replay_buffer.actions[:100], reference_model.replay_buffer.actions[:100])
    for name, value in state_of(reference_model).items():
        assert th.equal(state_of(model)[name], value), name


def test_a_cut_final_model_is_not_a_finished_run_and_resume_rebuilds_it(tmp_path) -> None:
    reference = touch_run(tmp_path / "run", checkpoint_freq=20)
    reference_model = reference.train()
    final = reference.path("final", "model.zip")
    truncate(final)
    assert not training.is_finished(reference.run_dir)
    with pytest.warns(UserWarning, match=r"model\.zip is not a whole model"):
        model = touch_run(tmp_path / "run", checkpoint_freq=20).train(resume=True)
    assert training.is_finished(reference.run_dir)
    for name, value in state_of(reference_model).items():
        assert th.equal(state_of(model)[name], value), name


def rewrite_state(checkpoint, **changes) -> None:
    """Edit a checkpoint's state.json, recording the files as they are now (as if they had been written so)."""
    from sb3_toc.lab.run_folder import file_sha256

    path = checkpoint / "state.json"
    state = json.loads(path.read_text())
    state["files"] = {name: (checkpoint / name).stat().st_size for name in state["files"]}
    state["sha256"] = {name: file_sha256(checkpoint / name) for name in state["files"]}
    state = {**state, **changes}
    path.write_text(json.dumps({**state, "state_sha256": run_folder.state_checksum(state)}))


def garble_in_place(path) -> None:
    data = bytearray(path.read_bytes())
    middle = len(data) // 2
    data[middle : middle + 64] = bytes(byte ^ 0xFF for byte in data[middle : middle + 64])  # the same size
    path.write_bytes(bytes(data))


def nan_reward(checkpoint) -> None:
    import pickle

    path = checkpoint / "replay_buffer.pkl"
    with path.open("rb") as file:
        buffer = pickle.load(file)
    buffer.rewards[3, 0] = np.nan
    with path.open("wb") as file:
        pickle.dump(buffer, file)
    rewrite_state(checkpoint)


def test_a_refused_resume_writes_nothing(tmp_path, monkeypatch) -> None:
    spec = tiny_spec(explore=150, total=160)
    spec.env_kwargs = {"max_episode_steps": 10}
    run_dir = tmp_path / "run"
    with monkeypatch.context() as patch:
        kill_at_step(patch, 125)  # checkpoints at 50 and 100, rows written after 100
        with pytest.raises(Killed):
            TwoPhaseRun(spec, run_dir, checkpoint_freq=50).train()
    # The curiosity state is damaged in a way the checksums cannot see (recorded as it is now), so only loading it
    # fails: after the model and the buffer have loaded.
    (run_dir / "checkpoint" / "curiosity.pt").write_bytes(b"not a torch file")
    rewrite_state(run_dir / "checkpoint")
    before = {path.relative_to(run_dir): path.read_bytes() for path in run_dir.rglob("*") if path.is_file()}
    with pytest.raises(RunFolderError, match=r"curiosity\.pt could not be loaded"):
        TwoPhaseRun(spec, run_dir, checkpoint_freq=50).train(resume=True)
    after = {path.relative_to(run_dir): path.read_bytes() for path in run_dir.rglob("*") if path.is_file()}
    assert after.keys() == before.keys()
    changed = [str(path) for path in before if before[path] != after[path]]
    assert changed == [], changed


def test_a_two_phase_run_on_channel_last_images(tmp_path) -> None:
    from test_sb3_toc_modules import channel_last

    run = touch_run(tmp_path / "run", env_fn=lambda: channel_last(TouchImageEnv()))
    model = run.train()
    assert model.observation_space["image"].shape == (1, 44, 44)  # SB3 transposed the (44, 44, 1) images
    assert training.is_finished(run.run_dir) and len(metrics_rows(run.path("metrics.csv"))) > 0


def test_env_module_may_be_a_python_file(tmp_path, monkeypatch) -> None:
    from sb3_toc.lab.spec import env_module_option

    module = tmp_path / "my_envs_for_test.py"
    module.write_text(
        "import os\n"
        "import gymnasium as gym\n"
        "os.environ['SB3_TOC_TEST_IMPORTS'] = str(int(os.environ['SB3_TOC_TEST_IMPORTS']) + 1)\n"
        "gym.register('TestFile/Point-v0', entry_point='sb3_toc.envs:PointEnv')\n"
    )
    monkeypatch.setenv("SB3_TOC_TEST_IMPORTS", "0")
    monkeypatch.chdir(tmp_path)
    assert env_module_option("my_envs_for_test.py") == str(module)  # recorded absolute: workers start elsewhere
    assert env_module_option("minitouch_envs") == "minitouch_envs" and env_module_option("") is None
    env = RunSpec(env="TestFile/Point-v0", method="rnd", env_module=str(module)).make_env()
    assert isinstance(env.unwrapped, PointEnv)
    env.close()
    RunSpec(env="TestFile/Point-v0", env_module=str(module)).make_env().close()
    assert os.environ["SB3_TOC_TEST_IMPORTS"] == "1"  # the file is imported once per process, as a module name is
    with pytest.raises(ValueError, match=r"env_module '.*missing\.py' cannot be imported \(no file .*missing\.py\)"):
        RunSpec(env="TestFile/Point-v0", env_module=str(tmp_path / "missing.py")).make_env()


def test_features_and_forward_weight_are_in_the_curiosity_group(tmp_path) -> None:
    """One schema: --features / --forward-weight and --set curiosity.<key> are the same setting, checked once."""
    by_field = run_config(tiny_spec(features="random", forward_weight=0.25))["resolved"]["curiosity"]
    moved = {"curiosity.features": "random", "curiosity.forward_weight": 0.25}
    by_override = replace(tiny_spec(), overrides={**TINY_OVERRIDES, **moved})
    assert run_config(by_override)["resolved"]["curiosity"] == by_field
    assert (by_field["features"], by_field["forward_weight"]) == ("random", 0.25)
    assert run_config(tiny_spec())["resolved"]["curiosity"]["features"] is None  # the method's default
    module = TwoPhaseRun(by_override, tmp_path / "run")._make_curiosity()
    assert module.features.features == "random" and module.forward_weight == 0.25
    with pytest.raises(ValueError, match=r"forward_weight=0.5 and the override curiosity.forward_weight=0.25 disagree"):
        run_config(replace(by_override, forward_weight=0.5))
    with pytest.raises(ValueError, match="method 'sac' has no curiosity"):
        run_config(replace(by_override, method="sac"))
    with pytest.raises(ValueError, match=r"method 'rnd' takes no forward_weight"):
        run_config(replace(by_override, method="rnd", overrides={"curiosity.forward_weight": 0.25}))
    with pytest.raises(ValueError, match=r"curiosity.forward_weight.*\[0, 1\]"):
        run_config(replace(tiny_spec(), overrides={"curiosity.forward_weight": 1.5}))
    with pytest.raises(ValueError, match=r"method 'toc' takes features \['learned', 'random', 'idf'\], got 'pixels'"):
        run_config(replace(tiny_spec(), overrides={"curiosity.features": "pixels"}))


def test_a_run_folder_from_before_the_keys_moved_still_resumes(tmp_path) -> None:
    spec = tiny_spec(explore=20, total=40, features="random", forward_weight=0.25)
    TwoPhaseRun(spec, tmp_path / "run").train()
    config_file = tmp_path / "run" / "config.json"
    saved = json.loads(config_file.read_text())
    del saved["resolved"]["curiosity"]["features"], saved["resolved"]["curiosity"]["forward_weight"]
    config_file.write_text(json.dumps(saved))  # as a run made before they joined the preset wrote it
    assert TwoPhaseRun(spec, tmp_path / "run").config_differences() == []
    assert TwoPhaseRun(replace(spec, forward_weight=0.5), tmp_path / "run").config_differences() == [
        "forward_weight", "resolved"]  # fmt: skip
