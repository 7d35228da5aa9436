"""`igate eval faces` with the background, sweep, run and subject-bootstrap options, as a
user runs it (a subprocess), on the rendered fixtures' warm embedding cache."""

from __future__ import annotations

import json
import subprocess
import sys

from face_runs import write_run


def igate(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "igate", *args], capture_output=True, text=True, timeout=300)


def test_eval_faces_with_every_section(rendered_eval, tmp_path):
    run = write_run(tmp_path / "runs")
    out = tmp_path / "report"
    r = igate(
        "eval", "faces",
        "--positives", str(rendered_eval["positives"][0]), "--positives", str(rendered_eval["positives"][1]),
        "--negatives", str(rendered_eval["negatives"]), "--enrol-from", str(rendered_eval["enrol"]),
        "--background", str(rendered_eval["background"]), "--sweep", str(rendered_eval["sweep"]),
        "--run", str(run), "--subjects", "--cache-dir", str(rendered_eval["cache"]), "--workers", "1",
        "--out", str(out), "--set", "identity.enrol_n=5",
    )
    assert r.returncode == 0, r.stderr[-2000:]
    assert "sweep: envelope 0.5-3 m; rho*=0.075 <->" in r.stdout
    assert "background: " in r.stdout and "run " in r.stdout and "subject bootstrap" in r.stdout
    rep = json.loads((out / "report.json").read_text())
    assert rep["cache"]["computed"] == 0  # everything came from the fixture's cache
    assert rep["sweep"]["standoff"]["standoff_m"] == rendered_eval["report"].sweep["standoff"]["standoff_m"]
    assert rep["background"]["n_frames"] == 16
    assert rep["runs"][0]["frr_per_frame"]["k"] == 4 and rep["runs"][0]["extra_thresholds"][0]["name"] == "offline EER threshold"
    assert rep["bootstrap"]["n_subjects"]["genuine"] == 2  # one subject per positives video
    table = (out / "table_iv.md").read_text()
    assert "sweep inside the envelope 0.5-3 m" in table and f"run {run.name}, deployed gate (logged)" in table
    names = {p.name for p in out.iterdir()}
    assert {"report.json", "table_iv.md", "scores.csv", "sweep.csv", "sweep.png", "det.png", "hist.png"} <= names


def test_bad_sweep_and_run_sources_are_one_line_errors(rendered_eval, tmp_path):
    base = ["eval", "faces", "--positives", str(rendered_eval["positives"][0]), "--negatives", str(rendered_eval["negatives"]),
            "--enrol-from", str(rendered_eval["enrol"]), "--cache-dir", str(rendered_eval["cache"]), "--workers", "1",
            "--out", str(tmp_path / "o"), "--set", "identity.enrol_n=5"]
    r = igate(*base, "--sweep", str(tmp_path / "nope"))
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert "sweep source" in r.stderr and "does not exist" in r.stderr
    r = igate(*base, "--run", str(tmp_path))
    assert r.returncode == 2 and "Traceback" not in r.stderr and "manifest.json" in r.stderr


def test_calibrate_gate_reports_the_standoff_with_a_sweep(rendered_eval):
    r = igate(
        "calibrate-gate", "--operator", str(rendered_eval["positives"][0]), "--operator", str(rendered_eval["positives"][1]),
        "--impostors", str(rendered_eval["negatives"]), "--sweep", str(rendered_eval["sweep"]),
        "--target-fmr", "0.1", "--cache-dir", str(rendered_eval["cache"]), "--set", "identity.enrol_n=5",
    )
    assert r.returncode == 0, r.stderr[-2000:]
    assert "deploy with: --set identity.dlib.tau_on=" in r.stdout
    tail = json.loads(r.stdout[r.stdout.index('{\n  "envelope_m"'):])
    assert tail["envelope_m"] == [0.5, 3.0] and 0.88 < tail["standoff"]["standoff_m"] < 1.0
