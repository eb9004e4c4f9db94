"""Sweeps on a local Ray (2 CPUs) over a tiny synthetic env, and the report's statistics."""

from __future__ import annotations

import csv
import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from test_sb3_toc_plotting import write_final_model

from sb3_toc.lab import TwoPhaseRun
from sb3_toc.lab.cli import main
from sb3_toc.lab.plotting import load_run
from sb3_toc.lab.report import (
    estimates,
    find_runs,
    interquartile_mean,
    probability_of_improvement,
    report,
    summarize,
)
from sb3_toc.lab.sweep import SweepRun, last_logged_step, load_sweep, sweep

yaml = pytest.importorskip("yaml")

TINY_SET = {
    "sac.buffer_size": 200,
    "sac.learning_starts": 20,
    "callback.learning_starts": 20,
    "callback.refresh_freq": 40,
    "policy.cnn_channels": [4, 8],
    "policy.cnn_output_dim": 16,
    "policy.net_arch": [16],
    "curiosity.features_dim": 16,
    "curiosity.hidden_dims": [16],
    "curiosity.cnn_channels": [4, 8],
}


def tiny_grid(tmp_path: Path, **changes) -> dict:
    grid = {
        "name": "tiny",
        "logdir": str(tmp_path / "sweeps"),
        "grid": {"method": ["sac", "toc"], "seed": [0, 1]},
        "env": "sb3_toc/TouchImage-v0",
        "env_module": "sb3_toc.envs",
        "env_kwargs": {"max_steps": 20},
        "explore_steps": 60,
        "total_steps": 100,
        "checkpoint_freq": 40,
        "set": dict(TINY_SET),
    }
    grid.update(changes)
    return grid


@pytest.fixture(scope="module")
def local_ray():
    ray = pytest.importorskip("ray")
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False, logging_level="WARNING")
    yield ray
    ray.shutdown()


def episode_rows(run_dir: Path) -> list[dict[str, str]]:
    with (run_dir / "metrics.csv").open(newline="") as file:
        return list(csv.DictReader(file))


def assert_one_timeline(run_dir: Path) -> None:
    rows = episode_rows(run_dir)
    assert len(rows) == 5  # 100 steps of 20-step episodes
    keys = [(row["phase"], row["episode"]) for row in rows]
    assert len(set(keys)) == len(keys)
    assert [row["phase"] for row in rows] == ["explore"] * 3 + ["adapt"] * 2


def test_a_grid_runs_to_the_end_then_is_skipped(tmp_path, local_ray) -> None:
    lines: list[str] = []
    result = sweep(tiny_grid(tmp_path, keep_checkpoint=False), progress_interval=5, print_fn=lines.append)
    assert result.ok and sorted(result.trained) == sorted(
        f"TouchImage-v0__{method}__{seed}" for method in ("sac", "toc") for seed in (0, 1)
    )
    folder = tmp_path / "sweeps" / "tiny"
    for name in result.trained:
        assert (folder / name / "final" / "model.zip").exists()
        assert not (folder / name / "checkpoint").exists()  # keep_checkpoint: false
        assert_one_timeline(folder / name)
        config = json.loads((folder / name / "config.json").read_text())
        assert config["resolved"]["torch"]["num_threads"] == 1  # one thread per CPU asked for
    assert sum(line.startswith("finished ") for line in lines) == 4
    assert "4/4 runs, 400/400 env steps" in lines[-3]
    with (folder / "summary.csv").open(newline="") as file:
        summary = list(csv.DictReader(file))
    success = [row for row in summary if row["metric"] == "episode_steps" and row["phase"] == "adapt"]
    assert {(row["method"], row["n"], row["seeds"]) for row in success} == {("sac", "2", "0 1"), ("toc", "2", "0 1")}
    assert all(float(row["mean"]) == 20 for row in success)
    assert "| sb3_toc/TouchImage-v0 | toc |" in (folder / "summary.md").read_text()
    again: list[str] = []
    second = sweep(tiny_grid(tmp_path), print_fn=again.append)
    assert second.ok and second.trained == [] and len(second.skipped) == 4
    assert "4 finished, 0 to train" in again[0]


