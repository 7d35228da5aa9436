"""What the arbiter sees on one tick: :class:`ArbiterInputs` (filled by the fly loop).

Times, not ages.  Every ``*_t_s`` field is a time on the injected monotonic clock
(``igate.clock``; for frames, the ``t_rx`` of the frame the value came from) and
``None`` means "never since arming".  The arbiter derives every age from the
``now`` it is given, so one tick is a pure function of (inputs, state, now) and a
replay reproduces it exactly.  A time slightly after ``now`` (a frame stamped by
the receive thread after the loop read the clock) counts as age 0, not an error.

Validation raises :class:`ArbiterInputError` naming the field and what was expected.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from igate.control.commands import GESTURE_LABELS, NO_GESTURE, NOT_A_GESTURE


class ArbiterInputError(ValueError):
    """An ArbiterInputs / FaceTarget field outside its contract (names the field)."""


def _check_time(owner: str, name: str, v: float | None) -> None:
    if v is None:
        return
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise ArbiterInputError(f"{owner}.{name}: expected a finite time in seconds or None, got {v!r}")


@dataclass(frozen=True, slots=True)
class FaceTarget:
    """The face box face following steers on (normalised image units, un-mirrored).

    The fly loop supplies the LARGEST face the identity gate vouched for (the gate was
    open for it); the embedding decides whether to follow, this box where to fly.
    ``centre_x_norm``/``centre_y_norm`` are the box centre (x right, y down, 0..1 of
    the frame; slightly outside is allowed for boxes clipped by the frame edge),
    ``area_frac`` is rho_t = box area / frame area, ``t_s`` the detection's ``t_rx``.
    """

    centre_x_norm: float
    centre_y_norm: float
    area_frac: float
    t_s: float

    def __post_init__(self) -> None:
        for name in ("centre_x_norm", "centre_y_norm"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not -0.5 <= v <= 1.5:
                raise ArbiterInputError(
                    f"FaceTarget.{name}: expected a normalised coordinate in [-0.5, 1.5], got {v!r}"
                )
        a = self.area_frac
        if isinstance(a, bool) or not isinstance(a, (int, float)) or not 0.0 <= a <= 1.0:
            raise ArbiterInputError(f"FaceTarget.area_frac: expected a fraction of the frame in [0, 1], got {a!r}")
        _check_time("FaceTarget", "t_s", self.t_s)
        if self.t_s is None:
            raise ArbiterInputError("FaceTarget.t_s: expected the detection time in seconds, got None")

    @classmethod
    def from_detection(cls, det: object) -> "FaceTarget":
        """From an ``igate.perception.types.FaceDetection`` (duck-typed: centre_norm, area_frac, t_rx).

        A detector box is taken as it comes, only saturated into the field ranges: a
        box hanging far off the frame edge must steer hard, not stop the flight loop.
        """
        cx, cy = det.centre_norm  # type: ignore[attr-defined]
        return cls(
            centre_x_norm=min(1.5, max(-0.5, float(cx))),
            centre_y_norm=min(1.5, max(-0.5, float(cy))),
            area_frac=min(1.0, float(det.area_frac)),  # type: ignore[attr-defined]
            t_s=float(det.t_rx),  # type: ignore[attr-defined]
        )


@dataclass(frozen=True, slots=True)
class ArbiterInputs:
    """Everything one arbiter tick depends on besides its state and ``now``.

    Link health:
      ``telemetry_t_s``  arrival of the latest telemetry packet (battery comes with it)
      ``video_t_s``      ``t_rx`` of the latest decoded video frame
      ``battery_pct``    latest battery reading, 0..100, ``None`` before the first one
      ``airborne``       the link's flying flag (logged; the arbiter's choice does not
                         depend on it, so a wrong flag cannot suppress a landing)
    Perception and identity (the latest values, each with the time of its frame):
      ``gesture``        classifier label of the latest hand reading, ``"OTHER"`` (a hand
                         that is not a gesture: treated as no reading), or ``"none"``
      ``gesture_t_s``    ``t_rx`` of that hand reading
      ``authorized_now`` a_t of the identity gate on THIS tick
      ``hand_seen_t_s``  latest time any hand was seen (any label, any identity)
      ``face_seen_t_s``  latest time any face of ANY identity was detected
      ``face_count``     faces in the latest face detection (logged)
      ``follow_face``    the largest authorized face box, or ``None``
      ``hand_bound``     command provenance (issue 16): ``True`` when the reading in
                         ``gesture`` comes from a hand bound to the operator's face track
                         (with margin), ``False`` when it does not (no binding, an
                         ambiguous one, or someone else's hand: no command, reason
                         ``hand_not_bound``).  ``None``: no binding stage (a replay of a
                         run recorded before binding existed, schema < 3: presence only)
    """

    battery_pct: float | None = None
    telemetry_t_s: float | None = None
    video_t_s: float | None = None
    airborne: bool = False
    gesture: str = NO_GESTURE
    gesture_t_s: float | None = None
    authorized_now: bool = False
    hand_seen_t_s: float | None = None
    face_seen_t_s: float | None = None
    face_count: int = 0
    follow_face: FaceTarget | None = None
    hand_bound: bool | None = None

    def __post_init__(self) -> None:
        b = self.battery_pct
        if b is not None and (
            isinstance(b, bool) or not isinstance(b, (int, float)) or not (0.0 <= b <= 100.0)
        ):
            raise ArbiterInputError(f"ArbiterInputs.battery_pct: expected a percentage in [0, 100] or None, got {b!r}")
        for name in ("telemetry_t_s", "video_t_s", "gesture_t_s", "hand_seen_t_s", "face_seen_t_s"):
            _check_time("ArbiterInputs", name, getattr(self, name))
        if self.gesture not in (NO_GESTURE, NOT_A_GESTURE) and self.gesture not in GESTURE_LABELS:
            raise ArbiterInputError(
                f"ArbiterInputs.gesture: expected one of {', '.join(GESTURE_LABELS)}, {NOT_A_GESTURE!r} or {NO_GESTURE!r}, "
                f"got {self.gesture!r}"
            )
        if self.gesture != NO_GESTURE and self.gesture_t_s is None:
            raise ArbiterInputError(
                f"ArbiterInputs.gesture_t_s: a gesture label ({self.gesture!r}) needs the time of its hand reading"
            )
        for name in ("airborne", "authorized_now"):
            if not isinstance(getattr(self, name), bool):
                raise ArbiterInputError(f"ArbiterInputs.{name}: expected a bool, got {getattr(self, name)!r}")
        if self.hand_bound is not None and not isinstance(self.hand_bound, bool):
            raise ArbiterInputError(f"ArbiterInputs.hand_bound: expected a bool or None, got {self.hand_bound!r}")
        c = self.face_count
        if isinstance(c, bool) or not isinstance(c, int) or c < 0:
            raise ArbiterInputError(f"ArbiterInputs.face_count: expected an int >= 0, got {c!r}")
        if self.follow_face is not None and not isinstance(self.follow_face, FaceTarget):
            raise ArbiterInputError(
                f"ArbiterInputs.follow_face: expected a FaceTarget or None, got {type(self.follow_face).__name__}"
            )
