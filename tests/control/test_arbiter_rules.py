"""One test per arbiter rule, on scripted worlds over a ManualClock (10 Hz ticks)."""

import math

import pytest

from igate.config import ControlConfig
from igate.control.arbiter import REASON_CODES, ArbiterState, ArbiterTimeError, arbitrate, rearm_failsafe
from igate.control.failsafe import FailsafeRearmError
from igate.control.inputs import ArbiterInputError, ArbiterInputs
from igate.control.modes import PRIORITY, Mode

from arbiter_sim import Sim

OP = (0.5, 0.5, 0.075)  # the operator's face, on target


def first(decisions, pred):
    for d in decisions:
        if pred(d):
            return d
    return None


def armed_sim(**kw):
    """A sim whose initial HOVER is already older than the 1.2 s hold."""
    s = Sim(**kw)
    s.world.other_face = True  # keep search away
    s.run(2.0)
    s.world.other_face = False
    return s


def test_priority_order_is_the_papers():
    assert PRIORITY == (Mode.BATTERY_FAILSAFE, Mode.LINK_LOST, Mode.VIDEO_STALE, Mode.GESTURE,
                        Mode.FACE_FOLLOW, Mode.SEARCH, Mode.HOVER)
    assert Mode.GESTURE.outranks(Mode.FACE_FOLLOW) and not Mode.HOVER.outranks(Mode.SEARCH)


def test_starts_in_hover_with_zero():
    s = Sim()
    d = s.step()
    assert d.mode is Mode.HOVER and d.command.is_zero and not d.land
    assert d.reason_code == "hover_waiting" and d.reason_code in REASON_CODES


def test_gesture_waits_for_hover_hold_then_maps_to_rc():
    s = Sim()
    s.world.hand, s.world.authorized = "LEFT", True
    ds = s.run(2.0)
    g = first(ds, lambda d: d.mode is Mode.GESTURE)
    assert g.t_s - s.start_s == pytest.approx(1.2)
    assert all(d.command.is_zero and d.reason_code == "hold" for d in ds if d.t_s < g.t_s)
    assert g.command.roll == -65 and g.switched and g.previous_mode is Mode.HOVER
    for label, axis, sign in [("RIGHT", "roll", 1), ("UP", "throttle", 1), ("DOWN", "throttle", -1),
                              ("FORWARD", "pitch", 1), ("BACK", "pitch", -1)]:
        s.world.hand = label
        d = s.step()
        assert d.mode is Mode.GESTURE and getattr(d.command, axis) == sign * 65
    s.world.hand = "CENTER"
    d = s.step()
    assert d.mode is Mode.GESTURE and d.command.is_zero and d.reason_code == "gesture"


def test_gesture_is_zero_the_very_tick_the_gate_closes_then_released():
    s = armed_sim()
    s.world.hand, s.world.authorized = "UP", True
    s.run(1.0)
    assert s.decisions[-1].command.throttle == 65
    s.world.authorized = False
    d = s.step()
    assert d.mode is Mode.GESTURE and d.command.is_zero and d.reason_code == "release_pending"
    ds = s.run(1.0)
    left = first(ds, lambda d: d.mode is not Mode.GESTURE)
    assert left.t_s - (d.t_s) == pytest.approx(0.8)  # false since d's tick, released 0.8 s later
    assert left.mode is Mode.HOVER and left.reason_code == "hover_not_authorized"
    assert all(x.command.is_zero for x in ds)


def test_stale_hand_reading_stops_gesture_command():
    s = armed_sim()
    s.world.hand, s.world.authorized = "RIGHT", True
    s.run(0.5)
    s.world.hand = None  # the hand leaves; the loop keeps passing the last label
    ds = s.run(1.5)
    assert s.inputs[-1].gesture == "RIGHT"
    moving = [d for d in ds if not d.command.is_zero]
    assert moving and all(d.gesture_age_s <= 0.5 + 1e-9 for d in moving)
    assert ds[-1].mode is Mode.HOVER