def test_a_sweep_killed_midway_resumes_its_runs(tmp_path, local_ray, monkeypatch) -> None:
    plan = load_sweep(tiny_grid(tmp_path))
    victim = next(run for run in plan.runs if run.name == "TouchImage-v0__toc__1")

    class Killed(RuntimeError):
        pass

    save = TwoPhaseRun.save_checkpoint

    def save_then_die(self, phase, exact=False):
        save(self, phase, exact)
        if self.model.num_timesteps >= 40:
            raise Killed

    with monkeypatch.context() as patch:
        patch.setattr(TwoPhaseRun, "save_checkpoint", save_then_die)
        with pytest.raises(Killed):
            TwoPhaseRun(victim.spec, victim.run_dir, checkpoint_freq=victim.checkpoint_freq).train()
    assert victim.steps_done() == 40 and not victim.finished()
    assert victim.steps_logged() == max(40, last_logged_step(victim.run_dir / "metrics.csv"))
    lines: list[str] = []
    result = sweep(tiny_grid(tmp_path), dry_run=True, print_fn=lines.append)
    assert "TouchImage-v0__toc__1: 100 env steps (resume at 40)" in lines
    assert "TouchImage-v0__sac__0: 100 env steps (new)" in lines
    result = sweep(tiny_grid(tmp_path, keep_checkpoint=False), progress_interval=5, print_fn=lines.append)
    assert result.ok and len(result.trained) == 4
    for run in plan.runs:
        assert_one_timeline(run.run_dir)
    # Its checkpoint fell at an episode's end (20-step episodes) and recorded the random state: resumed in a Ray
    # worker, the run trained what the same run trains uninterrupted in a sweep of its own.
    alone = tiny_grid(tmp_path / "alone", grid={"method": ["toc"], "seed": [1]})
    assert sweep(alone, progress_interval=5, print_fn=lines.append).ok
    uninterrupted = tmp_path / "alone" / "sweeps" / "tiny" / victim.name / "metrics.csv"
    assert (victim.run_dir / "metrics.csv").read_bytes() == uninterrupted.read_bytes()


def test_a_failing_run_is_reported_and_the_others_finish(tmp_path, local_ray, capsys) -> None:
    grid = tiny_grid(
        tmp_path,
        grid={"method": ["toc"], "env_kwargs": [{"max_steps": 20}, {"max_steps": 20, "nan_reward_at": 30}]},
    )
    grid.pop("env_kwargs")
    lines: list[str] = []
    result = sweep(grid, progress_interval=5, print_fn=lines.append)
    assert not result.ok
    (failed,) = result.failed
    assert "nan_reward_at" in failed and "FloatingPointError" in result.failed[failed]
    assert any(line.startswith(f"FAILED {failed}: FloatingPointError") for line in lines)
    (finished,) = result.trained
    assert (tmp_path / "sweeps" / "tiny" / finished / "final" / "model.zip").exists()
    grid_file = tmp_path / "grid.yaml"
    grid_file.write_text(yaml.safe_dump(grid))
    assert main(["sweep", str(grid_file), "--progress-interval", "5"]) == 1  # the failing run fails again
    assert f"1 run(s) failed: ['{failed}']" in capsys.readouterr().err


@pytest.mark.parametrize(
    ("changes", "match"),
    [
        ({"gird": {"seed": [0]}}, r"unknown sweep key\(s\) \['gird'\]"),
        ({"grid": {}}, "grid must be a non-empty mapping"),
        ({"grid": {"seed": 0}}, r"grid.seed must be a non-empty list of values, got 0"),
        ({"grid": {"seed": []}}, "grid.seed must be a non-empty list"),
        ({"grid": {"seeds": [0]}}, r"unknown grid key\(s\) \['seeds'\]"),
        ({"grid": {"method": ["toc", "toc"]}}, "lists a value twice"),
        (
            {"grid": {"method": ["toc", "ppo"]}},
            r"grid point \(method='ppo'\) would be refused.*'ppo' is plain PPO, but the run's algo is 'sac'",
        ),
        ({"grid": {"seed": [0, -1]}}, r"grid point \(seed=-1\) would be refused.*seed must be an integer"),
        ({"grid": {"set": {"sac.batch_size": [64, 0]}}}, r"set.sac.batch_size=0\) would be refused.*sac.batch_size"),
        ({"grid": {"set": {"sac.bath_size": [64]}}}, r"unknown configuration key 'sac.bath_size'"),
        ({"grid": {"method": ["sac"], "forward_weight": [0.5]}}, "'sac' has no curiosity: drop features / forward"),
        ({"grid": {"seed": [0]}, "env": "NoSuchEnv-v0", "env_module": None}, r"would be refused.*NoSuchEnv-v0"),
        ({"grid": {"seed": [0]}, "resources": {"cpus": 0}}, "resources.cpus must be positive"),
        ({"grid": {"seed": [0]}, "resources": {"gpu": 1}}, r"unknown resources key\(s\) \['gpu'\]"),
        ({"grid": {"seed": [0, 1]}, "seed": 3}, r"\['seed'\] are given both in grid and outside it"),
        ({"grid": {"seed": [0]}, "name": "a/b"}, "name must be a folder name"),
        ({"grid": {"seed": [0]}, "keep_checkpoint": "no"}, "keep_checkpoint must be True or False, got 'no'"),
    ],
)
def test_bad_grids_are_refused_before_any_run_starts(tmp_path, changes, match) -> None:
    with pytest.raises(ValueError, match=match):
        sweep(tiny_grid(tmp_path, **changes), print_fn=lambda line: None)
    assert not (tmp_path / "sweeps").exists()


