"""`igate demo` end to end (the project's end-to-end test), plus the issue's
closed-loop checks measured on the same run: the emulator over UDP, real H.264,
real MediaPipe, the dlib embedder process, the gate, the arbiter, the RC loop.

One run (~2.5 min) is shared by every test here; success of the demo itself is
decided by its own audit (exit status 0), the other tests re-measure specific
behaviours from the run directory and the emulator's own logs.

On a contended machine the run goes at a reduced time scale (``--speed``, see
tests/load_scale.py): everything asserted here is in scenario seconds, so only the
wall time changes (x1 idle; x2, x4 or x10 as the load average per CPU grows).
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def demo_run(tmp_path_factory) -> tuple[subprocess.CompletedProcess[str], Path]:
    from load_scale import load_time_scale

    import time

    out = tmp_path_factory.mktemp("demo")
    speed = load_time_scale()
    t0 = time.monotonic()
    proc = subprocess.run([sys.executable, "-m", "igate", "demo", "--headless", "--out", str(out),
                           "--speed", str(speed), "--rerun", str(out / "demo.rrd")],
                          capture_output=True, text=True, timeout=600 / speed)
    _WALL_S[0] = time.monotonic() - t0
    runs = [p for p in out.iterdir() if p.is_dir()]  # (demo.rrd is a file beside the run)
    assert len(runs) == 1, (proc.stdout[-2000:], proc.stderr[-4000:])
    return proc, runs[0]


_WALL_S = [0.0]  # the demo's real duration (the fixture's), for the time-scale check


def test_time_constants_keep_their_scenario_values(demo_run) -> None:
    """At whatever time scale the run had (1 idle, below under load): the scenario's durations
    are scenario seconds and the wall time divides by the speed.  (This was a second demo run
    at --speed 0.5, test_demo_speed.py, ~4 min; folded here for the suite's budget: the
    ScaledClock host path is flown at half speed by tests/faults/test_faults_people.py.)"""
    import numpy as np

    _, run = demo_run
    manifest = json.loads((run / "manifest.json").read_text())
    speed = float(manifest["fly"]["time_scale"])
    trials = pd.read_csv(run / "trials.csv").set_index("trial_id")
    scenario_s = float(trials.t_end.max() - trials.t_start.min())
    assert trials.loc["follow", "t_end"] - trials.loc["follow", "t_start"] == pytest.approx(15.0, abs=0.3)
    assert _WALL_S[0] >= 0.9 * scenario_s / speed  # a structural check on the ratio, not a speed test
    d = pd.read_csv(run / "decisions.csv")
    search = d[d["mode"] == "SEARCH"]
    after = d[d.t > search.t.max()]
    assert after.t.min() - search.t.min() == pytest.approx(28.0, abs=0.5)  # the sweep, 28 scenario s
    enc = sorted(json.loads(x)["t_encode_start"] for x in (run / "emulator" / "frames.jsonl").read_text().splitlines())
    assert float(np.median(np.diff(enc))) == pytest.approx(1 / 30, rel=0.1)  # 30 fps of scenario time


def _t0(run: Path) -> float:
    return float(pd.read_csv(run / "decisions.csv")["t"].min())


def test_demo_passes_its_audit(demo_run) -> None:
    proc, run = demo_run
    assert proc.returncode == 0, proc.stdout[-4000:] + proc.stderr[-3000:]
    assert "audit: PASS" in proc.stderr and "check: PASS" in proc.stderr
    assert (run / "report" / "report.md").exists()
    assert (run / "emulator" / "rc.jsonl").exists()


def test_face_following_converges_within_20_s(demo_run) -> None:
    _, run = demo_run
    trials = pd.read_csv(run / "trials.csv").set_index("trial_id")
    a = trials.loc["follow", "t_start"]
    f = pd.read_csv(run / "frames.csv")
    ff = f[(f.faces_ran == 1) & (f.t_rx >= a) & (f.t_rx <= a + 20.0)].copy()
    ok = ((ff.face_area_frac / 0.075 - 1).abs() <= 0.15) & ((ff.face_cx - 0.5).abs() <= 0.05) & \
         ((ff.face_cy - 0.5).abs() <= 0.05)
    # a 3 s stretch of consecutive face detections all inside the tolerance
    best, start = 0.0, None
    for t, good in zip(ff.t_rx, ok):
        if good:
            start = t if start is None else start
            best = max(best, t - start)
        else:
            start = None
    assert best >= 3.0, f"longest in-tolerance stretch {best:.2f} s"


def test_search_sweep_from_emulator_yaw(demo_run) -> None:
    _, run = demo_run
    d = pd.read_csv(run / "decisions.csv").sort_values("t").reset_index(drop=True)
    trials = pd.read_csv(run / "trials.csv")
    step = trials[trials.trial_id == "search"].iloc[0]
    # The sweep of the search step: the SEARCH episode entered inside its window (an earlier,
    # unrelated SEARCH -- the aircraft losing the operator for > 10 s under load -- is not it).
    in_search = d["mode"] == "SEARCH"
    starts = d.index[in_search & ~in_search.shift(fill_value=False)]
    starts = [i for i in starts if step.t_start <= d.t[i] <= step.t_end]
    assert starts, "no SEARCH entered in the search step"
    i0 = starts[0]
    rest = d.iloc[i0:]
    after = rest[rest["mode"] != "SEARCH"]
    t_a, t_b = d.t[i0], after.t.min()
    assert t_b - t_a == pytest.approx(28.0, abs=0.5)
    assert after.iloc[0]["mode"] == "HOVER"
    poses = [json.loads(x) for x in (run / "emulator" / "pose.jsonl").read_text().splitlines()]
    yaw = [p["yaw_deg"] for p in poses if t_a <= p["t"] <= t_b + 0.3]
    unwrapped = [yaw[0]]
    for y in yaw[1:]:
        dy = (y - unwrapped[-1] + 180.0) % 360.0 - 180.0
        unwrapped.append(unwrapped[-1] + dy)
    coverage = max(unwrapped) - min(unwrapped)
    assert 330.0 <= coverage <= 400.0, coverage


def test_pointing_gestures_move_toward_the_finger(demo_run) -> None:
    _, run = demo_run
    from igate.analysis.metrics import RunView, figure
    from igate.runlog import load_run

    view = RunView(load_run(run))
    for g in ("UP", "LEFT", "RIGHT", "DOWN"):
        value, n = figure("gesture_displacement_m", [view], "min", params={"gesture": g})
        assert n >= 1 and value > 0.05, (g, value, n)


def test_low_battery_lands_and_stays_down(demo_run) -> None:
    _, run = demo_run
    d = pd.read_csv(run / "decisions.csv")
    fs = d[d["mode"] == "BATTERY_FAILSAFE"]
    assert len(fs) and fs.battery_pct.max() <= 15
    assert (d[d.t >= fs.t.min()]["mode"] == "BATTERY_FAILSAFE").all()  # irreversible
    emu_cmds = [json.loads(x) for x in (run / "emulator" / "commands.jsonl").read_text().splitlines()]
    takeoffs = [c for c in emu_cmds if c["text"] == "takeoff" and c["outcome"] == "executed"]
    assert len(takeoffs) == 1 and takeoffs[0]["t"] < fs.t.min()
    poses = [json.loads(x) for x in (run / "emulator" / "pose.jsonl").read_text().splitlines()]
    assert all(p["z_m"] < 0.01 for p in poses if p["t"] > fs.t.min() + 4.0)


def test_the_demo_recording_reads_back_with_rerun(demo_run) -> None:
    """`igate demo --rerun`: the .rrd holds the flight as Rerun reads it (issue 19)."""
    import rerun.chunk as rc

    _, run = demo_run
    rows: dict[str, int] = {}
    for ch in rc.RrdReader(str(run.parent / "demo.rrd")).store().stream():
        if not ch.is_static:
            rows[ch.entity_path] = rows.get(ch.entity_path, 0) + ch.num_rows
    dec = pd.read_csv(run / "decisions.csv")
    frames = pd.read_csv(run / "frames.csv")
    assert rows["/decision"] == len(dec)
    assert rows["/camera/video"] >= 0.9 * len(frames)  # one sample per access unit with a frame
    assert rows["/camera/faces"] >= int(frames["faces_ran"].sum())
    assert rows["/camera/hands/0"] >= int(((frames["hands_ran"] == 1) & (frames["n_hands"] > 0)).sum()) > 20
    assert rows["/telemetry/battery_pct"] == len(pd.read_csv(run / "telemetry.csv"))
