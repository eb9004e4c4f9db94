"""A committed seeded run reproduces byte for byte: ``results/reproducibility/`` holds one, made before a refactor."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

RUN = Path(__file__).resolve().parent.parent / "results" / "reproducibility"


@pytest.mark.slow
def test_the_committed_seeded_toc_run_reproduces_byte_for_byte(tmp_path) -> None:
    """Its ``metrics.csv`` (every episode's metrics of both phases) is the same bytes when the run is made again."""
    pytest.importorskip("minitouch_envs")
    from sb3_toc.lab import RunSpec, TwoPhaseRun, run_config

    config = json.loads((RUN / "config.json").read_text())
    spec = RunSpec(**{key: value for key, value in config.items() if key != "resolved"})
    assert run_config(spec)["resolved"] == config["resolved"] | {
        "curiosity": {**config["resolved"]["curiosity"], "features": None, "forward_weight": None}
    }  # the same settings (the file predates the two keys the curiosity group gained)
    TwoPhaseRun(spec, tmp_path / "run").train()
    assert (tmp_path / "run" / "metrics.csv").read_bytes() == (RUN / "metrics.csv").read_bytes()
