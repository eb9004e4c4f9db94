"""
``metrics.csv`` as a resume needs it: its rows counted, checked and cut back to a checkpoint's (:func:`rewind_metrics`).
"""

from __future__ import annotations

import csv
import io
import math
import os
from pathlib import Path

from sb3_toc.lab.episode_metrics import CSV_COLUMNS, CSV_INDEX_COLUMNS
from sb3_toc.lab.run_files import PARTIAL_SUFFIX, RunFolderError


def count_rows(path: Path) -> int:
    """:return: the number of complete rows (lines after the header) of a CSV file, 0 if it does not exist"""
    if not path.exists():
        return 0
    with path.open("rb") as file:
        lines = sum(chunk.count(b"\n") for chunk in iter(lambda: file.read(1 << 20), b""))
    return max(lines - 1, 0)


def _kept_metrics(path: Path, rows: int) -> tuple[list[bytes], int, bool]:
    """
    :return: the complete lines of a metrics CSV, how many of them a rewind to ``rows`` rows keeps (the header
        and the rows, checked: :func:`check_metrics_text`) and whether a last line was cut short, reading only
    :raises RunFolderError: if the file holds fewer complete rows than ``rows`` or a kept line is not a metrics row
    """
    if not path.exists():
        if rows:
            raise RunFolderError(f"{path} is missing but the checkpoint counted {rows} rows in it: restore it")
        return [], 0, False
    if not path.is_file():
        raise RunFolderError(f"{path} is not a file: remove it (and resume from the start) or restore the file")
    *complete, tail = path.read_bytes().split(b"\n")  # the text after the last newline is empty or a row cut short
    kept = rows + 1 if complete or rows else 0  # the header and the rows; an empty file keeps nothing
    if len(complete) < kept:
        raise RunFolderError(
            f"{path} holds {max(len(complete) - 1, 0)} complete rows but the checkpoint counted {rows}: restore it"
        )
    try:
        text = b"\n".join(complete[:kept]).decode("utf-8")
    except UnicodeDecodeError as error:
        raise RunFolderError(f"{path} is not a text CSV file ({error}): restore it") from error
    if kept:
        check_metrics_text(path, text)
    return complete, kept, bool(tail)


def check_metrics(path: Path, rows: int) -> None:
    """
    Check, reading only, that a rewind of ``path`` to ``rows`` rows (:func:`rewind_metrics`) would succeed.

    :raises RunFolderError: naming the file, and the line where a kept line is not a metrics row
    """
    _kept_metrics(path, rows)


def rewind_metrics(path: Path, rows: int) -> int:
    """
    Keep the header and the first ``rows`` rows of a metrics CSV (one row per line), dropping the rows
    written after the checkpoint a run resumes from and any row cut short by a kill. The rows kept are checked
    first (:func:`check_metrics_text`): a refusal writes nothing.

    :param path: the CSV file
    :param rows: the number of rows to keep
    :return: the number of rows dropped
    :raises RunFolderError: if the file holds fewer complete rows than ``rows``, or a kept line is not a metrics row
    """
    complete, kept, cut = _kept_metrics(path, rows)
    dropped = len(complete) - kept + cut
    if dropped:
        temporary = path.with_name(path.name + PARTIAL_SUFFIX)
        temporary.write_bytes(b"".join(line + b"\n" for line in complete[:kept]))
        os.replace(temporary, path)
    return dropped


def check_metrics_text(path: Path, text: str) -> None:
    """
    Check the complete rows of a ``metrics.csv`` that a resume keeps: the header is the metrics columns
    (:data:`~sb3_toc.lab.episode_metrics.CSV_COLUMNS`), each row has their number of cells, its step, episode and env
    are whole numbers and each metric is a finite number or empty/``nan`` (no value, e.g. ``steps_to_success`` of a
    failed episode).

    :param path: the file, for the messages
    :param text: its header and the rows kept, one per line
    :raises RunFolderError: naming the file, the line and the cell
    """
    header, *rows = csv.reader(io.StringIO(text, newline=""))
    if tuple(header) != CSV_COLUMNS:
        raise RunFolderError(
            f"{path} line 1 has the columns {header}, not the metrics columns {list(CSV_COLUMNS)}: restore the file"
        )
    counters = CSV_INDEX_COLUMNS[1:]
    for line, cells in enumerate(rows, 2):
        if len(cells) != len(CSV_COLUMNS):
            raise RunFolderError(
                f"{path} line {line} has {len(cells)} cells where the header has {len(CSV_COLUMNS)}: restore the file"
            )
        for column, cell in zip(CSV_COLUMNS, cells):
            if column == "phase":
                good, kind = bool(cell), "a phase name"
            elif column in counters:
                good, kind = cell.isdigit(), "a whole number"
            else:
                good, kind = _is_metric(cell), "a finite number or empty"
            if not good:
                raise RunFolderError(f"{path} line {line}: {column}={cell!r} is not {kind}: restore the file")


def _is_metric(cell: str) -> bool:
    """:return: whether a cell is a finite number, or no value (empty or NaN, in any spelling float() reads), as the
    plots and reports read it (:func:`sb3_toc.lab.run_reader.load_run`)"""
    if cell == "":
        return True
    try:
        value = float(cell)
    except ValueError:
        return False
    return math.isfinite(value) or math.isnan(value)
