"""Hand pose from joint angles, with hysteresis: is this hand pointing, an open palm, or neither?

The rule (``igate.gesture.rule``) reads a direction only from a **pointing** hand — index
extended, middle, ring and little finger flexed (the thumb is free: people point with
it tucked or out) — and reads ``CENTER`` from an **open palm** (index to little finger
all extended: notbowen's "Stop").  Any other hand is ``OTHER`` ("not a gesture", issue
17).  The measure is :func:`igate.gesture.features.digit_flexion_deg` (total flexion per
digit, degrees: invariant to scale and in-plane rotation).

Hysteresis over consecutive readings (fail-closed in both directions):

* a pose is *entered* only after ``enter_readings`` consecutive readings meet its strict
  thresholds (``*_deg``), so a hand passing through a pointing shape for one frame does
  not command;
* once entered it is *held* while each reading meets the looser hold thresholds
  (``*_hold_deg``), so one noisy frame near a threshold does not flicker the command;
* one reading outside the hold thresholds leaves it at once (``OTHER``): stopping is
  never delayed.

Constants (``GestureConfig.pose_*``), chosen on MediaPipe Hands (legacy, static mode)
landmarks of the bundled ``pointing_up.jpg`` cut-out (24 views: 4 rotations x the demo's
3 hand distances x 2 positions on 960x720) and Google's ``victory`` / ``thumbs_up`` /
``thumbs_down`` samples (4 rotations each), measured in 3-D:

=================  ===========  =============================================
digit              pointing     others
=================  ===========  =============================================
index flexion      23-32°       thumbs up/down 210-224°; victory 19-21°
middle/ring/pinky  179-199°     victory middle 34-37°, ring/pinky 152-167°
=================  ===========  =============================================

so "extended" ≤ 60° (hold ≤ 75°) and "flexed" ≥ 120° (hold ≥ 100°) leave ≥ 28° to the
pointing hand's own range on each side and reject the V-sign by its middle finger.  The
evaluation data (HaGRID ``call``/``four``, the mediapipe-samples photos, notbowen's
rows) were not used to choose them (``igate eval gesture`` reports on those).

One :class:`PoseHysteresis` per hand track: it holds one hand's history and must never
be fed two hands (issue 16 keeps one per track).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from igate.config import GestureConfig
from igate.errors import UserError
from igate.gesture.features import digit_flexion_deg

POINTING = "pointing"
PALM = "palm"
NO_POSE = "other"

_FINGERS = slice(1, 5)  # index, middle, ring, pinky in digit_flexion_deg's order
_INDEX = 1
_CURLED = slice(2, 5)  # middle, ring, pinky


class PoseError(UserError, ValueError):
    pass


@dataclass(frozen=True)
class PoseThresholds:
    extended_max_deg: float = 60.0
    extended_hold_max_deg: float = 75.0
    flexed_min_deg: float = 120.0
    flexed_hold_min_deg: float = 100.0
    enter_readings: int = 2

    def __post_init__(self) -> None:
        if not 0.0 < self.extended_max_deg <= self.extended_hold_max_deg:
            raise PoseError(f"pose thresholds: expected 0 < extended_max_deg <= extended_hold_max_deg, got "
                            f"{self.extended_max_deg!r} / {self.extended_hold_max_deg!r}")
        if not self.flexed_hold_min_deg <= self.flexed_min_deg:
            raise PoseError(f"pose thresholds: expected flexed_hold_min_deg <= flexed_min_deg, got "
                            f"{self.flexed_hold_min_deg!r} / {self.flexed_min_deg!r}")
        if not self.extended_hold_max_deg < self.flexed_hold_min_deg:
            raise PoseError("pose thresholds: an extended digit must be straighter than a flexed one "
                            f"(extended_hold_max_deg {self.extended_hold_max_deg!r} >= flexed_hold_min_deg "
                            f"{self.flexed_hold_min_deg!r})")
        if isinstance(self.enter_readings, bool) or not isinstance(self.enter_readings, int) or self.enter_readings < 1:
            raise PoseError(f"pose enter_readings: expected an int >= 1, got {self.enter_readings!r}")

    @classmethod
    def from_config(cls, cfg: GestureConfig) -> "PoseThresholds":
        """From a :class:`igate.config.GestureConfig`."""
        return cls(
            extended_max_deg=cfg.pose_extended_max_deg,
            extended_hold_max_deg=cfg.pose_extended_hold_max_deg,
            flexed_min_deg=cfg.pose_flexed_min_deg,
            flexed_hold_min_deg=cfg.pose_flexed_hold_min_deg,
            enter_readings=cfg.pose_enter_readings,
        )


def classify_pose(flexion_deg: np.ndarray, th: PoseThresholds, *, hold: bool = False) -> str:
    """The pose of one reading from its digit flexions (pure): POINTING, PALM or NO_POSE.

    ``hold`` applies the looser hold thresholds (for a pose already entered).
    """
    f = np.asarray(flexion_deg, dtype=np.float64)
    ext = th.extended_hold_max_deg if hold else th.extended_max_deg
    flx = th.flexed_hold_min_deg if hold else th.flexed_min_deg
    if f[_INDEX] <= ext and bool(np.all(f[_CURLED] >= flx)):
        return POINTING
    if bool(np.all(f[_FINGERS] <= ext)):
        return PALM
    return NO_POSE


class PoseHysteresis:
    """One hand track's pose over consecutive readings (see the module docstring)."""

    def __init__(self, thresholds: PoseThresholds | None = None) -> None:
        self.thresholds = thresholds or PoseThresholds()
        self._held: str = NO_POSE
        self._candidate: str = NO_POSE
        self._count = 0

    @classmethod
    def from_config(cls, cfg: GestureConfig) -> "PoseHysteresis":
        return cls(PoseThresholds.from_config(cfg))

    @property
    def pose(self) -> str:
        return self._held

    @property
    def candidate(self) -> str:
        """The pose being entered (NO_POSE when none): ``pose`` once it has enough readings."""
        return self._candidate

    def reset(self) -> None:
        """The hand was lost: forget its history (the next pose must be entered again)."""
        self._held, self._candidate, self._count = NO_POSE, NO_POSE, 0

    def update(self, landmarks_norm: np.ndarray, *, image_wh_px: tuple[int, int] | None) -> str:
        """Feed one reading of this track; returns the held pose after it."""
        return self.update_flexion(digit_flexion_deg(landmarks_norm, image_wh_px=image_wh_px))

    def update_flexion(self, flexion_deg: np.ndarray) -> str:
        th = self.thresholds
        if self._held != NO_POSE and classify_pose(flexion_deg, th, hold=True) == self._held:
            return self._held  # held: the looser thresholds still hold
        if self._held != NO_POSE:  # left at once; re-entering needs enter_readings again
            self._held, self._candidate, self._count = NO_POSE, NO_POSE, 0
        strict = classify_pose(flexion_deg, th)
        if strict == NO_POSE:
            self._candidate, self._count = NO_POSE, 0
            return NO_POSE
        self._count = self._count + 1 if strict == self._candidate else 1
        self._candidate = strict
        if self._count >= th.enter_readings:
            self._held = strict
        return self._held
