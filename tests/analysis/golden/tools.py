"""Test helpers for the golden runs: copy them, and perturb one cell/row/manifest key.

Loaded by the analysis tests with ``load_tools()`` (a file import, so the tests do not
depend on ``tests/`` being a package).  Cells are edited as CSV text, exactly as a
hand-edit of the file would, and written back with the writer's line format.
"""

from __future__ import annotations

import csv
import io
import json
import shutil
from pathlib import Path
from typing import Any, Callable

GOLDEN = Path(__file__).resolve().parent
RUNS = GOLDEN / "rundirs"
RULE = RUNS / "golden_rule"
SVM = RUNS / "golden_svm"
PREREG = GOLDEN / "prereg_svm.md"


def golden_copy(tmp: Path) -> Path:
    """A writable copy of the golden tree (runs, models, prereg); returns its root."""
    dst = tmp / "golden"
    shutil.copytree(GOLDEN, dst, ignore=shutil.ignore_patterns("*.py", "__pycache__"))
    return dst


def read_rows(path: Path) -> tuple[list[str], list[dict[str, str]]]:
    with open(path, encoding="utf-8", newline="") as fh:
        r = csv.DictReader(fh)
        return list(r.fieldnames or []), list(r)


def write_rows(path: Path, header: list[str], rows: list[dict[str, str]]) -> None:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(header)
    for row in rows:
        w.writerow([row.get(c, "") for c in header])
    path.write_text(buf.getvalue(), encoding="utf-8")


def edit_table(run: Path, table: str, fn: Callable[[list[dict[str, str]]], Any]) -> None:
    """Apply ``fn`` to the rows (dicts of strings) of ``run/table.csv`` in place."""
    p = run / f"{table}.csv"
    header, rows = read_rows(p)
    out = fn(rows)
    write_rows(p, header, rows if out is None else out)


def scale_column(run: Path, table: str, column: str, factor: float) -> None:
    def fn(rows: list[dict[str, str]]) -> None:
        for r in rows:
            if r[column] != "":
                r[column] = repr(float(r[column]) * factor)

    edit_table(run, table, fn)


def set_cell(run: Path, table: str, row_index: int, column: str, value: str) -> None:
    """``row_index`` is 0-based over data rows."""

    def fn(rows: list[dict[str, str]]) -> None:
        rows[row_index][column] = value

    edit_table(run, table, fn)


def edit_manifest(run: Path, fn: Callable[[dict[str, Any]], Any]) -> None:
    p = run / "manifest.json"
    m = json.loads(p.read_text(encoding="utf-8"))
    fn(m)
    p.write_text(json.dumps(m, indent=2, sort_keys=True) + "\n", encoding="utf-8")
