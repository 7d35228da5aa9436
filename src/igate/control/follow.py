"""Face following: a proportional law from the face box to an RC setpoint.

Geometry: the camera looks along the aircraft's forward axis and the aircraft faces
the operator; image coordinates are the camera's own, un-mirrored (x right, y down).

* yaw      = +k_yaw · (cx − 0.5)            face RIGHT of centre → yaw right (clockwise, +),
                                             which turns the camera toward it;
* throttle = +k_thr · (0.5 − cy)            face ABOVE centre (cy < 0.5) → climb (+);
* pitch    = +k_pitch · (√ρ* − √ρ) / √ρ*    face too SMALL (too far) → forward (+).

The area term uses √ρ: a face's box side scales as 1/distance, so √ρ error is
~linear in range error and one gain serves near and far (with ρ itself the gain
would quadruple at half the distance).  ρ* = 0.075 of the frame ≈ 0.94 m standoff
(paper).  Centre offsets under the deadband (0.02 of the frame) are zeroed so the
aircraft does not hunt on detector jitter; every axis saturates at ``max_rc`` (30).
The law never rolls: lateral centring is done by yaw, which keeps the operator in
view while translating would not.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from igate.config import ControlConfig
from igate.control.commands import RcCommand
from igate.control.inputs import FaceTarget


@dataclass(frozen=True, slots=True, kw_only=True)
class FollowLaw:
    """Gains and limits of the face-follow law: no defaults here, the paper's values
    are ControlConfig's (``FollowLaw.from_config``)."""

    target_area_frac: float
    yaw_gain: float  # rc per frame width of horizontal offset
    throttle_gain: float  # rc per frame height of vertical offset
    pitch_gain: float  # rc per unit relative sqrt-area error
    max_rc: int
    deadband_frac: float

    def __post_init__(self) -> None:
        if not (0.0 < self.target_area_frac <= 1.0):
            raise ValueError(f"FollowLaw.target_area_frac: expected (0, 1], got {self.target_area_frac!r}")
        for name in ("yaw_gain", "throttle_gain", "pitch_gain", "deadband_frac"):
            if not getattr(self, name) >= 0.0:
                raise ValueError(f"FollowLaw.{name}: expected >= 0, got {getattr(self, name)!r}")
        if not 0 <= self.max_rc <= 100:
            raise ValueError(f"FollowLaw.max_rc: expected an int in 0..100, got {self.max_rc!r}")

    @classmethod
    def from_config(cls, cfg: ControlConfig) -> "FollowLaw":
        return cls(
            target_area_frac=cfg.follow_target_area_frac,
            yaw_gain=cfg.follow_yaw_gain,
            throttle_gain=cfg.follow_throttle_gain,
            pitch_gain=cfg.follow_pitch_gain,
            max_rc=cfg.follow_max_rc,
            deadband_frac=cfg.follow_deadband_frac,
        )

    def errors(self, face: FaceTarget) -> tuple[float, float, float]:
        """(horizontal, vertical, relative sqrt-area) errors, signed like the command axes."""
        ex = face.centre_x_norm - 0.5
        ey = 0.5 - face.centre_y_norm
        root_target = math.sqrt(self.target_area_frac)
        ea = (root_target - math.sqrt(max(0.0, face.area_frac))) / root_target
        return ex, ey, ea

    def command(self, face: FaceTarget) -> RcCommand:
        ex, ey, ea = self.errors(face)
        if abs(ex) < self.deadband_frac:
            ex = 0.0
        if abs(ey) < self.deadband_frac:
            ey = 0.0
        return RcCommand.clamped(
            yaw=self.yaw_gain * ex,
            throttle=self.throttle_gain * ey,
            pitch=self.pitch_gain * ea,
            limit=self.max_rc,
        )


def follow_command(face: FaceTarget, law: FollowLaw | None = None) -> RcCommand:
    """The face-follow setpoint for ``face`` under ``law`` (the config's defaults if omitted)."""
    return (law or FollowLaw.from_config(ControlConfig())).command(face)
