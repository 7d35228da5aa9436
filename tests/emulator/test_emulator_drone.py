"""SDK behaviour without sockets: grammar replies, motion policy, auto-land, reads, state."""

from __future__ import annotations

import pytest

from igate.drone.protocol import parse_reply, parse_state
from igate.emulator.drone import DroneBehaviour, SdkDrone
from igate.emulator.faults import FaultConfig, FaultInjector
from igate.emulator.flight import Phase
from igate.emulator.log import EmulatorLog

HOST = ("127.0.0.1", 40000)
OTHER = ("127.0.0.1", 40001)


class Rig:
    """An SdkDrone on a hand-advanced time base (no clock object needed)."""

    def __init__(self, faults: FaultConfig | None = None, **behaviour):
        self.t = 1000.0
        self.log = EmulatorLog()
        self.drone = SdkDrone(log=self.log, faults=FaultInjector(faults or FaultConfig()),
                              behaviour=DroneBehaviour(**behaviour))
        self.drone.tick(self.t)

    def send(self, text: str, source=HOST) -> list[str]:
        return [o.text for o in self.drone.handle(text.encode(), source, self.t)]

    def run(self, seconds: float, step: float = 0.05) -> list[tuple[tuple, str]]:
        out = []
        end = self.t + seconds
        while self.t < end - 1e-9:
            self.t = min(end, self.t + step)
            out += [(o.dest, o.text) for o in self.drone.tick(self.t)]
        return out

    def fly(self) -> None:
        assert self.send("command") == ["ok"]
        assert self.send("takeoff") == []
        assert self.run(5.0) == [(HOST, "ok")]


def test_command_first_then_ok_and_state_destination():
    r = Rig()
    assert r.send("takeoff") == []  # not in SDK mode: ignored
    assert r.log.commands(name="takeoff")[0]["outcome"] == "ignored"
    assert r.send("command") == ["ok"]
    assert r.drone.state_dest == ("127.0.0.1", 8890)


@pytest.mark.parametrize(
    "text,reply",
    [
        ("hover", "unknown command: hover"),
        ("up 10", "out of range"),
        ("cw 361", "out of range"),
        ("go 10 10 10 50", "out of range"),
        ("speed 5", "out of range"),
        ("flip q", "unknown command: flip q"),
        ("up", "unknown command: up"),
    ],
)
def test_grammar_and_range_replies(text, reply):
    r = Rig()
    r.send("command")
    assert r.send(text) == [reply]
    row = r.log.commands()[-1]
    assert row["outcome"] == "rejected" and row["reply"] == reply


def test_binary_datagram_gets_no_reply():
    r = Rig()
    r.send("command")
    assert r.drone.handle(b"\xcc\x58\x00", HOST, r.t) == []
    assert r.log.commands()[-1]["outcome"] == "rejected"


def test_motion_replies_at_completion_one_at_a_time():
    r = Rig()
    r.fly()
    assert r.send("forward 50") == []
    assert r.send("cw 90", source=OTHER) == ["error"]  # busy policy
    assert r.log.commands(name="cw")[0]["detail"].startswith("busy")
    assert r.send("battery?") == ["100"]  # reads still answered
    out = r.run(0.4)
    assert out == []
    out = r.run(1.0)  # 0.5 m at 1 m/s + 0.5 s settle
    assert out == [(HOST, "ok")]
    assert r.drone.flight.y_m == pytest.approx(0.5, abs=1e-6)
    assert len(r.log.commands(name="forward", outcome="executed")) == 1


def test_busy_policy_ignore():
    r = Rig(busy_policy="ignore")
    r.fly()
    r.send("up 100")
    assert r.send("down 100") == []
    assert r.log.commands(name="down")[0]["outcome"] == "ignored"


def test_takeoff_twice_and_land_on_ground_are_errors():
    r = Rig()
    r.send("command")
    assert r.send("land") == ["error"]
    r.send("takeoff")
    assert r.send("takeoff") == ["error"]  # still taking off: busy
    r.run(5.0)
    assert r.send("takeoff") == ["error"]  # already flying
    assert len(r.log.commands(name="takeoff", outcome="executed")) == 1


def test_stop_interrupts_and_sends_forced_stop():
    r = Rig()
    r.fly()
    r.send("forward 500")
    r.run(1.0)
    out = r.drone.handle(b"stop", OTHER, r.t)
    assert [(o.dest, o.text) for o in out] == [(OTHER, "ok"), (HOST, "forced stop")]
    assert out[1].delay_s > 0 and out[1].unsolicited
    assert r.run(10.0, step=0.5) == []  # the interrupted move never says ok
    assert r.drone.flight.phase is Phase.HOVER
    assert r.drone.flight.y_m == pytest.approx(1.0, abs=0.06)


def test_rc_drives_only_while_hovering_and_is_logged_when_airborne():
    r = Rig()
    r.send("command")
    assert r.send("rc 0 50 0 0") == []
    assert r.log.rc_commands() == []  # on the ground: not airborne, not logged as wire rc
    assert r.log.commands(name="rc")[0]["outcome"] == "ignored"
    r.send("takeoff")
    r.run(5.0)
    assert r.send("rc 0 0 0 13") == []
    r.run(2.0)
    assert r.drone.flight.yaw_deg == pytest.approx(13.0 * 2 - 1.3, abs=0.3)
    assert r.send("rc 0 0 0 200") == []  # clamped, not rejected (the drone never replies to rc)
    assert r.drone.flight.rc == (0, 0, 0, 100)
    wire = r.log.rc_commands()
    assert [(w["d"], w["applied"]) for w in wire] == [(13, True), (100, True)]


