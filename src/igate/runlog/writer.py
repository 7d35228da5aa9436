"""Writing a run directory: tables flushed per row, manifest before arming.

Crash safety: every row is written as one ``write`` of a complete CSV line and
flushed to the OS at once, so SIGKILL loses at most the row being written (a
partially written last line has no trailing newline, and the reader drops it and
says so).  ``fsync`` is not called per row: it would cost milliseconds per row on
a 10 Hz loop and only protects against power loss, not a killed process.
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
import secrets
import threading
import time
from pathlib import Path
from typing import Any, Mapping

from igate.errors import UserError
from igate.runlog.schema import TABLES, columns, schema_document


class RunLogError(UserError):
    """A run directory or table that cannot be written or read as specified."""


def _cell(value: Any) -> str:
    if value is None:
        return ""
    if isinstance(value, bool):
        return "1" if value else "0"
    if isinstance(value, float):
        if math.isnan(value):
            return ""
        return repr(value)
    return str(value)


class TableWriter:
    """One CSV table; thread-safe; each ``write`` is a complete, flushed line."""

    def __init__(self, path: Path, table: str) -> None:
        if table not in TABLES:
            raise RunLogError(f"unknown run table {table!r}; expected one of {', '.join(TABLES)}")
        self.path = path
        self.table = table
        self.columns = columns(table)
        self._colset = frozenset(self.columns)
        self._lock = threading.Lock()
        # newline="" so csv controls line endings; buffering is irrelevant since we flush.
        self._fh: io.TextIOWrapper | None = open(path, "w", newline="", encoding="utf-8")
        self._write_line(self.columns)
        self.rows_written = 0

    def _write_line(self, cells: Any) -> None:
        buf = io.StringIO()
        csv.writer(buf, lineterminator="\n").writerow(cells)
        assert self._fh is not None
        try:
            self._fh.write(buf.getvalue())
            self._fh.flush()
        except OSError as e:  # a full disk (ENOSPC), a removed medium: one line naming the file
            raise RunLogError(f"{self.path}: cannot write the run record ({e.strerror or e})") from None

    def write(self, row: Mapping[str, Any]) -> None:
        unknown = set(row) - self._colset
        if unknown:
            raise RunLogError(
                f"{self.table}.csv: unknown column(s) {sorted(unknown)}; the schema has {list(self.columns)}"
            )
        with self._lock:
            if self._fh is None:
                raise RunLogError(f"{self.path}: table is closed")
            self._write_line([_cell(row.get(c)) for c in self.columns])
            self.rows_written += 1

    def close(self) -> None:
        with self._lock:
            if self._fh is not None:
                try:
                    self._fh.close()
                except OSError:  # the buffered remainder of a line that already failed (and was reported)
                    pass
                self._fh = None


def new_run_name(wall_time_s: float | None = None) -> str:
    """``<YYYYMMDDTHHMMSSZ>-<4 hex>`` (UTC wall time; the only use of wall time)."""
    t = time.time() if wall_time_s is None else wall_time_s
    return time.strftime("%Y%m%dT%H%M%SZ", time.gmtime(t)) + "-" + secrets.token_hex(2)


class RunWriter:
    """A run directory being written.  Use as a context manager or call ``close()``.

    ``write_manifest`` must be called before arming (the control loop refuses to
    take off without it).  Tables are opened lazily on first use; every table of
    the schema is created (header only) at ``open`` so a run always has all files.
    """

    def __init__(self, path: Path) -> None:
        self.path = path
        self._tables: dict[str, TableWriter] = {}
        self._lock = threading.Lock()
        self.manifest_written = False
        # Called with (table, row) after every row is written (a live viewer's sink); an
        # observer that raises is dropped, never the row or the flight.
        self.observers: list[Any] = []

    @classmethod
    def create(cls, runs_dir: str | Path, *, name: str | None = None) -> "RunWriter":
        runs = Path(runs_dir)
        try:
            runs.mkdir(parents=True, exist_ok=True)
            for _ in range(16):
                path = runs / (name or new_run_name())
                try:
                    path.mkdir()
                    break
                except FileExistsError:
                    if name is not None:
                        raise RunLogError(f"run directory {str(path)!r} already exists") from None
            else:  # pragma: no cover - 16 collisions of 4 hex digits in one second
                raise RunLogError(f"could not create a unique run directory under {str(runs)!r}")
        except OSError as e:
            raise RunLogError(f"cannot create run directory under {str(runs)!r}: {e.strerror}") from None
        w = cls(path)
        _atomic_write_json(path / "schema.json", schema_document())
        for t in TABLES:
            w.table(t)
        return w

    def table(self, name: str) -> TableWriter:
        with self._lock:
            tw = self._tables.get(name)
            if tw is None:
                tw = TableWriter(self.path / f"{name}.csv", name)
                self._tables[name] = tw
            return tw

    def write(self, table: str, row: Mapping[str, Any]) -> None:
        self.table(table).write(row)
        if not self.observers:  # the per-row path of every flight: nothing to do without a viewer
            return
        for obs in list(self.observers):
            try:
                obs(table, row)
            except Exception:  # the run record matters more than its viewer
                self.observers.remove(obs)

    def write_manifest(self, manifest: Mapping[str, Any]) -> None:
        if self.manifest_written:
            raise RunLogError(f"{self.path}/manifest.json is written once, before arming")
        _atomic_write_json(self.path / "manifest.json", manifest)
        self.manifest_written = True

    def write_summary(self, summary: Mapping[str, Any]) -> None:
        _atomic_write_json(self.path / "summary.json", summary)

    def close(self) -> None:
        with self._lock:
            for tw in self._tables.values():
                tw.close()

    def __enter__(self) -> "RunWriter":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _atomic_write_json(path: Path, data: Mapping[str, Any]) -> None:
    tmp = path.with_suffix(path.suffix + ".tmp")
    try:
        with open(tmp, "w", encoding="utf-8") as fh:
            json.dump(data, fh, indent=2, sort_keys=True, default=_json_default)
            fh.write("\n")
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException as e:
        try:  # never leave a half-written <name>.tmp behind
            tmp.unlink()
        except OSError:
            pass
        if isinstance(e, OSError):
            raise RunLogError(f"{path}: cannot write ({e.strerror or e})") from None
        raise


def _json_default(o: Any) -> Any:
    if isinstance(o, Path):
        return str(o)
    if hasattr(o, "tolist"):
        return o.tolist()
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")
