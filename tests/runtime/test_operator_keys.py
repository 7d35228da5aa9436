"""Operator keys without a window: apply_key on a real FlightSession with a stand-in link."""

from __future__ import annotations

import threading
from pathlib import Path


from igate.clock import ManualClock
from igate.config import load_config
from igate.drone.rc import RcSender
from igate.runlog import load_run
from igate.runlog.manifest import build_manifest
from igate.runlog.writer import RunWriter
from igate.runtime.keys import KeyAction, apply_key, key_action
from igate.drone.protocol import TelloState
from igate.drone.state import StateSample
from igate.runtime.session import FlightSession


class StandInLink:
    """Where the aircraft would be: records calls; land blocks until released."""

    def __init__(self) -> None:
        self.calls: list[str] = []
        self.release = threading.Event()
        self.commands: list = []
        self.video_reconnects = 0
        self.link_rehandshakes = 0
        self.command_tap = None
        self.state = None  # a _Telemetry (set by _session)

    connected = True
    takeoff_timeout_s = 20.0
    last_motion = None

    def send_command(self, name: str, *args, timeout_s: float | None = None):
        """Only ``land`` (a failsafe landing sends it through the link's one command path)."""
        assert name == "land", name
        self.land()

    def land(self) -> None:
        self.calls.append("land")
        self.release.wait(10.0)

    def takeoff(self) -> None:
        self.calls.append("takeoff")

    def emergency(self) -> None:
        self.calls.append("emergency")


class _Telemetry:
    """The aircraft's telemetry, airborne at 0.8 m, with the test's battery value."""

    def __init__(self, battery: list[float], clock: ManualClock) -> None:
        self.battery, self.clock = battery, clock

    def latest(self) -> StateSample:
        st = TelloState(pitch=0, roll=0, yaw=0, vgx=0, vgy=0, vgz=0, templ=40, temph=43, tof=90, h=80,
                        bat=int(self.battery[0]), baro=0.0, time=5, agx=0, agy=0, agz=-1000)
        return StateSample(state=st, t_rx=self.clock.now())


def _session(tmp_path: Path, battery: list[float]):
    cfg = load_config()
    clock = ManualClock(start_s=100.0)
    run = RunWriter.create(tmp_path, name="keys")
    run.write_manifest(build_manifest(config=cfg.to_dict(), command_line=["test"]))
    link = StandInLink()
    s = FlightSession(cfg, clock=clock, source=None, perception=None, classifier=None, classifier_name="rule",
                      run=run, identity=None, rc=RcSender.from_config(cfg, lambda t: None, clock=clock),
                      drive_rc=False, link=link)
    link.state = _Telemetry(battery, clock)
    return s, link, clock, run


def test_key_map() -> None:
    assert key_action(-1) is None and key_action(None) is None and key_action(ord("x")) is None
    assert key_action(ord("l")) is KeyAction.LAND
    assert key_action(ord(" ")) is KeyAction.EMERGENCY
    assert key_action(27) is KeyAction.QUIT
    assert key_action(ord("r") | 0x100000) is KeyAction.REARM  # waitKey may set high bits


def test_land_and_emergency_never_block_the_loop(tmp_path: Path) -> None:
    s, link, clock, run = _session(tmp_path, [80.0])
    assert apply_key(s, ord("l")) is KeyAction.LAND  # land blocks in the link: not here
    assert apply_key(s, ord(" ")) is KeyAction.EMERGENCY  # emergency while the land is in flight
    assert link.calls[-1] == "emergency"
    link.release.set()
    assert s.action_done(timeout_s=5.0)
    assert sorted(link.calls) == ["emergency", "land"]
    run.close()
    kinds = [e["kind"] for e in load_run(run.path).tables["events"]]
    assert {"land", "landed", "emergency"} <= set(kinds)


def test_quit_stops_the_loop(tmp_path: Path) -> None:
    s, link, clock, run = _session(tmp_path, [80.0])
    apply_key(s, ord("q"))
    assert s.quit_requested and s._stop.is_set()
    run.close()


def test_rearm_only_lowers_and_only_on_the_key(tmp_path: Path) -> None:
    battery = [14.0]
    s, link, clock, run = _session(tmp_path, battery)
    d = s.tick(clock.advance(0.1))
    assert str(d.mode) == "BATTERY_FAILSAFE" and d.land
    # a failsafe holds: no automatic re-arm, ever, however long it waits
    for _ in range(50):
        assert str(s.tick(clock.advance(0.1)).mode) == "BATTERY_FAILSAFE"
    assert s.arbiter_state.battery_failsafe_pct == 15.0
    # take off is refused while latched
    apply_key(s, ord("t"))
    assert "takeoff" not in link.calls
    link.release.set()
    assert s.action_done(timeout_s=5.0) and s.landing_done(timeout_s=5.0)
    # the operator re-arms: the threshold steps down by the configured step (2 points here)
    apply_key(s, ord("r"), rearm_step_pct=2.0)
    assert s.arbiter_state.battery_failsafe_pct == 13.0 and s.arbiter_state.arming == 1
    d = s.tick(clock.advance(0.1))
    assert str(d.mode) != "BATTERY_FAILSAFE"  # 14 % > 13 %
    apply_key(s, ord("t"))
    assert s.action_done(timeout_s=5.0) and link.calls.count("takeoff") == 1
    # the battery falls to the new threshold: the failsafe lands again
    battery[0] = 13.0
    assert str(s.tick(clock.advance(0.1)).mode) == "BATTERY_FAILSAFE"
    assert s.landing_done(timeout_s=5.0) and link.calls.count("land") == 2
    run.close()
    ev = load_run(run.path).tables["events"]
    assert [e["detail"] for e in ev if e["kind"] == "failsafe_rearm"] == ["battery threshold 15% -> 13%"]


def test_rearm_below_zero_is_refused_not_raised(tmp_path: Path) -> None:
    s, link, clock, run = _session(tmp_path, [80.0])
    for _ in range(15):
        apply_key(s, ord("r"))
    assert s.arbiter_state.battery_failsafe_pct == 0.0
    apply_key(s, ord("r"))  # cannot go lower: an event, no exception
    assert s.arbiter_state.battery_failsafe_pct == 0.0
    run.close()
    assert any(e["kind"] == "key_ignored" for e in load_run(run.path).tables["events"])
