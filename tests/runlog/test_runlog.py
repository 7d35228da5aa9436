"""Run records: layout, schema round trip, crash safety under SIGKILL, clear read errors."""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pandas as pd
import pytest

from igate.config import Config
from igate.runlog import SCHEMA_VERSION, TABLES, RunLogError, RunWriter, load_run, read_table
from igate.runlog.manifest import build_manifest, sha256_file
from igate.runlog.schema import TIME_DEFINITIONS, schema_document


def _new_run(tmp_path: Path) -> RunWriter:
    w = RunWriter.create(tmp_path / "runs")
    w.write_manifest(build_manifest(config=Config().to_dict(), seeds={"split": 42}))
    return w


def test_layout_and_manifest(tmp_path: Path) -> None:
    w = _new_run(tmp_path)
    assert re.fullmatch(r"\d{8}T\d{6}Z-[0-9a-f]{4}", w.path.name)
    names = {p.name for p in w.path.iterdir()}
    assert {"manifest.json", "schema.json"} | {f"{t}.csv" for t in TABLES} <= names
    m = json.loads((w.path / "manifest.json").read_text())
    for key in ("schema_version", "config", "git", "packages", "host", "os", "cpu",
                "command_line", "seeds", "classifier", "embedder"):
        assert key in m, key
    assert m["schema_version"] == SCHEMA_VERSION
    assert m["config"]["identity"]["k"] == 3
    assert m["packages"]["numpy"]
    with pytest.raises(RunLogError, match="written once"):
        w.write_manifest({})
    w.close()


def test_schema_round_trip(tmp_path: Path) -> None:
    w = _new_run(tmp_path)
    doc = json.loads((w.path / "schema.json").read_text())
    assert doc == json.loads(json.dumps(schema_document()))
    assert doc["time_definitions"]["frame_age_ms"] == "t_consume - t_rx"
    assert set(doc["tables"]) == set(TABLES)
    for t, cols in doc["tables"].items():
        assert [c["name"] for c in cols] == [c.name for c in TABLES[t]]
        assert all(c["type"] in ("int", "float", "str", "bool") for c in cols)
    rows = [
        {"seq": i, "consumed_index": i, "t_rx": 10.0 + i / 30, "hands_ran": i % 2 == 0,
         "hand_ms": 12.5 if i % 2 == 0 else None, "gesture": "LEFT" if i % 2 == 0 else None,
         "gate_reason": 'quote "and", comma'}
        for i in range(10)
    ]
    for r in rows:
        w.write("frames", r)
    w.write_summary({"frames": 10})
    w.close()
    run = load_run(w.path)
    got = run.tables["frames"]
    assert len(got) == 10
    for r, g in zip(rows, got):
        for k, v in r.items():
            assert g[k] == v, (k, g[k], v)
    assert got[1]["hand_ms"] is None
    assert run.warnings == []
    # pandas loads a table in one line
    df = pd.read_csv(w.path / "frames.csv")
    assert list(df["seq"]) == list(range(10))


def test_unknown_column_is_refused(tmp_path: Path) -> None:
    w = _new_run(tmp_path)
    with pytest.raises(RunLogError, match="unknown column"):
        w.write("frames", {"seq": 1, "template": [0.1]})
    w.close()


WRITER = textwrap.dedent(
    """
    import sys, time
    from igate.runlog import RunWriter
    from igate.runlog.manifest import build_manifest
    w = RunWriter.create(sys.argv[1], name="killed")
    w.write_manifest(build_manifest(config={}))
    i = 0
    while True:
        w.write("frames", {"seq": i, "t_rx": i * 0.033, "gate_reason": "x" * 200})
        w.write("telemetry", {"t_rx": i * 0.1, "battery_pct": 90})
        if i == 50:
            print("ready", flush=True)
        i += 1
        if i % 500 == 0:
            time.sleep(0.001)
    """
)


def test_sigkill_mid_run_leaves_tables_readable(tmp_path: Path) -> None:
    proc = subprocess.Popen(
        [sys.executable, "-c", WRITER, str(tmp_path)], stdout=subprocess.PIPE, text=True
    )
    try:
        assert proc.stdout is not None
        assert proc.stdout.readline().strip() == "ready"
        time.sleep(0.3)  # let it write thousands of rows, then kill it mid-write
        os.kill(proc.pid, signal.SIGKILL)
    finally:
        proc.wait(timeout=10)
    assert proc.returncode == -signal.SIGKILL
    run = load_run(tmp_path / "killed")
    frames = run.tables["frames"]
    assert len(frames) > 50
    # every complete row is intact and in order: nothing lost but (at most) the last one
    assert [r["seq"] for r in frames] == list(range(len(frames)))
    assert all(r["gate_reason"] == "x" * 200 for r in frames)
    assert any("summary.json missing" in w for w in run.warnings)
    raw = (tmp_path / "killed" / "frames.csv").read_bytes()
    complete_lines = raw.count(b"\n") - 1  # minus the header
    assert len(frames) == complete_lines


