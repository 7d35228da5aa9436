"""Command-channel rules over real loopback UDP against a scripted drone.

Each test is bounded (timeouts of a few hundred ms); none asserts a duration.
"""

from __future__ import annotations

import threading

import pytest

from drone_stub import StubDrone, free_udp_port
from igate.drone.link import (
    CommandRefused,
    CommandTimeout,
    LinkError,
    MotionUnverified,
    TelloLink,
    resolve_local_ip,
)
from igate.drone.protocol import ProtocolError

FAST = dict(read_timeout_s=0.3, command_timeout_s=0.6, takeoff_timeout_s=3.0, motion_settle_s=0.3,
            motion_not_started_s=0.6, first_state_timeout_s=2.0, rehandshake_after_s=30.0)


def ok_to_everything(stub: StubDrone, text: str):
    if text.startswith("rc ") or text == "emergency":
        return []
    if text == "battery?":
        return [(0, b"87")]
    return [(0, b"ok")]


def make_link(stub: StubDrone, state_port: int, **kw) -> TelloLink:
    opts = dict(FAST)
    opts.update(kw)
    return TelloLink(drone_ip=stub.ip, local_ip="127.0.0.1", command_port=stub.port,
                     state_port=state_port, video_port=free_udp_port("127.0.0.1"), **opts)


def run(handler, body, **kw):
    sp = free_udp_port("127.0.0.1")
    with StubDrone(state_port=sp, handler=handler) as stub:
        link = make_link(stub, sp, **kw)
        try:
            link.connect()
            body(stub, link)
        finally:
            link.close()


def test_resolve_local_ip():
    assert resolve_local_ip("auto", "127.0.0.2") == "127.0.0.1" or resolve_local_ip("auto", "127.0.0.2").startswith("127.")
    assert resolve_local_ip("127.0.0.1", "127.0.0.2") == "127.0.0.1"
    with pytest.raises(LinkError, match="wildcard"):
        resolve_local_ip("0.0.0.0", "127.0.0.2")
    with pytest.raises(LinkError, match="not an IPv4 literal"):
        resolve_local_ip("auto", "localhost")
    with pytest.raises(LinkError, match="local_ip 'tello'"):
        resolve_local_ip("tello", "127.0.0.2")


def test_connect_reads_battery_and_binds_the_given_address():
    def body(stub, link):
        assert link.battery_pct() == 87
        assert link._sock.getsockname()[0] == "127.0.0.1"
        assert link.state.latest() is not None

    run(ok_to_everything, body)


def test_late_ok_does_not_shift_onto_the_next_command():
    # 'speed 50' gets its ok only after the link gave up; then battery? must read 87, not 'ok'
    def handler(stub, text):
        if text == "speed 50":
            return [(0.9, b"ok")]  # command_timeout_s is 0.6
        if text == "battery?":
            return [(0.05, b"87")]
        return ok_to_everything(stub, text)

    def body(stub, link):
        with pytest.raises(CommandTimeout):
            link.send_command("speed", 50)
        assert stub.count("speed 50") == 1  # not idempotent: never re-sent
        import time

        time.sleep(0.4)  # the late ok is now in the socket buffer (bounded wait, no assertion on time)
        assert link.battery_pct() == 87
        assert link.stale_replies >= 1

    run(handler, body)


def test_stale_ok_arriving_mid_read_is_skipped():
    # the late ok lands while battery? waits: it does not fit a read, so it is skipped
    def handler(stub, text):
        if text == "speed 40":
            return []
        if text == "battery?":
            return [(0.0, b"ok"), (0.05, b"91")]
        return ok_to_everything(stub, text)

    def body(stub, link):
        assert link.battery_pct() == 91
        assert link.stale_replies == 1

    run(handler, body)


def test_idempotent_commands_are_retried():
    lost = {"n": 0}

    def handler(stub, text):
        if text == "streamon":
            lost["n"] += 1
            return [] if lost["n"] <= 2 else [(0, b"ok")]
        return ok_to_everything(stub, text)

    def body(stub, link):
        assert link.send_command("streamon").ok
        assert stub.count("streamon") == 3 and link.command_retries == 2

    run(handler, body)


def test_idempotent_retries_are_bounded():
    def handler(stub, text):
        return [] if text == "sn?" else ok_to_everything(stub, text)

    def body(stub, link):
        with pytest.raises(CommandTimeout, match="after 3 attempt"):
            link.query("sn?")
        assert stub.count("sn?") == 3

    run(handler, body)


def test_lost_reply_to_a_move_is_never_resent():
    def handler(stub, text):
        return [] if text == "forward 50" else ok_to_everything(stub, text)

    def body(stub, link):
        with pytest.raises(MotionUnverified, match="NOT re-sent"):
            link.send_command("forward", 50)
        assert stub.count("forward 50") == 1

    run(handler, body)


