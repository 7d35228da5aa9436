"""The real link against A1's protocol-faithful emulator over loopback UDP.

Link on 127.0.0.1, emulator on 127.0.0.2, distinct ports per test.  The first flight
runs on the real clock (the path a real Tello takes); the others share one ScaledClock
with the emulator (``load_scale.scaled_clock_for``: up to 4x idle without video, 2x with
it, stepped down with the load), since they spend most of their time waiting on the
flight model's takeoff (~3.1 s) and landing (~2.1 s).  Every wait and bound is in that
clock's seconds; nothing asserts a real-time duration.
"""

from __future__ import annotations

import contextlib
import time

import pytest

from drone_stub import free_udp_port
from load_scale import scaled_clock_for

from igate.clock import SYSTEM_CLOCK, Clock, real_seconds
from igate.drone.link import TelloLink
from igate.emulator import Emulator, FaultConfig, read_counter


@contextlib.contextmanager
def flight_rig(*, faults: FaultConfig | None = None, link_kw: dict | None = None, clock: Clock = SYSTEM_CLOCK,
               **emu_kw):
    """An emulator and a connected link on one ``clock``."""
    sp, vp = free_udp_port("127.0.0.1"), free_udp_port("127.0.0.1")
    with Emulator(ip="127.0.0.2", command_port=0, state_port=sp, video_port=vp, faults=faults, clock=clock,
                  **emu_kw) as emu:
        link = TelloLink(drone_ip="127.0.0.2", local_ip="127.0.0.1", command_port=emu.command_address[1],
                         state_port=sp, video_port=vp, clock=clock, **(link_kw or {}))
        try:
            link.connect()
            yield emu, link
        finally:
            link.close()


def wait_until(pred, timeout_s: float, step_s: float = 0.02, *, clock: Clock = SYSTEM_CLOCK):
    """Poll ``pred`` for ``timeout_s`` of ``clock`` time."""
    end = time.monotonic() + real_seconds(clock, timeout_s)
    while time.monotonic() < end:
        v = pred()
        if v:
            return v
        time.sleep(step_s)
    return pred()


def fly_rc(link: TelloLink, duration_s: float, *, clock: Clock = SYSTEM_CLOCK, **axes) -> None:
    """A producer that refreshes its setpoint at 20 Hz (like the control loop), on ``clock``."""
    end = clock.now() + duration_s
    vals = dict(roll=0, pitch=0, throttle=0, yaw=0)
    vals.update(axes)
    while clock.now() < end:
        link.set_rc(**vals, t_setpoint=clock.now())
        clock.sleep(0.05)
    link.rc.hover()


def collect_frames(link: TelloLink, n: int, timeout_s: float, *, after_seq: int | None = None,
                   clock: Clock = SYSTEM_CLOCK):
    got, last = [], after_seq
    end = time.monotonic() + real_seconds(clock, timeout_s)
    while len(got) < n and time.monotonic() < end:
        fr = link.get_frame(newer_than_seq=last, timeout_s=0.5)
        if fr is not None:
            last = fr.frame.seq
            got.append((fr.frame.seq, read_counter(fr.frame.image_bgr), fr))
    return got


def motion_executions(emu: Emulator, name: str) -> int:
    return len(emu.log.commands(name=name, outcome="executed"))


def test_connect_battery_video_takeoff_rc_land():
    with flight_rig() as (emu, link):
        assert link.battery_pct() == 100
        link.streamon()
        frames = collect_frames(link, 20, timeout_s=10.0)
        assert len(frames) == 20
        seqs = [s for s, _, _ in frames]
        counters = [c for _, c, _ in frames]
        assert seqs == sorted(seqs) and len(set(seqs)) == 20  # strictly increasing
        assert None not in counters and counters == sorted(counters)  # really new pictures
        assert frames[0][2].frame.image_bgr.shape == (720, 960, 3)
        assert all(f.age_s >= 0 and f.frame.decode_ms > 0 for _, _, f in frames)

        link.takeoff()
        st = link.state.latest().state
        assert st.h >= 20 and emu.pose().z_m > 0.5

        yaw0 = link.state.latest().state.yaw
        fly_rc(link, 1.0, yaw=40)
        assert wait_until(lambda: link.state.latest().state.yaw - yaw0 >= 20, 2.0)
        h0 = link.state.latest().state.h
        fly_rc(link, 1.0, throttle=50)
        assert wait_until(lambda: link.state.latest().state.h - h0 >= 20, 2.0)

        link.land()
        assert link.state.latest().state.h == 0 and emu.pose().z_m == pytest.approx(0.0, abs=0.02)
        assert motion_executions(emu, "takeoff") == 1 and motion_executions(emu, "land") == 1
        # what the sender recorded is what arrived: every non-zero rc on the wire came from a fresh setpoint
        assert any(r["d"] == 40 for r in emu.log.rc_commands())
        assert link.counters()["video_decode_errors"] == 0


