"""Run folders to summary tables and learning curves: values computed by hand, the PNG, errors."""

from __future__ import annotations

import csv
import json
import math
import shutil
import struct
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

from sb3_toc.lab import CSV_COLUMNS
from sb3_toc.lab.plotting import learning_curves, load_run, plot_runs

ENV = "MiniTouch/Pushing-v1"
NAN = math.nan
# Per (method, seed): explore episodes at timesteps 5, 15, 25, 35 as (success, steps_to_success, touch_interaction),
# then adapt episodes at timesteps 40, 50 as (success,).
EXPLORE_TIMESTEPS = (5, 15, 25, 35)
ADAPT_TIMESTEPS = (40, 50)
RUNS = {
    ("toc", 0): ([(1, 5, 2.0), (0, NAN, 4.0), (1, 7, 6.0), (1, 9, 8.0)], [1, 1]),
    ("toc", 1): ([(0, NAN, 1.0), (0, NAN, 1.0), (1, 3, 1.0), (1, 5, 1.0)], [1, 0]),
    ("icm", 0): ([(0, NAN, 0.5), (0, NAN, 0.5), (0, NAN, 0.5), (1, 20, 0.5)], [0, 0]),
    ("icm", 1): ([(0, NAN, 0.0), (0, NAN, 0.0), (0, NAN, 0.0), (0, NAN, 0.0)], [1, 0]),
}


def write_final_model(folder: Path) -> None:
    """What marks a finished run: final/model.zip, a whole zip archive with SB3's ``data`` member."""
    (folder / "final").mkdir(parents=True)
    with zipfile.ZipFile(folder / "final" / "model.zip", "w") as archive:
        archive.writestr("data", "{}")


def write_run(folder: Path, method: str, seed: int, env: str = ENV) -> Path:
    """A finished run folder like the training command writes: config.json, a metrics.csv with both phases, and
    final/model.zip."""
    explore, adapt = RUNS[(method, seed)]
    folder.mkdir(parents=True)
    write_final_model(folder)
    (folder / "config.json").write_text(json.dumps({"method": method, "seed": seed, "env": env, "steps": 40}))
    with (folder / "metrics.csv").open("w", newline="") as file:
        writer = csv.DictWriter(file, CSV_COLUMNS, restval="nan")
        writer.writeheader()
        for episode, (timestep, (success, to_success, touch)) in enumerate(zip(EXPLORE_TIMESTEPS, explore)):
            writer.writerow(
                {"phase": "explore", "timestep": timestep, "episode": episode, "env": 0, "success": float(success)}
                | {"steps_to_success": to_success, "touch_interaction": touch}
            )
        for episode, (timestep, success) in enumerate(zip(ADAPT_TIMESTEPS, adapt)):
            writer.writerow(
                {"phase": "adapt", "timestep": timestep, "episode": episode, "env": 0, "success": float(success)}
            )
    return folder


@pytest.fixture
def run_dirs(tmp_path: Path) -> list[Path]:
    return [write_run(tmp_path / f"{method}_{seed}", method, seed) for method, seed in RUNS]


def test_load_run_reads_config_and_phases(run_dirs: list[Path]) -> None:
    run = load_run(run_dirs[0])
    assert (run.method, run.seed, run.env) == ("toc", 0, ENV)
    assert list(run.phases) == ["explore", "adapt"]
    np.testing.assert_array_equal(run.phases["explore"]["timestep"], EXPLORE_TIMESTEPS)
    np.testing.assert_array_equal(run.phases["explore"]["steps_to_success"], [5, NAN, 7, 9])
    assert np.isnan(run.phases["adapt"]["touch_interaction"]).all()


