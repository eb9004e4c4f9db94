"""Stopping on request (``sb3-toc stop``): a checkpoint at the next episode end, nothing lost, an exact resume."""

from __future__ import annotations

import json
import os
import threading
import time

import pytest
import torch as th
from test_sb3_toc_sweep import TINY_SET, local_ray, tiny_grid  # noqa: F401 (local_ray: the module's Ray fixture)
from test_sb3_toc_training import state_of, touch_run

import sb3_toc.lab.phases as phases
from sb3_toc.lab import RunStopped, request_stop
from sb3_toc.lab.cli import main
from sb3_toc.lab.sweep import sweep


def request_stop_at(monkeypatch, step: int, above: int = 0) -> None:
    """
    Make the stop request when training reaches ``step``, as another process would: in the run folder, or in the
    folder ``above`` levels up (1: a sweep's folder).
    """
    on_step = phases.PhaseCheckpointCallback._on_step

    def requesting(self):
        if self.num_timesteps == step:
            request_stop(self.run.run_dir.parents[above - 1] if above else self.run.run_dir)
        return on_step(self)

    monkeypatch.setattr(phases.PhaseCheckpointCallback, "_on_step", requesting)


def request_when(path, folder) -> threading.Thread:
    """Make the stop request in ``folder`` as soon as ``path`` exists (a run has started), from another thread."""

    def wait_and_request() -> None:
        deadline = time.monotonic() + 600  # a busy machine's Ray can take minutes to start a worker
        while not path.exists() and time.monotonic() < deadline:
            time.sleep(0.002)
        request_stop(folder)

    thread = threading.Thread(target=wait_and_request, daemon=True)
    thread.start()
    return thread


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


def test_a_request_made_before_training_started_is_ignored_whatever_its_time(tmp_path) -> None:
    run = touch_run(tmp_path / "run")
    run.run_dir.mkdir()
    stale = run.run_dir / "STOP"
    stale.write_text("stop requested 2026-01-01T00:00:00+00:00 0123456789abcdef\n")  # an earlier request's file
    future = time.time() + 3_600  # dated ahead: a clock ahead, or a shared file system's
    os.utime(stale, (future, future))
    assert run.train().num_timesteps == 100


def test_a_request_in_the_folder_above_stops_the_run_there(tmp_path, monkeypatch) -> None:
    run = touch_run(tmp_path / "sweep" / "run")
    with monkeypatch.context() as patch:
        request_stop_at(patch, 5, above=1)
        with pytest.raises(RunStopped) as stopped:
            run.train()
    assert stopped.value.num_timesteps == 10 and stopped.value.exact
    assert (tmp_path / "sweep" / "STOP").is_file() and not (run.run_dir / "STOP").exists()


def test_a_sweep_reports_stopped_runs_starts_none_after_a_request_and_goes_on_when_run_again(
    tmp_path,
    local_ray,  # noqa: F811
) -> None:
    grid = tiny_grid(tmp_path, grid={"method": ["toc"], "seed": [0, 1]})
    folder = tmp_path / "sweeps" / "tiny"
    first, second = (folder / f"TouchImage-v0__toc__{seed}" for seed in (0, 1))
    # The sweep's request, made once the first run has started: it stops there, the second is not started.
    request = request_when(first / "config.json", folder)
    lines: list[str] = []
    result = sweep(grid, max_concurrent=1, progress_interval=5, print_fn=lines.append)
    request.join()
    assert (result.stopped, result.trained, result.not_started) == ([first.name], [], [second.name])
    assert not result.ok and not result.failed
    stopped_at = json.loads((first / "checkpoint" / "state.json").read_text())["num_timesteps"]
    assert stopped_at % 20 == 0 and 0 < stopped_at < 100  # at an episode end (20-step episodes)
    assert f"stopped {first.name} at step {stopped_at} (on request; its checkpoint holds every step)" in lines
    assert any(line.startswith("stop requested (") and line.endswith("1 run(s) not started") for line in lines)
    # Run again, the request left in place: it was made before, so it asks nothing of the new sweep.
    result = sweep(grid, max_concurrent=1, progress_interval=5, print_fn=lines.append)
    assert result.ok and sorted(result.trained) == [first.name, second.name]


def test_the_stop_command_makes_the_request_and_refuses_a_missing_folder(tmp_path, capsys) -> None:
    (tmp_path / "config.json").write_text("{}")  # a run folder
    assert main(["stop", str(tmp_path)]) == 0
    assert (tmp_path / "STOP").read_text().startswith("stop requested ")
    assert str(tmp_path / "STOP") in capsys.readouterr().out
    with pytest.raises(SystemExit) as error:
        main(["stop", str(tmp_path / "missing")])
    assert error.value.code == 2
    assert "is not a folder: give a run folder" in capsys.readouterr().err


def test_train_on_the_command_line_reports_a_stop_and_exits_0(tmp_path, capsys, monkeypatch) -> None:
    logdir = tmp_path / "runs"
    settings = [f"--set={key}={json.dumps(value)}" for key, value in TINY_SET.items()]
    argv = ["train", "--env", "sb3_toc/TouchImage-v0", "--env-module", "sb3_toc.envs", "--method", "sac"]
    argv += ["--explore-steps", "60", "--total-steps", "100", "--logdir", str(logdir), "--no-progress-bar", *settings]
    with monkeypatch.context() as patch:
        request_stop_at(patch, 5, above=1)  # `sb3-toc stop runs` while it trains
        assert main(argv) == 0
    out = capsys.readouterr().out
    assert "stopped at step 10 (explore)" in out and "go on with the same command and --resume" in out
