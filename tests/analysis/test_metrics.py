"""The metric registry on the golden runs: every expected figure is computed by hand here.

The golden rows follow the patterns in golden/make_golden.py (k = consumed index):
golden_rule: t_rx = 4.0 + 0.1 k (k = 0..20), frame age 2 + k % 5 ms, camera-to-command
10 + k ms, hands on even k (hand_ms 20 + k), faces on k % 4 == 0 (face_ms 10..15),
a hand on k = 4..16 even, drops of 1 (k = 5) and 2 (k = 10), one duplicated row (k = 6).
golden_svm: t_rx = 20.0 + 0.2 k (k = 0..11), camera-to-command 30 + 2 k ms, a drop at k = 6.
"""

from __future__ import annotations

import importlib.util
import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from igate.analysis.metrics import (
    METRICS, STATISTICS, Filter, MetricError, RunView, figure, pearson_r, reduce, samples,
)
from igate.runlog import Run, load_run

_spec = importlib.util.spec_from_file_location("_golden_tools", Path(__file__).parent / "golden" / "tools.py")
T = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(T)


@pytest.fixture(scope="module")
def A():
    return RunView(load_run(T.RULE))


@pytest.fixture(scope="module")
def B():
    return RunView(load_run(T.SVM))


def fig(views, metric, stat=None, **flt):
    return figure(metric, views, stat, Filter.parse(flt) if flt else None)[0]


# --------------------------------------------------------------------------- latency


def test_camera_to_command(A, B):
    # values 10..30 ms: median 20; p95 at index 0.95 * 20 = 19 of the sorted list -> 29
    assert fig([A], "camera_to_command_ms", "median") == pytest.approx(20.0)
    assert fig([A], "camera_to_command_ms", "p95") == pytest.approx(29.0)
    # golden_svm: 30, 32, ..., 52: median (40 + 42) / 2
    assert fig([B], "camera_to_command_ms", "median") == pytest.approx(41.0)
    # pooled: 21 + 12 = 33 samples, 10..30 and 30..52 step 2; the 17th smallest is 26
    assert fig([A, B], "camera_to_command_ms", "median") == pytest.approx(26.0)


def test_frame_age(A):
    # 2,3,4,5,6 repeating over 21 frames (2 appears 5 times): median is the 11th = 4, p95 = 6
    assert fig([A], "frame_age_ms", "median") == pytest.approx(4.0)
    assert fig([A], "frame_age_ms", "p95") == pytest.approx(6.0)
    assert fig([A], "frame_age_ms", "mean") == pytest.approx((2 * 5 + (3 + 4 + 5 + 6) * 4) / 21)


def test_duplicate_frame_is_counted_once(A):
    assert A.duplicate_frames == 1
    assert fig([A], "frames_consumed", "count") == 21


def test_transmit_wait_and_jitter(A, B):
    # 60 RC rows: wait 1,2,3 repeating -> median 2, p95 3; jitter 0,1,2,3 repeating -> median 1.5
    assert fig([A], "transmit_wait_ms", "median") == pytest.approx(2.0)
    assert fig([A], "transmit_wait_ms", "p95") == pytest.approx(3.0)
    assert fig([A], "rc_jitter_ms", "median") == pytest.approx(1.5)
    assert fig([A], "rc_jitter_ms", "max") == pytest.approx(3.0)
    # golden_svm: 20 rows, jitter 0, 2 alternating -> median 1; wait 4 everywhere
    assert fig([B], "rc_jitter_ms", "median") == pytest.approx(1.0)
    assert fig([B], "transmit_wait_ms", "mean") == pytest.approx(4.0)