def test_higher_mode_waits_for_hold_of_current():
    s = armed_sim()
    s.world.operator_face, s.world.authorized = (0.7, 0.5, 0.075), True
    d = s.step()
    assert d.mode is Mode.FACE_FOLLOW and d.command.yaw > 0
    entered = d.t_s
    s.run(0.3)
    s.world.hand = "LEFT"
    ds = s.run(1.5)
    g = first(ds, lambda d: d.mode is Mode.GESTURE)
    assert g.t_s - entered == pytest.approx(1.2)
    held = [d for d in ds if d.t_s < g.t_s]
    assert held and all(d.mode is Mode.FACE_FOLLOW and d.held and d.candidate is Mode.GESTURE for d in held)
    # A held FACE_FOLLOW keeps following (its own condition still holds) but never rolls.
    assert all(d.command.yaw > 0 and d.command.roll == 0 for d in held)


def test_face_predicate_held_across_gaps_but_never_past_face_hold():
    s = armed_sim()
    s.world.authorized = True
    for _ in range(4):  # a face every 1.5 s: detection gaps shorter than 2.0 s
        s.world.operator_face = OP
        s.step()
        s.world.operator_face = None
        s.run(1.4)
    assert all(d.mode is Mode.FACE_FOLLOW for d in s.decisions[-40:])
    t_last = s.latest["follow_face"].t_s
    ds = s.run(3.0)
    left = first(ds, lambda d: d.mode is not Mode.FACE_FOLLOW)
    assert left.t_s - t_last == pytest.approx(2.1)  # first tick with the box older than 2.0 s
    assert all(d.follow_face_age_s <= 2.0 + 1e-9 for d in ds if d.mode is Mode.FACE_FOLLOW)


def test_face_follow_needs_the_gate_open():
    s = armed_sim()
    s.world.operator_face, s.world.authorized = OP, False
    ds = s.run(2.0)
    assert all(d.mode is Mode.HOVER and d.reason_code == "hover_not_authorized" for d in ds)


def test_battery_failsafe_switches_at_once_and_is_irreversible():
    s = Sim()
    s.world.hand, s.world.authorized = "LEFT", True
    s.run(1.3)
    assert s.decisions[-1].mode is Mode.GESTURE and s.decisions[-1].mode_age_s < 0.2
    s.world.battery_pct = 15.0
    d = s.step()
    assert d.mode is Mode.BATTERY_FAILSAFE and d.land and d.command.is_zero and d.battery_failsafe_active
    assert d.reason_code == "battery_failsafe"
    s.world.battery_pct = 100.0  # a glitch, or a fresh battery reading: still landing
    ds = s.run(60.0)
    assert all(x.mode is Mode.BATTERY_FAILSAFE and x.land and x.command.is_zero for x in ds)


def test_battery_failsafe_outranks_link_loss():
    s = Sim()
    s.world.video_on = False
    s.run(6.0)
    assert s.decisions[-1].mode is Mode.LINK_LOST
    s.world.battery_pct = 10.0
    d = s.step()
    assert d.mode is Mode.BATTERY_FAILSAFE and d.land


def test_no_battery_reading_is_no_failsafe():
    s = Sim()
    s.world.battery_pct = None
    assert all(d.mode is not Mode.BATTERY_FAILSAFE for d in s.run(3.0))


def test_operator_rearm_lowers_threshold_only():
    s = Sim()
    s.world.battery_pct = 14.0
    assert s.step().mode is Mode.BATTERY_FAILSAFE
    with pytest.raises(FailsafeRearmError):
        rearm_failsafe(s.state, new_threshold_pct=15.0, now_s=s.now)
    s.state = rearm_failsafe(s.state, new_threshold_pct=10.0, now_s=s.now)
    assert s.state.battery_failsafe_pct == 10.0 and s.state.arming == 1
    ds = s.run(2.0)
    assert all(d.mode is not Mode.BATTERY_FAILSAFE and d.arming == 1 for d in ds)
    s.world.battery_pct = 10.0
    d = s.step()
    assert d.mode is Mode.BATTERY_FAILSAFE and d.battery_failsafe_pct == 10.0


def test_rearm_never_happens_automatically():
    s = Sim()
    s.world.battery_pct = 12.0
    s.run(0.5)
    s.world.battery_pct = 60.0
    s.run(120.0)
    assert s.state.battery_failsafe_pct == 15.0 and s.state.arming == 0
    assert s.decisions[-1].mode is Mode.BATTERY_FAILSAFE


