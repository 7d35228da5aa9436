"""Arbiter properties over generated worlds (Hypothesis, ManualClock).

Each example is a sequence of segments (what is in view, which links deliver, the
battery) played at 10 Hz-ish ticks.  An independent oracle recomputes every mode's
condition from the raw inputs, and the properties are checked on the whole run:
the failsafe always wins and is irreversible; no non-zero GESTURE command unless
a_t = 1 and a fresh reading on that tick; every switch respects hold and release
(and none is late); a face older than 2.0 s never keeps FACE_FOLLOW; one sweep of
28 s at yaw 13 per absence episode.
"""

from __future__ import annotations

from hypothesis import HealthCheck, example, given, settings, strategies as st

from igate.control.arbiter import REASON_CODES
from igate.control.modes import PRIORITY, Mode

from arbiter_sim import Sim

EPS = 1e-6
LABELS = ["CENTER", "LEFT", "RIGHT", "UP", "DOWN", "FORWARD", "BACK", "OTHER", "none"]

segment = st.fixed_dictionaries(
    {
        "duration_s": st.one_of(st.floats(0.05, 3.0), st.floats(3.0, 45.0)),
        "dt_s": st.sampled_from([0.05, 0.1, 0.1, 0.1, 0.25]),
        "hand": st.one_of(st.none(), st.sampled_from(LABELS)),
        "authorized": st.booleans(),
        "operator_face": st.one_of(
            st.none(), st.tuples(st.floats(0.0, 1.0), st.floats(0.0, 1.0), st.floats(0.0, 0.5))
        ),
        "other_face": st.booleans(),
        "video_on": st.sampled_from([True, True, True, True, False]),
        "telemetry_on": st.sampled_from([True, True, True, True, True, True, False]),
        "battery_pct": st.sampled_from([None, 100.0, 90.0, 60.0, 40.0, 20.0, 16.0] * 4 + [15.0, 9.0]),
        "empty": st.booleans(),  # nothing at all in view, to reach the search
    }
)


def play(segments) -> Sim:
    s = Sim()
    for seg in segments:
        w = s.world
        w.authorized, w.video_on, w.telemetry_on = seg["authorized"], seg["video_on"], seg["telemetry_on"]
        w.battery_pct = seg["battery_pct"]
        if seg["empty"]:
            w.hand, w.operator_face, w.other_face = None, None, False
        else:
            w.hand, w.operator_face, w.other_face = seg["hand"], seg["operator_face"], seg["other_face"]
        s.run(seg["duration_s"], seg["dt_s"]) if seg["duration_s"] >= seg["dt_s"] else s.step(seg["dt_s"])
    return s


def oracle_run(s: Sim):
    """Per tick: the oracle's condition for every mode (independent of the arbiter's code)."""
    cfg, armed = s.cfg, s.start_s
    battery_ever_low = link_ever_lost = False
    last_seen, sweep_start, episode = armed, None, 0
    prev_mode = None
    out = []
    for inp, d in zip(s.inputs, s.decisions):
        t = d.t_s
        if inp.battery_pct is not None and inp.battery_pct <= cfg.battery_failsafe_pct:
            battery_ever_low = True
        v_age = t - (armed if inp.video_t_s is None else inp.video_t_s)
        tel_age = t - (armed if inp.telemetry_t_s is None else inp.telemetry_t_s)
        if v_age > cfg.link_lost_land_s + EPS or tel_age > cfg.link_lost_land_s + EPS:
            link_ever_lost = True
        sightings = [x for x in (inp.hand_seen_t_s, inp.face_seen_t_s, inp.gesture_t_s) if x is not None]
        if sightings and max(sightings) > last_seen:
            last_seen, sweep_start, episode = max(sightings), None, episode + 1
        face_age = None if inp.follow_face is None else t - inp.follow_face.t_s
        # OTHER (a hand that is not a gesture) counts as no reading (issue 17).
        g_age = None if inp.gesture in ("none", "OTHER") else t - inp.gesture_t_s
        absent = t - last_seen >= cfg.search_after_s - EPS
        finished = sweep_start is not None and t - sweep_start >= cfg.search_duration_s - EPS
        conds = {
            Mode.BATTERY_FAILSAFE: battery_ever_low,
            Mode.LINK_LOST: link_ever_lost,
            Mode.VIDEO_STALE: v_age > cfg.video_stale_hover_s + EPS,
            Mode.GESTURE: g_age is not None and g_age <= cfg.gesture_max_age_s + EPS and inp.authorized_now,
            Mode.FACE_FOLLOW: face_age is not None and face_age <= cfg.face_hold_s + EPS and inp.authorized_now,
            Mode.SEARCH: absent and not finished,
            Mode.HOVER: True,
        }
        if d.mode is Mode.SEARCH and prev_mode is not Mode.SEARCH and sweep_start is None:
            # The sweep clock starts when SEARCH is *entered*.  A SEARCH that only lingers
            # through the 0.8 s release after a sighting ended its episode is the old
            # episode's tail, not the new episode's sweep (Hypothesis found this: the
            # oracle used to start the new episode's clock on such a tail, 10 s early).
            sweep_start = t
        prev_mode = d.mode
        out.append(dict(conds=conds, g_age=g_age, face_age=face_age, episode=episode, v_age=v_age,
                        sweep_start=sweep_start, finished=finished))
    return out


