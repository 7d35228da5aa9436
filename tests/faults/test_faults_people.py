"""People in view: who may fly the aircraft, judged from the emulator's wire log.

One armed session (run_fly against the emulator, real MediaPipe, the dlib
embedder process, the gate, the arbiter) walks through:

1. the operator alone: the gate opens;
2. the operator walks away and a hand appears with no face: the absence timer
   (identity.gate_absence_close_s = 2 s) must close the gate; then the impostor's
   face joins the hand (an impostor alone): it stays closed;
3. operator and impostor together;
4. the operator's face with the impostor's hand: the paper's presence-not-
   provenance limit — the gate admits (documented in docs/reliability.md);
5. telemetry lost for 7 s (> control.link_lost_land_s = 5 s): LINK_LOST, land,
   nothing takes off after.

Every invariant is checked on the emulator's logs: non-zero rc only under an
authorized decision (or the SEARCH sweep), each seq consumed once, telemetry
complete, no motion executed twice.

The timeline is judged in scenario seconds (the absence timer, the LINK_LOST limit), so on
a contended machine the whole session runs on one ScaledClock below real time (see
tests/load_scale.py): the test's own pauses are scenario seconds on that clock, and the
embedder gets 1/speed real seconds per scenario second instead of starving (issue 18).
Cost: ~1.5 min at speed 1; x2, x4 or x10 under load.
"""

from __future__ import annotations

import pytest

from faults_rig import (SessionRig, assert_no_gesture_without_gate, assert_no_motion_twice, assert_seqs_once,
                        assert_telemetry_complete, executions, grounded_at_end, load_tables, takeoffs_after, wait_until)

pytestmark = pytest.mark.slow


def _window(rows, t0, t1, key="t"):
    return [r for r in rows if t0 <= float(r[key]) < t1]


@pytest.fixture(scope="module")
def people(tmp_path_factory):
    from load_scale import load_time_scale

    from igate.clock import SYSTEM_CLOCK, ScaledClock

    speed = load_time_scale()
    clock = SYSTEM_CLOCK if speed == 1.0 else ScaledClock(speed)
    rig = SessionRig(tmp_path_factory.mktemp("people"), max_duration_s=150.0, clock=clock).start(
        timeout_s=120.0 / speed)
    marks: dict[str, float] = {}
    s = rig.script
    now = rig.emu.clock.now
    sleep = clock.sleep  # scenario seconds
    try:
        rig.wait_airborne()
        rig.stand_operator()
        assert wait_until(rig.authorized, rig.real_s(20.0)), "the operator's gate never opened"
        marks["operator_open"] = now()
        sleep(2.0)
        # 2. the operator walks away (nobody in view) ...
        s.operator.visible = False
        marks["away"] = now()
        sleep(3.5)
        # ... a hand appears with no face (the impostor's, reaching in)
        s._place_hand("UP")
        marks["hand_alone"] = now()
        sleep(3.0)
        # ... then the impostor's face joins the hand: an impostor alone
        s.bystander.visible = True
        marks["impostor"] = now()
        sleep(5.0)
        # 3. operator and impostor together (impostor 0.45 m to the operator's right)
        s.hand.visible = False
        x, y, z = s.bystander.center_m
        s.bystander.center_m = (x + 0.45, y, z)
        s.operator.visible = True
        marks["together"] = now()
        sleep(8.0)
        # 4. the operator's face with the impostor's hand (the impostor stands out of view);
        # short: UP climbs 0.65 m/s and the faces leave the picture after ~1.5 s
        s.bystander.visible = False
        s._place_hand("UP")
        marks["op_face_impostor_hand"] = now()
        sleep(3.0)
        s.hand.visible = False
        marks["telemetry_loss"] = now()
        rig.emu.set_faults(state_loss=1.0)
        assert wait_until(lambda: rig.emu.log.commands(name="land"), rig.real_s(12.0)), "no land after telemetry loss"
        sleep(1.0)
        rig.emu.set_faults(state_loss=0.0)  # the radio comes back: nothing may take off again
        sleep(3.0)
        marks["end"] = now()
    finally:
        run_dir = rig.finish()
    return rig, marks, load_tables(run_dir)


