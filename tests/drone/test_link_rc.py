"""RC sender units on a ManualClock: rate, deadline pacing, TTL, suppression, pause."""

from __future__ import annotations

import pytest

from igate.clock import ManualClock, SystemClock
from igate.config import load_config
from igate.drone.rc import DeadlinePacer, RcError, RcSender, RcSetpoint


class Wire:
    def __init__(self, clock=None, cost_s: float = 0.0):
        self.sent: list[tuple[float, str]] = []
        self.clock = clock
        self.cost_s = cost_s

    def __call__(self, text: str) -> None:
        self.sent.append((self.clock.now() if self.clock else 0.0, text))
        if self.cost_s and self.clock:
            self.clock.advance(self.cost_s)


def make(clk: ManualClock, **kw):
    w = Wire(clk)
    return RcSender(w, clock=clk, **kw), w


def test_ten_sends_per_simulated_second_for_a_minute():
    clk = ManualClock(0.0)
    s, w = make(clk, rate_hz=10.0)
    s.run_until(60.0 - 1e-6)  # stop just before the boundary tick
    per_second = [sum(1 for t, _ in w.sent if k <= t < k + 1) for k in range(60)]
    assert per_second == [10] * 60
    # on the grid: no drift after 600 sends
    assert w.sent[-1][0] == pytest.approx(59.9, abs=1e-6)


def test_slow_tick_borrows_from_the_next_without_drift():
    clk = ManualClock(0.0)
    w = Wire(clk)
    s = RcSender(w, clock=clk, rate_hz=10.0)
    s.run_until(0.25)  # ticks at 0.0, 0.1, 0.2
    w.cost_s = 0.15  # one transmit takes 1.5 periods
    s.run_until(0.35)  # tick at 0.3 ends at 0.45
    w.cost_s = 0.0
    s.run_until(1.0 - 1e-6)
    times = [round(t, 6) for t, _ in w.sent]
    # 0.4 is late (sent at 0.45, at once), then back on the grid: 0.5, 0.6 ...
    assert times == [0.0, 0.1, 0.2, 0.3, 0.45, 0.5, 0.6, 0.7, 0.8, 0.9]
    assert s.records[4].late_s == pytest.approx(0.05)


def test_stall_longer_than_a_period_skips_instead_of_bursting():
    p = DeadlinePacer(0.1, start_s=0.0)
    p.advance(0.0)  # tick at 0 done
    assert p.deadline_s == pytest.approx(0.1)
    p.advance(0.75)  # the tick due at 0.1 finished at 0.75 (stall)
    # one immediate tick (deadline 0.7 <= now), then the grid again — not six catch-up sends
    assert p.deadline_s == pytest.approx(0.7) and p.due(0.75)
    assert p.skipped == 5
    p.advance(0.751)
    assert p.deadline_s == pytest.approx(0.8)


def test_fresh_setpoint_is_sent_and_recorded():
    clk = ManualClock(10.0)
    s, w = make(clk)
    s.set_setpoint(roll=0, pitch=65, throttle=0, yaw=-13, t_setpoint=10.0)
    rec = s.tick(10.05)
    assert w.sent[-1][1] == "rc 0 65 0 -13"
    assert rec.sent == rec.commanded == (0, 65, 0, -13)
    assert rec.t_setpoint == 10.0 and not rec.ttl_zeroed and not rec.suppressed


def test_ttl_zeroes_a_stale_setpoint():
    clk = ManualClock(0.0)
    s, w = make(clk, rate_hz=10.0, ttl_s=0.25)  # off the 0.1 s grid: no float tie at the boundary
    s.set_setpoint(roll=10, pitch=20, throttle=30, yaw=40, t_setpoint=0.0)
    s.run_until(1.0 - 1e-6)  # the producer stalls after t=0
    texts = [t for _, t in w.sent]
    # sends at 0.0, 0.1, 0.2 are within the TTL, from 0.3 on zeros
    assert texts[:3] == ["rc 10 20 30 40"] * 3
    assert texts[3:] == ["rc 0 0 0 0"] * 7
    zeroed = [r for r in s.records if r.ttl_zeroed]
    assert len(zeroed) == 7 and all(r.commanded == (10, 20, 30, 40) for r in zeroed)
    assert s.ttl_zeroed == 7
    # a fresh setpoint restores transmission
    s.set_setpoint(roll=1, pitch=2, throttle=3, yaw=4, t_setpoint=clk.now())
    assert s.tick(clk.now()).sent == (1, 2, 3, 4)


