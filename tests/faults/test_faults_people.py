"""People in view: only the operator's own hand flies the aircraft, judged from the emulator's wire log.

One armed session (run_fly against the emulator over UDP: real H.264, real MediaPipe
Hands/Face/Pose, the dlib embedder process, face and hand tracks, identity per track,
hand -> person binding, the arbiter) walks whole people (issue 16, the demo's cast:
emulator/people.py) through:

1. the operator alone gestures RIGHT with her own arm: admitted as before;
2. a bystander beside her (the demo's side-by-side offset) raises her hand (read as a
   vocabulary gesture, CENTER or UP): no GESTURE decision, and no gesture command on the wire (what moves the aircraft there is the
   face follow on the operator, never an UP climb);
3. both hands at once (the bystander UP, the operator RIGHT): only the operator's
   hand commands (every moving GESTURE is RIGHT; no UP on the wire);
4. the operator leaves and, 1 s later (inside the 2 s window that admitted any hand
   before issue 16), a hand appears: no gesture command (the follow may steer to her last
   box for <= 2 s after her track ends, then zeros);
5. telemetry lost for 7 s (> control.link_lost_land_s = 5 s): LINK_LOST, land, nothing
   takes off after.

This replaces the test that asserted the leak (the operator's face plus another person's
hand was admitted).  Verdicts come from the emulator's own rc log and the run's tables.
Runs at half speed or slower under load (a ScaledClock shared by the emulator, the host and
the cast, as ``igate demo --speed 0.5``): at full speed on the shared 2-core host the
embedder's crops arrive later than Δmax = 0.35 s and the gate fails closed (measured at load
9-14 in session 4, with Pose still inline).  Cost: ~1.5 min idle (slow).
"""

from __future__ import annotations

import bisect

import pytest
from faults_rig import (
    SessionRig,
    assert_no_motion_twice,
    assert_seqs_once,
    assert_telemetry_complete,
    executions,
    load_tables,
    takeoffs_after,
    wait_until,
)

from load_scale import load_time_scale

from igate.config import Config
from igate.control.commands import gesture_command
from igate.gesture.labels import GESTURES

pytestmark = pytest.mark.slow

# Half speed, lower under load (tests/load_scale.py): body evidence runs off the loop since
# session 5, but two faces plus Pose on the 2-core host still leave the embedder's crops late
# at full speed under load; at quarter speed the test cost ~160 s, at half ~85 s.
SPEED = min(0.5, load_time_scale())
MOVE = ("cmd_lr", "cmd_fb", "cmd_ud", "cmd_yaw")


def _window(rows, t0, t1, key="t"):
    return [r for r in rows if t0 <= float(r[key]) < t1]


def _vec(d):
    return tuple(int(d[c] or 0) for c in MOVE)


def _gesture_vec(label: str) -> tuple[int, int, int, int]:
    c = gesture_command(label, speed_rc=Config().control.gesture_rc())
    return (c.roll, c.pitch, c.throttle, c.yaw)


def _wire_sources(rig, dec, t0, t1):
    """Each non-zero rc the emulator received in [t0, t1) with the decisions just before it that commanded it."""
    ts = [float(d["t"]) for d in dec]
    out = []
    for w in _window(rig.emu.log.rc_commands(), t0, t1):
        vals = (int(w["a"]), int(w["b"]), int(w["c"]), int(w["d"]))
        if vals == (0, 0, 0, 0):
            continue
        i = bisect.bisect_left(ts, float(w["t"]))
        match = [dec[j] for j in (i - 1, i - 2, i - 3) if j >= 0 and _vec(dec[j]) == vals]
        out.append((w, vals, match))
    return out


def _face_the_aircraft(rig, person) -> None:
    """Put ``person``'s face at the follow standoff straight ahead of the aircraft (true pose):
    after a lateral gesture the aircraft has moved ~1 m and she would be out of the picture."""
    import math

    from igate.demo.scene import STANDOFF_M

    p = rig.emu.pose()
    psi = math.radians(p.yaw_deg)
    f = person.face_world()
    person.set_face((p.x_m + math.sin(psi) * STANDOFF_M, p.y_m + math.cos(psi) * STANDOFF_M, float(f[2])))


