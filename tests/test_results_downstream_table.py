"""results/downstream_table.py's per-run figures, on a committed run folder (issue 15)."""

from __future__ import annotations

import importlib.util
import json
import math
import shutil
from pathlib import Path

import pytest

from sb3_toc.metrics.plotting import load_run

ROOT = Path(__file__).resolve().parents[1]
RUN = ROOT / "results" / "downstream" / "opening_v1" / "Opening-v1__toc__0"


def _table_module():
    spec = importlib.util.spec_from_file_location("downstream_table", ROOT / "results" / "downstream_table.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture()
def run_copy(tmp_path: Path) -> Path:
    copy = tmp_path / RUN.name
    shutil.copytree(RUN, copy, ignore=shutil.ignore_patterns("*.npz"))
    return copy


def test_run_figures_read_both_evaluations(run_copy: Path):
    table = _table_module()
    figures = table.run_figures(load_run(run_copy))
    assert list(figures) == list(table.FIGURES)
    deterministic = json.loads((run_copy / "evaluation.json").read_text())["success_rate"]
    sampled = json.loads((run_copy / "evaluation_stochastic.json").read_text())["success_rate"]
    assert figures["eval_success"] == deterministic
    assert figures["eval_success_sampled"] == sampled
    assert 0.0 <= figures["exploration_success"] <= 1.0 and 0.0 <= figures["success"] <= 1.0


def test_run_figures_without_sampled_evaluation_is_nan(run_copy: Path):
    (run_copy / "evaluation_stochastic.json").unlink()
    figures = _table_module().run_figures(load_run(run_copy))
    assert math.isnan(figures["eval_success_sampled"])
    assert not math.isnan(figures["eval_success"])


def test_run_figures_refuse_a_deterministic_file_as_sampled(run_copy: Path):
    shutil.copy(run_copy / "evaluation.json", run_copy / "evaluation_stochastic.json")
    with pytest.raises(ValueError, match="deterministic=True"):
        _table_module().run_figures(load_run(run_copy))