def test_truncated_last_row_is_dropped_with_warning(tmp_path: Path) -> None:
    w = _new_run(tmp_path)
    for i in range(3):
        w.write("telemetry", {"t_rx": float(i), "battery_pct": 80})
    w.close()
    p = w.path / "telemetry.csv"
    p.write_bytes(p.read_bytes() + b"3.0,8")
    warnings: list[str] = []
    rows = read_table(p, "telemetry", warnings)
    assert len(rows) == 3
    assert "incomplete last row" in warnings[0]


@pytest.mark.parametrize(
    "damage, fragments",
    [
        (lambda p: (p / "manifest.json").unlink(), ["manifest.json", "missing"]),
        (lambda p: (p / "manifest.json").write_text("{not json"), ["manifest.json", "not valid JSON"]),
        (lambda p: (p / "frames.csv").unlink(), ["frames.csv", "missing table"]),
        (lambda p: (p / "frames.csv").write_text(""), ["frames.csv", "empty file"]),
        (lambda p: (p / "telemetry.csv").write_text(
            (p / "telemetry.csv").read_text().replace("1.0,80", "1.0,eighty")),
         ["telemetry.csv", "row 2", "battery_pct", "'eighty'", "int"]),
        (lambda p: (p / "telemetry.csv").write_text(
            (p / "telemetry.csv").read_text().replace("2.0,80", "2.0,80,1,2,3,4,5,6,7,8,9,10,11,12,13,14,15,16,17,18")),
         ["telemetry.csv", "row 3", "cells"]),
        (lambda p: (p / "manifest.json").write_text('{"schema_version": 99}'), ["schema_version 99"]),
    ],
)
def test_damaged_runs_give_clear_errors(tmp_path: Path, damage, fragments) -> None:
    w = _new_run(tmp_path)
    for i in range(3):
        w.write("telemetry", {"t_rx": float(i), "battery_pct": 80})
    w.close()
    damage(w.path)
    with pytest.raises(RunLogError) as ei:
        load_run(w.path)
    for f in fragments:
        assert f in str(ei.value), (f, str(ei.value))


def test_missing_directory(tmp_path: Path) -> None:
    with pytest.raises(RunLogError, match="not a run directory"):
        load_run(tmp_path / "nope")


def test_sha256_file(tmp_path: Path) -> None:
    p = tmp_path / "x.bin"
    p.write_bytes(b"abc")
    assert sha256_file(p) == "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad"


def test_time_definitions_documented() -> None:
    for k in ("t_rx", "frame_age_ms", "camera_to_command_ms", "transmit_wait_ms", "rc_jitter_ms"):
        assert k in TIME_DEFINITIONS


def test_schema_1_runs_read_through_the_migration() -> None:
    """A frozen copy of the golden run as it was written at schema 1 (before OTHER existed):
    it reads, the columns schema 2 added are empty on every row, no gesture cell holds OTHER,
    and ``igate check``'s schema stage accepts it against schema 1's own columns."""
    from igate.analysis.check import CheckReport, _check_schema
    from igate.runlog.schema import COLUMNS_ADDED, columns_missing_in

    golden = Path(__file__).resolve().parent / "data" / "schema1_golden_rule"
    run = load_run(golden)
    rep = CheckReport(run_path=golden)
    assert _check_schema(golden, run.manifest, rep) and not rep.failures, rep.failures
    assert run.manifest["schema_version"] == 1 and run.migrated_from == 1 and SCHEMA_VERSION == 3
    assert COLUMNS_ADDED[2]["frames"] == ("gesture_reason", "faces_rejected")
    assert columns_missing_in(1, "frames") == COLUMNS_ADDED[2]["frames"] + COLUMNS_ADDED[3]["frames"]
    frames = run.tables["frames"]
    assert frames and all(r["gesture_reason"] is None and r["faces_rejected"] is None for r in frames)
    assert "OTHER" not in {r["gesture"] for r in frames}
    assert columns_missing_in(2, "frames") == COLUMNS_ADDED[3]["frames"]
    assert columns_missing_in(3, "frames") == ()


def test_schema_2_runs_read_through_the_migration() -> None:
    """A frozen copy of the golden run as written at schema 2 (before command provenance,
    issue 16): it reads, every column schema 3 added is empty on every row, and ``igate
    check``'s schema stage accepts it against schema 2's own columns."""
    from igate.analysis.check import CheckReport, _check_schema
    from igate.runlog.schema import COLUMNS_ADDED

    golden = Path(__file__).resolve().parent / "data" / "schema2_golden_rule"
    run = load_run(golden)
    rep = CheckReport(run_path=golden)
    assert _check_schema(golden, run.manifest, rep) and not rep.failures, rep.failures
    assert run.manifest["schema_version"] == 2 and run.migrated_from == 2
    for table, cols in COLUMNS_ADDED[3].items():
        rows = run.tables[table]
        assert rows and all(r[c] is None for r in rows for c in cols), table


def test_schema_2_columns_round_trip(tmp_path: Path) -> None:
    w = _new_run(tmp_path)
    w.write("frames", {"seq": 1, "gesture": "OTHER", "gesture_reason": "not_pointing", "faces_rejected": 2})
    w.close()
    run = load_run(w.path)
    assert run.migrated_from is None
    (r,) = run.tables["frames"]
    assert (r["gesture"], r["gesture_reason"], r["faces_rejected"]) == ("OTHER", "not_pointing", 2)
