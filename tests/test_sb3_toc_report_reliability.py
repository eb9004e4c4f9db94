"""What report and plot count: finished runs only (unless asked), rows written whole, metric cells that are numbers."""

from __future__ import annotations

import csv
import json
import warnings
from pathlib import Path

import numpy as np
import pytest
from test_sb3_toc_plotting import write_final_model

from sb3_toc.lab import CSV_COLUMNS
from sb3_toc.lab.cli import main
from sb3_toc.lab.plotting import learning_curves, load_run, plot_runs
from sb3_toc.lab.report import find_runs, report

ROOT = Path(__file__).resolve().parents[1]
ENV = "MiniTouch/Pushing-v1"
EPISODE = 20  # env steps of every episode
EXPLORE_STEPS, TOTAL_STEPS = 60, 100


def write_run(folder: Path, seed: int, marker: str | None = "model", last: int = TOTAL_STEPS, **config) -> Path:
    """
    A run folder of ``EPISODE``-step episodes up to step ``last``, and what marks how far it got (``marker``):
    ``"model"`` a whole final/model.zip; ``"checkpoint"`` a checkpoint/ (a run training, or killed); ``"evaluation"``
    / ``"evaluation of checkpoint"`` a copy's evaluation.json of final/model.zip / checkpoint/model.zip; ``"cut
    model"`` a final/model.zip cut short; ``None`` nothing (a copy of the small files).
    """
    folder.mkdir(parents=True)
    settings = {"env": ENV, "method": "toc", "seed": seed, "total_steps": TOTAL_STEPS, "n_envs": 1, **config}
    (folder / "config.json").write_text(json.dumps(settings))
    with (folder / "metrics.csv").open("w", newline="") as file:
        writer = csv.DictWriter(file, CSV_COLUMNS, restval="nan")
        writer.writeheader()
        for episode, step in enumerate(range(EPISODE, last + 1, EPISODE)):
            phase = "explore" if step <= EXPLORE_STEPS else "adapt"
            row = {"phase": phase, "timestep": step, "episode": episode, "env": 0, "episode_steps": EPISODE}
            writer.writerow(row | {"success": float(seed % 2), "touch_interaction": seed + step / 100})
    if marker == "model":
        write_final_model(folder)
    elif marker == "cut model":
        (folder / "final").mkdir()
        (folder / "final" / "model.zip").write_bytes(b"PK\x03\x04 cut")
    elif marker == "checkpoint":
        (folder / "checkpoint").mkdir()
        (folder / "checkpoint" / "state.json").write_text("{}")
    elif marker is not None:
        model = "final/model.zip" if marker == "evaluation" else "checkpoint/model.zip"
        (folder / "evaluation.json").write_text(json.dumps({"model": model, "episodes": 1, "success_rate": 0.0}))
    return folder


