"""Operator keys of ``igate fly``: one pure mapping and one function the loop calls.

The overlay window (:mod:`igate.runtime.overlay_window`) reads a key code with
``cv2.waitKey``; the loop hands it to :func:`apply_key`, which needs no window, so
every key is testable headless with a fake session.

=========  ===========================================================
key        action
=========  ===========================================================
``l``      land (on a thread; the loop keeps running and logging)
``space``  emergency stop: motors off at once (``TelloLink.emergency``, never blocks)
``e``      emergency stop (same)
``q``/Esc  quit: end the loop; shutdown lands the aircraft
``r``      failsafe re-arm: a new arming with the battery threshold LOWERED by
           ``rearm_step_pct`` (the paper stepped it down after each activation to get
           eleven landings in one flight).  Only this explicit key ever lowers it.
``t``      take off again (refused while a failsafe is latched: re-arm first)
=========  ===========================================================

Safety: none of these can make the aircraft move on its own — land, emergency and
quit reduce motion; re-arm only lowers a threshold and returns the arbiter to HOVER;
take off is an explicit operator request the link verifies from telemetry.
"""

from __future__ import annotations

import enum
from typing import Any

from igate.control.failsafe import FailsafeRearmError

#: Default re-arm step: 1 percentage point below the threshold in force.  The paper's
#: eleven landings in a 580 s flight stepped a 15 % threshold down one activation at a time.
DEFAULT_REARM_STEP_PCT = 1.0


class KeyAction(str, enum.Enum):
    LAND = "land"
    EMERGENCY = "emergency"
    QUIT = "quit"
    REARM = "rearm"
    TAKEOFF = "takeoff"


KEYMAP: dict[int, KeyAction] = {
    ord("l"): KeyAction.LAND, ord("L"): KeyAction.LAND,
    ord(" "): KeyAction.EMERGENCY, ord("e"): KeyAction.EMERGENCY, ord("E"): KeyAction.EMERGENCY,
    ord("q"): KeyAction.QUIT, ord("Q"): KeyAction.QUIT, 27: KeyAction.QUIT,
    ord("r"): KeyAction.REARM, ord("R"): KeyAction.REARM,
    ord("t"): KeyAction.TAKEOFF, ord("T"): KeyAction.TAKEOFF,
}

HELP_TEXT = "keys: l land | space/e EMERGENCY | q quit (lands) | r re-arm failsafe lower | t take off"


def key_action(key: int | None) -> KeyAction | None:
    """The action of a ``cv2.waitKey`` code (-1 / None: no key; unknown keys: None)."""
    if key is None or key < 0:
        return None
    return KEYMAP.get(key & 0xFF)


def apply_key(session: Any, key: int | None, *, rearm_step_pct: float = DEFAULT_REARM_STEP_PCT) -> KeyAction | None:
    """Carry out the action bound to ``key`` on a :class:`FlightSession`; returns it.

    Never blocks: land and take off run on the session's action thread, emergency is
    two datagrams.  A re-arm below 0 % is refused (logged as an event), not raised.
    """
    action = key_action(key)
    if action is None:
        return None
    if action is KeyAction.EMERGENCY:
        session.emergency()
    elif action is KeyAction.LAND:
        session.request_land(why="operator key")
    elif action is KeyAction.QUIT:
        session.request_quit()
    elif action is KeyAction.REARM:
        current = float(session.arbiter_state.battery_failsafe_pct)
        try:
            session.rearm_failsafe(new_threshold_pct=max(0.0, current - float(rearm_step_pct))
                                   if current > 0 else -1.0)
        except FailsafeRearmError as e:
            session.run.write("events", {"t": session.clock.now(), "kind": "key_ignored", "detail": str(e)})
    elif action is KeyAction.TAKEOFF:
        session.request_takeoff()
    return action