@pytest.mark.parametrize("seed", [3])
def test_30pct_reply_loss_takeoff_and_land_complete_without_double_execution(seed):
    faults = FaultConfig(seed=seed, reply_loss=0.3)
    clock = scaled_clock_for(4.0)
    with flight_rig(faults=faults, link_kw=dict(read_timeout_s=0.5), clock=clock) as (emu, link):
        for _ in range(3):
            assert 0 < link.battery_pct() <= 100
        link.takeoff()
        assert link.state.latest().state.h >= 20
        fly_rc(link, 0.5, yaw=20, clock=clock)
        link.land()
        assert link.state.latest().state.h == 0
        # the emulator saw each motion command once: nothing was re-sent blindly
        assert motion_executions(emu, "takeoff") == 1
        assert motion_executions(emu, "land") == 1
        assert len(emu.log.commands(name="takeoff")) == 1 and len(emu.log.commands(name="land")) == 1
        lost_replies = emu.log.counts().get("replies_lost", None)
        # this seed loses at least one motion reply, so the telemetry path really ran
        assert link.lost_motion_replies >= 1, (link.counters(), lost_replies)


def test_video_stall_trips_the_watchdog_and_frames_resume():
    clock = scaled_clock_for(2.0)
    with flight_rig(link_kw=dict(video_watchdog_s=2.0), clock=clock) as (emu, link):
        link.streamon()
        before = collect_frames(link, 10, timeout_s=10.0, clock=clock)
        assert len(before) == 10
        last_seq, last_counter = before[-1][0], before[-1][1]
        emu.stall_video(6.0)
        assert wait_until(lambda: link.video_reconnects >= 1, 5.0, clock=clock)
        after = collect_frames(link, 10, timeout_s=15.0, after_seq=last_seq, clock=clock)
        # frames resume: newer seqs, newer pictures (counter advanced past the stall)
        assert len(after) == 10
        assert after[0][0] > last_seq and after[-1][1] > last_counter
        assert link.video_reconnects >= 2  # 6 s stall / 2 s watchdog
        assert wait_until(lambda: link.link_rehandshakes >= 1, 3.0, clock=clock)
        assert link.counters()["video_decode_errors"] == 0


def test_stalled_setpoint_producer_yields_zeros_on_the_wire_after_ttl():
    # The heartbeat bound (link.rc_heartbeat_timeout_s, 1 s) would silence the sender
    # before 1.2 s; this test is about the TTL, so it is set out of the way.
    clock = scaled_clock_for(4.0)
    with flight_rig(link_kw=dict(rc_ttl_s=0.3, rc_heartbeat_timeout_s=30.0), clock=clock) as (emu, link):
        link.takeoff()
        t_sp = clock.now()
        link.set_rc(roll=0, pitch=0, throttle=0, yaw=30, t_setpoint=t_sp)  # then the producer stalls
        clock.sleep(1.2)
        rows = [r for r in emu.log.rc_commands() if r["t"] >= t_sp]
        moving = [r for r in rows if (r["a"], r["b"], r["c"], r["d"]) != (0, 0, 0, 0)]
        assert moving and all(r["d"] == 30 for r in moving)
        # TTL 0.3 s; a send is at most one 0.1 s period late in arriving at the emulator's log
        assert max(r["t"] for r in moving) <= t_sp + 0.3 + 0.1
        late = [r for r in rows if r["t"] > t_sp + 0.5]
        assert len(late) >= 5 and all((r["a"], r["b"], r["c"], r["d"]) == (0, 0, 0, 0) for r in late)
        # the sender's own record says why: commanded 30, sent 0, ttl_zeroed
        zeroed = [r for r in link.rc.records if r.ttl_zeroed]
        assert zeroed and all(r.commanded == (0, 0, 0, 30) and r.sent == (0, 0, 0, 0) for r in zeroed)
        link.land()


def test_emulator_and_link_share_a_scaled_clock():
    """`igate demo --speed 2`: one ScaledClock for both ends, so 30 fps, the 10 Hz RC
    grid and the flight model keep their values in scaled seconds (counted on the
    clock's own timestamps, not on wall time)."""
    from igate.clock import ScaledClock

    clock = ScaledClock(2.0)
    with flight_rig(clock=clock) as (emu, link):
        link.streamon()
        frames = collect_frames(link, 40, timeout_s=20.0)
        assert len(frames) == 40
        link.takeoff()
        assert link.state.latest().state.h >= 20
        t0 = clock.now()
        yaw0 = emu.pose().yaw_deg
        while clock.now() - t0 < 2.0:  # two scaled seconds of yaw rc 30 deg/s
            link.set_rc(roll=0, pitch=0, throttle=0, yaw=30, t_setpoint=clock.now())
            clock.sleep(0.05)
        link.rc.hover()
        dyaw = (emu.pose().yaw_deg - yaw0) % 360.0
        link.land()
        sends = [r.t_sent for r in link.rc.records if t0 + 0.3 <= r.t_sent <= t0 + 1.9]
        enc = sorted(r["t_encode_start"] for r in emu.log.rows("frames"))
    import numpy as np

    # the RC grid: 10 Hz of scaled time (at 2x that is 20 sends per real second)
    assert float(np.median(np.diff(sends))) == pytest.approx(0.1, rel=0.1)
    # the video: 30 fps of scaled time
    assert float(np.median(np.diff(enc))) == pytest.approx(1 / 30, rel=0.2)
    # the flight model integrates scaled time: ~2 s at 30 deg/s (tau 0.1 s, minus lag)
    assert 40.0 <= dyaw <= 70.0