def test_keep_checkpoint_reaches_every_run(tmp_path) -> None:
    assert all(run.trainer().keep_checkpoint for run in load_sweep(tiny_grid(tmp_path)).runs)  # the default
    plan = load_sweep(tiny_grid(tmp_path, keep_checkpoint=False))
    assert [run.trainer().keep_checkpoint for run in plan.runs] == [False] * 4


def test_a_changed_grid_over_existing_runs_is_refused(tmp_path) -> None:
    plan = load_sweep(tiny_grid(tmp_path, grid={"seed": [0]}))
    (run,) = plan.runs
    run.run_dir.mkdir(parents=True)
    (run.run_dir / "config.json").write_text(json.dumps({"env": "other"}))
    with pytest.raises(ValueError, match="holds a run of another configuration"):
        load_sweep(tiny_grid(tmp_path, grid={"seed": [0]}))


def test_dry_run_lists_the_runs_and_ablation_names(tmp_path, capsys) -> None:
    grid = tiny_grid(tmp_path, grid={"method": ["toc"], "forward_weight": [0.2, 0.8], "seed": [0, 1, 2]})
    grid_file = tmp_path / "grid.yaml"
    grid_file.write_text(yaml.safe_dump(grid))
    assert main(["sweep", str(grid_file), "--dry-run"]) == 0
    out = capsys.readouterr().out
    assert "TouchImage-v0__toc__2__forward_weight=0.8: 100 env steps (new)" in out
    assert "sweep tiny: 6 runs, 600 env steps" in out
    assert not (tmp_path / "sweeps").exists()


def commit(run: SweepRun, done: Path, model: str | None = "final/model.zip", **config_changes) -> Path:
    """
    Write into ``done/<run>`` what results/state/collect_runs.py commits of a run (its config.json, a metrics.csv and an
    evaluation.json of ``model``; ``None``: none), without training it.
    """
    folder = done / run.name
    folder.mkdir(parents=True)
    (folder / "config.json").write_text(json.dumps({**run.trainer().config, **config_changes}))
    with (folder / "metrics.csv").open("w", newline="") as file:
        writer = csv.writer(file)
        writer.writerow(["phase", "timestep", "episode", "env", "episode_steps", "success"])
        for episode in range(5):  # 100 steps of 20-step episodes
            writer.writerow(["explore" if episode < 3 else "adapt", 20 * (episode + 1), episode, 0, 20, 0.0])
    if model is not None:
        (folder / "evaluation.json").write_text(json.dumps({"model": model, "episodes": 1, "success_rate": 0.0}))
    return folder


def test_runs_committed_to_the_results_folder_are_not_trained(tmp_path, monkeypatch) -> None:
    monkeypatch.setitem(sys.modules, "ray", None)  # a sweep that trained anything would need Ray
    done = tmp_path / "results"
    plan = load_sweep(tiny_grid(tmp_path))
    for run in plan.runs:
        commit(run, done)
    lines: list[str] = []
    result = sweep(tiny_grid(tmp_path), done=done, print_fn=lines.append)
    assert result.ok and result.trained == [] and result.skipped == []
    assert sorted(result.committed) == sorted(run.name for run in plan.runs)
    assert f"(0 finished, 4 committed in {done}, 0 to train)" in lines[0]
    assert not any(run.run_dir.exists() for run in plan.runs)
    assert "| sb3_toc/TouchImage-v0 | sac |" in (plan.folder / "summary.md").read_text()  # reported from done/