def test_stage_costs_are_conditioned_on_execution(A, B):
    # Hands ran on 11 frames (k even): 20, 22, ..., 40 -> median 30, p95 at index 9.5 -> 39
    assert fig([A], "hand_ms", "count") == 11
    assert fig([A], "hand_ms", "median") == 30.0
    assert fig([A], "hand_ms", "p95") == pytest.approx(39.0)
    # faces on 6 frames: 10..15 -> median 12.5, p95 at index 4.75 -> 14.75
    assert fig([A], "face_ms", "count") == 6
    assert fig([A], "face_ms", "p95") == pytest.approx(14.75)
    # rule on the 7 frames with a hand: 0.05..0.11 -> mean 0.08; no SVM sample at all
    assert fig([A], "rule_ms", "mean") == pytest.approx(0.08)
    assert fig([A], "svm_ms", "count") == 0
    assert fig([B], "svm_ms", "mean") == pytest.approx(0.86)
    assert fig([B], "hand_ms", "median") == pytest.approx(25.5)  # 20..31 on all 12 frames
    assert fig([A], "embed_ms", "median") == 115.0  # 100, 110, 120, 130


# --------------------------------------------------------------------------- identity, stream


def test_identity(A, B):
    assert fig([A], "authorized_share") == pytest.approx(16 / 21)  # k >= 5
    assert fig([B], "authorized_share") == pytest.approx(11 / 12)  # k >= 1
    assert fig([A], "similarity", "median") == pytest.approx((0.96 + 0.91) / 2)
    assert fig([A], "authorized_share", mode="FACE_FOLLOW") == 1.0


def test_stream_fps(A, B):
    # golden_rule: 20 frames after the first + 3 dropped in 2.0 s
    assert fig([A], "stream_fps", "value") == pytest.approx(23 / 2.0)
    assert fig([A], "consumed_fps", "value") == pytest.approx(20 / 2.0)
    # golden_svm: 11 + 1 dropped in 2.2 s
    assert fig([B], "stream_fps", "value") == pytest.approx(12 / 2.2)
    assert fig([A, B], "stream_fps", "median") == pytest.approx((11.5 + 12 / 2.2) / 2)
    assert fig([A, B], "video_reconnects", "sum") == 2
    assert samples("video_reconnects", [A, B]) == [2.0, 0.0]


def test_fps_battery_pooled_correlation(A, B):
    # 1-s windows: golden_rule (11 fps, 86 %), (12, 85); golden_svm (5, 17), (6, 16).
    # means 8.5 and 51; Sxy = 2.5*35 + 3.5*34 + 3.5*34 + 2.5*35 = 413; Sxx = 37; Syy = 4762
    r = figure("fps_battery_r", [A, B], "value", params={"window_s": 1.0})[0]
    assert r == pytest.approx(413 / math.sqrt(37 * 4762))
    # the default 10-s window leaves no complete window in these short runs
    with pytest.raises(MetricError, match="at least 3 paired points"):
        figure("fps_battery_r", [A, B])


# --------------------------------------------------------------------------- modes, search, failsafe


def test_modes(A, B):
    # entries: HOVER (first decision), FACE_FOLLOW, GESTURE, FACE_FOLLOW, SEARCH, HOVER
    assert fig([A], "mode_entered", "count") == 6
    assert fig([A], "mode_entered", "count", mode="FACE_FOLLOW") == 2
    assert fig([B], "mode_entered", "count") == 5
    # 46 decisions (21 frame + 25 tick), 20 of them SEARCH
    assert figure("mode_share", [A], params={"mode": "SEARCH"})[0] == pytest.approx(20 / 46)


def test_search_coverage_unwraps_signed_yaw(A, B):
    # golden_rule: 150, 175, -160, -120 -> 150..240 = 90 deg; golden_svm: 170, 178, -175, -160, -150 -> 40 deg
    assert samples("search_yaw_coverage_deg", [A, B]) == pytest.approx([90.0, 40.0])
    assert fig([A, B], "search_yaw_coverage_deg", "median") == pytest.approx(65.0)
    assert [round(e.start, 3) for e in B.episodes] == [22.3] and round(B.episodes[0].end, 3) == 22.7


def test_failsafe(A, B):
    assert fig([B], "failsafe_decisions", "count") == 5
    assert fig([B], "failsafe_decisions", "max") == 15.0  # 22.7..22.9 at 15 %, 23.0..23.1 at 14 %
    assert fig([A, B], "takeoffs_after_failsafe", "count") == 0
    assert fig([A, B], "nonzero_gesture_commands_while_unauthorized", "count") == 0


