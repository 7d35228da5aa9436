"""An interrupt in any phase lands (issue 18.1): ``land_until_down`` against the emulator.

Judged on the emulator's own log (commands executed/rejected, the true pose).  The
interrupt is a real SIGALRM raising KeyboardInterrupt inside ``link.takeoff()`` —
where ``igate fly``'s Ctrl-C used to fire, outside the loop's handler.  Each case
flies a takeoff (~3.1 s) and landing (~2.1 s) of the flight model, on one ScaledClock
shared by emulator, link, landing policy and the alarm (``load_scale.scaled_clock_for``:
4x idle, never below real time): ~6 s each at 1x, ~2 s at 4x.
"""

from __future__ import annotations

import signal
import socket

import pytest

from load_scale import scaled_clock_for

from igate.clock import ManualClock, real_seconds
from igate.drone.landing import (
    ACKNOWLEDGED,
    EMERGENCY_LOW,
    GROUND,
    UNCONFIRMED,
    GroundWatch,
    LandingPolicy,
    land_until_down,
)
from igate.drone.link import TelloLink
from igate.drone.protocol import TelloState
from igate.emulator import Emulator

POLICY = LandingPolicy(bound_s=20.0, retry_interval_s=0.3, ground_settle_s=1.5, emergency_max_height_cm=20.0)


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _state(h: int = 0, tof: int = 10, vgz: int = 0, time_s: int = 0) -> TelloState:
    return TelloState(pitch=0, roll=0, yaw=0, vgx=0, vgy=0, vgz=vgz, templ=40, temph=43, tof=tof, h=h,
                      bat=90, baro=0.0, time=time_s, agx=0, agy=0, agz=-1000)


# ---------------------------------------------------------------- the ground, from telemetry (pure)


def test_ground_needs_the_motors_off_for_the_settle_window() -> None:
    w = GroundWatch(1.5)
    # A takeoff spinning up: h = 0, tof at ground, but the motor time ticks every second.
    proven = [w.update(t / 10, _state(time_s=int(t / 10))) for t in range(0, 40)]
    assert not any(proven)
    w = GroundWatch(1.5)
    proven = [w.update(t / 10, _state(time_s=7)) for t in range(0, 16)]
    assert proven.index(True) == 15  # 1.5 s after the first ground sample
    w = GroundWatch(1.5)
    assert not any(w.update(t / 10, _state(h=30 if t % 5 == 0 else 0, time_s=7)) for t in range(0, 40))


# ---------------------------------------------------------------- against the emulator over UDP


class _Rig:
    def __init__(self) -> None:
        sp, vp = _free_port(), _free_port()
        self.clock = scaled_clock_for(4.0)
        self.emu = Emulator(ip="127.0.0.2", command_port=0, state_port=sp, video_port=vp, clock=self.clock)
        self.emu.start()
        self.link = TelloLink(drone_ip="127.0.0.2", local_ip="127.0.0.1", command_port=self.emu.command_address[1],
                              state_port=sp, video_port=vp, rc_sender="thread", clock=self.clock)
        self.link.connect()
        self.events: list[tuple[str, str]] = []

    def close(self) -> None:
        self.link.close()
        self.emu.stop()

    def land(self, *, watch_first: bool, policy: LandingPolicy = POLICY):
        return land_until_down(self.link, policy=policy, clock=self.clock, watch_first=watch_first,
                               event=lambda k, d: self.events.append((k, d)))

    def executed(self, name: str) -> list[dict]:
        return self.emu.log.commands(name=name, outcome="executed")


@pytest.fixture
def rig():
    r = _Rig()
    yield r
    r.close()


def _interrupt_takeoff_after(link: TelloLink, delay_s: float, clock) -> None:
    """SIGALRM ``delay_s`` seconds of ``clock`` (the link's) into ``link.takeoff()``."""
    def boom(signum, frame):
        raise KeyboardInterrupt("test: SIGALRM")

    old = signal.signal(signal.SIGALRM, boom)
    signal.setitimer(signal.ITIMER_REAL, real_seconds(clock, delay_s))
    try:
        with pytest.raises(KeyboardInterrupt):
            link.takeoff()
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, old)


@pytest.mark.parametrize("delay_s", [0.2, 1.5])
def test_an_interrupt_inside_takeoff_still_lands(rig: _Rig, delay_s: float) -> None:
    _interrupt_takeoff_after(rig.link, delay_s, rig.clock)
    assert rig.emu.flight.busy, "the takeoff must still be in progress when the landing starts"
    out = rig.land(watch_first=rig.link.last_motion[0] != "takeoff")
    assert out.outcome == ACKNOWLEDGED and out.landed
    # the emulator's own log: land refused while the takeoff ran, then executed once
    rejected = rig.emu.log.commands(name="land", outcome="rejected")
    assert rejected and all("takeoff in progress" in r["detail"] for r in rejected)
    assert out.refusals == len(rejected)
    (land,) = rig.executed("land")
    (takeoff,) = rig.executed("takeoff")
    assert land["t"] > takeoff["t"]
    # the true height: it climbed (the takeoff finished), and it is back on the ground
    poses = rig.emu.log.poses()
    assert max(p["z_m"] for p in poses) > 0.5
    assert rig.emu.pose().z_m < 0.02 and rig.emu.flight.phase.value == "ground"
    assert not rig.executed("emergency")


def test_on_the_ground_nothing_is_sent(rig: _Rig) -> None:
    out = rig.land(watch_first=True)
    assert out.outcome == GROUND and out.attempts == 0
    assert rig.emu.log.commands(name="land") == []


def test_after_an_emergency_the_ground_is_seen_not_landed_again(rig: _Rig) -> None:
    rig.link.takeoff()
    rig.link.emergency()
    assert rig.link.last_motion[0] == "emergency"
    out = rig.land(watch_first=True)
    assert out.outcome == GROUND
    assert rig.emu.log.commands(name="land") == []


class _StuckLink:
    """A link whose every land is refused and whose telemetry says: hovering at ``h``."""

    connected = True
    takeoff_timeout_s = 20.0

    def __init__(self, h: int) -> None:
        from igate.drone.state import StateSample

        self.emergencies = 0
        self.lands = 0
        self._sample = StateSample(state=_state(h=h, tof=h + 10, time_s=5), t_rx=0.0)

        class _State:
            def latest(_self):
                return self._sample

        self.state = _State()

    def send_command(self, name: str, *, timeout_s: float):
        from igate.drone.link import CommandRefused

        self.lands += 1
        raise CommandRefused("land", "error")

    def emergency(self) -> None:
        self.emergencies += 1


@pytest.mark.parametrize("h, outcome, emergencies", [(15, EMERGENCY_LOW, 1), (80, UNCONFIRMED, 0)])
def test_the_bound_ends_it_and_emergency_is_not_a_landing_above_the_limit(h, outcome, emergencies) -> None:
    link = _StuckLink(h)
    clock = ManualClock(start_s=0.0)  # sleep advances it: the 20 s bound passes instantly
    out = land_until_down(link, policy=POLICY, clock=clock, watch_first=False)
    assert out.outcome == outcome
    assert link.emergencies == emergencies
    assert out.landed is (outcome == EMERGENCY_LOW)
    assert link.lands == out.attempts and 20.0 <= clock.now() < 21.0
    assert out.attempts >= POLICY.bound_s / POLICY.retry_interval_s * 0.9
