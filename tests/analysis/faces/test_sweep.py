"""The cued distance sweep (Fig. 3): sources, per-mark rates, envelope, standoff
calibration -- on known observations, then on the operator rendered through the
emulator's calibrated camera and real H.264, with the real detector and dlib."""

from __future__ import annotations

import csv
import json
import math

import cv2
import numpy as np
import pytest

from igate.analysis.faces.sweep import (
    FrameObs,
    SweepError,
    SweepReport,
    load_sweep,
    parse_distance_m,
    plot_sweep,
    summarise_sweep,
)


@pytest.mark.parametrize(
    "text,need_unit,expected",
    [("0.5m", False, 0.5), ("150cm", False, 1.5), ("1.25m.mp4", False, 1.25), ("2", False, 2.0), ("2.mp4", False, 2.0),
     ("750mm", False, 0.75), ("3 m", False, 3.0), ("far", False, None), ("0m", False, None), ("x1.5m", False, None),
     ("d=1.5m", True, 1.5), ("standoff 150 cm", True, 1.5), ("1.5", True, None), ("mark 3", True, None)],
)
def test_parse_distance(text, need_unit, expected):
    got = parse_distance_m(text, need_unit=need_unit)
    assert got == (pytest.approx(expected) if expected is not None else None)


def _png(path):
    cv2.imwrite(str(path), np.full((48, 64, 3), 128, np.uint8))
    return path


def test_load_sweep_from_a_folder_named_by_distance(tmp_path):
    (tmp_path / "50cm").mkdir()
    _png(tmp_path / "50cm" / "a.png")
    _png(tmp_path / "50cm" / "b.png")
    _png(tmp_path / "0.5m extra.png")  # pooled with 50cm
    _png(tmp_path / "1.25m.png")
    (tmp_path / "notes.txt").write_text("not media: ignored")
    marks = load_sweep(tmp_path)
    assert [m.distance_m for m in marks] == [0.5, 1.25]
    assert len(marks[0].items) == 3 and len(marks[1].items) == 1
    _png(tmp_path / "far.png")
    with pytest.raises(SweepError, match="cannot read a distance from \\['far.png'\\]"):
        load_sweep(tmp_path)


def test_load_sweep_from_a_csv(tmp_path, shared_data):
    video = shared_data / "videos" / "gesture_recognizer_test_video.mp4"
    _png(tmp_path / "a.png")
    p = tmp_path / "sweep.csv"
    with open(p, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["distance_m", "path", "frame_start", "frame_end"])
        w.writerow([1.0, "a.png", "", ""])
        w.writerow([2.0, str(video), 10, 19])
        w.writerow([2.0, str(video), 30, 30])
    marks = load_sweep(p)
    assert [m.distance_m for m in marks] == [1.0, 2.0]
    assert [it.frame_index for it in marks[1].items] == list(range(10, 20)) + [30]
    bad = tmp_path / "bad.csv"
    bad.write_text("distance_m,path\nnear,a.png\n")
    with pytest.raises(SweepError, match="line 2: distance_m 'near' is not a number"):
        load_sweep(bad)
    bad.write_text("d,file\n1,a.png\n")
    with pytest.raises(SweepError, match="columns distance_m and path"):
        load_sweep(bad)
    with pytest.raises(SweepError, match="does not exist"):
        load_sweep(tmp_path / "nope")


def _pinhole_obs(d, n, *, m_true=0.258, score=0.99, fta_every=0, t0=0.0, frame=(960, 720)):
    """n frames at d with a face box of sqrt(rho) = m_true / d (plus +-3 % jitter)."""
    out = []
    for i in range(n):
        if fta_every and i % fta_every == 0:
            out.append(FrameObs(t0 + 0.25 * i, detected=False, score=None))
            continue
        rho = (m_true * (1 + 0.03 * math.sin(i)) / d) ** 2
        out.append(FrameObs(t0 + 0.25 * i, detected=True, score=score, box_px=math.sqrt(rho * frame[0] * frame[1]), area_frac=rho))
    return out


def test_envelope_and_standoff_on_known_observations():
    marks = [
        (0.5, _pinhole_obs(0.5, 20)),
        (1.0, _pinhole_obs(1.0, 20)),
        (1.5, _pinhole_obs(1.5, 20, score=0.96)),
        (1.75, _pinhole_obs(1.75, 20, score=0.90)),  # below tau_off: the gate never opens
        (2.5, _pinhole_obs(2.5, 20)),  # admitting again, but not contiguous with the near run
        (3.0, _pinhole_obs(3.0, 20, fta_every=1)),  # nothing acquired
    ]
    rep = summarise_sweep(marks[::-1], tau_on=0.95, tau_off=0.93, k=3, target_area_frac=0.075)
    assert [m["distance_m"] for m in rep.marks] == [0.5, 1.0, 1.5, 1.75, 2.5, 3.0]
    assert [m["admitting"] for m in rep.marks] == [True, True, True, False, True, False]
    assert rep.envelope_m == [0.5, 1.5]
    assert [m["inside_envelope"] for m in rep.marks] == [True, True, True, False, False, False]
    far = rep.marks[-1]
    assert far["n_scored"] == 0 and far["fta"]["rate"] == 1.0 and far["gate"]["rate"] is None
    assert rep.marks[3]["gate"]["k"] == 0 and rep.marks[3]["per_frame"]["k"] == 0
    # sqrt(rho) d = 0.258 m by construction -> rho* = 0.075 sits at 0.258 / sqrt(0.075) = 0.942 m
    st = rep.standoff
    assert st["n_frames"] == 60
    assert st["median_sqrt_rho_d_m"] == pytest.approx(0.258, rel=0.01)
    assert st["standoff_m"] == pytest.approx(0.942, rel=0.01) and st["standoff_inside_envelope"]
    lo, hi = rep.marks[0]["gate"]["ci95"]
    assert rep.marks[0]["gate"]["rate"] == 1.0 and lo == pytest.approx(0.8389, abs=1e-3) and hi == 1.0  # Wilson 20/20
    assert rep.marks[0]["median_box_px"] == pytest.approx(0.258 / 0.5 * math.sqrt(960 * 720), rel=0.03)
    assert [r["frames"] for r in rep.table_iv] == [60, 60] and rep.table_iv[0]["frr"] == 0.0


