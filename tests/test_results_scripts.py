"""The results/ scripts of the downstream comparison (issue 15): collect_runs.py and downstream_table.py."""

from __future__ import annotations

import csv
import importlib.util
import json
import math
import shutil
from pathlib import Path

import pytest

from sb3_toc.metrics.plotting import load_run

ROOT = Path(__file__).resolve().parents[1]
RUN = ROOT / "results" / "downstream" / "opening_v1" / "Opening-v1__toc__0"


def _script(name: str):
    spec = importlib.util.spec_from_file_location(name, ROOT / "results" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture()
def run_copy(tmp_path: Path) -> Path:
    copy = tmp_path / RUN.name
    shutil.copytree(RUN, copy, ignore=shutil.ignore_patterns("*.npz"))
    return copy


def test_run_figures_read_both_evaluations(run_copy: Path):
    table = _script("downstream_table")
    figures = table.run_figures(load_run(run_copy))
    assert list(figures) == list(table.FIGURES)
    deterministic = json.loads((run_copy / "evaluation.json").read_text())["success_rate"]
    sampled = json.loads((run_copy / "evaluation_stochastic.json").read_text())["success_rate"]
    assert figures["eval_success"] == deterministic
    assert figures["eval_success_sampled"] == sampled
    assert 0.0 <= figures["exploration_success"] <= 1.0 and 0.0 <= figures["success"] <= 1.0
    # The first downstream success, counted from the switch, against metrics.csv's own rows.
    with (run_copy / "metrics.csv").open(newline="") as file:
        rows = [row for row in csv.DictReader(file) if row["phase"] == "adapt" and float(row["success"]) > 0]
    first = min(int(row["timestep"]) for row in rows)
    assert (
        figures["first_adapt_success_step"]
        == first - json.loads((run_copy / "config.json").read_text())["explore_steps"]
    )
    assert 0 < figures["first_adapt_success_step"] <= 30000


def test_run_figures_without_sampled_evaluation_is_nan(run_copy: Path):
    (run_copy / "evaluation_stochastic.json").unlink()
    figures = _script("downstream_table").run_figures(load_run(run_copy))
    assert math.isnan(figures["eval_success_sampled"])
    assert not math.isnan(figures["eval_success"])


def test_run_figures_refuse_a_deterministic_file_as_sampled(run_copy: Path):
    shutil.copy(run_copy / "evaluation.json", run_copy / "evaluation_stochastic.json")
    with pytest.raises(ValueError, match="deterministic=True"):
        _script("downstream_table").run_figures(load_run(run_copy))


def test_collect_runs_evaluates_both_ways_and_copies_small_files(tmp_path: Path):
    pytest.importorskip("minitouch_envs")
    from test_sb3_toc_cli import TRAIN

    from sb3_toc.cli import main

    runs, out = tmp_path / "runs", tmp_path / "out"
    assert main([*TRAIN, "--logdir", str(runs)]) == 0
    collect_runs = _script("collect_runs")
    assert collect_runs.collect(runs, out, episodes=1) == ["Playing-v1__toc__0"]
    copied = out / "Playing-v1__toc__0"
    assert not (copied / "evaluation_stochastic.json").exists()
    assert json.loads((copied / "evaluation.json").read_text())["deterministic"] is True
    # Again with sampled actions: the deterministic evaluation is kept, the sampled one added and copied.
    before = (copied / "evaluation.json").read_text()
    assert collect_runs.collect(runs, out, episodes=1, sampled=True) == ["Playing-v1__toc__0"]
    assert (copied / "evaluation.json").read_text() == before
    sampled = json.loads((copied / "evaluation_stochastic.json").read_text())
    assert sampled["deterministic"] is False and sampled["episodes"] == 1
    assert {path.name for path in copied.iterdir()} >= {"config.json", "metrics.csv", "heatmaps_explore.npz"}
    assert not any(path.suffix in (".zip", ".pkl", ".pt") for path in copied.rglob("*"))
    figures = _script("downstream_table").run_figures(load_run(copied))
    assert figures["eval_success_sampled"] == sampled["success_rate"]
