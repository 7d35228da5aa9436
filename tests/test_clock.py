from __future__ import annotations

import threading

import pytest

from igate.clock import Clock, ManualClock, SystemClock, ScaledClock, is_real_time, real_seconds


def test_manual_clock_advances_and_sleep_is_instant() -> None:
    c = ManualClock(start_s=5.0)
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


def test_manual_clock_is_thread_safe() -> None:
    c = ManualClock(start_s=0.0)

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


class _RealTime:
    """A stand-in for time.monotonic/time.sleep: sleeping advances it, nothing waits."""

    def __init__(self, t: float = 500.0) -> None:
        self.t = t
        self.slept: list[float] = []

    def monotonic(self) -> float:
        return self.t

    def sleep(self, d: float) -> None:
        self.slept.append(d)
        self.t += d


@pytest.mark.parametrize("speed", [0.1, 0.5, 2.0, 4.0])
def test_scaled_clock_runs_speed_times_real_time(speed: float) -> None:
    rt = _RealTime()
    c = ScaledClock(speed, monotonic=rt.monotonic, real_sleep=rt.sleep)
    assert isinstance(c, Clock) and is_real_time(c)
    t0 = c.now()
    assert t0 == pytest.approx(500.0)  # anchored to the real monotonic time at creation
    rt.t += 1.0  # one real second
    assert c.now() - t0 == pytest.approx(speed)
    c.sleep(1.0)  # one scaled second lasts 1/speed real seconds
    assert rt.slept[-1] == pytest.approx(1.0 / speed)
    assert c.now() - t0 == pytest.approx(speed + 1.0)
    assert real_seconds(c, 0.3) == pytest.approx(0.3 / speed)
    c.sleep(0.0)
    c.sleep(-1.0)
    assert len(rt.slept) == 1  # no sleep for non-positive durations


@pytest.mark.parametrize("bad", [0.0, 0.05, 4.5, -1.0, float("nan"), float("inf")])
def test_scaled_clock_refuses_speeds_outside_its_range(bad: float) -> None:
    with pytest.raises(ValueError, match="time scale"):
        ScaledClock(bad)


def test_real_seconds_and_is_real_time_for_the_other_clocks() -> None:
    assert real_seconds(SystemClock(), 0.25) == 0.25
    assert real_seconds(ManualClock(), 0.25) == 0.25
    assert is_real_time(SystemClock()) and not is_real_time(ManualClock())


@pytest.mark.parametrize("load, cpus, speed", [(0.3, 2, 1.0), (2.0, 2, 1.0), (2.1, 2, 0.5), (4.0, 2, 0.5),
                                               (6.0, 2, 0.25), (8.1, 2, 0.1), (30.0, 8, 0.25), (0.0, 1, 1.0)])
def test_speed_for_load_steps_down_with_the_load_per_cpu(load: float, cpus: int, speed: float) -> None:
    from igate.clock import speed_for_load

    assert speed_for_load(load_1min=load, n_cpu=cpus) == speed


@pytest.mark.parametrize("load, cpus", [(float("nan"), 2), (-1.0, 2), (1.0, 0)])
def test_speed_for_load_refuses_nonsense(load: float, cpus: int) -> None:
    from igate.clock import speed_for_load

    with pytest.raises(ValueError, match="expected a load"):
        speed_for_load(load_1min=load, n_cpu=cpus)