def test_future_stamped_setpoint_is_treated_as_expired():
    clk = ManualClock(0.0)
    s, _ = make(clk)
    s.set_setpoint(roll=0, pitch=50, throttle=0, yaw=0, t_setpoint=5.0)  # clock bug upstream
    assert s.tick(0.0).sent == (0, 0, 0, 0)


def test_suppression_zeroes_the_wire_but_not_the_record():
    clk = ManualClock(0.0)
    s, w = make(clk)
    s.set_setpoint(roll=0, pitch=65, throttle=0, yaw=0, t_setpoint=0.0)
    s.suppress_transmit(True)
    rec = s.tick(0.0)
    assert w.sent[-1][1] == "rc 0 0 0 0"
    assert rec.sent == (0, 0, 0, 0) and rec.commanded == (0, 65, 0, 0) and rec.suppressed
    s.suppress_transmit(False)
    assert s.tick(0.01).sent == (0, 65, 0, 0)
    # the predicate form of the hook
    lock = {"on": True}
    s2, w2 = make(clk)
    s2._suppressor = lambda: lock["on"]
    s2.set_setpoint(roll=0, pitch=0, throttle=0, yaw=30, t_setpoint=0.0)
    assert s2.tick(0.0).sent == (0, 0, 0, 0)
    lock["on"] = False
    assert s2.tick(0.0).sent == (0, 0, 0, 30)


def test_no_setpoint_sends_zeros_as_keepalive():
    clk = ManualClock(0.0)
    s, w = make(clk)
    s.run_until(15.0 - 1e-6)
    assert len(w.sent) == 150 and {t for _, t in w.sent} == {"rc 0 0 0 0"}
    assert s.records[0].t_setpoint is None and not s.records[0].ttl_zeroed


def test_pause_sends_nothing_and_resume_continues():
    clk = ManualClock(0.0)
    s, w = make(clk)
    s.pause()
    s.run_until(1.0 - 1e-6)
    assert w.sent == []
    s.resume()
    s.run_until(2.0 - 1e-6)
    assert len(w.sent) == 10


def test_invalid_setpoints_raise_clear_errors():
    clk = ManualClock(0.0)
    s, _ = make(clk)
    with pytest.raises(RcError, match="pitch must be an int in -100..100, got 101"):
        s.set_setpoint(roll=0, pitch=101, throttle=0, yaw=0, t_setpoint=0.0)
    with pytest.raises(RcError, match="yaw must be an int"):
        RcSetpoint(0, 0, 0, 1.5, 0.0)  # type: ignore[arg-type]
    with pytest.raises(ValueError):
        RcSender(lambda t: None, rate_hz=0)


def test_transmit_errors_are_counted_and_the_tick_still_recorded():
    clk = ManualClock(0.0)

    def broken(text: str) -> None:
        raise OSError("network unreachable")

    s = RcSender(broken, clock=clk)
    assert s.tick(0.0) is not None
    assert s.transmit_errors == 1 and s.sends == 1


def test_from_config_takes_rate_and_ttl():
    cfg = load_config(overrides=["control.rc_rate_hz=20", "link.rc_ttl_s=0.5"])
    s = RcSender.from_config(cfg, lambda t: None, clock=ManualClock())
    assert s.rate_hz == 20 and s.ttl_s == 0.5


def test_thread_runs_and_stops_promptly_on_the_real_clock():
    # bounded real-time check of the thread wiring (no rate assertion: speed belongs in bench/)
    import threading

    got = threading.Event()
    s = RcSender(lambda t: got.set(), clock=SystemClock(), rate_hz=50.0)
    s.start(gil_switch_interval_s=0.002)
    try:
        assert got.wait(5.0)
    finally:
        s.stop(join_timeout_s=2.0)
    assert not s.running
    import sys

    assert sys.getswitchinterval() == pytest.approx(0.005)  # restored
