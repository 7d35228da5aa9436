"""``python -m bench``'s Markdown renders issue 16's hand figures from the benches' real JSON.

The inputs are results committed in bench/results/issue16-hands/ (a `bench.binding --hands-only`
run and a quiet-machine `bench.e2e_hands` run), so the section is checked against figures a
benchmark actually wrote.  ~0.1 s.
"""

from __future__ import annotations

import json
from pathlib import Path

from bench._report import render

RESULTS = Path(__file__).resolve().parents[2] / "bench" / "results" / "issue16-hands"


def _combined(**benches: dict) -> dict:
    return {"started_utc": "2026-12-18T14:00:00+00:00", "quick": False, "total_s": 1.0,
            "host": {"hostname": "h", "cpu": "Intel(R) Xeon(R) Processor", "cpus": 2, "python": "3.x"},
            "loadavg_before": [1.0, 1.0, 1.0], "loadavg_after": [1.0, 1.0, 1.0],
            "benches": {k: {"result": v, "exit": 0} for k, v in benches.items()}}


def test_report_renders_the_two_hand_figures() -> None:
    hands = json.loads((RESULTS / "binding-hands-load1.1-4.6.json").read_text())
    e2e_hands = json.loads((RESULTS / "e2e_hands-s7-load1.3-1.4.json").read_text())
    md = render(_combined(binding=hands, e2e_hands=e2e_hands), json_name="x.json")
    assert "## Two hands in view, and the binding" in md
    ig = hands["hands_targets"]["igate"]
    # the deployed graph's hand-stage row: its medians and its ratio, with the verdict
    row = next(line for line in md.splitlines() if line.startswith("| igate graph, parallel") and "run-queue" not in line)
    assert f"{ig['median_two_in_view_ms']:.2f}" in row and f"{ig['ratio_two_over_one']:.2f} (**missed**)" in row
    loop = [line for line in md.splitlines() if line.startswith("| igate graph, parallel")][1]
    t = e2e_hands["targets"]["igate"]
    assert f"{t['c2c_two_median_ms']:.2f}" in loop and f"{t['ratio_two_over_one']:.2f} (**missed**)" in loop
    assert "load average 1.26 -> 1.38" in md


def test_report_without_hand_benches_has_no_hand_section() -> None:
    assert "Two hands in view" not in render(_combined(), json_name="x.json")


def test_report_renders_the_graph_alone_beside_the_loop() -> None:
    """Session 9's `bench.e2e_hands --graphs igate` run: the loop's two conditions and, after the
    session, the igate graph alone on the same scene; the report shows both ratios."""
    e2e_hands = json.loads((RESULTS / "e2e_hands-s9-igate-load1.1-1.9.json").read_text())
    md = render(_combined(e2e_hands=e2e_hands), json_name="x.json")
    ga = e2e_hands["targets"]["igate_graph_alone"]
    assert f"two / one {ga['ratio_two_over_one']:.3f}" in md
    assert "igate graph, parallel branches (deployed)" in md
    assert "stock MediaPipe" not in md.split("The igate graph alone")[0].split("In the loop")[1]  # igate only


def test_e2e_hands_refuses_an_unknown_graph(capsys) -> None:
    from bench.e2e_hands import main

    assert main(["--graphs", "igate,fast"]) == 2
    err = capsys.readouterr().err
    assert "--graphs expected a comma-separated subset of stock,igate_seq,igate" in err and "'igate,fast'" in err


def test_the_emulator_child_can_run_under_sched_idle() -> None:
    """``bench.e2e_hands --emulator-idle``: the child's policy is SCHED_IDLE (what its threads inherit)."""
    import os
    import subprocess
    import sys

    from bench._common import _sched_idle

    out = subprocess.run([sys.executable, "-c", "import os; print(os.sched_getscheduler(0))"], preexec_fn=_sched_idle,
                         capture_output=True, text=True, check=True).stdout
    assert int(out) == os.SCHED_IDLE
    plain = subprocess.run([sys.executable, "-c", "import os; print(os.sched_getscheduler(0))"],
                           capture_output=True, text=True, check=True).stdout
    assert int(plain) == os.SCHED_OTHER