def test_dry_run_says_which_runs_are_committed_and_what_the_others_lack(tmp_path, capsys) -> None:
    grid = tiny_grid(tmp_path, grid={"method": ["sac", "toc"], "seed": [0, 1, 2]})
    done = tmp_path / "results"
    runs = {run.name: run for run in load_sweep(grid).runs}
    commit(runs["TouchImage-v0__sac__0"], done)
    part_way = commit(runs["TouchImage-v0__sac__1"], done, model="checkpoint/model.zip")
    unevaluated = commit(runs["TouchImage-v0__toc__0"], done, model=None)
    (done / "TouchImage-v0__toc__1").mkdir()  # no config.json
    grid_file = tmp_path / "grid.yaml"
    grid_file.write_text(yaml.safe_dump(grid))
    assert main(["sweep", str(grid_file), "--done", str(done), "--dry-run"]) == 0
    out = capsys.readouterr().out
    assert f"TouchImage-v0__sac__0: 100 env steps (committed in {done / 'TouchImage-v0__sac__0'}: skipped)\n" in out
    assert (
        f"TouchImage-v0__sac__1: 100 env steps (new; not committed: {part_way / 'evaluation.json'} evaluates "
        f"checkpoint/model.zip, not final/model.zip: the run had not finished when committed)\n"
    ) in out
    assert f"TouchImage-v0__toc__0: 100 env steps (new; not committed: {unevaluated} holds no evaluation.json" in out
    assert f"TouchImage-v0__toc__1: 100 env steps (new; not committed: {done / 'TouchImage-v0__toc__1'} holds no" in out
    assert "TouchImage-v0__toc__2: 100 env steps (new)\n" in out
    assert f"(0 finished, 1 committed in {done}, 5 to train)" in out
    assert not (tmp_path / "sweeps").exists()


def test_a_committed_run_of_another_configuration_is_refused(tmp_path, capsys) -> None:
    grid = tiny_grid(tmp_path, grid={"method": ["sac"], "seed": [0]})
    done = tmp_path / "results"
    (run,) = load_sweep(grid).runs
    committed = commit(run, done, total_steps=200)
    with pytest.raises(ValueError, match="another configuration") as refused:
        sweep(grid, done=done, dry_run=True, print_fn=lambda line: None)
    message = str(refused.value)
    assert str(committed) in message and str(run.run_dir) in message and "differing: ['total_steps']" in message
    grid_file = tmp_path / "grid.yaml"
    grid_file.write_text(yaml.safe_dump(grid))
    with pytest.raises(SystemExit) as exit_info:
        main(["sweep", str(grid_file), "--done", str(tmp_path / "missing")])
    error = capsys.readouterr().err
    assert exit_info.value.code == 2 and f"the results folder {tmp_path / 'missing'} (--done) is not a folder" in error
    assert not (tmp_path / "sweeps").exists()


def test_the_done_option_goes_on_where_the_committed_runs_stand(tmp_path, local_ray, capsys) -> None:
    """One machine trains SAC seed 0 and its files are committed; the next trains only ToC seed 0 from the grid."""
    first = tmp_path / "first"
    (sac,) = load_sweep(tiny_grid(first, grid={"method": ["sac"], "seed": [0]})).runs
    sac.trainer().train()
    done = tmp_path / "results"
    (done / sac.name).mkdir(parents=True)
    for name in ("config.json", "metrics.csv"):
        (done / sac.name / name).write_bytes((sac.run_dir / name).read_bytes())
    evaluation = done / sac.name / "evaluation.json"
    assert main(["evaluate", str(sac.run_dir), "--episodes", "1", "--device", "cpu", "--out", str(evaluation)]) == 0
    grid_file = tmp_path / "grid.yaml"
    grid_file.write_text(yaml.safe_dump(tiny_grid(tmp_path / "second", grid={"method": ["sac", "toc"], "seed": [0]})))
    capsys.readouterr()
    assert main(["sweep", str(grid_file), "--done", str(done), "--progress-interval", "5"]) == 0
    out = capsys.readouterr().out
    assert f"(0 finished, 1 committed in {done}, 1 to train)" in out
    assert "finished TouchImage-v0__toc__0: 100 env steps" in out and "2/2 runs, 200/200 env steps" in out
    folder = tmp_path / "second" / "sweeps" / "tiny"
    assert (folder / "TouchImage-v0__toc__0" / "final" / "model.zip").exists()
    assert not (folder / sac.name).exists()
    summary = (folder / "summary.md").read_text()
    assert "| sb3_toc/TouchImage-v0 | sac |" in summary and "| sb3_toc/TouchImage-v0 | toc |" in summary