def check(s: Sim) -> None:
    cfg = s.cfg
    orc = oracle_run(s)
    ds = s.decisions
    entered_at = s.start_s
    false_since: float | None = None
    for i, (inp, d, o) in enumerate(zip(s.inputs, ds, orc)):
        conds = o["conds"]
        # The candidate M* is the oracle's highest true mode.
        cand = next(m for m in PRIORITY if conds[m])
        assert d.candidate is cand, (i, d.t_s, d.candidate, cand)
        assert d.reason_code in REASON_CODES and d.reason_text
        assert d.held == (d.mode is not cand)

        # Failsafe always wins, at once, irreversibly.
        if conds[Mode.BATTERY_FAILSAFE]:
            assert d.mode is Mode.BATTERY_FAILSAFE and d.land and d.command.is_zero
        else:
            assert d.mode is not Mode.BATTERY_FAILSAFE
        if conds[Mode.LINK_LOST]:
            assert d.land and d.command.is_zero

        # No non-zero GESTURE command unless a_t = 1 and a fresh reading NOW; in general no
        # motion except the three laws under their own conditions.
        if not d.command.is_zero:
            assert d.mode in (Mode.GESTURE, Mode.FACE_FOLLOW, Mode.SEARCH)
            assert conds[d.mode]
            assert o["v_age"] <= cfg.video_stale_hover_s + EPS
            if d.mode is Mode.GESTURE:
                assert inp.authorized_now and o["g_age"] <= cfg.gesture_max_age_s + EPS
            if d.command.roll != 0:
                assert d.mode is Mode.GESTURE and inp.authorized_now
            if d.mode is Mode.SEARCH:
                assert d.command.as_sdk() == (0, 0, 0, cfg.search_yaw_rc())
        if d.mode is Mode.GESTURE and not inp.authorized_now:
            assert d.command.is_zero

        # A face older than face_hold_s never keeps FACE_FOLLOW.
        if d.mode is Mode.FACE_FOLLOW:
            assert o["face_age"] is not None and o["face_age"] <= cfg.face_hold_s + EPS and inp.authorized_now

        # Hold and release, measured on the sequence.
        prev = ds[i - 1].mode if i else Mode.HOVER
        assert d.previous_mode is prev
        prev_false_since = false_since if not conds[prev] else None
        if not conds[prev] and prev_false_since is None:
            prev_false_since = d.t_s
        if prev is Mode.FACE_FOLLOW or (prev is Mode.SEARCH and o["finished"]):
            release_s = 0.0
        else:
            release_s = cfg.mode_release_s
        age = d.t_s - entered_at
        if d.mode is not prev:
            assert d.switched and d.mode is cand
            if cand.is_safety:
                pass  # at once
            elif cand.outranks(prev):
                assert age >= cfg.mode_hold_s - EPS, (i, prev, cand, age)
            else:
                assert prev_false_since is not None
                assert d.t_s - prev_false_since >= release_s - EPS, (i, prev, cand)
            entered_at, false_since = d.t_s, None
        else:
            assert not d.switched
            if cand is not prev:  # held: it must not be late
                if cand.outranks(prev):
                    assert not cand.is_safety and age < cfg.mode_hold_s - EPS, (i, prev, cand, age)
                else:
                    assert d.t_s - prev_false_since < release_s - EPS
            false_since = prev_false_since

    # One sweep per absence episode, at most search_duration_s long.
    by_episode: dict[int, list] = {}
    for d, o in zip(ds, orc):
        by_episode.setdefault(o["episode"], []).append((d, o))
    for ep, rows in by_episode.items():
        entries = [(d, o) for d, o in rows if d.switched and d.mode is Mode.SEARCH]
        yawing = [d for d, _ in rows if d.mode is Mode.SEARCH and not d.command.is_zero]
        if entries:
            # The sweep clock starts at the first entry; a safety mode may interrupt it and
            # SEARCH may resume, but only inside that one 28 s window.
            start = entries[0][0].t_s
            assert all(d.t_s - start < cfg.search_duration_s - EPS for d, _ in entries), ep
            assert all(start <= d.t_s < start + cfg.search_duration_s - EPS for d in yawing), ep
        else:
            assert not yawing
        # A quiet episode (video and telemetry fine, long enough) sweeps exactly once, on time.
        t0, t1 = rows[0][0].t_s, rows[-1][0].t_s
        quiet = all(o["v_age"] <= cfg.video_stale_hover_s + EPS and not d.land for d, o in rows)
        if ep > 0 and quiet and t1 - t0 >= cfg.search_after_s + cfg.search_duration_s + 1.0:
            assert len(entries) == 1, ep
            assert entries[0][0].absence_s <= cfg.search_after_s + 0.25 + EPS
            assert yawing[-1].t_s - entries[0][0].t_s >= cfg.search_duration_s - 0.25 - EPS