def test_rows_cut_short_or_garbled_are_refused_with_their_line(run_dirs: list[Path]) -> None:
    path = run_dirs[0] / "metrics.csv"
    lines = path.read_text().splitlines(keepends=True)
    cut = lines[2][: len(lines[2]) // 3] + "\n"  # row 2 of 6 (line 3) lost its end mid-file
    path.write_text("".join([*lines[:2], cut, *lines[3:]]))
    with pytest.raises(ValueError, match=r"metrics\.csv line 3 has \d+ cells where the header has"):
        load_run(run_dirs[0])
    path.write_text("".join(lines).replace("explore,25,", "explore,2x5,", 1))
    with pytest.raises(ValueError, match=r"metrics\.csv line 4: timestep='2x5' is not a number"):
        load_run(run_dirs[0])
    path.write_bytes(b"\x80\x81\xfe binary")
    with pytest.raises(ValueError, match=r"metrics\.csv is not a text CSV file"):
        load_run(run_dirs[0])
    (run_dirs[1] / "config.json").write_text('{"method": ')
    with pytest.raises(ValueError, match=r"config\.json is not readable JSON"):
        load_run(run_dirs[1])
    # The last line of a run killed while writing it is dropped with a warning (a resume drops it too).
    (run_dirs[2] / "metrics.csv").write_text("".join(lines) + "adapt,60,2,0,1")
    with pytest.warns(UserWarning, match="dropped its last line 8, cut short"):
        run = load_run(run_dirs[2])
    np.testing.assert_array_equal(run.phases["adapt"]["timestep"], ADAPT_TIMESTEPS)


def test_learning_curves_bin_by_timestep(run_dirs: list[Path]) -> None:
    curves = learning_curves(run_dirs, metrics=["success"], bins=2)
    explore_toc, explore_icm, adapt_toc, adapt_icm = curves
    # explore: bins over the phase's span [5, 35]: [5, 20) and [20, 35]: timesteps 5, 15 | 25, 35.
    np.testing.assert_allclose(explore_toc.steps, [12.5, 27.5])
    np.testing.assert_allclose(explore_toc.mean, [0.25, 1.0])  # seed 0: 0.5, 1; seed 1: 0, 1
    np.testing.assert_allclose(explore_toc.std, [0.25, 0.0])
    np.testing.assert_allclose(explore_icm.mean, [0.0, 0.25])
    assert (explore_icm.method, explore_icm.seeds) == ("icm", [0, 1])
    # adapt continues the timestep count: bins over its own span [40, 50], one episode in each.
    np.testing.assert_allclose(adapt_toc.steps, [42.5, 47.5])
    np.testing.assert_allclose(adapt_toc.mean, [1.0, 0.5])  # seed 0: 1, 1; seed 1: 1, 0
    np.testing.assert_allclose(adapt_toc.std, [0.0, 0.5])
    np.testing.assert_allclose(adapt_icm.mean, [0.5, 0.0])
    three = learning_curves(run_dirs, metrics=["success"], bins=3, phase="adapt")[0]
    assert np.isnan(three.mean[1]) and np.isnan(three.std[1])  # the middle bin holds no episode
    np.testing.assert_allclose(three.mean[[0, 2]], [1.0, 0.5])
    default = learning_curves(run_dirs, phase="explore")
    assert list(dict.fromkeys(curve.metric for curve in default)) == [
        "success",
        "steps_to_success",
        "touch_interaction",
    ]  # the metrics some episode has, in METRIC_NAMES order


def test_plot_runs_writes_a_png(run_dirs: list[Path], tmp_path: Path) -> None:
    pytest.importorskip("matplotlib")
    out = plot_runs(run_dirs, tmp_path / "figures" / "curves.png", metrics=["success", "touch_interaction"], bins=4)
    assert out == tmp_path / "figures" / "curves.png"
    data = out.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 5_000
    width, height = struct.unpack(">II", data[16:24])
    assert (width, height) == (900, 640)  # 2 metrics x 4.5 in, 2 phases x 3.2 in, at 100 dpi
    # By default the paper's four metrics (those the runs have), and every metric wraps onto rows of 4 panels.
    default = plot_runs(run_dirs, tmp_path / "default.png", bins=4).read_bytes()
    assert struct.unpack(">II", default[16:24]) == (900, 640)  # success and touch_interaction are the runs' only ones
    every = plot_runs(run_dirs, tmp_path / "all.png", metrics=["all"], bins=4).read_bytes()
    assert struct.unpack(">II", every[16:24]) == (1350, 640)  # success, steps_to_success, touch_interaction


def test_plot_runs_without_matplotlib_says_how_to_install(
    run_dirs: list[Path], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setitem(sys.modules, "matplotlib.figure", None)
    with pytest.raises(ImportError, match=r"sb3-toc\[plots\]"):
        plot_runs(run_dirs, tmp_path / "curves.png")


def test_missing_files_raise(run_dirs: list[Path], tmp_path: Path) -> None:
    (run_dirs[0] / "metrics.csv").unlink()
    with pytest.raises(FileNotFoundError, match=r"toc_0 has no metrics\.csv"):
        load_run(run_dirs[0])
    # Among other runs, a run not started (config.json alone) is left out, and named.
    with pytest.warns(UserWarning, match=r"left out .*toc_0 \(no metrics\.csv: a run not started\)"):
        curves = learning_curves(run_dirs, metrics=["success"], bins=2)
    assert [curve.seeds for curve in curves[:2]] == [[1], [0, 1]]
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(FileNotFoundError, match=r"has no config\.json"):
        learning_curves([empty])


@pytest.mark.parametrize(
    ("config", "message"),
    [({"method": "toc", "env": ENV}, "'seed' as a int"), ({"method": "toc", "seed": 0, "env": 3}, "'env' as a str")],
)
def test_bad_config_raises(run_dirs: list[Path], config: dict, message: str) -> None:
    (run_dirs[0] / "config.json").write_text(json.dumps(config))
    with pytest.raises(ValueError, match=message):
        learning_curves(run_dirs)


def test_bad_arguments_raise(run_dirs: list[Path], tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="non-empty list"):
        learning_curves([])
    with pytest.raises(ValueError, match="non-empty list"):
        learning_curves(str(run_dirs[0]))
    with pytest.raises(ValueError, match=r"unknown metrics \['reward'\]; accepted: \['success'"):
        learning_curves(run_dirs, metrics=["success", "reward"])
    with pytest.raises(ValueError, match="bins must be a positive integer, got 0"):
        learning_curves(run_dirs, bins=0)
    with pytest.raises(ValueError, match=r"phase 'test'; phases found: \['explore', 'adapt'\]"):
        learning_curves(run_dirs, phase="test")
    copy = shutil.copytree(run_dirs[0], tmp_path / "copy")
    with pytest.raises(ValueError, match="are both env"):
        learning_curves([run_dirs[0], copy])


def test_learning_curves_carry_the_bootstrap_interval_of_the_mean(run_dirs: list[Path]) -> None:
    explore_toc = learning_curves(run_dirs, metrics=["success"], bins=2)[0]
    # Bin 0: the seeds' means 0.5 and 0; the resampled means are 0, 0.25 or 0.5 (1/4, 1/2, 1/4): [0, 0.5].
    np.testing.assert_allclose(explore_toc.low, [0.0, 1.0])
    np.testing.assert_allclose(explore_toc.high, [0.5, 1.0])
    assert (explore_toc.low <= explore_toc.mean).all() and (explore_toc.mean <= explore_toc.high).all()
    one_seed = learning_curves(run_dirs[:1], metrics=["success"], bins=2)[0]
    assert np.isnan(one_seed.low).all() and np.isnan(one_seed.high).all()  # no interval from one seed
    again = learning_curves(run_dirs, metrics=["success"], bins=2)[0]
    np.testing.assert_array_equal(again.low, explore_toc.low)  # a fixed seed: the same runs, the same bands


def test_plot_runs_draws_either_band_and_refuses_others(run_dirs: list[Path], tmp_path: Path) -> None:
    pytest.importorskip("matplotlib")
    std = plot_runs(run_dirs, tmp_path / "std.png", metrics=["touch_interaction"], bins=4).read_bytes()
    boot = plot_runs(run_dirs, tmp_path / "b.png", metrics=["touch_interaction"], bins=4, band="bootstrap").read_bytes()
    assert std != boot and boot[:8] == b"\x89PNG\r\n\x1a\n"
    with pytest.raises(ValueError, match=r"unknown band 'iqr': accepted are \['std', 'bootstrap'\]"):
        plot_runs(run_dirs, tmp_path / "x.png", band="iqr")


def test_a_band_stays_within_the_values_its_metric_takes(run_dirs: list[Path], tmp_path: Path, monkeypatch) -> None:
    """A rate's std band within [0, 1], a variance's above 0: the mean ± std of three seeds would leave them."""
    pytest.importorskip("matplotlib")
    from matplotlib.axes import Axes

    monkeypatch.setitem(RUNS, ("toc", 2), ([(0, NAN, 20.0), (0, NAN, 20.0), (0, NAN, 20.0), (0, NAN, 20.0)], [0, 0]))
    third = write_run(tmp_path / "toc_2", "toc", 2)
    drawn: list[tuple[Axes, np.ndarray, np.ndarray]] = []
    fill_between = Axes.fill_between

    def recorded(self, x, low, high, **kwargs):
        drawn.append((self, np.asarray(low), np.asarray(high)))
        return fill_between(self, x, low, high, **kwargs)

    monkeypatch.setattr(Axes, "fill_between", recorded)
    curves = learning_curves([*run_dirs, third], metrics=["success", "touch_interaction"], bins=4)
    [success] = [c for c in curves if (c.phase, c.method, c.metric) == ("adapt", "toc", "success")]
    [touch] = [c for c in curves if (c.phase, c.method, c.metric) == ("explore", "toc", "touch_interaction")]
    assert np.nanmax(success.mean + success.std) > 1 and np.nanmin(touch.mean - touch.std) < 0  # unclipped
    plot_runs([*run_dirs, third], tmp_path / "bands.png", metrics=["success", "touch_interaction"], bins=4)
    bands = {(ax.get_title(), round(float(np.nanmax(high)), 6)): (low, high) for ax, low, high in drawn}
    adapt_success = [band for (title, _), band in bands.items() if title == "adapt: success"]
    explore_touch = [band for (title, _), band in bands.items() if title == "explore: touch_interaction"]
    assert adapt_success and explore_touch
    for low, high in adapt_success:
        assert np.nanmin(low) >= 0 and np.nanmax(high) <= 1
    assert any(np.nanmax(high) == 1 for _, high in adapt_success)  # toc's band reaches the bound, clipped there
    for low, _ in explore_touch:
        assert np.nanmin(low) >= 0
    assert any(np.nanmin(low) == 0 for low, _ in explore_touch)


def test_report_draws_its_learning_curves_unless_told_not_to(run_dirs: list[Path], tmp_path: Path, capsys) -> None:
    pytest.importorskip("matplotlib")
    from sb3_toc.lab.cli import main

    folder = run_dirs[0].parent
    assert main(["report", str(folder), "--out", str(tmp_path / "report")]) == 0
    figure = tmp_path / "report" / "learning_curves.png"
    assert figure.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    width, height = struct.unpack(">II", figure.read_bytes()[16:24])
    assert (width, height) == (1350, 640)  # the reported metrics the runs have: 3 panels, 2 phases
    assert f"wrote {figure}" in capsys.readouterr().out
    assert main(["report", str(folder), "--out", str(tmp_path / "tables"), "--no-figure"]) == 0
    assert (tmp_path / "tables" / "summary.md").exists() and not (tmp_path / "tables" / "learning_curves.png").exists()
