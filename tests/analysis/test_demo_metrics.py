"""The demo's metrics: the emulator's own logs (wire, true pose) and the follow standoff.

A small run is written here row by row; every expected figure is worked out by
hand in the comments, not by the code under test.  Each metric also gets a
perturbation that must change its figure.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from igate.analysis.metrics import DEMO_METRICS, Filter, RunView, figure
from igate.runlog import RunWriter, load_run
from igate.runlog.manifest import build_manifest


def _dec(t, mode, auth, gesture="none", lr=0, fb=0, ud=0, yaw=0, battery=80.0, hand_bound=True):
    return {"t": t, "source": "frame", "mode": mode, "prev_mode": mode, "candidate_mode": mode,
            "reason": "x", "cmd_lr": lr, "cmd_fb": fb, "cmd_ud": ud, "cmd_yaw": yaw,
            "authorized": auth, "gesture": gesture, "battery_pct": battery, "failsafe_threshold_pct": 15.0,
            "hand_bound": hand_bound if gesture != "none" else None}


def make_run(tmp: Path, *, pose_shift_m: float = 0.0, wire_extra: list | None = None,
             unauth_at: float | None = None, area_scale: float = 1.0, fly_up_after_failsafe: bool = False,
             unbound_at: float | None = None, bystander_extra: bool = False,
             transient_down: bool = False) -> Path:
    w = RunWriter.create(tmp / "runs", name="demo-mini")
    w.write_manifest(build_manifest(config={"control": {"follow_target_area_frac": 0.075}}))
    # Decisions: 1.0-1.2 s GESTURE LEFT authorized (roll -65), 1.3 s GESTURE LEFT with a_t
    # false (zero command: the arbiter's invariant), 2.0-2.2 GESTURE UP authorized,
    # 3.0 BATTERY_FAILSAFE at 15 %.
    decs = [_dec(0.5, "FACE_FOLLOW", True, fb=10)]
    decs += [_dec(t, "GESTURE", True, "LEFT", lr=-65) for t in (1.0, 1.1, 1.2)]
    decs += [_dec(1.3, "GESTURE", False, "LEFT")]
    decs += [_dec(t, "GESTURE", True, "UP", ud=65) for t in (2.0, 2.1, 2.2)]
    decs += [_dec(2.5, "HOVER", True), _dec(3.0, "BATTERY_FAILSAFE", False, battery=15.0)]
    if unauth_at is not None:  # a GESTURE decision with a non-zero command while a_t is false
        decs.append(_dec(unauth_at, "GESTURE", False, "LEFT", lr=-65))
    if unbound_at is not None:  # a moving GESTURE from a hand not bound to the operator (issue 16)
        decs.append(_dec(unbound_at, "GESTURE", True, "LEFT", lr=-65, hand_bound=False))
    if transient_down:  # a 20 ms DOWN read between the sends at 2.51 and 2.61 s, then HOVER
        decs += [_dec(t, "GESTURE", True, "DOWN", ud=-65) for t in (2.52, 2.54)]
        decs.append(_dec(2.56, "HOVER", True))
    decs.sort(key=lambda d: d["t"])
    for d in decs:
        w.write("decisions", d)
    # RC transmissions at 10 Hz carrying the setpoint of the latest decision.
    for i in range(36):
        t_sent = 0.5 + 0.1 * i + 0.01
        dec = max((d for d in decs if d["t"] <= t_sent), key=lambda d: d["t"])
        w.write("commands", {"t_sent": t_sent, "channel": "rc", "rc_index": i, "t_setpoint": dec["t"],
                             "text": f"rc {dec['cmd_lr']} {dec['cmd_fb']} {dec['cmd_ud']} {dec['cmd_yaw']}",
                             "outcome": "no_reply_expected"})
    # Frames with faces: areas 0.0675, 0.075, 0.0825 -> ratios 0.9, 1.0, 1.1 (median 1.0).
    for k, a in enumerate((0.0675, 0.075, 0.0825)):
        w.write("frames", {"seq": k, "consumed_index": k, "t_rx": 0.4 + 0.01 * k, "faces_ran": True,
                           "face_area_frac": a * area_scale})
    # Hand frames (issue 16): operator track 1; two hands each, UP bound to 1 (hers) and
    # LEFT bound to 2 (a bystander's) -> 1 bystander reading per frame, 2 bound, 0 unbound.
    hand_rows = [("UP;LEFT", "1;2", 2, 0)] * 2
    if bystander_extra:  # + a frame with her UP bound and another UP bound to nobody
        hand_rows.append(("UP;UP", ";1", 1, 1))
    for k, (labels, faces, nb, nu) in enumerate(hand_rows):
        w.write("frames", {"seq": 10 + k, "consumed_index": 10 + k, "t_rx": 1.0 + 0.05 * k, "hands_ran": True,
                           "n_hands": 2, "hand_gestures": labels, "hand_face_tracks": faces, "operator_track": 1,
                           "hands_bound": nb, "hands_unbound": nu})
    w.write_summary({})
    w.close()
    emu = w.path / "emulator"
    emu.mkdir()
    # The wire: the emulator receives each transmission 1 ms after it was sent.
    wire = []
    for i in range(36):
        t_sent = 0.5 + 0.1 * i + 0.01
        dec = max((d for d in decs if d["t"] <= t_sent), key=lambda d: d["t"])
        wire.append({"t": t_sent + 0.001, "a": dec["cmd_lr"], "b": dec["cmd_fb"], "c": dec["cmd_ud"],
                     "d": dec["cmd_yaw"]})
    wire += wire_extra or []
    (emu / "rc.jsonl").write_text("".join(json.dumps(r) + "\n" for r in wire))
    # True pose at 10 Hz, yaw 0 (facing north): LEFT moves west (-x), UP climbs.
    poses = []
    for i in range(80):  # 0.5 .. 8.4 s
        t = 0.5 + 0.1 * i
        x = -0.5 * max(0.0, min(t, 1.7) - 1.0)      # 1.0 -> 1.7 s: 0.35 m west
        z = 0.8 + 0.4 * max(0.0, min(t, 2.7) - 2.0)  # 2.0 -> 2.7 s: 0.28 m up
        if t >= 3.2:  # landed by 3.2 s
            z = 0.8 if (fly_up_after_failsafe and t >= 5.0) else 0.0
        poses.append({"t": t, "x_m": x + (pose_shift_m if 1.0 < t < 2.0 else 0.0), "y_m": 0.0, "z_m": z,
                      "yaw_deg": 0.0})
    (emu / "pose.jsonl").write_text("".join(json.dumps(r) + "\n" for r in poses))
    return w.path


def fig(path: Path, metric: str, statistic: str, **flt):
    return figure(metric, [RunView(load_run(path))], statistic, Filter.parse(flt or None))


def test_hand_computed_figures(tmp_path: Path) -> None:
    run = make_run(tmp_path)
    # No non-zero datagram was computed by an unauthorized GESTURE decision.
    assert fig(run, "wire_nonzero_gesture_while_unauthorized", "count") == (0.0, 0)
    # Non-zero datagrams: every send at or after 0.5 s carries FACE_FOLLOW fb 10 (0.51,
    # 0.61 .. 0.91: 5), LEFT (1.01, 1.11, 1.21: 3), UP (2.01 .. 2.41: 5) -> 13; the
    # zero setpoints of 1.3 (a_t false), 2.5 (HOVER) and 3.0 (failsafe) are not counted.
    assert fig(run, "wire_nonzero_rc", "count")[0] == 13
    # LEFT episode 1.0-1.2 s: pose at 1.0 (x 0) and at 1.7 (x -0.35): 0.35 m to the left;
    # UP episode 2.0-2.2 s: pose at 2.0 (z 0.8) and 2.7 (z 1.08): 0.28 m up.
    assert fig(run, "gesture_displacement_m", "count")[0] == 2
    assert fig(run, "gesture_displacement_m", "min")[0] == pytest.approx(0.28, abs=1e-6)
    assert fig(run, "gesture_displacement_m", "max")[0] == pytest.approx(0.35, abs=1e-6)
    # From 3.0 + 4 s settle: landed, height 0.
    assert fig(run, "height_after_failsafe_m", "max")[0] == 0.0
    assert fig(run, "follow_area_ratio", "median")[0] == pytest.approx(1.0)
    assert fig(run, "follow_area_ratio", "min")[0] == pytest.approx(0.9)
    # Provenance (issue 16): the LEFT of track 2 on both hand frames; 2 + 2 hands bound.
    assert fig(run, "bystander_hand_readings", "count")[0] == 2
    assert fig(run, "hands_bound", "sum")[0] == 4 and fig(run, "hands_unbound", "sum")[0] == 0
    # every moving GESTURE decision carries hand_bound = True
    assert fig(run, "commands_from_unbound_hands", "count")[0] == 0


@pytest.mark.parametrize("metric, statistic, kwargs, expect", [
    # an unauthorized GESTURE decision at 1.35 s with roll -65: the sends at 1.41 .. 1.91
    # carry it (6 datagrams) until the UP decision at 2.0 s
    ("wire_nonzero_gesture_while_unauthorized", "count", {"unauth_at": 1.35}, 6.0),
    ("wire_nonzero_rc", "count", {"wire_extra": [{"t": 3.5, "a": 0, "b": 0, "c": 40, "d": 0}]}, 14.0),
    # the LEFT episode's end pose moved 0.5 m east: -0.35 + 0.5 -> the aircraft went 0.15 m right
    ("gesture_displacement_m", "min", {"pose_shift_m": 0.5}, -0.15),
    ("height_after_failsafe_m", "max", {"fly_up_after_failsafe": True}, 0.8),
    ("follow_area_ratio", "median", {"area_scale": 1.5}, 1.5),
    # issue 16: one moving GESTURE from an unbound hand; one more frame with an unbound UP
    ("commands_from_unbound_hands", "count", {"unbound_at": 1.35}, 1.0),
    ("bystander_hand_readings", "count", {"bystander_extra": True}, 3.0),
    ("hands_bound", "sum", {"bystander_extra": True}, 5.0),
    ("hands_unbound", "sum", {"bystander_extra": True}, 1.0),
])
def test_each_perturbation_changes_its_figure(tmp_path: Path, metric, statistic, kwargs, expect) -> None:
    base = fig(make_run(tmp_path / "a"), metric, statistic)[0]
    got = fig(make_run(tmp_path / "b", **kwargs), metric, statistic)[0]
    assert got != base
    assert got == pytest.approx(expect, abs=1e-6)


def test_every_demo_metric_is_pinned_here() -> None:
    import inspect

    src = inspect.getsource(test_each_perturbation_changes_its_figure)
    assert all(f'"{m}"' in src for m in DEMO_METRICS)


def test_missing_emulator_log_is_a_clear_error(tmp_path: Path) -> None:
    from igate.analysis.metrics import MetricError

    run = make_run(tmp_path)
    (run / "emulator" / "rc.jsonl").unlink()
    with pytest.raises(MetricError, match="emulator/rc.jsonl: missing"):
        fig(run, "wire_nonzero_rc", "count")


def test_an_episode_that_never_reached_the_wire_is_not_counted(tmp_path: Path) -> None:
    """The demo flake: a 20 ms DOWN read (decisions 2.52, 2.54 s, HOVER at 2.56) falls between
    the sends at 2.51 (carries HOVER 2.5) and 2.61 (carries HOVER 2.56), so no transmission
    has t_setpoint 2.52 or 2.54.  Counted, it would give DOWN's displacement from the pose at
    2.6 s (z 1.04) to 3.04 + 0.5 -> pose at 3.1 (z 1.08): -0.04 m, failing the min >= 0 claim."""
    run = make_run(tmp_path, transient_down=True)
    view = RunView(load_run(run))
    sent = {r["t_setpoint"] for r in view.rows("commands")}
    assert not sent & {2.52, 2.54}  # the transient really never reached the wire
    assert fig(run, "gesture_displacement_m", "count")[0] == 2
    assert fig(run, "gesture_displacement_m", "min")[0] == pytest.approx(0.28, abs=1e-6)
    # the same read held until the 2.61 send carries it -> an episode, measured
    longer = make_run(tmp_path / "held", transient_down=True)
    _retarget_send(longer, t_sent=2.61, t_setpoint=2.54)
    assert fig(longer, "gesture_displacement_m", "count")[0] == 3
    assert fig(longer, "gesture_displacement_m", "min")[0] == pytest.approx(-0.04, abs=1e-6)


def _retarget_send(run: Path, *, t_sent: float, t_setpoint: float) -> None:
    import csv

    path = run / "commands.csv"
    with open(path, newline="", encoding="utf-8") as fh:
        rows = list(csv.DictReader(fh))
    for r in rows:
        if r["t_sent"] and abs(float(r["t_sent"]) - t_sent) < 1e-6:
            r["t_setpoint"] = repr(t_setpoint)
    with open(path, "w", newline="", encoding="utf-8") as fh:
        wr = csv.DictWriter(fh, fieldnames=list(rows[0]))
        wr.writeheader()
        wr.writerows(rows)