@pytest.fixture(scope="module")
def people(tmp_path_factory):
    # Quarter speed (as `igate demo --speed 0.25`): on the shared 2-core host the embedder's crops
    # arrive 0.4-5 s late at full speed, beyond Delta_max = 0.35 s, and the gate fails closed.
    rig = SessionRig(tmp_path_factory.mktemp("people"), max_duration_s=170.0, speed=SPEED).start()
    marks: dict[str, float] = {}
    s = rig.script
    op, by = s.operator_person, s.bystander_person
    now = rig.emu.clock.now
    try:
        rig.wait_airborne(timeout_s=30.0 / SPEED)
        rig.stand_operator()
        assert wait_until(rig.authorized, 30.0 / SPEED), "the operator's gate never opened"
        rig.sleep(4.0)  # the follow settles at the standoff
        # 1. the operator alone gestures RIGHT with her own arm
        marks["alone"] = now()
        op.set_pose("RIGHT")
        rig.sleep(1.5)
        op.set_pose("rest")
        rig.sleep(0.5)
        _face_the_aircraft(rig, op)  # she walks after it
        rig.sleep(4.0)
        # 2. the bystander walks in beside her (the demo's side-by-side staging) and raises her hand
        from igate.demo.scene import SIDE_BY_SIDE_OFFSET_M

        f = op.face_world()
        dx, dy, dz = SIDE_BY_SIDE_OFFSET_M
        by.set_pose("rest")
        by.board.facing_deg = op.board.facing_deg
        by.set_face((f[0] + dx, f[1] + dy, f[2] + dz))
        by.visible = True
        rig.sleep(3.0)
        marks["bystander"] = now()
        by.set_pose("UP")
        rig.sleep(3.0)
        marks["bystander_end"] = now()
        # 3. both hands at once
        op.set_pose("RIGHT")
        marks["both"] = now()
        rig.sleep(1.5)
        marks["both_end"] = now()
        op.set_pose("rest")
        by.set_pose("rest")
        by.visible = False
        rig.sleep(0.5)
        _face_the_aircraft(rig, op)
        rig.sleep(3.0)
        # 4. the operator leaves; 1 s later a hand appears (someone reaching in)
        op.visible = False
        marks["away"] = now()
        rig.sleep(1.0)
        s._place_hand("UP")
        marks["hand_in"] = now()
        rig.sleep(3.0)
        s.hand.visible = False
        marks["hand_out"] = now()
        # 5. telemetry lost
        marks["telemetry_loss"] = now()
        rig.emu.set_faults(state_loss=1.0)
        assert wait_until(lambda: rig.emu.log.commands(name="land"), 12.0 / SPEED), "no land after telemetry loss"
        rig.sleep(1.0)
        rig.emu.set_faults(state_loss=0.0)  # the radio comes back: nothing may take off again
        rig.sleep(3.0)
        marks["end"] = now()
    finally:
        run_dir = rig.finish()
    return rig, marks, load_tables(run_dir)


def test_the_operator_alone_is_obeyed(people) -> None:
    rig, m, t = people
    right = _gesture_vec("RIGHT")
    g = [d for d in _window(t["decisions"], m["alone"], m["bystander"]) if d["mode"] == "GESTURE" and _vec(d) == right]
    assert len(g) >= 3, "the operator's own RIGHT was not obeyed"
    assert all(d["hand_bound"] is True and d["authorized"] is True for d in g)
    wire = [v for _, v, _ in _wire_sources(rig, t["decisions"], m["alone"], m["bystander"])]
    assert right in wire


def test_a_bystander_beside_her_gesturing_commands_nothing(people) -> None:
    rig, m, t = people
    fr = _window(t["frames"], m["bystander"], m["bystander_end"], "t_rx")
    # not vacuous: two faces, and her hand read as a vocabulary gesture (live, her raised hand
    # at the picture's edge reads CENTER - the hover command - more often than UP: bound to
    # the operator it would have entered GESTURE), never bound to the operator
    assert any(int(r.get("n_faces") or 0) >= 2 for r in fr)
    reads = [r for r in fr if set(str(r.get("hand_gestures") or "").split(";")) & set(GESTURES)]
    assert len(reads) >= 3, "the bystander's hand was never read as a gesture"
    assert all(int(r.get("hands_operator") or 0) == 0 for r in fr)
    dec = _window(t["decisions"], m["bystander"], m["bystander_end"])
    assert any(d["authorized"] for d in dec), "the operator was not authorized beside her (vacuous)"
    assert not [d for d in dec if d["mode"] == "GESTURE"], "a GESTURE decision from the bystander's hand"
    assert any(d["hand_bound"] is False and d["gesture"] in GESTURES for d in dec)
    up = _gesture_vec("UP")
    for w, vals, match in _wire_sources(rig, t["decisions"], m["bystander"], m["bystander_end"]):
        assert vals != up, f"the bystander's UP on the wire at {w['t']:.3f}"
        assert match and all(d["mode"] == "FACE_FOLLOW" for d in match), (w, match)