def test_hand_readings(A):
    assert fig([A], "hand_readings", "count") == 7
    assert fig([A], "hand_readings", "count", gesture="UP") == 3  # k = 6, 8, 10
    assert fig([A], "hand_readings", "count", trial="T2") == 6  # t_rx 4.6..5.6: k = 6..16 even


def test_narrator(A, B):
    assert fig([A, B], "narrator_calls", "count") == 5  # the golden_svm rows are template-only
    assert fig([A, B], "narrator_timeouts", "count") == 1
    assert fig([A, B], "narrator_guard_rejections", "count") == 1
    assert fig([A], "narrator_latency_ms", "mean") == pytest.approx((800 + 2000 + 1200 + 600 + 900) / 5)


# --------------------------------------------------------------------------- trials and airborne


def test_airborne_intervals(A, B):
    # takeoff reply at 3.0 to land sent at 9.0; golden_svm: decided from state at 18.5 to 22.8
    assert [(iv.start, iv.end) for iv in A.airborne] == [(3.0, 9.0)]
    assert [(iv.start, iv.end) for iv in B.airborne] == [(18.5, 22.8)]
    assert fig([A], "airborne_s", "value") == pytest.approx(6.0)


def test_trials(A, B):
    got = {o.trial_id: (o.valid, o.passed) for o in A.trials + B.trials}
    assert got == {
        "T1": (True, True), "T2": (True, True), "T3": (True, True),
        "T4": (False, None),  # window 8.5..9.5 runs past the landing at 9.0
        "T5": (True, False),  # webcam: needs no flight, but no decision in 2..3 s
        "T6": (True, None),  # a cued hold has no expected transition
        "U1": (True, True),
        "U2": (False, None),  # opened across the failsafe landing
        "U3": (True, False),
    }
    assert "not airborne" in next(o for o in A.trials if o.trial_id == "T4").exclusion
    assert fig([A, B], "trial_valid", "sum") == 7
    assert fig([A, B], "trial_passed", "sum") == 4
    assert fig([A, B], "trial_passed", "share") == pytest.approx(4 / 6)
    assert fig([A], "trial_valid", "value", trial="T4") == 0


def test_flight_trial_needs_telemetry_height(tmp_path):
    root = T.golden_copy(tmp_path)
    run = root / "rundirs" / "golden_rule"
    # height 10 cm at t = 4.5 s, inside T1's window 4.0..5.0: below the 20 cm takeoff-done height
    T.set_cell(run, "telemetry", 9, "height_cm", "10")
    v = RunView(load_run(run))
    t1 = next(o for o in v.trials if o.trial_id == "T1")
    assert not t1.valid and "height below 20 cm" in t1.exclusion


# --------------------------------------------------------------------------- filters


def test_window_and_run_filters(A, B):
    # decisions at t = 4.01 + 0.101 k: k = 0..4 lie in [4.0, 4.45]: 10..14 ms
    assert fig([A], "camera_to_command_ms", "median", window=[4.0, 4.45]) == pytest.approx(12.0)
    assert fig([A, B], "camera_to_command_ms", "count", run="golden_svm") == 12
    assert figure("airborne_s", [A, B], "sum", Filter.parse({"run": "golden_rule"}))[0] == pytest.approx(6.0)


def test_mode_filter_on_frames_uses_the_frames_decision(A):
    # GESTURE decisions came from k = 8..15: ages 5, 6, 2, 3, 4, 5, 6, 2 -> median 4.5
    assert fig([A], "frame_age_ms", "median", mode="GESTURE") == pytest.approx(4.5)


def test_airborne_filter(A):
    assert fig([A], "rc_jitter_ms", "count", airborne=True) == 60
    assert fig([A], "rc_jitter_ms", "count", airborne=False) == 0


@pytest.mark.parametrize("data,match", [
    ({"colour": "red"}, "unknown filter 'colour'"),
    ({"mode": "DANCE"}, "unknown name 'DANCE'"),
    ({"gesture": "WAVE"}, "unknown name 'WAVE'"),
    ({"window": [5, 1]}, "t0 <= t1"),
    ({"airborne": "yes"}, "expected true or false"),
    ({"where": {"nope": 1}}, "unknown column 'nope' of table 'frames'"),
])
def test_bad_filters_are_named(data, match):
    with pytest.raises(MetricError, match=match):
        Filter.parse(data, where_table="frames")


