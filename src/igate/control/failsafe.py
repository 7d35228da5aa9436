"""Failsafe predicates: the battery threshold, link health, and the operator re-arm check.

* Battery: ``battery_pct <= threshold_pct`` (15 % by default) lands the aircraft and
  latches for the arming.  Only an explicit operator re-arm (a key or CLI action
  calling ``igate.control.arbiter.rearm_failsafe``) may LOWER the threshold — the
  paper stepped it down after each activation and got eleven landings in one 580 s
  flight; nothing ever lowers it automatically, and it can never be raised into a
  state that would silence an active landing because a re-arm is a new arming.
* Link: a frame older than ``video_stale_s`` (0.5 s) hovers; telemetry or video older
  than ``lost_s`` (5 s) lands (latched).  Ages are measured from arming when nothing
  has arrived yet.  With ``expect_telemetry=False`` (``--drone none``: a webcam or a
  file, no aircraft) only video counts.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from igate.errors import UserError

_EPS_S = 1e-9


class FailsafeRearmError(UserError, ValueError):
    """A re-arm that would not lower the battery threshold (or is out of range)."""


def battery_low(battery_pct: float | None, *, threshold_pct: float) -> bool:
    """True when a battery reading exists and is at or below the threshold."""
    return battery_pct is not None and battery_pct <= threshold_pct


def check_rearm_threshold(*, current_pct: float, new_pct: float) -> float:
    """Validate an operator re-arm: the new threshold must be in [0, current)."""
    if isinstance(new_pct, bool) or not isinstance(new_pct, (int, float)) or not math.isfinite(new_pct):
        raise FailsafeRearmError(f"failsafe re-arm: new threshold must be a number, got {new_pct!r}")
    if not 0.0 <= new_pct < current_pct:
        raise FailsafeRearmError(
            f"failsafe re-arm: new battery threshold {new_pct!r}% must be >= 0 and below the "
            f"current {current_pct:g}% (a re-arm may only lower it)"
        )
    return float(new_pct)


@dataclass(frozen=True, slots=True)
class LinkHealth:
    video_age_s: float
    telemetry_age_s: float | None  # None when telemetry is not expected
    video_stale: bool
    lost_cause: str | None  # "telemetry" | "video" | None


def link_health(
    *,
    now_s: float,
    armed_s: float,
    video_t_s: float | None,
    telemetry_t_s: float | None,
    expect_telemetry: bool,
    video_stale_s: float,
    lost_s: float,
) -> LinkHealth:
    """Ages (clamped at 0: a packet stamped just after ``now`` is fresh) and verdicts."""
    video_age = max(0.0, now_s - (armed_s if video_t_s is None else video_t_s))
    tel_age = max(0.0, now_s - (armed_s if telemetry_t_s is None else telemetry_t_s)) if expect_telemetry else None
    cause = None
    # Telemetry first: without it the battery failsafe is blind, the worse of the two.
    if tel_age is not None and tel_age > lost_s + _EPS_S:
        cause = "telemetry"
    elif video_age > lost_s + _EPS_S:
        cause = "video"
    return LinkHealth(
        video_age_s=video_age,
        telemetry_age_s=tel_age,
        video_stale=video_age > video_stale_s + _EPS_S,
        lost_cause=cause,
    )