def test_with_both_hands_in_view_only_the_operators_commands(people) -> None:
    rig, m, t = people
    right, up = _gesture_vec("RIGHT"), _gesture_vec("UP")
    dec = _window(t["decisions"], m["both"], m["both_end"])
    fr = _window(t["frames"], m["both"], m["both_end"], "t_rx")
    assert any(int(r.get("n_hands") or 0) >= 1 for r in fr), "no hand seen (vacuous)"
    moving = [d for d in dec if d["mode"] == "GESTURE" and any(_vec(d))]
    assert all(_vec(d) == right and d["gesture"] == "RIGHT" and d["hand_bound"] is True for d in moving)
    for w, vals, match in _wire_sources(rig, t["decisions"], m["both"], m["both_end"] + 0.3):
        assert vals != up, f"UP on the wire at {w['t']:.3f}"


def test_with_both_hands_in_view_the_operators_hand_is_obeyed(people) -> None:
    rig, m, t = people
    dec = _window(t["decisions"], m["both"], m["both_end"])
    moving = [d for d in dec if d["mode"] == "GESTURE" and any(_vec(d))]
    assert moving, "the operator's RIGHT beside the bystander's UP was not obeyed"


def test_a_hand_after_the_operator_left_commands_nothing(people) -> None:
    rig, m, t = people
    fr = _window(t["frames"], m["hand_in"], m["hand_out"], "t_rx")
    assert sum(int(r.get("n_hands") or 0) > 0 for r in fr) >= 3, "the hand was never seen (vacuous)"
    dec = _window(t["decisions"], m["hand_in"], m["hand_out"])
    assert not [d for d in dec if d["mode"] == "GESTURE" and any(_vec(d))]
    assert not [d for d in dec if d["mode"] == "GESTURE" and d["prev_mode"] != "GESTURE"]
    # On the wire: no gesture.  What may still move it is the follow steering to her last box
    # for at most identity.gate_absence_close_s = 2 s after her track ended (the follow hold;
    # no hand is admitted during it), then zeros.
    up = _gesture_vec("UP")
    for w, vals, match in _wire_sources(rig, t["decisions"], m["hand_in"], m["hand_out"]):
        assert vals != up, f"the hand's UP on the wire at {w['t']:.3f}"
        assert match and all(d["mode"] == "FACE_FOLLOW" for d in match), (w, match)
        assert float(w["t"]) <= m["away"] + 0.6 + 2.0 + 0.5, f"the follow hold outlived 2 s: {w}"
    late = _window(rig.emu.log.rc_commands(), m["away"] + 3.5, m["hand_out"])
    assert late and all((w["a"], w["b"], w["c"], w["d"]) == (0, 0, 0, 0) for w in late)


def test_no_moving_gesture_from_an_unbound_hand_all_run(people) -> None:
    rig, _, t = people
    dec = t["decisions"]
    moving = [d for d in dec if d["mode"] == "GESTURE" and any(_vec(d))]
    assert moving and all(d["hand_bound"] is True and d["authorized"] is True for d in moving)
    for w, vals, match in _wire_sources(rig, dec, 0.0, float("inf")):
        assert match, f"wire rc {vals} at {w['t']:.3f} matches none of the decisions just before it"
        assert any(d["mode"] in ("FACE_FOLLOW", "SEARCH") or d["hand_bound"] is True for d in match), match


def test_telemetry_loss_lands_and_nothing_takes_off_after(people) -> None:
    rig, m, t = people
    lost = [d for d in _window(t["decisions"], m["telemetry_loss"], m["end"]) if d["mode"] == "LINK_LOST"]
    assert lost and lost[0]["reason"] == "link_lost_telemetry"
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