def test_statistics_match_a_hand_computation() -> None:
    scores = np.array([1.0, 2.0, 3.0, 10.0])
    found = estimates(scores, reps=500, seed=0)
    assert found["mean"][0] == 4.0 and found["median"][0] == 2.5
    assert found["iqm"][0] == interquartile_mean(scores) == 2.5  # the middle two of four
    assert interquartile_mean(np.array([1.0, 2.0, 9.0])) == 4.0  # 25% of 3 runs cuts none
    for point, low, high in found.values():
        assert 1.0 <= low <= point <= high <= 10.0
    assert all(math.isnan(low) and math.isnan(high) for _, low, high in estimates(np.array([5.0])).values())
    # Pairs (x > y) + half the ties: 1 beats 0; 2 ties 2 twice and beats 0; 3 beats all: (1 + 2 + 3) / 9.
    assert probability_of_improvement(np.array([1.0, 2.0, 3.0]), np.array([2.0, 2.0, 0.0])) == pytest.approx(6 / 9)


def write_run(folder: Path, method: str, seed: int, steps: list[float], **config) -> Path:
    folder.mkdir(parents=True)
    write_final_model(folder)  # a finished run: the report counts no other
    (folder / "config.json").write_text(json.dumps({"env": "E-v0", "method": method, "seed": seed, **config}))
    with (folder / "metrics.csv").open("w", newline="") as file:
        writer = csv.writer(file)
        writer.writerow(["phase", "timestep", "episode", "env", "episode_steps", "success"])
        for index, value in enumerate(steps):
            writer.writerow(["adapt", 10 * (index + 1), index, 0, value, float(value < 50)])
    return folder


def test_report_groups_ablations_and_compares_with_sac(tmp_path) -> None:
    write_run(tmp_path / "s0", "sac", 0, [100, 80])  # run mean 90
    write_run(tmp_path / "s1", "sac", 1, [60, 60])  # 60
    write_run(tmp_path / "a0", "toc", 0, [40, 60], forward_weight=0.2)  # 50
    write_run(tmp_path / "a1", "toc", 1, [20, 20], forward_weight=0.2)  # 20
    write_run(tmp_path / "b0", "toc", 0, [100, 100], forward_weight=0.8)  # 100
    runs = [load_run(path) for path in find_runs([tmp_path])]
    rows = summarize(runs, metrics=["episode_steps", "success"], reps=200)
    table = {(row["method"], row["ablation"], row["metric"]): row for row in rows}
    low = table[("toc", "forward_weight=0.2", "episode_steps")]
    assert (low["n"], low["mean"], low["median"]) == (2, 35.0, 35.0)
    # Fewer steps is better: both runs (50, 20) beat both SAC runs (90, 60).
    assert low["p_improvement_over_sac"] == 1.0
    high = table[("toc", "forward_weight=0.8", "episode_steps")]
    assert high["p_improvement_over_sac"] == 0.0 and math.isnan(high["mean_low"])  # one run: no interval
    assert table[("toc", "forward_weight=0.2", "success")]["mean"] == 0.75  # run means 0.5 and 1
    assert math.isnan(table[("sac", "", "episode_steps")]["p_improvement_over_sac"])
    with pytest.warns(UserWarning, match=r"too few runs .*adapt/E-v0/toc/forward_weight=0\.8 \(n=1\)"):
        csv_path, md_path = report([tmp_path], out_dir=tmp_path / "out", metrics=["episode_steps"], reps=200)
    summary = md_path.read_text()
    assert "| E-v0 | toc | forward_weight=0.2 | episode_steps | 2 | 35 [" in summary
    assert "| E-v0 | toc | forward_weight=0.8 | episode_steps | 1 | 100 (one run: no interval) |" in summary
    assert "**Too few runs to read as statistics**: adapt/E-v0/sac (n=2)" in summary
    assert len(list(csv.DictReader(csv_path.open()))) == 3
    with pytest.raises(ValueError, match="neither a run folder"):
        find_runs([tmp_path / "out"])