def test_refusal_carries_the_drones_text():
    def handler(stub, text):
        return [(0, b"error Motor stop")] if text == "takeoff" else ok_to_everything(stub, text)

    def body(stub, link):
        with pytest.raises(CommandRefused, match="Motor stop") as ei:
            link.takeoff()
        assert ei.value.reply_text == "error Motor stop"
        assert stub.count("takeoff") == 1

    run(handler, body)


def test_takeoff_with_lost_reply_completes_from_telemetry_without_resend():
    def handler(stub, text):
        if text == "takeoff":
            stub.motor_s = 1
            stub.climb(80, over_s=0.5)
            return []  # the ok is lost
        return ok_to_everything(stub, text)

    def body(stub, link):
        link.takeoff()  # returns: completion decided from telemetry (h >= 20, stable)
        assert stub.count("takeoff") == 1
        assert link.lost_motion_replies == 1 and link.motion_resends == 0
        assert link.state.latest().state.h >= 20
        assert link.commands[-1].outcome == "state_done"

    run(handler, body)


def test_takeoff_resent_only_when_telemetry_proves_it_was_not_executed():
    seen = {"n": 0}

    def handler(stub, text):
        if text == "takeoff":
            seen["n"] += 1
            if seen["n"] == 1:
                return []  # the command itself was lost: nothing moves
            stub.motor_s = 1
            stub.climb(80, over_s=0.3)
            return [(0.35, b"ok")]
        return ok_to_everything(stub, text)

    def body(stub, link):
        link.takeoff()
        assert stub.count("takeoff") == 2 and link.motion_resends == 1

    run(handler, body)


def test_land_with_lost_reply_completes_from_telemetry():
    def handler(stub, text):
        if text == "land":
            stub.climb(0, over_s=0.4)
            return []
        return ok_to_everything(stub, text)

    def body(stub, link):
        stub.h_cm = 80
        import time

        time.sleep(0.2)  # let a state packet with h=80 arrive
        link.land()
        assert stub.count("land") == 1 and link.state.latest().state.h == 0

    run(handler, body)


def test_takeoff_unverifiable_raises_and_is_not_resent():
    # telemetry moves (motors on) but never reaches 20 cm: neither done nor provably not started
    def handler(stub, text):
        if text == "takeoff":
            stub.motor_s = 1
            stub.climb(10, over_s=0.2)
            return []
        return ok_to_everything(stub, text)

    def body(stub, link):
        with pytest.raises(MotionUnverified):
            link.takeoff()
        assert stub.count("takeoff") == 1

    run(handler, body, takeoff_timeout_s=1.5)


def test_emergency_does_not_wait_even_while_a_command_is_in_flight():
    release = threading.Event()

    def handler(stub, text):
        if text == "takeoff":
            return []  # hangs the takeoff until its timeout
        if text == "emergency":
            release.set()
            return []  # the EDU often does not answer
        return ok_to_everything(stub, text)

    def body(stub, link):
        t = threading.Thread(target=lambda: pytest.raises(LinkError, link.takeoff), daemon=True)
        t.start()
        while not link._cmd_lock.locked():
            pass
        link.emergency()  # the command lock is held by takeoff: emergency must not need it
        assert release.wait(2.0)
        assert link._cmd_lock.locked()  # takeoff still waiting: emergency went around it
        assert link.rc.paused
        t.join(timeout=5.0)

    run(handler, body, takeoff_timeout_s=2.0, motion_not_started_s=10.0)


def test_rc_setpoints_reach_the_wire_and_close_is_clean():
    def body(stub, link):
        link.set_rc(roll=0, pitch=0, throttle=0, yaw=30, t_setpoint=link._clock.now() + 0.0)
        import time

        for _ in range(100):
            if any(r == "rc 0 0 0 30" for r in stub.received):
                break
            time.sleep(0.02)
        assert "rc 0 0 0 30" in stub.received

    run(ok_to_everything, body)


def test_bad_commands_and_lifecycle_errors():
    def body(stub, link):
        with pytest.raises(ProtocolError):
            link.send_command("forward", 5)  # below 20 cm
        with pytest.raises(LinkError, match="has no reply"):
            link.send_command("rc", 0, 0, 0, 0)

    run(ok_to_everything, body)
    link = TelloLink(drone_ip="127.0.0.2", local_ip="127.0.0.1")
    link.close()
    with pytest.raises(LinkError, match="closed"):
        link.connect()


def test_connect_without_telemetry_fails_clearly_and_releases_ports():
    sp = free_udp_port("127.0.0.1")

    def handler(stub, text):
        return ok_to_everything(stub, text)

    with StubDrone(state_port=free_udp_port("127.0.0.1"), handler=handler) as stub:  # sends state elsewhere
        link = make_link(stub, sp, first_state_timeout_s=0.5)
        with pytest.raises(LinkError, match="no telemetry"):
            link.connect()
        # ports released: a new link can bind the same state port
        link2 = make_link(stub, sp)
        link2.state = None
        import socket

        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        s.bind(("127.0.0.1", sp))
        s.close()
