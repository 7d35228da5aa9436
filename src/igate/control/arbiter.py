"""The arbiter: a pure function ``(inputs, state, now) -> (Decision, new state)``.

No I/O, no clock reads, no globals: the fly loop calls :func:`arbitrate` once per
consumed frame and on every 10 Hz tick without a frame, and transmits
``decision.command`` (or lands when ``decision.land``).  Replaying the same inputs
at the same times reproduces every decision.

Each tick (paper §III-C, issue 6):

1. Conditions.  BATTERY_FAILSAFE: battery ≤ threshold (latched).  LINK_LOST:
   telemetry or video older than 5 s (latched).  VIDEO_STALE: newest frame older
   than 0.5 s.  GESTURE: a hand reading younger than ``gesture_max_age_s`` with a
   label, AND a_t = 1 on this tick, AND (issue 16) the reading's hand is bound to
   the operator's face track (``hand_bound``; otherwise reason ``hand_not_bound``
   when nothing else acts).  FACE_FOLLOW: an authorized face box younger
   than ``face_hold_s`` (2.0 s — the predicate is held across detection gaps) AND
   a_t = 1 now.  SEARCH: nothing seen for 10 s and this absence episode's 28 s
   sweep not finished (``search.py``).  HOVER: always.
2. M* = the highest-priority mode (``modes.PRIORITY``) whose condition holds.
3. Switching.  M* outranks the current mode → switch once the current mode is
   ≥ ``mode_hold_s`` (1.2 s) old; a safety mode switches at once.  M* ranks lower
   → switch once the current mode's condition has been false ≥ ``mode_release_s``
   (0.8 s).  Two modes carry their own release instead: FACE_FOLLOW leaves as soon
   as its predicate fails (its 2.0 s face hold already is the release; adding
   0.8 s would keep a 2.8 s-old box in command — the stale-box defect), and SEARCH
   leaves as soon as its sweep completes (the sweep is 28 s, not 28.8 s).
4. Command.  A mode recomputes its command from THIS tick's inputs, and a mode
   whose condition is false on this tick (held, or releasing) outputs zero.  So a
   GESTURE command is non-zero only if a fresh reading from the operator's own hand
   and a_t = 1 hold NOW — the
   safety invariant — and FACE_FOLLOW is zero once its face is older than 2.0 s.
   Landing modes output zero and set ``land``.

Hover lock is not an input: it is applied at the transmit boundary.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any

from igate.config import ControlConfig
from igate.control.commands import NO_GESTURE, NOT_A_GESTURE, ZERO, RcCommand, gesture_command
from igate.control.failsafe import battery_low, check_rearm_threshold, link_health
from igate.control.follow import FollowLaw
from igate.control.inputs import ArbiterInputs
from igate.control.modes import PRIORITY, Mode
from igate.control.search import SearchSweep

_EPS_S = 1e-9  # float slack: ManualClock time is a sum of 0.1 s steps


class ArbiterTimeError(ValueError):
    """``now`` went backwards or is not finite (the clock must be monotonic)."""


@dataclass(frozen=True, slots=True)
class ArbiterState:
    """Everything the arbiter remembers between ticks (one arming)."""

    mode: Mode
    mode_since_s: float  # when ``mode`` was entered
    cond_false_since_s: float | None  # first tick the current mode's condition was false (None: true)
    armed_s: float  # start of this arming: ages of never-received inputs count from here
    arming: int  # 0 for the first arming, +1 per operator re-arm
    battery_failsafe_pct: float
    battery_latched: bool
    link_lost_cause: str | None  # latched "telemetry" | "video"
    last_seen_s: float  # last sighting of any face or hand (or arming)
    search_started_s: float | None  # this absence episode's sweep start
    expect_telemetry: bool
    last_tick_s: float | None

    @classmethod
    def initial(
        cls, now_s: float, *, battery_failsafe_pct: float = 15.0, expect_telemetry: bool = True, arming: int = 0
    ) -> "ArbiterState":
        """A fresh arming in HOVER at ``now_s``.  ``expect_telemetry=False`` for ``--drone none``."""
        if not math.isfinite(now_s):
            raise ArbiterTimeError(f"ArbiterState.initial: now_s must be finite, got {now_s!r}")
        if not 0.0 <= battery_failsafe_pct <= 100.0:
            raise ValueError(f"ArbiterState.initial: battery_failsafe_pct must be in [0, 100], got {battery_failsafe_pct!r}")
        return cls(
            mode=Mode.HOVER,
            mode_since_s=now_s,
            cond_false_since_s=None,
            armed_s=now_s,
            arming=arming,
            battery_failsafe_pct=float(battery_failsafe_pct),
            battery_latched=False,
            link_lost_cause=None,
            last_seen_s=now_s,
            search_started_s=None,
            expect_telemetry=expect_telemetry,
            last_tick_s=None,
        )

    @classmethod
    def from_config(cls, now_s: float, cfg: ControlConfig, *, expect_telemetry: bool = True) -> "ArbiterState":
        return cls.initial(now_s, battery_failsafe_pct=cfg.battery_failsafe_pct, expect_telemetry=expect_telemetry)


@dataclass(frozen=True, slots=True)
class Decision:
    """One tick's outcome plus everything its per-frame log row needs."""

    t_s: float
    mode: Mode
    command: RcCommand
    land: bool  # the mode's action is a landing (command is then zero)
    reason_code: str  # short machine-readable code (see REASON_CODES)
    reason_text: str  # one human sentence
    candidate: Mode  # M*: the highest-priority mode whose condition holds now
    previous_mode: Mode
    switched: bool
    held: bool  # mode != candidate: the hold (1.2 s) or the release (0.8 s) is pending
    mode_condition: bool  # the current mode's own condition holds on this tick
    mode_age_s: float
    battery_pct: float | None
    battery_failsafe_pct: float
    battery_failsafe_active: bool
    link_lost: bool
    video_age_s: float
    telemetry_age_s: float | None
    gesture: str
    gesture_age_s: float | None
    authorized_now: bool
    face_count: int
    follow_face_age_s: float | None
    absence_s: float  # time since anything was seen
    search_elapsed_s: float | None  # this episode's sweep time (None: not started)
    airborne: bool
    arming: int

    def to_record(self) -> dict[str, Any]:
        """A flat dict for the run log (enums as strings, command as rc_* columns)."""
        out: dict[str, Any] = {}
        for f in self.__dataclass_fields__:  # type: ignore[attr-defined]
            v = getattr(self, f)
            if f == "command":
                for k, x in v.to_dict().items():
                    out[f"rc_{k}"] = x
            elif isinstance(v, Mode):
                out[f] = str(v)
            else:
                out[f] = v
        return out


