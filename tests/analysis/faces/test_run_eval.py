"""Recorded runs as an evaluation source: exact answers on a hand-written run
directory, a run's cued trials as a distance sweep, and (slow) a real replayed run."""

from __future__ import annotations

import json
import math

import pytest

from face_runs import write_run
from igate.analysis.faces.run_eval import RunEvaluationError, evaluate_run
from igate.analysis.faces.sweep import load_sweep, observe_marks, summarise_sweep
from igate.runlog.manifest import build_manifest


def test_per_frame_and_gate_frr_of_a_run(tmp_path):
    from igate.analysis.faces.background import BackgroundPopulation

    run = write_run(tmp_path / "runs")
    pop = BackgroundPopulation.from_scores([0.895, 0.90, 0.905, 0.91], n_frames=4)
    ev = evaluate_run(run, extra_thresholds=[("offline EER", 0.905)], background=pop)
    assert (ev.embedder, ev.tau_on, ev.tau_off, ev.k) == ("dlib", 0.95, 0.93, 3)
    assert ev.n_frames == 40 and ev.n_detection_frames == 10 and ev.n_scored == 8
    assert (ev.fta["k"], ev.fta["n"]) == (2, 10)
    assert (ev.frr_per_frame["k"], ev.frr_per_frame["n"]) == (4, 8)  # 0.94 0.92 0.91 0.90 < 0.95
    assert ev.frr_gate_logged["k"] == 2  # closed at 30, and the flipped frame 26
    assert ev.frr_gate_replayed["k"] == 1  # the replay only closes at 30
    assert any("replayed gate differs" in w for w in ev.warnings)
    assert ev.duration_s == pytest.approx(3.9)
    assert ev.switches_per_min["per_frame"] == pytest.approx(3 / 3.9 * 60)  # opens at 2, closes at 18, reopens at 34
    assert ev.switches_per_min["gate_logged"] == pytest.approx(5 / 3.9 * 60)  # 26 closes and reopens too
    x = ev.extra_thresholds[0]
    assert x["tau_off"] == pytest.approx(0.885) and x["frr_per_frame"]["k"] == 1 and x["frr_gate_replayed"]["k"] == 0
    assert ev.background_share["k"] == 2  # 0.90 and 0.91 inside [0.9025 +- 1.96 sd]
    rows = ev.table_iv()
    assert [r["frr"] for r in rows] == [0.5, 0.25, 0.125, 0.0] and all(r["frames"] == 8 for r in rows)
    json.dumps(ev.to_dict())


def test_run_errors_are_typed(tmp_path):
    with pytest.raises(RunEvaluationError, match="not a run directory"):
        evaluate_run(tmp_path / "missing")
    with pytest.raises(RunEvaluationError, match="no frame has a similarity"):
        evaluate_run(write_run(tmp_path / "a", scores={}))
    m = build_manifest(config={"identity": {}}, command_line=["t"])
    with pytest.raises(RunEvaluationError, match="lacks config.identity"):
        evaluate_run(write_run(tmp_path / "b", manifest=m))


def test_a_runs_cued_distance_trials_are_a_sweep(tmp_path):
    run = write_run(tmp_path / "runs")
    marks = load_sweep(run)
    assert [m.distance_m for m in marks] == [1.0, 2.0]  # the LEFT hold names no distance
    assert marks[0].run_windows == [(str(run), 0.0, 1.95)] and not marks[0].items
    obs = observe_marks(marks, [[] for _ in marks], template=None)
    rep = summarise_sweep(obs, tau_on=0.95, tau_off=0.93)
    near, far = rep.marks
    assert (near["n_frames"], near["n_scored"], near["fta"]["k"], near["fta"]["n"]) == (20, 3, 2, 5)
    assert near["gate"]["k"] == 3 and near["admitting"]
    assert (far["n_scored"], far["gate"]["k"]) == (5, 3) and not far["admitting"]  # logged a_t: 26 and 30 closed
    assert near["median_box_px"] == pytest.approx(math.sqrt(0.0625 * 960 * 720))
    assert rep.envelope_m == [1.0, 1.0]
    assert rep.standoff["median_sqrt_rho_d_m"] == pytest.approx(0.25)
    assert rep.standoff["standoff_m"] == pytest.approx(0.25 / math.sqrt(0.075))
    bad = write_run(tmp_path / "plain", trials=False)
    with pytest.raises(Exception, match="no trials row has a cue naming a distance"):
        load_sweep(bad)


@pytest.mark.slow
def test_a_real_replayed_run_of_the_operator(tmp_path, shared_data):
    """igate fly on the test video (no drone; enrolled on its own head): the logged
    gate admits at least as many scored frames as the bare threshold does."""
    from igate.config import load_config
    from igate.runtime.fly import FlyOptions, run_fly

    cfg = load_config(overrides=[f"run.runs_dir={str(tmp_path / 'runs')!r}"])
    video = shared_data / "videos" / "gesture_recognizer_test_video.mp4"
    run = run_fly(cfg, FlyOptions(drone="none", camera=str(video), headless=True, command_line=["test"]))
    ev = evaluate_run(run)
    assert ev.n_scored >= 40 and ev.fta["k"] == 0
    assert ev.frr_gate_logged["rate"] <= ev.frr_per_frame["rate"]
    assert ev.frr_gate_logged["rate"] <= 0.2
    # the replayed trigger on the logged scores agrees with the logged one on most frames
    assert abs(ev.frr_gate_replayed["rate"] - ev.frr_gate_logged["rate"]) <= 0.1