def test_auto_land_after_15_s_without_commands():
    r = Rig()
    r.fly()
    r.send("battery?")  # any datagram counts as activity
    r.run(14.5)
    assert r.drone.flight.phase is Phase.HOVER
    r.send("battery?")
    r.run(14.5)
    assert r.drone.flight.phase is Phase.HOVER
    r.run(1.0)
    assert r.log.events("auto_land")
    r.run(3.0)
    assert r.drone.flight.phase is Phase.GROUND


def test_rc_stream_keeps_it_flying():
    r = Rig()
    r.fly()
    for _ in range(300):  # 30 s of rc at 10 Hz
        r.send("rc 0 0 0 0")
        r.run(0.1)
    assert r.drone.flight.phase is Phase.HOVER and not r.log.events("auto_land")


def test_low_battery_motor_stop_and_auto_land():
    r = Rig()
    r.send("command")
    r.drone.flight.battery_pct = 10.0
    assert r.send("takeoff") == ["error Motor stop"]
    r.drone.flight.battery_pct = 30.0
    r.send("takeoff")
    r.run(5.0)
    assert r.send("flip l") == ["error"]  # < 50 %: no flips
    r.send("forward 500")
    r.drone.flight.battery_pct = 5.0
    out = r.run(0.1)
    assert out == [(HOST, "error Auto land")]
    r.run(3.0)
    assert r.drone.flight.phase is Phase.GROUND


def test_emergency_reply_configurable():
    r = Rig()
    r.fly()
    assert r.send("emergency") == ["ok"]
    assert r.drone.flight.phase is Phase.GROUND and r.drone.flight.z_m == 0.0
    r = Rig(emergency_reply=False)
    r.fly()
    assert r.send("emergency") == []
    assert r.log.commands(name="emergency")[0]["outcome"] == "executed"


def test_scripted_error_reply():
    r = Rig(faults=FaultConfig(error_replies=(("takeoff", "error No valid imu"),)))
    r.send("command")
    assert r.send("takeoff") == ["error No valid imu"]
    assert r.drone.flight.phase is Phase.GROUND


def test_reads_in_real_drone_form():
    r = Rig()
    r.fly()
    r.drone.flight.battery_pct = 86.4
    replies = {q: r.send(q)[0] for q in ("battery?", "speed?", "time?", "wifi?", "sdk?", "sn?", "height?",
                                         "temp?", "attitude?", "acceleration?", "tof?", "baro?")}
    assert replies["battery?"] == "87"
    assert replies["speed?"] == "100.0"
    assert replies["sdk?"] == "20" and replies["sn?"] == "0TQDG7BEDB0E9P"
    assert replies["height?"] == "8dm" and replies["tof?"] == "900mm"
    assert replies["time?"].endswith("s")
    for text in replies.values():  # every read answer parses with the host's parser
        assert parse_reply(text.encode()).kind == "value"
    assert parse_reply(replies["temp?"].encode()).range is not None
    r2 = Rig(units_in_reads=False)
    r2.send("command")
    assert r2.send("height?") == ["0"] and r2.send("tof?") == ["100"]


def test_state_is_coherent_on_ground_and_in_flight():
    r = Rig()
    r.send("command")
    s = parse_state(r.drone.state_payload())
    assert (s.tof, s.h, s.bat, s.time, s.mid) == (10, 0, 100, 0, -1)
    assert s.agz == pytest.approx(-1000.0) and s.baro == pytest.approx(17.84)
    r.send("takeoff")
    r.run(5.0)
    r.send("rc 0 100 0 -30")
    r.run(3.0)
    s = parse_state(r.drone.state_payload())
    assert s.h == 80 and s.tof == 90 and s.baro == pytest.approx(17.84 + 0.8, abs=0.01)
    assert s.time == 8 and s.bat < 100
    assert s.vgx == 10 and s.pitch == -10  # 1 m/s forward = 10 dm/s, nose down
    assert s.yaw < 0  # ccw: signed yaw
    sdk13 = Rig(edu_state=False)
    assert parse_state(sdk13.drone.state_payload()).mid is None
    sdk3 = Rig(pad_profile="sdk3")
    s3 = parse_state(sdk3.drone.state_payload())
    assert (s3.mid, s3.x) == (-2, -200)
    sdk3.send("command")
    sdk3.send("mon")
    assert parse_state(sdk3.drone.state_payload()).mid == -1


def test_settings_commands():
    r = Rig()
    r.send("command")
    assert r.send("speed 50") == ["ok"] and r.drone.flight.speed_cm_s == 50
    assert r.send("setfps low") == ["ok"] and r.drone.fps_setting == 5
    assert r.send("port 9000 9001") == ["ok"] and r.drone.state_dest == ("127.0.0.1", 9000)
    assert r.send("streamon") == ["ok"] and r.drone.video_dest == ("127.0.0.1", 9001)
    assert r.send("go 100 0 0 50 m1") == ["error Not valid marker"]
    assert r.send("reboot") == ["ok"] and not r.drone.sdk_mode and not r.drone.streaming


def test_behaviour_validation():
    with pytest.raises(ValueError, match="busy_policy"):
        DroneBehaviour(busy_policy="queue")
    with pytest.raises(ValueError, match="pad_profile"):
        DroneBehaviour(pad_profile="sdk4")