def test_video_stale_hovers_at_once_then_link_lost_lands_and_latches():
    s = armed_sim()
    s.world.hand, s.world.authorized = "FORWARD", True
    s.run(1.3)
    assert s.decisions[-1].command.pitch == 65
    t_last_frame = s.latest["video_t_s"]
    s.world.video_on = False
    ds = s.run(6.0)
    stale = first(ds, lambda d: d.mode is Mode.VIDEO_STALE)
    assert stale.t_s - t_last_frame == pytest.approx(0.6) and stale.command.is_zero
    assert all(d.command.is_zero for d in ds if d.t_s - t_last_frame > 0.5 + 1e-6)
    lost = first(ds, lambda d: d.mode is Mode.LINK_LOST)
    assert lost.t_s - t_last_frame == pytest.approx(5.1) and lost.land and lost.reason_code == "link_lost_video"
    s.world.video_on = True
    assert all(d.mode is Mode.LINK_LOST for d in s.run(10.0))


def test_short_video_dropout_releases_after_release_time():
    s = armed_sim()
    s.world.video_on = False
    s.run(1.0)
    assert s.decisions[-1].mode is Mode.VIDEO_STALE
    s.world.video_on = True
    back = s.step()
    ds = [back] + s.run(1.0)
    assert back.mode is Mode.VIDEO_STALE and back.reason_code == "release_pending"
    out = first(ds, lambda d: d.mode is not Mode.VIDEO_STALE)
    assert out.t_s - back.t_s == pytest.approx(0.8)


def test_telemetry_loss_lands_even_with_video():
    s = armed_sim()
    s.world.telemetry_on = False
    ds = s.run(6.0)
    lost = first(ds, lambda d: d.mode is Mode.LINK_LOST)
    assert lost is not None and lost.reason_code == "link_lost_telemetry"
    assert all(d.mode is not Mode.VIDEO_STALE for d in ds)


def test_no_drone_means_no_telemetry_expected():
    s = Sim(expect_telemetry=False)
    s.world.battery_pct = None
    s.world.other_face = True
    ds = s.run(20.0)
    assert all(d.mode is Mode.HOVER and d.telemetry_age_s is None for d in ds)


def test_one_sweep_of_28s_at_13_per_absence_episode():
    s = Sim()
    ds = s.run(100.0)
    search = [d for d in ds if d.mode is Mode.SEARCH]
    assert search[0].t_s - s.start_s == pytest.approx(10.0)
    assert all(d.command.yaw == 13 and d.command.roll == d.command.pitch == d.command.throttle == 0
               for d in search)
    yaw_deg = sum(d.command.yaw * 0.1 for d in ds)  # 100 deg/s at |rc| = 100, 0.1 s ticks
    assert yaw_deg == pytest.approx(364.0, abs=1.3)
    assert search[-1].t_s - search[0].t_s == pytest.approx(27.9)
    after = [d for d in ds if d.t_s > search[-1].t_s]
    assert after[0].mode is Mode.HOVER and after[0].reason_code == "hover_search_done"
    assert all(d.mode is Mode.HOVER and d.command.is_zero for d in after)
    entries = [d for d in ds if d.switched and d.mode is Mode.SEARCH]
    assert len(entries) == 1
    # Something seen (any identity) ends the episode; 10 s later comes one new sweep.
    s.world.other_face = True
    s.step()
    s.world.other_face = False
    ds2 = s.run(60.0)
    assert len([d for d in ds2 if d.switched and d.mode is Mode.SEARCH]) == 1
    assert first(ds2, lambda d: d.mode is Mode.SEARCH).absence_s == pytest.approx(10.0)


def test_an_interrupted_sweep_resumes_inside_its_one_28s_window():
    s = Sim()
    s.run(20.0)
    assert s.decisions[-1].mode is Mode.SEARCH and s.decisions[-1].search_elapsed_s == pytest.approx(10.0)
    s.world.video_on = False  # a 1.5 s dropout: VIDEO_STALE at once, nothing seen meanwhile
    s.run(1.5)
    s.world.video_on = True
    ds = s.run(30.0)
    assert first(ds, lambda d: d.switched and d.mode is Mode.SEARCH) is not None  # resumed
    yawing = [d for d in s.decisions if d.command.yaw]
    assert yawing[-1].t_s - s.start_s == pytest.approx(10.0 + 27.9)  # ends on the first start's clock
    # The dropout cost 1.8 s of yaw: stale from 0.6 s after the last frame until 0.8 s
    # (release) after video returned — not made up by a longer sweep.
    assert sum(d.command.yaw * 0.1 for d in s.decisions) == pytest.approx(364.0 - 13 * 1.8)
    assert s.decisions[-1].mode is Mode.HOVER and s.decisions[-1].reason_code == "hover_search_done"


