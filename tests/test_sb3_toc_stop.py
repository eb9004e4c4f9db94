"""Stopping on request (``sb3-toc stop``): a checkpoint at the next episode end, nothing lost, an exact resume."""

from __future__ import annotations

import json
import os
import time

import pytest
import torch as th
from test_sb3_toc_sweep import TINY_SET, local_ray, tiny_grid  # noqa: F401 (local_ray: the module's Ray fixture)
from test_sb3_toc_training import state_of, touch_run

import sb3_toc.lab.phases as phases
from sb3_toc.lab import RunStopped, request_stop
from sb3_toc.lab.cli import main
from sb3_toc.lab.sweep import sweep


def request_stop_at(monkeypatch, step: int) -> None:
    """Make the stop request (in the run folder) when training reaches ``step``, as another process would."""
    on_step = phases.PhaseCheckpointCallback._on_step

    def requesting(self):
        if self.num_timesteps == step:
            request_stop(self.run.run_dir)
        return on_step(self)

    monkeypatch.setattr(phases.PhaseCheckpointCallback, "_on_step", requesting)


@pytest.mark.parametrize(("request_at", "stops_at", "phase"), [(25, 30, "explore"), (70, 70, "adapt")])
def test_a_stop_request_checkpoints_at_the_episode_end_and_resumes_to_the_uninterrupted_run(
    tmp_path, monkeypatch, request_at, stops_at, phase
) -> None:
    reference = touch_run(tmp_path / "reference", checkpoint_freq=1_000)
    reference_model = reference.train()
    with monkeypatch.context() as patch:
        request_stop_at(patch, request_at)
        with pytest.raises(RunStopped, match=f"stopped at step {stops_at} \\({phase}\\)") as stopped:
            touch_run(tmp_path / "stopped", checkpoint_freq=1_000).train()
    # 10-step episodes: the request is seen at once and the checkpoint waits for the episode's end.
    assert (stopped.value.num_timesteps, stopped.value.phase, stopped.value.exact) == (stops_at, phase, True)
    run = touch_run(tmp_path / "stopped", checkpoint_freq=1_000)
    state = run.checkpoint_state()
    assert (state["phase"], state["num_timesteps"]) == (phase, stops_at) and "random_state.json" in state["files"]
    # The request is older than the resumed process: it does not stop it again.
    model = run.train(resume=True)
    assert model.num_timesteps == 100
    assert run.path("metrics.csv").read_bytes() == reference.path("metrics.csv").read_bytes()
    for name, value in state_of(reference_model).items():
        assert th.equal(state_of(model)[name], value), name


def test_a_request_made_before_training_started_is_ignored(tmp_path) -> None:
    run = touch_run(tmp_path / "run")
    run.run_dir.mkdir()
    stale = request_stop(run.run_dir)
    past = time.time() - 60
    os.utime(stale, (past, past))
    assert run.train().num_timesteps == 100


def test_a_request_in_the_folder_above_stops_the_run_there(tmp_path, monkeypatch) -> None:
    run = touch_run(tmp_path / "sweep" / "run")
    run.run_dir.mkdir(parents=True)
    future_request(tmp_path / "sweep")
    with pytest.raises(RunStopped) as stopped:
        run.train()
    assert stopped.value.num_timesteps == 10 and stopped.value.exact


def future_request(folder) -> None:
    """A request dated an hour ahead: "made after" whatever starts now, so seen at once."""
    future = time.time() + 3_600
    os.utime(request_stop(folder), (future, future))


def test_a_sweep_reports_stopped_runs_starts_none_after_a_request_and_goes_on_when_run_again(
    tmp_path,
    local_ray,  # noqa: F811
) -> None:
    grid = tiny_grid(tmp_path, grid={"method": ["toc"], "seed": [0, 1]})
    folder = tmp_path / "sweeps" / "tiny"
    first, second = (folder / f"TouchImage-v0__toc__{seed}" for seed in (0, 1))
    first.mkdir(parents=True)
    future_request(first)  # the first run's own request: it stops at its first episode end (20-step episodes)
    lines: list[str] = []
    result = sweep(grid, max_concurrent=1, progress_interval=5, print_fn=lines.append)
    assert (result.stopped, result.trained, result.not_started) == ([first.name], [second.name], [])
    assert not result.ok and not result.failed
    assert f"stopped {first.name} at step 20 (on request; its checkpoint holds every step)" in lines
    assert json.loads((first / "checkpoint" / "state.json").read_text())["num_timesteps"] == 20
    (first / "STOP").unlink()
    future_request(folder)  # the sweep's request: no run is started
    result = sweep(grid, max_concurrent=1, progress_interval=5, print_fn=lines.append)
    assert (result.stopped, result.trained, result.not_started) == ([], [], [first.name])
    assert any(line.startswith("stop requested (") and line.endswith("1 run(s) not started") for line in lines)
    (folder / "STOP").unlink()
    result = sweep(grid, max_concurrent=1, progress_interval=5, print_fn=lines.append)
    assert result.ok and result.trained == [first.name] and result.skipped == [second.name]


def test_the_stop_command_makes_the_request_and_refuses_a_missing_folder(tmp_path, capsys) -> None:
    assert main(["stop", str(tmp_path)]) == 0
    assert (tmp_path / "STOP").is_file() and str(tmp_path / "STOP") in capsys.readouterr().out
    with pytest.raises(SystemExit) as error:
        main(["stop", str(tmp_path / "missing")])
    assert error.value.code == 2
    assert "is not a folder: give a run folder" in capsys.readouterr().err


def test_train_on_the_command_line_reports_a_stop_and_exits_0(tmp_path, capsys) -> None:
    logdir = tmp_path / "runs"
    logdir.mkdir()
    future_request(logdir)
    settings = [f"--set={key}={json.dumps(value)}" for key, value in TINY_SET.items()]
    argv = ["train", "--env", "sb3_toc/TouchImage-v0", "--env-module", "sb3_toc.envs", "--method", "sac"]
    argv += ["--explore-steps", "60", "--total-steps", "100", "--logdir", str(logdir), "--no-progress-bar", *settings]
    assert main(argv) == 0
    out = capsys.readouterr().out
    assert "stopped at step 10 (explore)" in out and "go on with the same command and --resume" in out
