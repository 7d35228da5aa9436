"""Land until the aircraft is down: the answer to an interrupt in every phase (issue 18.1).

``igate fly`` calls :func:`land_until_down` on its way out whenever the aircraft may
be off the ground (a takeoff was sent, telemetry shows height, or the session was
interrupted).  The one rule: **retry ``land`` until it is acknowledged or telemetry
shows the ground, for at most ``link.land_retry_bound_s``.**

Why retries: a Tello (and the emulator) refuses ``land`` with ``error`` while a
takeoff is still in progress (the emulator logs ``busy: takeoff in progress``); a
Ctrl-C 0.2 s into the ~2.7 s takeoff used to skip the landing (height still
≤ 10 cm) and 1.5 s into it sent one refused ``land`` and gave up, so the aircraft
climbed to 0.8 m and hovered until the Tello's own 15 s auto-land.

"The ground" (:class:`GroundWatch`) is telemetry, not a height threshold alone: h ≤ 0,
tof at ground level, no vertical speed, **and the motor-on time unchanged** for
``link.land_ground_settle_s`` (> 1 s, because the Tello counts motor time in whole
seconds).  A takeoff spinning up shows h = 0 with the motors running, so it never
passes for "landed".

``emergency`` (motors off) is not a landing: only when the bound has run out and the
aircraft is at or below ``link.emergency_land_max_height_cm`` does this cut the
motors (a drop of at most that height); above it the outcome is ``unconfirmed`` and
the caller reports it (exit status 3 of ``igate fly``).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from typing import Any, Callable

from igate.clock import Clock
from igate.config import LinkConfig
from igate.drone.protocol import TelloState

log = logging.getLogger(__name__)

GROUND_TOF_CM = 30  # a landed Tello reports tof 10 cm; 30 leaves room for a soft floor (as link.py)

# outcomes
ACKNOWLEDGED = "acknowledged"  # a land was answered ok (or completed per telemetry)
GROUND = "ground"  # telemetry shows the ground with the motors off
EMERGENCY_LOW = "emergency_low"  # the bound ran out at or below the emergency height: motors cut
UNCONFIRMED = "unconfirmed"  # the bound ran out above it (or the link is gone): NOT landed
NO_LINK = "no_link"

LANDED_OUTCOMES = (ACKNOWLEDGED, GROUND, EMERGENCY_LOW)


@dataclass(frozen=True)
class LandingPolicy:
    """The constants of :func:`land_until_down` (``link.*`` in the config)."""

    bound_s: float
    retry_interval_s: float
    ground_settle_s: float
    emergency_max_height_cm: float

    @classmethod
    def from_config(cls, link_cfg: LinkConfig) -> "LandingPolicy":
        return cls(bound_s=link_cfg.land_retry_bound_s, retry_interval_s=link_cfg.land_retry_interval_s,
                   ground_settle_s=link_cfg.land_ground_settle_s,
                   emergency_max_height_cm=link_cfg.emergency_land_max_height_cm)


@dataclass(frozen=True)
class LandingOutcome:
    outcome: str
    attempts: int
    refusals: int
    elapsed_s: float
    height_cm: int | None  # the last telemetry height seen
    detail: str = ""

    @property
    def landed(self) -> bool:
        return self.outcome in LANDED_OUTCOMES


def on_ground_now(st: TelloState) -> bool:
    return st.h <= 0 and st.tof <= GROUND_TOF_CM and st.vgz == 0


class GroundWatch:
    """Pure: fed telemetry samples (t, state), says when the ground is proven.

    Proven when every sample for ``settle_s`` is on the ground and the motor time did
    not change over that window.
    """

    def __init__(self, settle_s: float) -> None:
        self.settle_s = settle_s
        self._t0: float | None = None
        self._motor_time: int | None = None
        self._last_t: float | None = None

    def update(self, t: float, st: TelloState) -> bool:
        if self._last_t is not None and t <= self._last_t:  # the same sample again
            return self._t0 is not None and self._last_t - self._t0 >= self.settle_s
        self._last_t = t
        if not on_ground_now(st):
            self._t0 = self._motor_time = None
            return False
        if self._t0 is None or st.time != self._motor_time:  # (re)start: the motors ran
            self._t0, self._motor_time = t, st.time
            return False
        return t - self._t0 >= self.settle_s


def land_until_down(link: Any, *, policy: LandingPolicy, clock: Clock, watch_first: bool,
                    event: Callable[[str, str], None] = lambda kind, detail: None) -> LandingOutcome:
    """Land ``link``'s aircraft; never raises for a link error (it is logged as an event).

    ``watch_first``: look for the ground before the first ``land`` (when no takeoff is in
    progress — nothing took off, or the last motion was a landing), so a grounded
    aircraft gets no needless ``land``.  ``event(kind, detail)`` writes run events.
    """
    from igate.drone.link import CommandRefused, LinkError, NotConnected

    t0 = clock.now()
    end = t0 + policy.bound_s
    attempts = refusals = 0
    watch = GroundWatch(policy.ground_settle_s)
    last_h: int | None = None

    def observe_until(t_stop: float) -> bool:
        """Watch telemetry until ``t_stop``; True once the ground is proven."""
        nonlocal last_h
        while True:
            sample = link.state.latest() if link.state is not None else None
            if sample is not None:
                last_h = sample.state.h
                if watch.update(sample.t_rx, sample.state):
                    return True
            if clock.now() >= t_stop:
                return False
            clock.sleep(0.05)  # half a state period at 10 Hz

    def done(outcome: str, detail: str = "") -> LandingOutcome:
        res = LandingOutcome(outcome=outcome, attempts=attempts, refusals=refusals,
                             elapsed_s=clock.now() - t0, height_cm=last_h, detail=detail)
        log.info("landing: %s after %d attempt(s), %d refused, %.1f s", outcome, attempts, refusals, res.elapsed_s)
        return res

    if not link.connected:
        return done(NO_LINK, "the link is not connected")
    # + 1 s: a landing or an emergency drop that is still finishing (a 0.8 m fall takes 0.4 s).
    if watch_first and observe_until(min(end, clock.now() + policy.ground_settle_s + 1.0)):
        return done(GROUND, "telemetry: on the ground, motors off")
    while clock.now() < end:
        attempts += 1
        remaining = end - clock.now()
        try:
            link.send_command("land", timeout_s=max(0.5, min(link.takeoff_timeout_s, remaining)))
            event("landed", f"land acknowledged (attempt {attempts})")
            return done(ACKNOWLEDGED)
        except CommandRefused as e:
            # 'error' while a takeoff is in progress (emulator: "busy: takeoff in progress"),
            # or because the aircraft is not flying: the telemetry decides which.
            refusals += 1
            event("land_refused", f"attempt {attempts}: {e}")
        except NotConnected as e:
            event("error", f"land: {e}")
            return done(NO_LINK, str(e))
        except LinkError as e:  # timeout / unverified: look at the telemetry, then retry
            event("land_retry", f"attempt {attempts}: {e}")
        if observe_until(min(end, clock.now() + policy.retry_interval_s)):
            return done(GROUND, "telemetry: on the ground, motors off")
    sample = link.state.latest() if link.state is not None else None
    if sample is not None:
        last_h = sample.state.h
    if sample is not None and sample.state.h <= policy.emergency_max_height_cm:
        try:
            link.emergency()
        except LinkError as e:
            event("error", f"emergency at {sample.state.h} cm: {e}")
            return done(UNCONFIRMED, str(e))
        event("emergency", f"landing bound {policy.bound_s:g} s over at h={sample.state.h} cm "
                           f"(<= {policy.emergency_max_height_cm:g} cm): motors off")
        return done(EMERGENCY_LOW)
    detail = (f"no landing confirmed within {policy.bound_s:g} s "
              f"(last height {'unknown' if last_h is None else f'{last_h} cm'})")
    event("error", detail)
    return done(UNCONFIRMED, detail)
