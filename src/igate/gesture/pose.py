"""Hand pose from joint angles, with hysteresis: is this hand pointing, an open palm, or neither?

The rule (``igate.gesture.rule``) reads a direction only from a **pointing** hand — index
extended, middle, ring and little finger flexed (the thumb is free: people point with
it tucked or out) — and reads ``CENTER`` from an **open palm** (index to little finger
all extended: notbowen's "Stop").  Any other hand is ``OTHER`` ("not a gesture", issue
17).  The measures are the joint angles of :func:`igate.gesture.features.digit_joint_angles_deg`
(degrees at the MCP, PIP and DIP joints; a digit's *flexion* is their sum): invariant to
scale and in-plane rotation.

* **index extended (pointing)**: the finger itself straight — PIP + DIP flexion
  <= ``index_distal_max_deg`` — and the finger not folded at the knuckle beyond
  ``index_mcp_max_deg``.  The two are judged apart because a curled finger bends at
  the PIP/DIP joints, while a straight finger pointing down or toward the camera is
  often bent at the knuckle: its MCP angle grows, its PIP/DIP stay near 0;
* **middle/ring/little flexed**: each digit's total flexion >= ``flexed_min_deg``;
* **open palm**: index to little finger each with total flexion <= ``extended_max_deg``.

Hysteresis over consecutive readings (fail-closed in both directions):

* a pose is *entered* only after ``enter_readings`` consecutive readings meet its strict
  thresholds, so a hand passing through a pointing shape for one frame does not command;
* once entered it is *held* while each reading meets the looser hold thresholds
  (``*_hold_*``), so one noisy frame near a threshold does not flicker the command;
* one reading outside the hold thresholds leaves it at once (``OTHER``): stopping is
  never delayed.

Constants (``GestureConfig.pose_*``).  Flexed / palm thresholds: chosen on MediaPipe Hands
(legacy, static mode) landmarks of the bundled ``pointing_up.jpg`` cut-out (24 views: 4
rotations x the demo's 3 hand distances x 2 positions on 960x720) and Google's
``victory`` / ``thumbs_up`` / ``thumbs_down`` samples (4 rotations each), in 3-D:

=================  ===========  =============================================
digit              pointing     others
=================  ===========  =============================================
index MCP angle    16-24°       thumbs up/down 100-116°; victory 6-8°
index PIP + DIP    6-11°        thumbs up/down 102-117°; victory 13-15°
middle/ring/pinky  179-199°     victory middle 34-37°, ring/pinky 152-167°
=================  ===========  =============================================

so "flexed" >= 120° (hold >= 100°) and "extended" (palm) <= 60° (hold <= 75°) leave
>= 28° to the pointing hand's own range and reject the V-sign by its middle finger.  The
index's split (MCP <= 75°, PIP + DIP <= 30°; hold 90° / 45°) was chosen on the **full**
public Kazuhito00 ``keypoint.csv`` (2-D rows, one collector; commit 19311a68, Apache-2.0;
its Pointer rows are pointing hands, its Close rows fists), against the former single
test (index total flexion <= 60°), with the flexed test above:

=============================  ==================  =====================  ===========
index test                     Pointer (1356 rows)  fist rows read pointing  photo views
=============================  ==================  =====================  ===========
total <= 60° (before)          70.4%               7 / 1572 = 0.45%         24 / 24
MCP <= 75° and PIP+DIP <= 30°  75.4%               4 / 1572 = 0.25%         24 / 24
MCP <= 75° and PIP+DIP <= 40°  77.4%               11 / 1572 = 0.70%        24 / 24
=============================  ==================  =====================  ===========

(the chosen test accepts more pointing rows *and* fewer fists; of the 1522 Open rows 2 read
pointing, 0 before; 2-D rows exaggerate
foreshortened angles, which is why the Pointer share is below the photos').  The
evaluation data (HaGRID ``call``/``four``, the mediapipe-samples photos, notbowen's rows)
were not used to choose them (``igate eval gesture`` reports on those); notbowen's Down
rows showed the failure mode (straight fingers bent 50-80° at the knuckle), the constants
were then chosen on Kazuhito00's rows only.

One :class:`PoseHysteresis` per hand track: it holds one hand's history and must never
be fed two hands (issue 16 keeps one per track).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from igate.config import GestureConfig
from igate.errors import UserError
from igate.gesture.features import digit_joint_angles_deg

POINTING = "pointing"
PALM = "palm"
NO_POSE = "other"

_FINGERS = slice(1, 5)  # index, middle, ring, pinky in digit_joint_angles_deg's row order
_INDEX = 1
_CURLED = slice(2, 5)  # middle, ring, pinky
_MCP = 0  # joint columns: MCP, PIP, DIP


class PoseError(UserError, ValueError):
    pass


@dataclass(frozen=True)
class PoseThresholds:
    extended_max_deg: float = 60.0
    extended_hold_max_deg: float = 75.0
    flexed_min_deg: float = 120.0
    flexed_hold_min_deg: float = 100.0
    enter_readings: int = 2
    index_mcp_max_deg: float = 75.0
    index_mcp_hold_max_deg: float = 90.0
    index_distal_max_deg: float = 30.0
    index_distal_hold_max_deg: float = 45.0

    def __post_init__(self) -> None:
        for a, b in (("index_mcp_max_deg", "index_mcp_hold_max_deg"), ("index_distal_max_deg", "index_distal_hold_max_deg")):
            lo, hi = getattr(self, a), getattr(self, b)
            if not 0.0 < lo <= hi:
                raise PoseError(f"pose thresholds: expected 0 < {a} <= {b}, got {lo!r} / {hi!r}")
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
            index_mcp_max_deg=cfg.pose_index_mcp_max_deg,
            index_mcp_hold_max_deg=cfg.pose_index_mcp_hold_max_deg,
            index_distal_max_deg=cfg.pose_index_distal_max_deg,
            index_distal_hold_max_deg=cfg.pose_index_distal_hold_max_deg,
        )


def classify_pose(joint_angles_deg: np.ndarray, th: PoseThresholds, *, hold: bool = False) -> str:
    """The pose of one reading from its joint angles (pure): POINTING, PALM or NO_POSE.

    ``joint_angles_deg`` is (5, 3) as :func:`igate.gesture.features.digit_joint_angles_deg`
    gives it.  ``hold`` applies the looser hold thresholds (for a pose already entered).
    """
    j = np.asarray(joint_angles_deg, dtype=np.float64)
    if j.shape != (5, 3):
        raise PoseError(f"joint angles: expected shape (5, 3) (digit x MCP/PIP/DIP), got {j.shape}")
    f = j.sum(axis=1)
    ext = th.extended_hold_max_deg if hold else th.extended_max_deg
    flx = th.flexed_hold_min_deg if hold else th.flexed_min_deg
    mcp = th.index_mcp_hold_max_deg if hold else th.index_mcp_max_deg
    distal = th.index_distal_hold_max_deg if hold else th.index_distal_max_deg
    index_straight = j[_INDEX, _MCP] <= mcp and j[_INDEX, 1] + j[_INDEX, 2] <= distal
    if index_straight and bool(np.all(f[_CURLED] >= flx)):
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
        return self.update_angles(digit_joint_angles_deg(landmarks_norm, image_wh_px=image_wh_px))

    def update_angles(self, joint_angles_deg: np.ndarray) -> str:
        """Feed one reading's joint angles ((5, 3), see :func:`classify_pose`)."""
        th = self.thresholds
        if self._held != NO_POSE and classify_pose(joint_angles_deg, th, hold=True) == self._held:
            return self._held  # held: the looser thresholds still hold
        if self._held != NO_POSE:  # left at once; re-entering needs enter_readings again
            self._held, self._candidate, self._count = NO_POSE, NO_POSE, 0
        strict = classify_pose(joint_angles_deg, th)
        if strict == NO_POSE:
            self._candidate, self._count = NO_POSE, 0
            return NO_POSE
        self._count = self._count + 1 if strict == self._candidate else 1
        self._candidate = strict
        if self._count >= th.enter_readings:
            self._held = strict
        return self._held