def test_a_sighting_stops_the_sweep_at_once():
    s = Sim()
    s.run(15.0)
    assert s.decisions[-1].mode is Mode.SEARCH
    s.world.hand = "none"  # an unreadable hand of anyone: something is seen
    d = s.step()
    assert d.mode is Mode.SEARCH and d.command.is_zero and d.reason_code == "release_pending"
    s.world.hand = None
    ds = s.run(1.0)
    assert first(ds, lambda d: d.mode is Mode.HOVER).t_s - d.t_s == pytest.approx(0.8)
    assert all(x.command.is_zero for x in ds)


def test_decision_record_is_flat_and_complete():
    s = Sim()
    rec = s.step().to_record()
    for k in ("t_s", "mode", "rc_roll", "rc_pitch", "rc_throttle", "rc_yaw", "land", "reason_code",
              "reason_text", "candidate", "held", "battery_failsafe_active", "search_elapsed_s",
              "video_age_s", "telemetry_age_s", "authorized_now"):
        assert k in rec
    assert rec["mode"] == "HOVER" and rec["rc_yaw"] == 0 and rec["reason_code"] == "hover_waiting"


def test_time_must_not_go_backwards():
    cfg = ControlConfig()
    st = ArbiterState.from_config(10.0, cfg)
    _, st = arbitrate(ArbiterInputs(video_t_s=10.0, telemetry_t_s=10.0), st, 10.5, cfg)
    with pytest.raises(ArbiterTimeError, match="monotonic"):
        arbitrate(ArbiterInputs(), st, 10.4, cfg)
    with pytest.raises(ArbiterTimeError):
        arbitrate(ArbiterInputs(), st, math.nan, cfg)


def test_bad_inputs_name_the_field():
    with pytest.raises(ArbiterInputError, match="battery_pct"):
        ArbiterInputs(battery_pct=120)
    with pytest.raises(ArbiterInputError, match="ArbiterInputs.gesture:"):
        ArbiterInputs(gesture="left", gesture_t_s=1.0)
    with pytest.raises(ArbiterInputError, match="gesture_t_s"):
        ArbiterInputs(gesture="LEFT")
    with pytest.raises(ArbiterInputError, match="video_t_s"):
        ArbiterInputs(video_t_s=float("inf"))
    with pytest.raises(ArbiterInputError, match="authorized_now"):
        ArbiterInputs(authorized_now=1)


def test_pure_same_inputs_same_decision():
    cfg = ControlConfig()
    st = ArbiterState.from_config(0.0, cfg)
    inp = ArbiterInputs(battery_pct=50, video_t_s=0.9, telemetry_t_s=0.9, gesture="UP", gesture_t_s=0.9,
                        authorized_now=True)
    a = arbitrate(inp, st, 1.3, cfg)
    b = arbitrate(inp, st, 1.3, cfg)
    assert a == b and st == ArbiterState.from_config(0.0, cfg)


def test_other_is_no_reading_never_motion_and_logged():
    """Issue 17: a hand that is not a gesture (OTHER) never commands, whatever the gate."""
    s = armed_sim()
    s.world.hand, s.world.authorized = "OTHER", True
    ds = s.run(3.0)
    assert ds and all(d.command.is_zero for d in ds)
    assert all(d.mode is not Mode.GESTURE and d.candidate is not Mode.GESTURE for d in ds)
    assert ds[-1].mode is Mode.HOVER and ds[-1].reason_code == "hover_not_a_gesture"
    assert "hover_not_a_gesture" in REASON_CODES
    # A GESTURE in progress: OTHER ends it like a lost hand (zero at once, release after 0.8 s).
    s.world.hand = "LEFT"
    g = first(s.run(2.0), lambda d: d.mode is Mode.GESTURE)
    assert g is not None and g.command.roll == -65
    s.world.hand = "OTHER"
    d = s.step()
    assert d.command.is_zero and d.candidate is not Mode.GESTURE


def test_other_needs_its_reading_time_and_unknown_labels_fail():
    with pytest.raises(ArbiterInputError, match="needs the time"):
        ArbiterInputs(gesture="OTHER")
    with pytest.raises(ArbiterInputError, match="'OTHER'"):
        ArbiterInputs(gesture="THUMBS_UP", gesture_t_s=0.0)
