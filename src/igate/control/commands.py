"""The RC setpoint the arbiter emits, and what each gesture means as one.

Axes and signs follow the Tello SDK's ``rc a b c d`` (all ints in -100..100):

===========  =====  ==========================================================
field        SDK    positive means
===========  =====  ==========================================================
``roll``     a      move to the aircraft's own RIGHT (negative = its left)
``pitch``    b      move FORWARD, i.e. the way the camera looks
``throttle`` c      climb
``yaw``      d      rotate clockwise seen from above (the camera turns right)
===========  =====  ==========================================================

``RcCommand(...)`` validates (an out-of-range or non-integer axis is a bug and
raises :class:`RcCommandError`); :meth:`RcCommand.clamped` is the explicit
"round and saturate" entry point the control laws use.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Final

from igate.gesture.labels import GESTURES, NONE, OTHER

from igate.vocab import RC_LIMIT, RcRangeError, check_rc_axis  # noqa: E402  (one RC range check)

#: The one error type of an RC axis (igate.vocab): out of range, not an int, not finite.
RcCommandError = RcRangeError


@dataclass(frozen=True, slots=True)
class RcCommand:
    """One RC setpoint; see the module docstring for axes and signs."""

    roll: int = 0
    pitch: int = 0
    throttle: int = 0
    yaw: int = 0

    def __post_init__(self) -> None:
        for name in ("roll", "pitch", "throttle", "yaw"):
            check_rc_axis(name, getattr(self, name), where="RcCommand.")

    @classmethod
    def clamped(
        cls,
        *,
        roll: float = 0.0,
        pitch: float = 0.0,
        throttle: float = 0.0,
        yaw: float = 0.0,
        limit: int = RC_LIMIT,
    ) -> "RcCommand":
        """Round each axis to the nearest int and saturate it at ``±limit`` (≤ 100)."""
        if isinstance(limit, bool) or not isinstance(limit, int) or not 0 <= limit <= RC_LIMIT:
            raise RcCommandError(f"RcCommand.clamped: limit must be an int in 0..{RC_LIMIT}, got {limit!r}")
        out: dict[str, int] = {}
        for name, v in (("roll", roll), ("pitch", pitch), ("throttle", throttle), ("yaw", yaw)):
            fv = float(v)
            if not math.isfinite(fv):
                raise RcCommandError(f"RcCommand.clamped: {name} must be finite, got {v!r}")
            out[name] = int(max(-limit, min(limit, round(fv))))
        return cls(**out)

    @property
    def is_zero(self) -> bool:
        """True when every axis is 0: the aircraft holds position (hover)."""
        return self.roll == 0 and self.pitch == 0 and self.throttle == 0 and self.yaw == 0

    def as_sdk(self) -> tuple[int, int, int, int]:
        """``(a, b, c, d)`` in the order of the SDK's ``rc a b c d``."""
        return (self.roll, self.pitch, self.throttle, self.yaw)

    def to_dict(self) -> dict[str, int]:
        return {"roll": self.roll, "pitch": self.pitch, "throttle": self.throttle, "yaw": self.yaw}


ZERO: Final[RcCommand] = RcCommand()

# --------------------------------------------------------------------------- gestures

# The seven labels the classifiers emit, plus "none" = no reading (one vocabulary, owned
# by igate.gesture.labels).
GESTURE_LABELS: Final[tuple[str, ...]] = GESTURES
NO_GESTURE: Final[str] = NONE
# "A hand, but not a gesture" (issue 17): never motion; the arbiter treats it as no reading.
NOT_A_GESTURE: Final[str] = OTHER

# Gesture -> unit direction (roll, pitch, throttle, yaw), scaled by ControlConfig.gesture_rc()
# (65 = 0.65 m/s with the defaults).  Geometry: the camera is NOT mirrored and the aircraft
# faces the operator, so image-left is the aircraft's own left.  A finger pointing to the
# image's LEFT reads LEFT, and the aircraft moves where the finger points: toward image-left
# = its own left = roll NEGATIVE.  FORWARD is the camera direction, i.e. toward the
# operator; BACK moves away.  CENTER is an explicit hover.  No gesture ever yaws.
GESTURE_DIRECTIONS: Final[dict[str, tuple[int, int, int, int]]] = {  # one row per GESTURES label
    #            roll pitch throttle yaw
    "CENTER":  (0,    0,    0,      0),
    "LEFT":    (-1,   0,    0,      0),
    "RIGHT":   (+1,   0,    0,      0),
    "UP":      (0,    0,    +1,     0),
    "DOWN":    (0,    0,    -1,     0),
    "FORWARD": (0,    +1,   0,      0),
    "BACK":    (0,    -1,   0,      0),
}


def gesture_command(label: str, *, speed_rc: int) -> RcCommand:
    """The RC setpoint for a gesture label at ``speed_rc`` (|rc| of the moving axis).

    ``"none"`` (no reading) and ``OTHER`` (not a gesture) map to zero.  An unknown label
    raises :class:`RcCommandError`.
    """
    if label == NO_GESTURE or label == NOT_A_GESTURE:
        return ZERO
    try:
        r, p, t, y = GESTURE_DIRECTIONS[label]
    except KeyError:
        raise RcCommandError(
            f"gesture label {label!r} is not one of {', '.join(GESTURE_LABELS)}, {NOT_A_GESTURE!r} or {NO_GESTURE!r}"
        ) from None
    return RcCommand.clamped(roll=r * speed_rc, pitch=p * speed_rc, throttle=t * speed_rc, yaw=y * speed_rc)
