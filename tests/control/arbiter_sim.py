"""A scripted world for driving the arbiter on a ManualClock (tests only).

The world holds what is physically in view and which links deliver; each ``step``
advances the clock, refreshes the "latest" values the way the fly loop would (only
on ticks where a frame or a telemetry packet arrives), and calls ``arbitrate``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from igate.clock import ManualClock
from igate.config import ControlConfig
from igate.control.arbiter import ArbiterState, Decision, arbitrate
from igate.control.inputs import ArbiterInputs, FaceTarget


@dataclass
class World:
    battery_pct: float | None = 80.0
    video_on: bool = True
    telemetry_on: bool = True
    hand: str | None = None  # label read from the visible hand (None: no hand in view)
    authorized: bool = False  # the gate's a_t
    operator_face: tuple[float, float, float] | None = None  # (cx, cy, area) of the operator's face
    other_face: bool = False  # a face of another identity in view
    airborne: bool = True


@dataclass
class Sim:
    cfg: ControlConfig = field(default_factory=ControlConfig)
    expect_telemetry: bool = True
    start_s: float = 1000.0

    def __post_init__(self) -> None:
        self.clock = ManualClock(self.start_s)
        self.world = World()
        self.state = ArbiterState.from_config(self.clock.now(), self.cfg, expect_telemetry=self.expect_telemetry)
        now = self.clock.now()
        self.latest = dict(
            battery_pct=None, telemetry_t_s=now if self.expect_telemetry else None, video_t_s=now,
            gesture="none", gesture_t_s=None, hand_seen_t_s=None, face_seen_t_s=None,
            face_count=0, follow_face=None,
        )
        self.decisions: list[Decision] = []
        self.inputs: list[ArbiterInputs] = []

    @property
    def now(self) -> float:
        return self.clock.now()

    def _refresh(self) -> None:
        w, now, L = self.world, self.clock.now(), self.latest
        if w.telemetry_on and self.expect_telemetry:
            L["telemetry_t_s"] = now
            L["battery_pct"] = w.battery_pct
        if w.video_on:
            L["video_t_s"] = now
            if w.hand is not None:
                L["hand_seen_t_s"] = now
                if w.hand != "none":
                    L["gesture"], L["gesture_t_s"] = w.hand, now
            faces = (w.operator_face is not None) + bool(w.other_face)
            L["face_count"] = faces
            if faces:
                L["face_seen_t_s"] = now
            if w.operator_face is not None and w.authorized:
                cx, cy, a = w.operator_face
                L["follow_face"] = FaceTarget(centre_x_norm=cx, centre_y_norm=cy, area_frac=a, t_s=now)

    def step(self, dt_s: float = 0.1) -> Decision:
        self.clock.advance(dt_s)
        self._refresh()
        L = self.latest
        inp = ArbiterInputs(
            battery_pct=L["battery_pct"], telemetry_t_s=L["telemetry_t_s"], video_t_s=L["video_t_s"],
            airborne=self.world.airborne, gesture=L["gesture"], gesture_t_s=L["gesture_t_s"],
            authorized_now=self.world.authorized, hand_seen_t_s=L["hand_seen_t_s"],
            face_seen_t_s=L["face_seen_t_s"], face_count=L["face_count"], follow_face=L["follow_face"],
        )
        d, self.state = arbitrate(inp, self.state, self.clock.now(), self.cfg)
        self.inputs.append(inp)
        self.decisions.append(d)
        return d

    def run(self, duration_s: float, dt_s: float = 0.1) -> list[Decision]:
        n = int(round(duration_s / dt_s))
        return [self.step(dt_s) for _ in range(n)]