def test_a_sweep_process_killed_mid_run_and_started_again_completes_every_run(tmp_path) -> None:
    """The whole sweep (driver and Ray) killed with SIGKILL while runs are part-way, then the same command again."""
    pytest.importorskip("ray")
    grid_file = tmp_path / "grid.yaml"
    grid_file.write_text(yaml.safe_dump(tiny_grid(tmp_path, explore_steps=200, total_steps=400)))
    command = [sys.executable, "-m", "sb3_toc", "sweep", str(grid_file), "--progress-interval", "5"]
    folder = tmp_path / "sweeps" / "tiny"
    log = tmp_path / "first_sweep.log"
    with log.open("w") as output:
        process = subprocess.Popen(command, start_new_session=True, stdout=output, stderr=subprocess.STDOUT)
    try:
        # Wait for a run part-way, giving up when the sweep ends by itself (a crash is then reported, not waited out).
        deadline = time.monotonic() + 600
        while (
            time.monotonic() < deadline
            and process.poll() is None
            and not any(
                (run / "checkpoint" / "state.json").exists() and not (run / "final").exists()
                for run in folder.glob("*")
            )
        ):
            time.sleep(0.2)
        ended = process.poll()
    finally:
        os.killpg(process.pid, signal.SIGKILL)
        process.wait()
    part_way = [run for run in folder.glob("*") if (run / "checkpoint").exists() and not (run / "final").exists()]
    state = "was still running" if ended is None else f"had exited with {ended}"
    assert part_way, (
        f"no run was part-way when the sweep was killed (it {state}); its output:\n{log.read_text()[-3000:]}"
    )
    again = subprocess.run(command, capture_output=True, text=True, timeout=900)
    assert again.returncode == 0, again.stderr[-2000:]
    for run in sorted(folder.glob("*__*")):
        rows = episode_rows(run)
        keys = [(row["phase"], row["episode"]) for row in rows]
        assert len(rows) == 20 and len(set(keys)) == len(keys), run.name  # 400 steps of 20-step episodes
        assert (run / "final" / "model.zip").exists()


def test_a_ray_that_does_not_start_is_a_clear_error_and_no_run_starts(tmp_path, monkeypatch, capsys) -> None:
    ray = pytest.importorskip("ray")

    def timed_out(**kwargs):
        raise Exception("The current node timed out during startup.")  # what Ray raises on a busy machine

    monkeypatch.setattr(ray, "is_initialized", lambda: False)
    monkeypatch.setattr(ray, "init", timed_out)
    with pytest.raises(ConnectionError, match=r"could not start a local Ray node .*timed out.*ray start --head"):
        sweep(tiny_grid(tmp_path), print_fn=lambda line: None)
    with pytest.raises(ConnectionError, match=r"connect to the Ray cluster at 'auto'"):
        sweep(tiny_grid(tmp_path), address="auto", print_fn=lambda line: None)
    assert not any((tmp_path / "sweeps" / "tiny").glob("*__*"))  # no run folder was made
    grid_file = tmp_path / "grid.yaml"
    grid_file.write_text(yaml.safe_dump(tiny_grid(tmp_path)))
    with pytest.raises(SystemExit) as exit_info:
        main(["sweep", str(grid_file)])
    assert exit_info.value.code == 1 and "could not start a local Ray node" in capsys.readouterr().err


def test_without_ray_the_sweep_says_how_to_install_it(tmp_path, monkeypatch, capsys) -> None:
    monkeypatch.setitem(sys.modules, "ray", None)
    with pytest.raises(ImportError, match=r'pip install -e "\.\[sweep\]"'):
        sweep(tiny_grid(tmp_path), print_fn=lambda line: None)
    grid_file = tmp_path / "grid.yaml"
    grid_file.write_text(yaml.safe_dump(tiny_grid(tmp_path)))
    with pytest.raises(SystemExit) as exit_info:
        main(["sweep", str(grid_file)])
    assert exit_info.value.code == 2 and "sweeps run on Ray" in capsys.readouterr().err


def test_last_logged_step_reads_the_last_complete_row(tmp_path) -> None:
    metrics = tmp_path / "metrics.csv"
    assert last_logged_step(metrics) == 0  # no file
    metrics.write_text("phase,timestep,episode,success\n")
    assert last_logged_step(metrics) == 0  # the header alone
    rows = "".join(f"explore,{200 * (index + 1)},{index},0.0\n" for index in range(2_000))
    metrics.write_text("phase,timestep,episode,success\n" + rows)
    assert last_logged_step(metrics) == 400_000
    assert last_logged_step(metrics, tail_bytes=40) == 400_000  # a tail that starts inside a row
    metrics.write_text("phase,timestep,episode,success\n" + rows + "adapt,400200,20")  # a row being written
    assert last_logged_step(metrics) == 400_000
    metrics.write_text("phase,episode\nexplore,3\n")
    assert last_logged_step(metrics) == 0  # no timestep column