REASON_CODES: frozenset[str] = frozenset(
    {
        "battery_failsafe",
        "link_lost_telemetry",
        "link_lost_video",
        "video_stale",
        "gesture",
        "face_follow",
        "search_sweep",
        "hover_search_done",
        "hover_not_authorized",
        "hover_waiting",
        "hover_not_a_gesture",
        "hand_not_bound",
        "hold",
        "release_pending",
    }
)


def _age(now_s: float, t_s: float | None) -> float | None:
    return None if t_s is None else max(0.0, now_s - t_s)


def arbitrate(
    inputs: ArbiterInputs, state: ArbiterState, now: float, cfg: ControlConfig
) -> tuple[Decision, ArbiterState]:
    """One arbiter tick.  Pure: the same arguments always give the same result."""
    if not isinstance(now, (int, float)) or not math.isfinite(now):
        raise ArbiterTimeError(f"arbitrate: now must be a finite time in seconds, got {now!r}")
    if state.last_tick_s is not None and now < state.last_tick_s:
        raise ArbiterTimeError(
            f"arbitrate: now {now!r} is before the previous tick {state.last_tick_s!r}; the clock must be monotonic"
        )
    sweep = SearchSweep.from_config(cfg)

    # --- sightings: any hand or any face ends the absence episode (and its sweep).
    seen = [t for t in (inputs.hand_seen_t_s, inputs.face_seen_t_s, inputs.gesture_t_s) if t is not None]
    if inputs.follow_face is not None:
        seen.append(inputs.follow_face.t_s)
    last_seen_s, search_started_s = state.last_seen_s, state.search_started_s
    if seen and max(seen) > last_seen_s:
        last_seen_s, search_started_s = max(seen), None

    # --- link health and the latches.
    link = link_health(
        now_s=now,
        armed_s=state.armed_s,
        video_t_s=inputs.video_t_s,
        telemetry_t_s=inputs.telemetry_t_s,
        expect_telemetry=state.expect_telemetry,
        video_stale_s=cfg.video_stale_hover_s,
        lost_s=cfg.link_lost_land_s,
    )
    battery_latched = state.battery_latched or battery_low(inputs.battery_pct, threshold_pct=state.battery_failsafe_pct)
    link_lost_cause = state.link_lost_cause or link.lost_cause

    # OTHER (a hand that is not a gesture, issue 17) is treated exactly like no reading:
    # it can never make GESTURE a candidate, so it can never command motion.
    is_reading = inputs.gesture not in (NO_GESTURE, NOT_A_GESTURE)
    gesture_age = _age(now, inputs.gesture_t_s) if is_reading else None
    gesture_fresh = gesture_age is not None and gesture_age <= cfg.gesture_max_age_s + _EPS_S
    face = inputs.follow_face
    face_age = _age(now, face.t_s) if face is not None else None
    face_fresh = face_age is not None and face_age <= cfg.face_hold_s + _EPS_S

    conds: dict[Mode, bool] = {
        Mode.BATTERY_FAILSAFE: battery_latched,
        Mode.LINK_LOST: link_lost_cause is not None,
        Mode.VIDEO_STALE: link.video_stale,
        # Issue 16: and the reading's hand is bound to the operator's track (hand_bound is
        # None only in a replay of a run recorded before binding existed).
        Mode.GESTURE: gesture_fresh and inputs.authorized_now and inputs.hand_bound is not False,
        Mode.FACE_FOLLOW: face_fresh and inputs.authorized_now,
        Mode.SEARCH: sweep.due(now_s=now, last_seen_s=last_seen_s, started_s=search_started_s),
        Mode.HOVER: True,
    }
    candidate = next(m for m in PRIORITY if conds[m])

    # --- hold and release.
    cur = state.mode
    cur_false_since = None if conds[cur] else (state.cond_false_since_s if state.cond_false_since_s is not None else now)
    mode_age = now - state.mode_since_s
    new_mode, pending = cur, ""
    if candidate != cur:
        if candidate.outranks(cur):
            if candidate.is_safety or mode_age >= cfg.mode_hold_s - _EPS_S:
                new_mode = candidate
            else:
                pending = "hold"
        else:
            assert cur_false_since is not None  # M* is the highest true mode, so cur's is false
            if cur is Mode.FACE_FOLLOW or (
                cur is Mode.SEARCH and sweep.finished(now_s=now, started_s=search_started_s)
            ):
                release_s = 0.0
            else:
                release_s = cfg.mode_release_s
            if now - cur_false_since >= release_s - _EPS_S:
                new_mode = candidate
            else:
                pending = "release_pending"

    switched = new_mode != cur
    if switched:
        mode_since, false_since = now, None
        if new_mode is Mode.SEARCH and search_started_s is None:
            search_started_s = now
    else:
        mode_since, false_since = state.mode_since_s, cur_false_since

    # --- the command, from this tick's inputs only.
    command = ZERO
    if not new_mode.lands and conds[new_mode]:
        if new_mode is Mode.GESTURE:
            # conds[GESTURE] is (fresh reading, authorized_now, hand bound): the safety invariant.
            command = gesture_command(inputs.gesture, speed_rc=cfg.gesture_rc())
        elif new_mode is Mode.FACE_FOLLOW:
            assert face is not None
            command = FollowLaw.from_config(cfg).command(face)
        elif new_mode is Mode.SEARCH:
            command = sweep.command()

    absence_s = max(0.0, now - last_seen_s)
    search_elapsed = None if search_started_s is None else now - search_started_s
    code, text = _reason(
        new_mode=new_mode, candidate=candidate, pending=pending, cur=cur, mode_age=mode_age,
        cur_false_since=cur_false_since, now=now, cfg=cfg, inputs=inputs, link=link,
        link_lost_cause=link_lost_cause, state=state, gesture_age=gesture_age, face_age=face_age,
        absence_s=absence_s, search_elapsed=search_elapsed, sweep=sweep,
    )

    new_state = replace(
        state,
        mode=new_mode,
        mode_since_s=mode_since,
        cond_false_since_s=false_since,
        battery_latched=battery_latched,
        link_lost_cause=link_lost_cause,
        last_seen_s=last_seen_s,
        search_started_s=search_started_s,
        last_tick_s=now,
    )
    decision = Decision(
        t_s=now,
        mode=new_mode,
        command=command,
        land=new_mode.lands,
        reason_code=code,
        reason_text=text,
        candidate=candidate,
        previous_mode=cur,
        switched=switched,
        held=new_mode != candidate,
        mode_condition=conds[new_mode],
        mode_age_s=now - mode_since,
        battery_pct=inputs.battery_pct,
        battery_failsafe_pct=state.battery_failsafe_pct,
        battery_failsafe_active=battery_latched,
        link_lost=link_lost_cause is not None,
        video_age_s=link.video_age_s,
        telemetry_age_s=link.telemetry_age_s,
        gesture=inputs.gesture,
        gesture_age_s=gesture_age,
        authorized_now=inputs.authorized_now,
        face_count=inputs.face_count,
        follow_face_age_s=face_age,
        absence_s=absence_s,
        search_elapsed_s=search_elapsed,
        airborne=inputs.airborne,
        arming=state.arming,
    )
    return decision, new_state