def _seg(**over):
    d = dict(duration_s=1.0, dt_s=0.1, hand=None, authorized=False, operator_face=None, other_face=False,
             video_on=True, telemetry_on=True, battery_pct=80.0, empty=True)
    d.update(over)
    return d


# A sweep interrupted by a video dropout and resumed (the resume must stay in the 28 s window).
_INTERRUPTED_SWEEP = [_seg(duration_s=20.0), _seg(duration_s=1.5, video_on=False), _seg(duration_s=40.0)]
# The operator hands over from face following to a gesture while FACE_FOLLOW is young.
_FACE_THEN_GESTURE = [_seg(duration_s=2.0, empty=False, other_face=True),
                      _seg(duration_s=0.4, empty=False, authorized=True, operator_face=(0.7, 0.4, 0.03)),
                      _seg(duration_s=3.0, empty=False, authorized=True, operator_face=(0.7, 0.4, 0.03), hand="LEFT"),
                      _seg(duration_s=3.0, empty=False, authorized=False, hand="LEFT")]

# Found by Hypothesis: a bystander seen 10.25-11.0 s ends the absence episode while SEARCH
# lingers through the 0.8 s release; the next episode's sweep starts when SEARCH is next
# entered (t = 21 s), not on that tail.
_LINGERING_SEARCH_TAIL = [_seg(duration_s=10.0, dt_s=0.05, empty=False, battery_pct=None),
                          _seg(duration_s=1.0, dt_s=0.25, empty=False, battery_pct=None, other_face=True),
                          _seg(duration_s=28.0, dt_s=0.05, empty=False, battery_pct=None)]


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(segment, min_size=1, max_size=12))
@example(_INTERRUPTED_SWEEP)
@example(_FACE_THEN_GESTURE)
@example(_LINGERING_SEARCH_TAIL)
def test_arbiter_properties_hold_on_generated_worlds(segments):
    check(play(segments))


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(segment.filter(lambda g: g["battery_pct"] not in (15.0, 9.0) and g["video_on"]
                               and g["telemetry_on"]), min_size=2, max_size=8))
def test_properties_without_failsafes(segments):
    """The same checks where the operating modes (not the failsafes) dominate."""
    s = play(segments)
    check(s)
    assert all(not d.land for d in s.decisions)