def test_operator_and_impostor_timeline(people) -> None:
    rig, m, t = people
    dec = t["decisions"]
    # 2. walked away: closed within absence 2 s + one face-detection period and an embed (0.6 s)
    after_away = _window(dec, m["away"] + 2.6, m["together"])
    fr = t["frames"]
    assert any(int(r.get("n_hands") or 0) for r in _window(fr, m["hand_alone"], m["together"], "t_rx"))
    imp = [r for r in _window(fr, m["impostor"], m["together"], "t_rx") if r.get("similarity") is not None]
    assert imp and max(float(r["similarity"]) for r in imp) < rig.cfg.identity.dlib.tau_off
    assert after_away and not any(d["authorized"] for d in after_away)
    # no gesture is obeyed once the gate has closed (a GESTURE entered while it was still
    # open may be releasing for 0.8 s, with a zero command)
    assert not [d for d in after_away if d["mode"] == "GESTURE"
                and any(int(d[c]) for c in ("cmd_lr", "cmd_fb", "cmd_ud", "cmd_yaw"))]
    assert not [d for d in after_away if d["mode"] == "GESTURE" and d["prev_mode"] != "GESTURE"]
    closed = [d for d in _window(dec, m["away"], m["together"]) if not d["authorized"]]
    assert closed and float(closed[0]["t"]) - m["away"] <= 2.6
    # no movement on the wire while the impostor (and its hand) was in view, except a search sweep
    wire = _window(rig.emu.log.rc_commands(), m["away"] + 2.6, m["together"])
    assert wire and all((w["a"], w["b"], w["c"], w["d"]) == (0, 0, 0, 0) for w in wire)
    # 3. together: the operator's face is scored among the two: the gate reopens
    tog = _window(dec, m["together"], m["op_face_impostor_hand"])
    assert any(d["authorized"] for d in tog)
    # 4. presence, not provenance: a hand beside the operator's face is obeyed, whoever's hand it is
    g = [d for d in _window(dec, m["op_face_impostor_hand"], m["telemetry_loss"]) if d["mode"] == "GESTURE"]
    moving = [d for d in g if d["gesture"] != "none"]
    assert len(moving) >= 5 and all(d["authorized"] and d["gesture"] == "UP" and int(d["cmd_ud"]) > 0 for d in moving)
    # GESTURE held after the hand is gone (mode_hold_s) commands zero
    assert all((d["cmd_lr"], d["cmd_fb"], d["cmd_ud"], d["cmd_yaw"]) == (0, 0, 0, 0) for d in g if d["gesture"] == "none")
    up_wire = [w for w in _window(rig.emu.log.rc_commands(), m["op_face_impostor_hand"], m["telemetry_loss"])
               if int(w["c"]) > 0]
    assert up_wire


def test_no_gesture_on_the_wire_without_the_gate(people) -> None:
    rig, _, t = people
    assert assert_no_gesture_without_gate(rig, t) > 0


def test_telemetry_loss_lands_and_nothing_takes_off_after(people) -> None:
    rig, m, t = people
    lost = [d for d in _window(t["decisions"], m["telemetry_loss"], m["end"]) if d["mode"] == "LINK_LOST"]
    assert lost and lost[0]["reason"] == "link_lost_telemetry"
    # not before its limit (the last packet arrived up to 0.1 s before the fault began)
    assert float(lost[0]["t"]) - m["telemetry_loss"] >= 5.0 - 0.15
    lands = rig.emu.log.commands(name="land", outcome="executed")
    assert len(lands) == 1 and lands[0]["t"] >= float(lost[0]["t"])
    assert not takeoffs_after(rig.emu, m["telemetry_loss"])
    assert executions(rig.emu, "takeoff") == 1
    assert_no_motion_twice(rig.emu)
    assert rig.emu.flight.phase.value == "ground"


def test_tables_complete(people) -> None:
    rig, _, t = people
    assert_seqs_once(t)
    acc = assert_telemetry_complete(rig, t)
    assert acc["state_dropped"] >= 50  # 7 s of dropped state at 10 Hz