def test_unknown_metric_and_statistic_are_named(A):
    with pytest.raises(MetricError, match="unknown metric 'latency'"):
        figure("latency", [A])
    with pytest.raises(MetricError, match="unknown statistic 'mode'"):
        figure("hand_ms", [A], "mode")
    with pytest.raises(MetricError, match="needs parameter 'mode'"):
        figure("mode_share", [A])
    with pytest.raises(MetricError, match="unknown parameter 'speed'"):
        figure("hand_ms", [A], params={"speed": 1})


# --------------------------------------------------------------------------- statistics


def test_statistics_definitions():
    v = [1.0, 2.0, 3.0, 4.0, 10.0]
    assert reduce("median", v) == 3.0
    assert reduce("p95", v) == pytest.approx(4.0 + 0.8 * 6.0)  # index 0.95 * 4 = 3.8
    assert reduce("p25", v) == 2.0
    assert reduce("mean", v) == 4.0
    assert reduce("count", []) == 0 and reduce("sum", []) == 0
    assert reduce("share", [1, 0, 0, 1]) == 0.5
    assert reduce("std", [1.0, 3.0]) == pytest.approx(math.sqrt(2.0))
    with pytest.raises(MetricError, match="undefined on no samples"):
        reduce("median", [])
    with pytest.raises(MetricError, match="needs 0/1 samples"):
        reduce("share", [2.0])
    with pytest.raises(MetricError, match="exactly one sample"):
        reduce("value", [1.0, 2.0])


def test_every_metric_has_a_known_default_statistic_and_table():
    for m in METRICS.values():
        assert m.default_statistic in STATISTICS
        assert m.doc and m.table


@settings(max_examples=40, deadline=None)
@given(st.lists(st.tuples(st.floats(-1e3, 1e3), st.floats(-1e3, 1e3)), min_size=3, max_size=30))
def test_pearson_matches_numpy(pairs):
    x, y = [p[0] for p in pairs], [p[1] for p in pairs]
    assume(np.ptp(x) > 1e-3 and np.ptp(y) > 1e-3)
    assert pearson_r(x, y) == pytest.approx(float(np.corrcoef(x, y)[0, 1]), abs=1e-9)


def test_pearson_undefined_cases():
    with pytest.raises(MetricError, match="constant"):
        pearson_r([1.0, 2.0, 3.0], [5.0, 5.0, 5.0])
    with pytest.raises(MetricError, match="at least 3"):
        pearson_r([1.0, 2.0], [1.0, 2.0])


def _search_run(yaws_unwrapped: list[float]) -> RunView:
    """An in-memory run: one SEARCH episode with the given (unwrapped) yaw track."""
    n = len(yaws_unwrapped)
    wrapped = [int(round(((y + 180.0) % 360.0) - 180.0)) for y in yaws_unwrapped]
    telemetry = [{"t_rx": 0.1 * i, "yaw_deg": w, "battery_pct": 50, "height_cm": 80} for i, w in enumerate(wrapped)]
    decisions = [{"t": 0.1 * i, "mode": "SEARCH", "prev_mode": "SEARCH" if i else "HOVER"} for i in range(n)]
    decisions.append({"t": 0.1 * n, "mode": "HOVER", "prev_mode": "SEARCH"})
    tables = {"telemetry": telemetry, "decisions": decisions, "frames": [], "commands": [], "trials": [],
              "narrator": [], "events": []}
    return RunView(Run(path=Path("mem"), manifest={"config": {}}, tables=tables, summary=None))


@settings(max_examples=60, deadline=None)
@given(st.integers(-179, 179), st.lists(st.integers(-170, 170), min_size=1, max_size=40))
def test_search_coverage_equals_the_unwrapped_span(start, steps):
    """Any yaw track whose steps stay under 180 deg is recovered from its wrapped telemetry."""
    track = [float(start)]
    for s in steps:
        track.append(track[-1] + s)
    v = _search_run(track)
    [cov] = samples("search_yaw_coverage_deg", [v])
    assert cov == pytest.approx(max(track) - min(track), abs=1e-9)
