from __future__ import annotations

import threading

import pytest

from igate.clock import Clock, FakeClock, SystemClock


def test_fake_clock_advances_and_sleep_is_instant() -> None:
    c = FakeClock(start_s=5.0)
    assert isinstance(c, Clock)
    assert c.now() == 5.0
    c.sleep(0.25)
    assert c.now() == pytest.approx(5.25)
    c.advance(1.0)
    assert c.now() == pytest.approx(6.25)
    with pytest.raises(ValueError):
        c.advance(-1)
    with pytest.raises(ValueError):
        c.set(1.0)


def test_fake_clock_is_thread_safe() -> None:
    c = FakeClock(start_s=0.0)

    def work() -> None:
        for _ in range(1000):
            c.advance(0.001)

    ts = [threading.Thread(target=work) for _ in range(4)]
    for t in ts:
        t.start()
    for t in ts:
        t.join()
    assert c.now() == pytest.approx(4.0)


def test_system_clock_is_monotonic() -> None:
    c = SystemClock()
    assert isinstance(c, Clock)
    a = c.now()
    b = c.now()
    assert b >= a