def test_failures_to_acquire_keep_a_mark_out_and_fta_frames_hold_the_gate():
    obs = _pinhole_obs(1.0, 20, fta_every=2)  # half the frames have no face
    rep = summarise_sweep([(1.0, obs)], tau_on=0.95, tau_off=0.93, max_fta=0.4)
    m = rep.marks[0]
    assert m["fta"]["rate"] == 0.5 and m["gate"]["rate"] == 1.0 and not m["admitting"]
    assert rep.envelope_m is None and rep.standoff["standoff_m"] is None and rep.table_iv == []
    assert summarise_sweep([(1.0, obs)], tau_on=0.95, tau_off=0.93, max_fta=0.5).envelope_m == [1.0, 1.0]


def test_logged_authorization_is_used_when_present():
    obs = [FrameObs(0.1 * i, detected=True, score=0.99, area_frac=0.07, authorized=(i % 2 == 0)) for i in range(10)]
    m = summarise_sweep([(1.0, obs)], tau_on=0.95, tau_off=0.93).marks[0]
    assert m["gate"]["k"] == 5 and m["per_frame"]["k"] == 10


def test_background_share_per_mark():
    from igate.analysis.faces.background import BackgroundPopulation

    pop = BackgroundPopulation.from_scores([0.15, 0.2, 0.25, 0.18, 0.22], n_frames=5)
    near = _pinhole_obs(1.0, 10)
    far = [FrameObs(0.25 * i, detected=True, score=0.2, area_frac=0.02) for i in range(10)]
    rep = summarise_sweep([(1.0, near), (3.0, far)], tau_on=0.95, tau_off=0.93, background=pop)
    assert rep.marks[0]["background_share"]["k"] == 0 and rep.marks[1]["background_share"]["rate"] == 1.0
    assert rep.background["n_scores"] == 5


def test_summarise_rejects_bad_input():
    with pytest.raises(SweepError, match="at least one standoff mark"):
        summarise_sweep([], tau_on=0.95, tau_off=0.93)
    with pytest.raises(SweepError, match="target_area_frac"):
        summarise_sweep([(1.0, [])], tau_on=0.95, tau_off=0.93, target_area_frac=0.0)


def test_rendered_sweep_envelope_and_standoff(rendered_eval, tmp_path):
    """grace_hopper at 0.5-6 m on the calibrated emulator camera, real H.264, MediaPipe,
    dlib.  The follower's rho* = 0.075 must map to about the paper's 0.94 m, and beyond
    the detector's reach the gate is scoring the drawn face on the wall."""
    sw = rendered_eval["report"].sweep
    marks = {m["distance_m"]: m for m in sw["marks"]}
    assert sorted(marks) == [0.5, 0.75, 1.0, 1.25, 1.5, 2.0, 2.5, 3.0, 5.0, 6.0]
    assert sw["envelope_m"] == [0.5, 3.0]
    inside = [m for m in sw["marks"] if m["inside_envelope"]]
    assert all(m["gate"]["rate"] == 1.0 and m["n_scored"] == 4 and m["fta"]["k"] == 0 for m in inside)
    # the emulator's optics reproduce the paper's calibration: 0.258 m -> 0.94 m
    st = sw["standoff"]
    assert st["median_sqrt_rho_d_m"] == pytest.approx(0.258, rel=0.06)
    assert st["standoff_m"] == pytest.approx(0.94, rel=0.06) and st["standoff_inside_envelope"]
    assert st["n_frames"] == sum(m["n_scored"] for m in inside)
    # apparent size falls with distance inside the envelope ...
    sizes = [m["median_box_px"] for m in inside]
    assert sizes == sorted(sizes, reverse=True)
    assert marks[1.0]["median_box_px"] == pytest.approx(214.5, rel=0.15)
    # ... and "rises again" beyond it, where the applied face is the poster and the
    # scores are the background population (the paper's Sec. V-C signature)
    for d in (5.0, 6.0):
        assert not marks[d]["inside_envelope"]
        assert marks[d]["median_box_px"] > marks[3.0]["median_box_px"]
    assert marks[6.0]["background_share"]["rate"] >= 0.75
    assert all(m["background_share"]["k"] == 0 for m in inside)
    # the sweep's Table IV rows: inside the envelope, per frame and through the gate
    rows = [r for r in rendered_eval["report"].table_iv if r["condition"].startswith("sweep inside")]
    assert len(rows) == 2 and rows[0]["frames"] == st["n_frames"] and rows[1]["frr"] == 0.0
    # the report round-trips and draws Fig. 3
    rep = SweepReport(**json.loads(json.dumps(sw)))
    assert plot_sweep(rep, tmp_path / "sweep.png").stat().st_size > 10_000
    assert rep.write_csv(tmp_path / "sweep.csv").read_text().count("\n") == 11
