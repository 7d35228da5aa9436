"""Kinematic flight model of a Tello, stepped on an injected clock.

Frames: world ENU (x east, y north, z up, m); yaw is a compass heading in
degrees clockwise from north, wrapped to (-180, 180] (the Tello's `cw`
increases it, its state reports it signed).  Body axes: forward, right, up.

rc mapping (matches ``ControlConfig.rc_full_scale_m_s = 1.0`` and
``rc_full_scale_yaw_deg_s = 100``):
  * ``rc a b c d``: a = roll -> right speed, b = pitch -> forward speed,
    c = throttle -> climb speed, each ``value/100 * RC_FULL_SCALE_M_S`` (so
    |rc| = 100 -> 1.0 m/s); d = yaw -> ``d/100 * RC_FULL_SCALE_YAW_DEG_S``
    deg/s, i.e. **rc yaw r gives r deg/s: rc 13 is the paper's ~13 deg/s
    search sweep** (28 s per turn).
  * First-order response towards the commanded velocity, time constant
    ``VELOCITY_TAU_S`` = 0.25 s for translation (a Tello reaches a commanded
    speed in well under a second) and ``YAW_TAU_S`` = 0.10 s for yaw; the
    update is the exact discretisation ``v += (v_cmd - v) * (1 - exp(-dt/tau))``.
  * rc setpoints are held until the next rc, ``stop``, a manoeuvre or landing
    (the drone has no rc timeout of its own; the host's TTL must send zeros).

Manoeuvres (motion commands) are scripted trajectories of linear segments:
takeoff = 1.0 s motor spin-up, climb to 0.80 m at 0.5 m/s, 0.5 s settle
(~3.1 s total: "climbs to ~80 cm in a few seconds"); land = descent at
0.5 m/s, 0.5 s spin-down; moves at the ``speed`` setting (default 100
cm/s) + 0.5 s settle; rotations at 90 deg/s + 0.5 s settle; flips 1.5 s.

Battery: drains ``BATTERY_DRAIN_PCT_PER_MOTOR_S`` = 100 % / 600 s of motor
time (a ~10 min flight, the Tello's rated 13 min less reserve); settable.
Temperatures rise from 40/43 C towards 85/88 C with a 300 s motor-time
constant.  Attitude follows speed: 10 deg of tilt per m/s (nose down going
forward, right roll going right).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import Enum

__all__ = [
    "RC_FULL_SCALE_M_S",
    "RC_FULL_SCALE_YAW_DEG_S",
    "VELOCITY_TAU_S",
    "YAW_TAU_S",
    "TAKEOFF_HEIGHT_M",
    "Phase",
    "Pose",
    "FlightModel",
]

RC_FULL_SCALE_M_S = 1.0
RC_FULL_SCALE_YAW_DEG_S = 100.0
VELOCITY_TAU_S = 0.25
YAW_TAU_S = 0.10
TAKEOFF_SPINUP_S = 1.0
TAKEOFF_HEIGHT_M = 0.80
VERTICAL_SPEED_M_S = 0.5  # takeoff climb and landing descent
SETTLE_S = 0.5
LAND_SPINDOWN_S = 0.5
ROTATE_DEG_S = 90.0
FLIP_S = 1.5
MIN_FLYING_HEIGHT_M = 0.2  # rc throttle-down stops here; landing needs `land`
MAX_HEIGHT_M = 30.0
BATTERY_DRAIN_PCT_PER_MOTOR_S = 100.0 / 600.0
TILT_DEG_PER_M_S = 10.0
TEMP_START_C = 40.0
TEMP_PLATEAU_C = 85.0
TEMP_TAU_S = 300.0
MAX_STEP_S = 0.02  # integrate in sub-steps of at most 20 ms


class Phase(str, Enum):
    GROUND = "ground"
    TAKING_OFF = "taking_off"
    HOVER = "hover"  # flying, free for rc
    MANOEUVRE = "manoeuvre"  # a move / rotation / flip in progress
    LANDING = "landing"


@dataclass(frozen=True)
class Pose:
    """True pose at time ``t_s``: world ENU metres, compass yaw degrees."""

    t_s: float
    x_m: float
    y_m: float
    z_m: float
    yaw_deg: float


@dataclass
class _Segment:
    duration_s: float
    d_world_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    d_yaw_deg: float = 0.0


@dataclass
class _Manoeuvre:
    kind: str
    segments: list[_Segment]
    elapsed_s: float = 0.0
    tag: object = None  # opaque: the drone keeps the pending reply here

    @property
    def duration_s(self) -> float:
        return sum(s.duration_s for s in self.segments)


def wrap_deg(angle: float) -> float:
    """Wrap to (-180, 180]."""
    a = math.fmod(angle, 360.0)
    if a <= -180.0:
        a += 360.0
    elif a > 180.0:
        a -= 360.0
    return a


@dataclass
class FlightModel:
    """The aircraft's true state; call :meth:`step` with the clock's time."""

    t_s: float = 0.0
    x_m: float = 0.0
    y_m: float = 0.0
    z_m: float = 0.0
    yaw_deg: float = 0.0
    battery_pct: float = 100.0
    motor_time_s: float = 0.0
    speed_cm_s: float = 100.0  # the `speed` setting used by moves
    phase: Phase = Phase.GROUND
    # body velocities (forward, right, up) m/s and yaw rate deg/s
    v_fwd: float = 0.0
    v_right: float = 0.0
    v_up: float = 0.0
    yaw_rate: float = 0.0
    rc: tuple[int, int, int, int] = (0, 0, 0, 0)
    manoeuvre: _Manoeuvre | None = None
    _accel_up: float = 0.0
    _completed: list[_Manoeuvre] = field(default_factory=list)

    # ------------------------------------------------------------------ queries

    @property
    def flying(self) -> bool:
        return self.phase in (Phase.TAKING_OFF, Phase.HOVER, Phase.MANOEUVRE, Phase.LANDING)

    @property
    def motors_on(self) -> bool:
        return self.flying

    @property
    def busy(self) -> bool:
        return self.manoeuvre is not None

    def pose(self) -> Pose:
        return Pose(self.t_s, self.x_m, self.y_m, self.z_m, self.yaw_deg)

    def world_velocity(self) -> tuple[float, float, float]:
        s, c = math.sin(math.radians(self.yaw_deg)), math.cos(math.radians(self.yaw_deg))
        return (self.v_fwd * s + self.v_right * c, self.v_fwd * c - self.v_right * s, self.v_up)

    def pitch_deg(self) -> float:
        return -TILT_DEG_PER_M_S * self.v_fwd

    def roll_deg(self) -> float:
        return TILT_DEG_PER_M_S * self.v_right

    def temperatures_c(self) -> tuple[float, float]:
        low = TEMP_PLATEAU_C - (TEMP_PLATEAU_C - TEMP_START_C) * math.exp(-self.motor_time_s / TEMP_TAU_S)
        return low, low + 3.0

    def accel_mg(self) -> tuple[float, float, float]:
        """Specific force in 0.001 g, body axes as the Tello reports them (agz ~ -1000 at rest)."""
        p, r = math.radians(self.pitch_deg()), math.radians(self.roll_deg())
        g_up = 1.0 + self._accel_up / 9.81
        return (-1000.0 * math.sin(p) * g_up, 1000.0 * math.sin(r) * math.cos(p) * g_up,
                -1000.0 * math.cos(p) * math.cos(r) * g_up)

    # ------------------------------------------------------------------ commands

    def set_rc(self, a: int, b: int, c: int, d: int) -> bool:
        """Accept an rc setpoint (values clamped to +-100); only in HOVER. Returns accepted."""
        if self.phase is not Phase.HOVER:
            return False
        clamp = lambda v: max(-100, min(100, int(v)))  # noqa: E731
        self.rc = (clamp(a), clamp(b), clamp(c), clamp(d))
        return True

    def start_takeoff(self, tag: object = None) -> None:
        climb = max(0.0, TAKEOFF_HEIGHT_M - self.z_m)
        self._begin("takeoff", [
            _Segment(TAKEOFF_SPINUP_S),
            _Segment(climb / VERTICAL_SPEED_M_S, (0.0, 0.0, climb)),
            _Segment(SETTLE_S),
        ], tag, Phase.TAKING_OFF)

    def start_land(self, tag: object = None) -> None:
        self._begin("land", [
            _Segment(self.z_m / VERTICAL_SPEED_M_S, (0.0, 0.0, -self.z_m)),
            _Segment(LAND_SPINDOWN_S),
        ], tag, Phase.LANDING)

    def start_move(self, kind: str, forward_m: float, right_m: float, up_m: float, *,
                   speed_m_s: float | None = None, tag: object = None) -> None:
        """A straight body-frame displacement at the `speed` setting, then settle."""
        speed = speed_m_s if speed_m_s is not None else self.speed_cm_s / 100.0
        s, c = math.sin(math.radians(self.yaw_deg)), math.cos(math.radians(self.yaw_deg))
        dx = forward_m * s + right_m * c
        dy = forward_m * c - right_m * s
        up_m = max(up_m, MIN_FLYING_HEIGHT_M - self.z_m)
        up_m = min(up_m, MAX_HEIGHT_M - self.z_m)
        dist = math.sqrt(dx * dx + dy * dy + up_m * up_m)
        self._begin(kind, [_Segment(dist / speed, (dx, dy, up_m)), _Segment(SETTLE_S)], tag, Phase.MANOEUVRE)

    def start_path(self, kind: str, points_body_m: list[tuple[float, float, float]], *,
                   speed_m_s: float, tag: object = None) -> None:
        """Fly through body-frame waypoints (forward, right, up) relative to the start."""
        s, c = math.sin(math.radians(self.yaw_deg)), math.cos(math.radians(self.yaw_deg))
        segs, prev = [], (0.0, 0.0, 0.0)
        for f, r, u in points_body_m:
            df, dr, du = f - prev[0], r - prev[1], u - prev[2]
            d = (df * s + dr * c, df * c - dr * s, du)
            segs.append(_Segment(math.sqrt(df * df + dr * dr + du * du) / speed_m_s, d))
            prev = (f, r, u)
        segs.append(_Segment(SETTLE_S))
        self._begin(kind, segs, tag, Phase.MANOEUVRE)

    def start_rotate(self, kind: str, d_yaw_deg: float, tag: object = None) -> None:
        self._begin(kind, [_Segment(abs(d_yaw_deg) / ROTATE_DEG_S, d_yaw_deg=d_yaw_deg), _Segment(SETTLE_S)],
                    tag, Phase.MANOEUVRE)

    def start_flip(self, tag: object = None) -> None:
        self._begin("flip", [_Segment(FLIP_S)], tag, Phase.MANOEUVRE)

    def stop(self) -> _Manoeuvre | None:
        """Hover now: cancel a move/rotation/flip (not takeoff/land) and zero rc.
        Returns the interrupted manoeuvre, if any."""
        self.rc = (0, 0, 0, 0)
        m = self.manoeuvre
        if m is not None and self.phase is Phase.MANOEUVRE:
            self.manoeuvre = None
            self.phase = Phase.HOVER
            self.v_fwd = self.v_right = self.v_up = self.yaw_rate = 0.0
            return m
        return None

    def emergency(self) -> _Manoeuvre | None:
        """Motors off now; the aircraft drops to the floor. Returns the cancelled manoeuvre."""
        m = self.manoeuvre
        self.manoeuvre = None
        self.phase = Phase.GROUND
        self.z_m = 0.0
        self.rc = (0, 0, 0, 0)
        self.v_fwd = self.v_right = self.v_up = self.yaw_rate = 0.0
        return m

    def _begin(self, kind: str, segments: list[_Segment], tag: object, phase: Phase) -> None:
        self.manoeuvre = _Manoeuvre(kind, [s for s in segments if s.duration_s > 0] or [_Segment(1e-3)], tag=tag)
        self.phase = phase
        self.rc = (0, 0, 0, 0)

    # ------------------------------------------------------------------ time

    def step(self, t_s: float) -> list[_Manoeuvre]:
        """Advance to time ``t_s``; returns manoeuvres completed in this step."""
        self._completed = []
        dt_total = t_s - self.t_s
        if dt_total <= 0:
            return []
        n = max(1, int(math.ceil(dt_total / MAX_STEP_S)))
        dt = dt_total / n
        for _ in range(n):
            self._substep(dt)
        self.t_s = t_s
        return self._completed

    def _substep(self, dt: float) -> None:
        if self.motors_on:
            self.motor_time_s += dt
            self.battery_pct = max(0.0, self.battery_pct - BATTERY_DRAIN_PCT_PER_MOTOR_S * dt)
        m = self.manoeuvre
        v_up_before = self.v_up
        if m is not None:
            self._advance_manoeuvre(m, dt)
        elif self.phase is Phase.HOVER:
            a, b, c, d = self.rc
            k_v = 1.0 - math.exp(-dt / VELOCITY_TAU_S)
            k_y = 1.0 - math.exp(-dt / YAW_TAU_S)
            self.v_right += (a / 100.0 * RC_FULL_SCALE_M_S - self.v_right) * k_v
            self.v_fwd += (b / 100.0 * RC_FULL_SCALE_M_S - self.v_fwd) * k_v
            self.v_up += (c / 100.0 * RC_FULL_SCALE_M_S - self.v_up) * k_v
            self.yaw_rate += (d / 100.0 * RC_FULL_SCALE_YAW_DEG_S - self.yaw_rate) * k_y
            vx, vy, vz = self.world_velocity()
            self.x_m += vx * dt
            self.y_m += vy * dt
            self.z_m = min(MAX_HEIGHT_M, max(MIN_FLYING_HEIGHT_M, self.z_m + vz * dt))
            self.yaw_deg = wrap_deg(self.yaw_deg + self.yaw_rate * dt)
        else:
            self.v_fwd = self.v_right = self.v_up = self.yaw_rate = 0.0
        self._accel_up = (self.v_up - v_up_before) / dt if dt > 0 else 0.0

    def _advance_manoeuvre(self, m: _Manoeuvre, dt: float) -> None:
        remaining = dt
        vx = vy = vz = yr = 0.0
        while remaining > 1e-12 and m.segments:
            seg = m.segments[0]
            left = seg.duration_s - m.elapsed_s
            use = min(left, remaining)
            frac = use / seg.duration_s
            self.x_m += seg.d_world_m[0] * frac
            self.y_m += seg.d_world_m[1] * frac
            self.z_m = max(0.0, self.z_m + seg.d_world_m[2] * frac)
            self.yaw_deg = wrap_deg(self.yaw_deg + seg.d_yaw_deg * frac)
            vx, vy, vz = (d / seg.duration_s for d in seg.d_world_m)
            yr = seg.d_yaw_deg / seg.duration_s
            m.elapsed_s += use
            remaining -= use
            if m.elapsed_s >= seg.duration_s - 1e-12:
                m.segments.pop(0)
                m.elapsed_s = 0.0
        # Body velocities from the world velocity of the current segment.
        s, c = math.sin(math.radians(self.yaw_deg)), math.cos(math.radians(self.yaw_deg))
        self.v_fwd = vx * s + vy * c
        self.v_right = vx * c - vy * s
        self.v_up = vz
        self.yaw_rate = yr
        if not m.segments:
            self.manoeuvre = None
            self.v_fwd = self.v_right = self.v_up = self.yaw_rate = 0.0
            if m.kind == "land":
                self.phase = Phase.GROUND
                self.z_m = 0.0
            else:
                self.phase = Phase.HOVER
            self._completed.append(m)