def _reason(
    *, new_mode: Mode, candidate: Mode, pending: str, cur: Mode, mode_age: float, cur_false_since: float | None,
    now: float, cfg: ControlConfig, inputs: ArbiterInputs, link: Any, link_lost_cause: str | None,
    state: ArbiterState, gesture_age: float | None, face_age: float | None, absence_s: float,
    search_elapsed: float | None, sweep: SearchSweep,
) -> tuple[str, str]:
    if pending == "hold":
        return "hold", f"{candidate} wanted; {cur} is held until {cfg.mode_hold_s:g} s old (now {mode_age:.2f} s)"
    if pending == "release_pending":
        assert cur_false_since is not None
        return "release_pending", (
            f"{cur} condition false for {now - cur_false_since:.2f} s of {cfg.mode_release_s:g} s before "
            f"{candidate}; command zero"
        )
    m = new_mode
    if m is Mode.BATTERY_FAILSAFE:
        b = "?" if inputs.battery_pct is None else f"{inputs.battery_pct:g}%"
        return "battery_failsafe", f"battery {b} reached the {state.battery_failsafe_pct:g}% failsafe: landing (latched for this arming)"
    if m is Mode.LINK_LOST:
        what = link_lost_cause or "link"
        return f"link_lost_{what}", f"{what} lost for more than {cfg.link_lost_land_s:g} s: landing (latched for this arming)"
    if m is Mode.VIDEO_STALE:
        return "video_stale", f"no new video frame for {link.video_age_s:.2f} s (> {cfg.video_stale_hover_s:g} s): hover"
    if m is Mode.GESTURE:
        return "gesture", f"gesture {inputs.gesture} from an authorized operator (reading {gesture_age or 0.0:.2f} s old)"
    if m is Mode.FACE_FOLLOW:
        return "face_follow", f"following the authorized face (box {face_age or 0.0:.2f} s old)"
    if m is Mode.SEARCH:
        return "search_sweep", (
            f"nothing seen for {absence_s:.1f} s: yaw sweep {search_elapsed or 0.0:.1f} of {sweep.duration_s:g} s"
        )
    if search_elapsed is not None and search_elapsed >= sweep.duration_s - _EPS_S:
        return "hover_search_done", "this absence episode's sweep is done: hover until something is seen"
    if not inputs.authorized_now and (gesture_age is not None or face_age is not None or inputs.face_count > 0):
        return "hover_not_authorized", "a hand or face is seen but the identity gate is closed: hover"
    if inputs.hand_bound is False and gesture_age is not None and gesture_age <= cfg.gesture_max_age_s + _EPS_S:
        return "hand_not_bound", (
            f"gesture {inputs.gesture} from a hand not bound to the operator's face track: no command"
        )
    if inputs.gesture == NOT_A_GESTURE:
        return "hover_not_a_gesture", "a hand is seen but it is not a gesture of the vocabulary: hover"
    return "hover_waiting", f"nothing to act on (absence {absence_s:.1f} s of {sweep.after_s:g} s before search): hover"


def rearm_failsafe(state: ArbiterState, *, new_threshold_pct: float, now_s: float) -> ArbiterState:
    """Operator re-arm: a NEW arming with a strictly LOWER battery threshold.

    Only an explicit operator action (a key or CLI command) calls this; the arbiter
    never lowers its threshold by itself.  Both latches (battery, link lost) clear,
    the mode returns to HOVER and the absence episode restarts at ``now_s``; if the
    battery (or the link) is still past its limit the next tick latches again at once.
    Raises ``FailsafeRearmError`` (a user error) unless ``0 <= new < current``.
    """
    new = check_rearm_threshold(current_pct=state.battery_failsafe_pct, new_pct=new_threshold_pct)
    if state.last_tick_s is not None and now_s < state.last_tick_s:
        raise ArbiterTimeError(f"rearm_failsafe: now_s {now_s!r} is before the last tick {state.last_tick_s!r}")
    fresh = ArbiterState.initial(
        now_s, battery_failsafe_pct=new, expect_telemetry=state.expect_telemetry, arming=state.arming + 1
    )
    return replace(fresh, last_tick_s=state.last_tick_s)
