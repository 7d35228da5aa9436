"""The time scale a behaviour-judging end-to-end test runs at, from the machine's load.

The demo and the people timeline judge behaviour in scenario seconds (the gate opens,
the sweep lasts 28 s, a gesture moves the aircraft).  Their CPU cost does not scale:
dlib's ~100 ms per face must fit the 0.35 s crop freshness, and beside other work (load
average 6-11 on the 2 cores, issue 18) the embedder starved and the gate failed closed.
So these tests run on one ``igate.clock.ScaledClock`` shared by emulator and host at a
speed below 1 when the machine is contended: every time constant keeps its value in
scenario seconds (what is asserted does not change), the run gets 1/speed real seconds
per scenario second.  The speed steps down with the 1-minute load average per CPU (a
rough share of the CPU a process gets): at load 20 on 2 cores (what eight helpers make
here) 0.25 still starved the embedder (the people timeline's gate never opened in 20
scenario s), so the last step is ScaledClock's minimum, 0.1.  Cost: the run's wall time
divides by the speed (x1 idle, x2, x4 or x10 under load).
"""

from __future__ import annotations

import os


def load_time_scale(*, load_1min: float | None = None, n_cpu: int | None = None) -> float:
    """1.0 when the 1-minute load average is at most the CPU count, 0.5 up to twice it,
    0.25 up to four times it, else 0.1 (ScaledClock's minimum)."""
    load = os.getloadavg()[0] if load_1min is None else load_1min
    cpus = (os.cpu_count() or 1) if n_cpu is None else n_cpu
    ratio = load / cpus
    if ratio <= 1.0:
        return 1.0
    if ratio <= 2.0:
        return 0.5
    return 0.25 if ratio <= 4.0 else 0.1


def fast_time_scale(fast: float, *, load_1min: float | None = None, n_cpu: int | None = None) -> float:
    """A speed above real time for a test that mostly waits on the emulator's real-time
    manoeuvres (a takeoff is ~3.1 s, a landing ~2.1 s of flight-model time) and judges
    only what happened in scenario seconds: ``fast`` on an idle machine, stepped down with
    the load like :func:`load_time_scale` (``fast * load_time_scale()``), never below 1
    (real time, what these tests ran at before, beside load averages of 3-5 on 2 cores)
    nor above ScaledClock's 4.  At 4x a reply timeout of 1 s leaves 250 real ms, hundreds
    of times a loopback round trip.  With ``fast`` = 4: 4x idle, 2x up to a load of 2 per
    CPU, 1x beyond; with ``fast`` = 2 (video: 60 encoded and decoded frames per real
    second): 2x idle, 1x beyond."""
    from igate.clock import ScaledClock

    speed = fast * load_time_scale(load_1min=load_1min, n_cpu=n_cpu)
    return min(ScaledClock.MAX_SPEED, max(1.0, speed))


def scaled_clock_for(fast: float):
    """The clock for such a test: SYSTEM_CLOCK at speed 1, else a ScaledClock shared by the
    emulator, the link and the test's own waits (``clock.sleep``, ``real_seconds``)."""
    from igate.clock import SYSTEM_CLOCK, ScaledClock

    speed = fast_time_scale(fast)
    return SYSTEM_CLOCK if speed == 1.0 else ScaledClock(speed)
