"""In-flight failsafe landings retry like every other landing (issue 15).

A landing decision of the arbiter (battery failsafe, link lost) lands through
``igate.drone.landing.land_until_down``: ``land`` is retried until acknowledged or the
telemetry shows the ground, bounded by ``link.land_retry_bound_s``.  Before, the
session sent ``land`` once: a lost reply or a refusal (a takeoff still in progress
refuses ``land``) left the aircraft in the air.  Judged on a scripted link with the
manual clock (its ``sleep`` advances time, so the 0.5 s retry waits pass at once).
"""

from __future__ import annotations

from pathlib import Path

import pytest

from igate.clock import ManualClock
from igate.config import load_config
from igate.drone.landing import ACKNOWLEDGED, GROUND, UNCONFIRMED
from igate.drone.link import CommandRefused, MotionUnverified
from igate.drone.protocol import Reply, TelloState
from igate.drone.rc import RcSender
from igate.drone.state import StateSample
from igate.runlog import load_run
from igate.runlog.manifest import build_manifest
from igate.runlog.writer import RunWriter
from igate.runtime.session import FlightSession

LOST = "lost"  # the reply never came and telemetry could not confirm the landing
REFUSED = "refused"  # 'error' (the emulator: busy, takeoff in progress)
OK = "ok"


class ScriptedLink:
    """``land`` answers from a script; telemetry hovers at 0.8 m until a land is executed."""

    connected = True
    takeoff_timeout_s = 20.0
    last_motion = ("takeoff", 100.0)
    command_tap = None
    video_reconnects = 0
    link_rehandshakes = 0

    def __init__(self, clock: ManualClock, battery_pct: float, script: list[str], *, lands_anyway: bool = False) -> None:
        self.clock, self.battery_pct, self.script = clock, battery_pct, list(script)
        self.lands_anyway = lands_anyway  # a lost reply whose land executed: the aircraft comes down
        self.sent: list[float] = []  # clock time of each land
        self.emergencies = 0
        self.down = False
        link = self

        class _State:
            def latest(self) -> StateSample:
                h = 0 if link.down else 80
                st = TelloState(pitch=0, roll=0, yaw=0, vgx=0, vgy=0, vgz=0, templ=40, temph=43, tof=h + 10,
                                h=h, bat=int(link.battery_pct), baro=0.0, time=5, agx=0, agy=0, agz=-1000)
                return StateSample(state=st, t_rx=link.clock.now())

        self.state = _State()

    def send_command(self, name: str, *args, timeout_s: float | None = None) -> Reply:
        assert name == "land", name
        self.sent.append(self.clock.now())
        answer = self.script.pop(0) if self.script else REFUSED
        if answer == LOST:
            self.clock.advance(timeout_s or self.takeoff_timeout_s)  # the wait for the lost reply
            self.down = self.down or self.lands_anyway
            raise MotionUnverified("land", timeout_s, 1, "telemetry could not confirm completion; NOT re-sent")
        if answer == REFUSED:
            raise CommandRefused("land", "error")
        self.down = True
        return Reply("ok", "ok")

    def land(self) -> None:
        raise AssertionError("a failsafe landing goes through land_until_down (send_command)")

    def emergency(self) -> None:
        self.emergencies += 1


def _fly_into_the_failsafe(tmp_path: Path, link_script: list[str], **kw):
    cfg = load_config()
    clock = ManualClock(start_s=100.0)
    run = RunWriter.create(tmp_path, name="failsafe")
    run.write_manifest(build_manifest(config=cfg.to_dict(), command_line=["test"]))
    link = ScriptedLink(clock, battery_pct=cfg.control.battery_failsafe_pct - 1, script=link_script, **kw)
    s = FlightSession(cfg, clock=clock, source=None, perception=None, classifier=None, classifier_name="rule",
                      run=run, identity=None, rc=RcSender.from_config(cfg, lambda t: None, clock=clock),
                      drive_rc=False, link=link)
    d = s.tick(clock.advance(0.1))
    assert str(d.mode) == "BATTERY_FAILSAFE" and d.land
    assert s.landing_done(timeout_s=10.0)
    run.close()
    events = [(e["kind"], e["detail"]) for e in load_run(run.path).tables["events"]]
    return s, link, cfg, events


def test_two_lost_or_refused_land_replies_still_land(tmp_path: Path) -> None:
    s, link, cfg, events = _fly_into_the_failsafe(tmp_path, [LOST, REFUSED, OK])
    out = s.failsafe_landing
    assert out is not None and out.outcome == ACKNOWLEDGED and out.landed
    assert (out.attempts, out.refusals) == (3, 1) and len(link.sent) == 3 and link.down
    # the refused one waited the retry interval before the next land
    assert link.sent[2] - link.sent[1] == pytest.approx(cfg.link.land_retry_interval_s, abs=0.06)
    kinds = [k for k, _ in events]
    assert kinds.count("failsafe_land") == 1
    assert [k for k in kinds if k.startswith("land")] == ["land_retry", "land_refused", "landed"]
    assert ("landed", "BATTERY_FAILSAFE: land acknowledged (attempt 3)") in events
    assert link.emergencies == 0


def test_a_lost_reply_of_an_executed_land_ends_on_the_ground(tmp_path: Path) -> None:
    """The land executed but its reply was lost: the telemetry ends it (the retries meanwhile
    are refused on the ground, as a Tello refuses ``land`` when not flying)."""
    s, link, cfg, events = _fly_into_the_failsafe(tmp_path, [LOST], lands_anyway=True)
    out = s.failsafe_landing
    assert out.outcome == GROUND and out.landed and out.refusals == out.attempts - 1 == len(link.sent) - 1
    # proven once the settle window of ground telemetry has passed after the lost reply's wait
    t_lost_done = link.sent[0] + link.takeoff_timeout_s
    assert cfg.link.land_ground_settle_s <= out.elapsed_s - (t_lost_done - link.sent[0]) \
        < cfg.link.land_ground_settle_s + cfg.link.land_retry_interval_s + 0.1
    assert ("landed", "BATTERY_FAILSAFE: telemetry: on the ground, motors off") in events


def test_every_land_refused_ends_at_the_bound_unconfirmed(tmp_path: Path) -> None:
    """At 0.8 m a refused landing is not turned into an emergency (above the 20 cm limit)."""
    s, link, cfg, events = _fly_into_the_failsafe(tmp_path, [])
    out = s.failsafe_landing
    assert out.outcome == UNCONFIRMED and not out.landed and link.emergencies == 0
    bound = cfg.link.land_retry_bound_s
    assert link.sent[-1] - link.sent[0] < bound <= out.elapsed_s < bound + 1.0
    assert out.attempts >= bound / cfg.link.land_retry_interval_s * 0.9
    assert any(k == "error" and "no landing confirmed within 30 s" in d for k, d in events)