@pytest.fixture
def sweep_folder(tmp_path: Path) -> Path:
    """Three finished seeds and a fourth killed half-way (its checkpoint, half its rows)."""
    folder = tmp_path / "sweep"
    for seed in range(3):
        write_run(folder / f"Pushing-v1__toc__{seed}", seed)
    write_run(folder / "Pushing-v1__toc__3", 3, marker="checkpoint", last=TOTAL_STEPS // 2)
    return folder


def left_out(caught: list[warnings.WarningMessage]) -> list[str]:
    return [str(warning.message) for warning in caught if str(warning.message).startswith("left out")]


def summary_rows(path: Path) -> dict[tuple[str, str], dict[str, str]]:
    with path.open(newline="") as file:
        return {(row["phase"], row["metric"]): row for row in csv.DictReader(file)}


def test_report_leaves_out_a_part_way_run_and_names_it(sweep_folder: Path, tmp_path: Path) -> None:
    reason = r"left out .*Pushing-v1__toc__3 \(no final/model\.zip beside its checkpoint: a part-way run\)"
    with pytest.warns(UserWarning, match=reason) as caught:
        csv_path, md_path = report([sweep_folder], metrics=["success", "touch_interaction"], reps=100)
    assert len(left_out(caught)) == 1 and "--include-unfinished" in left_out(caught)[0]
    rows = summary_rows(csv_path)
    assert (rows[("explore", "success")]["n"], rows[("explore", "success")]["seeds"]) == ("3", "0 1 2")
    assert float(rows[("explore", "success")]["mean"]) == pytest.approx(1 / 3)  # seeds 0, 1, 2: 0, 1, 0
    assert "part_way" not in rows[("explore", "success")] and "part-way" not in md_path.read_text()
    # The command line says the same, and the figure draws the same three seeds.
    pytest.importorskip("matplotlib")
    with pytest.warns(UserWarning, match=reason):
        assert main(["report", str(sweep_folder), "--out", str(tmp_path / "cli"), "--metrics", "success"]) == 0
    assert summary_rows(tmp_path / "cli" / "summary.csv")[("explore", "success")]["seeds"] == "0 1 2"
    with pytest.warns(UserWarning, match=reason):
        curves = learning_curves(find_runs([sweep_folder]), metrics=["success"], bins=2)
    assert all(curve.seeds == [0, 1, 2] and curve.part_way == 0 for curve in curves)


def test_include_unfinished_counts_part_way_runs_and_marks_them(sweep_folder: Path, tmp_path: Path) -> None:
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        csv_path, md_path = report([sweep_folder], metrics=["success"], reps=100, include_unfinished=True)
    assert left_out(caught) == []
    row = summary_rows(csv_path)[("explore", "success")]
    assert (row["n"], row["seeds"], row["part_way"]) == ("4", "0 1 2 3", "1")
    summary = md_path.read_text()
    assert "| MiniTouch/Pushing-v1 | toc *(1 of 4 part-way)* | - | success | 4 |" in summary
    assert "**Part-way runs counted** (include_unfinished)" in summary
    command = ["report", str(sweep_folder), "--out", str(tmp_path / "cli"), "--no-figure", "--include-unfinished"]
    assert main(command) == 0
    assert summary_rows(tmp_path / "cli" / "summary.csv")[("explore", "success")]["part_way"] == "1"
    curves = learning_curves(find_runs([sweep_folder]), metrics=["success"], bins=2, include_unfinished=True)
    explore, adapt = curves  # the part-way seed had no downstream episode yet
    assert (explore.seeds, explore.part_way, adapt.seeds, adapt.part_way) == ([0, 1, 2, 3], 1, [0, 1, 2], 0)
    pytest.importorskip("matplotlib")
    out = tmp_path / "curves.png"
    assert main(["plot", *map(str, find_runs([sweep_folder])), "--out", str(out), "--include-unfinished"]) == 0
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_every_run_left_out_is_refused_naming_the_folders_and_the_flag(tmp_path: Path, capsys) -> None:
    folder = tmp_path / "sweep"
    runs = [write_run(folder / f"toc_{seed}", seed, marker="checkpoint", last=40) for seed in range(2)]
    message = r"no finished run to count, every folder was left out: .*toc_0 \(.*\); .*toc_1 \(.*--include-unfinished"
    with pytest.raises(ValueError, match=message):
        report([folder], metrics=["success"], reps=100)
    with pytest.raises(ValueError, match=message):
        learning_curves(runs)
    with pytest.raises(SystemExit) as refused:
        main(["report", str(folder), "--no-figure"])
    assert refused.value.code == 2
    err = capsys.readouterr().err
    assert "sb3-toc report: error: no finished run to count" in err and "toc_1" in err
    assert not (folder / "summary.csv").exists()
    with pytest.raises(SystemExit) as refused:
        main(["plot", *map(str, runs), "--out", str(tmp_path / "x.png")])
    assert refused.value.code == 2 and "--include-unfinished" in capsys.readouterr().err


@pytest.mark.parametrize(
    ("marker", "last", "config", "reason"),
    [
        ("evaluation", TOTAL_STEPS, {}, ""),
        ("evaluation of checkpoint", TOTAL_STEPS, {}, "evaluates checkpoint/model.zip, not final/model.zip"),
        (None, TOTAL_STEPS, {}, ""),  # a copy made before evaluation.json was copied with it: its rows tell
        (None, TOTAL_STEPS - EPISODE, {}, ""),  # the episode under way at the end is never logged
        (None, TOTAL_STEPS - 2 * EPISODE, {}, "its episodes end at step 60 of 100: a part-way run"),
        (None, TOTAL_STEPS - 2 * EPISODE, {"n_envs": 2}, ""),  # two envs: two episodes under way
        (None, TOTAL_STEPS, {"total_steps": None}, "no total_steps in config.json: cannot tell that it finished"),
        ("cut model", TOTAL_STEPS, {}, "its final/model.zip is not a whole zip archive"),
    ],
)
def test_a_folder_without_the_model_is_finished_by_its_evaluation_or_its_rows(
    tmp_path: Path, marker: str | None, last: int, config: dict, reason: str
) -> None:
    from sb3_toc.lab.plotting import read_runs

    finished = [write_run(tmp_path / f"toc_{seed}", seed) for seed in range(2)]
    copy = write_run(tmp_path / "toc_2", 2, marker=marker, last=last, **config)
    found = load_run(copy).part_way
    assert reason in found if reason else found == ""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        runs = read_runs([*finished, copy])
    assert [run.seed for run in runs] == ([0, 1] if reason else [0, 1, 2])
    messages = left_out(caught)
    if reason:
        assert len(messages) == 1 and messages[0].startswith(f"left out {copy} (") and reason in messages[0]
    else:
        assert messages == []


def test_a_run_not_started_is_left_out_and_named(sweep_folder: Path) -> None:
    (sweep_folder / "Pushing-v1__toc__4").mkdir()
    (sweep_folder / "Pushing-v1__toc__4" / "config.json").write_text(json.dumps({"env": ENV, "method": "toc"}))
    with pytest.warns(UserWarning, match=r"left out .*toc__4 \(no metrics\.csv: a run not started\)") as caught:
        csv_path, _ = report([sweep_folder], metrics=["success"], reps=100)
    assert len(left_out(caught)) == 2  # and the part-way seed 3
    assert summary_rows(csv_path)[("explore", "success")]["seeds"] == "0 1 2"


def test_report_of_a_sweep_folder_counts_the_runs_of_the_sweeps_summary(tmp_path: Path) -> None:
    from test_sb3_toc_sweep import tiny_grid

    from sb3_toc.lab.sweep import _write_report, load_sweep

    plan = load_sweep(tiny_grid(tmp_path, grid={"method": ["toc"], "seed": [0, 1, 2, 3]}))
    for run in plan.runs:  # three finished, the last one killed half-way
        killed = run.spec.seed == 3
        write_run(run.run_dir, run.spec.seed, marker="checkpoint" if killed else "model", last=40 if killed else 100)
        (run.run_dir / "config.json").write_text(json.dumps(run.trainer().config))
    lines: list[str] = []
    _write_report(plan, [], lines.append)  # what a sweep writes at its end: its finished and committed runs
    with pytest.warns(UserWarning, match=r"left out .*TouchImage-v0__toc__3 \(no final/model\.zip"):
        csv_path, _ = report([plan.folder], out_dir=tmp_path / "again")
    assert csv_path.read_text() == (plan.folder / "summary.csv").read_text()
    assert summary_rows(csv_path)[("explore", "success")]["seeds"] == "0 1 2"


def test_the_committed_results_read_as_finished_and_the_part_way_ones_do_not() -> None:
    # The committed folders hold no model: their evaluation.json, or their rows, tell that they finished.
    reported = ["archive/playing", "archive/playing_lr", "state/pilot", "state/opening", "opening_v3"]
    reported += [str(path.relative_to(ROOT / "results")) for path in (ROOT / "results/archive/downstream").iterdir()]
    folders = [ROOT / "results" / name for name in reported if (ROOT / "results" / name).is_dir()]
    runs = [load_run(path) for path in find_runs(folders) if (path / "metrics.csv").is_file()]
    assert len(runs) > 100 and [run.path for run in runs if run.part_way] == []
    part_way = [load_run(path) for path in find_runs([ROOT / "results/archive/state_opening_partway"])]
    assert len(part_way) == 2 and all("a part-way run" in run.part_way for run in part_way)


@pytest.mark.parametrize("cut", ["0.90424978137", "7.2"])  # 0.904249781370163 and 7.2e-05, cut short
def test_a_last_row_cut_inside_its_last_cell_is_dropped(tmp_path: Path, cut: str) -> None:
    runs = [write_run(tmp_path / f"toc_{seed}", seed) for seed in range(3)]
    path = runs[0] / "metrics.csv"
    metric = CSV_COLUMNS[-1]  # the last cell of a row, which no other row of these runs has a value for
    row = ["adapt", str(TOTAL_STEPS + EPISODE), "5", "0", *["nan"] * (len(CSV_COLUMNS) - 5), cut]
    path.write_text(path.read_text() + ",".join(row))  # killed while writing its last cell: as many cells, no line end
    with pytest.warns(UserWarning, match=r"metrics\.csv: dropped its last line 7, cut short \(no line end"):
        run = load_run(runs[0])
    assert run.phases["adapt"]["timestep"].tolist() == [80, 100] and np.isnan(run.phases["adapt"][metric]).all()
    with pytest.warns(UserWarning, match=r"dropped its last line 7"):
        csv_path, _ = report([tmp_path], metrics=[metric], reps=100)
    assert summary_rows(csv_path)[("adapt", metric)]["n"] == "0"  # no run has a value: not 0.904... nor 7.2
    path.write_text(path.read_text() + "\n")  # the same row, whole: it counts
    assert load_run(runs[0]).phases["adapt"][metric][-1] == float(cut)


@pytest.mark.parametrize("cell", ["inf", "-inf", "Infinity", "1e999", "0.5x", "--"])
def test_a_metric_cell_that_is_no_finite_number_is_named(tmp_path: Path, cell: str) -> None:
    runs = [write_run(tmp_path / f"toc_{seed}", seed) for seed in range(3)]
    path = runs[1] / "metrics.csv"
    lines = path.read_text().splitlines(keepends=True)
    cells = lines[2].rstrip("\r\n").split(",")
    column = CSV_COLUMNS.index("touch_interaction")
    cells[column] = cell
    path.write_text("".join([*lines[:2], ",".join(cells) + "\n", *lines[3:]]))
    message = rf"toc_1/metrics\.csv line 3: touch_interaction={cell!r} is not"
    with pytest.raises(ValueError, match=message):
        report([tmp_path], metrics=["touch_interaction"], reps=100)
    with pytest.raises(ValueError, match=message):
        learning_curves(runs)


def test_empty_and_nan_cells_are_an_episode_without_the_value(tmp_path: Path) -> None:
    runs = [write_run(tmp_path / f"toc_{seed}", seed) for seed in range(3)]
    path = runs[1] / "metrics.csv"
    lines = path.read_text().splitlines(keepends=True)
    column = CSV_COLUMNS.index("touch_interaction")
    for index, cell in ((1, ""), (2, "nan"), (3, "NaN")):
        cells = lines[index].rstrip("\r\n").split(",")
        cells[column] = cell
        lines[index] = ",".join(cells) + "\n"
    path.write_text("".join(lines))
    assert np.isnan(load_run(runs[1]).phases["explore"]["touch_interaction"]).all()
    csv_path, _ = report([tmp_path], metrics=["touch_interaction"], reps=100)
    assert summary_rows(csv_path)[("explore", "touch_interaction")]["n"] == "2"  # seed 1 has no explore value
    cells = lines[1].rstrip("\r\n").split(",")
    cells[CSV_COLUMNS.index("timestep")] = ""
    path.write_text("".join([lines[0], ",".join(cells) + "\n", *lines[2:]]))
    with pytest.raises(ValueError, match=r"line 2: timestep='' is not the env step the episode ended at"):
        load_run(runs[1])


def test_plot_runs_leaves_out_a_part_way_run(sweep_folder: Path, tmp_path: Path) -> None:
    pytest.importorskip("matplotlib")
    runs = find_runs([sweep_folder])
    with pytest.warns(UserWarning, match=r"left out .*Pushing-v1__toc__3"):
        default = plot_runs(runs, tmp_path / "default.png", metrics=["success"], bins=2).read_bytes()
    included = plot_runs(runs, tmp_path / "all.png", metrics=["success"], bins=2, include_unfinished=True)
    assert default != included.read_bytes()  # another mean, and the legend says "4 seeds, 1 part-way"
