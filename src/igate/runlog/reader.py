"""Reading a run directory back, with clear errors naming file and row."""

from __future__ import annotations

import csv
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from igate.runlog.schema import OLDEST_READABLE_VERSION, SCHEMA_VERSION, TABLES, columns_missing_in
from igate.runlog.writer import RunLogError


def _parse(value: str, type_: str) -> Any:
    if value == "":
        return None
    if type_ == "int":
        return int(value)
    if type_ == "float":
        v = float(value)
        if math.isnan(v):
            return None
        return v
    if type_ == "bool":
        if value in ("1", "true", "True"):
            return True
        if value in ("0", "false", "False"):
            return False
        raise ValueError("not a boolean (expected 0 or 1)")
    return value


@dataclass
class Run:
    path: Path
    manifest: dict[str, Any]
    tables: dict[str, list[dict[str, Any]]]
    summary: dict[str, Any] | None
    warnings: list[str] = field(default_factory=list)
    # The schema version the run was written at, when older than SCHEMA_VERSION (it was
    # read through the migration: columns added since read as empty); None otherwise.
    migrated_from: int | None = None

    def column(self, table: str, name: str) -> list[Any]:
        return [r.get(name) for r in self.tables.get(table, [])]


# Columns whose values are a closed set (the arbiter's modes); anything else is a corrupt
# or foreign run, refused rather than counted as a mode of its own.
_MODE_COLUMNS = {"decisions": ("mode", "prev_mode", "candidate_mode")}


def _mode_names() -> frozenset[str]:
    from igate.vocab import MODES

    return frozenset(MODES)


def read_table(path: Path, table: str, warnings: list[str] | None = None, *,
               version: int = SCHEMA_VERSION) -> list[dict[str, Any]]:
    """Parse one table; a truncated last line (no newline) is dropped with a warning.

    ``version`` is the run's schema version: columns added after it are not required
    and read as empty (``None``) on every row (the migration, see ``schema.COLUMNS_ADDED``).
    A time column (float, unit s) must be finite: a row at t=inf cannot be placed on the
    run's time line, and dropping it silently would change every figure."""
    cols = {c.name: c.type for c in TABLES[table]}
    added_later = columns_missing_in(version, table)
    times = {c.name for c in TABLES[table] if c.type == "float" and c.unit == "s"}
    mode_cols = _MODE_COLUMNS.get(table, ())
    modes = _mode_names() if mode_cols else frozenset()
    try:
        raw = path.read_bytes()
    except OSError as e:
        raise RunLogError(f"{path}: cannot read table: {e.strerror}") from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as e:
        raise RunLogError(f"{path}: not UTF-8 text (byte {e.start})") from None
    if not text:
        raise RunLogError(f"{path}: empty file; expected a header line with columns {list(cols)}")
    lines = text.split("\n")
    truncated = lines[-1] != ""
    if truncated:
        # The writer flushes complete lines; a line without '\n' was being written when the
        # process died.  It is the one row a crash may lose.
        if warnings is not None:
            warnings.append(f"{path.name}: dropped an incomplete last row (the run did not end cleanly)")
        lines = lines[:-1]
    else:
        lines = lines[:-1]
    if not lines:
        raise RunLogError(f"{path}: truncated before the header line")
    rows_iter = csv.reader(lines)
    header = next(rows_iter)
    missing = [c for c in cols if c not in header and c not in added_later]
    fill = [c for c in added_later if c not in header]
    if missing:
        raise RunLogError(f"{path}: header lacks column(s) {missing}; found {header}")
    out: list[dict[str, Any]] = []
    for lineno, cells in enumerate(rows_iter, start=2):
        if len(cells) != len(header):
            raise RunLogError(
                f"{path}: row {lineno - 1} (line {lineno}) has {len(cells)} cells; expected {len(header)}"
            )
        row: dict[str, Any] = dict.fromkeys(fill)
        for name, value in zip(header, cells):
            t = cols.get(name, "str")
            try:
                row[name] = _parse(value, t)
            except ValueError:
                raise RunLogError(
                    f"{path}: row {lineno - 1} (line {lineno}), column {name!r}: {value!r} is not {t}"
                ) from None
            v = row[name]
            if name in times and v is not None and not math.isfinite(v):
                raise RunLogError(f"{path}: row {lineno - 1} (line {lineno}), column {name!r}: {value!r} "
                                  "is not a finite time in seconds")
            if name in mode_cols and v is not None and v not in modes:
                raise RunLogError(f"{path}: row {lineno - 1} (line {lineno}), column {name!r}: {value!r} "
                                  f"is not a mode; expected one of {', '.join(sorted(modes))}")
        out.append(row)
    return out


def load_run(path: str | Path) -> Run:
    p = Path(path)
    if not p.is_dir():
        raise RunLogError(f"{str(p)!r} is not a run directory (no such directory)")
    mpath = p / "manifest.json"
    if not mpath.exists():
        raise RunLogError(f"{mpath}: missing; a run directory needs the manifest written before arming")
    try:
        manifest = json.loads(mpath.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
        raise RunLogError(f"{mpath}: not valid JSON ({e})") from None
    if not isinstance(manifest, dict):
        raise RunLogError(f"{mpath}: expected a JSON object")
    version = manifest.get("schema_version")
    if isinstance(version, bool) or not isinstance(version, int) or not OLDEST_READABLE_VERSION <= version <= SCHEMA_VERSION:
        raise RunLogError(
            f"{mpath}: schema_version {version!r}; this IGate reads schema versions "
            f"{OLDEST_READABLE_VERSION}..{SCHEMA_VERSION}"
        )
    warnings: list[str] = []
    tables: dict[str, list[dict[str, Any]]] = {}
    for t in TABLES:
        tp = p / f"{t}.csv"
        if not tp.exists():
            raise RunLogError(f"{tp}: missing table (every run has all of {', '.join(TABLES)})")
        tables[t] = read_table(tp, t, warnings, version=version)
    summary = None
    sp = p / "summary.json"
    if sp.exists():
        try:
            summary = json.loads(sp.read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
            raise RunLogError(f"{sp}: not valid JSON ({e})") from None
    else:
        warnings.append("summary.json missing: the run did not shut down cleanly")
    return Run(path=p, manifest=manifest, tables=tables, summary=summary, warnings=warnings,
               migrated_from=version if version < SCHEMA_VERSION else None)
