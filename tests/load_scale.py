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
    0.25 up to four times it, else 0.1 (ScaledClock's minimum): the product's own rule,
    :func:`igate.clock.speed_for_load` (``igate demo --speed auto``)."""
    from igate.clock import speed_for_load

    load = os.getloadavg()[0] if load_1min is None else load_1min
    cpus = (os.cpu_count() or 1) if n_cpu is None else n_cpu
    return speed_for_load(load_1min=load, n_cpu=cpus)


def fast_time_scale(fast: float, *, load_1min: float | None = None, n_cpu: int | None = None) -> float:
    """A speed above real time for a test that mostly waits on the emulator's real-time
    manoeuvres (a takeoff is ~3.1 s, a landing ~2.1 s of flight-model time) and judges
    only what happened in scenario seconds.  Such a test is idle most of its run, so its
    own CPU share matters little; what the speed shortens is every timeout in real time
    (at 4x a 0.5 s reply timeout leaves 125 real ms, still ~100 times a loopback round
    trip).  ``fast`` up to a load of 2 per CPU (the suite itself keeps ~2 of 2 CPUs
    busy, so "idle" is never below 1 per CPU), half of it (at least 1) up to 4 per CPU,
    real time beyond; never above ScaledClock's 4.  Measured on this 2-core host: the
    link flights passed at 4x beside load averages of 4.4-6.7, the video ones (``fast`` =
    2: 60 frames encoded and decoded per real second) at 2x beside 2.9."""
    from igate.clock import ScaledClock

    load = os.getloadavg()[0] if load_1min is None else load_1min
    cpus = (os.cpu_count() or 1) if n_cpu is None else n_cpu
    ratio = load / cpus
    speed = fast if ratio <= 2.0 else fast / 2.0 if ratio <= 4.0 else 1.0
    return min(ScaledClock.MAX_SPEED, max(1.0, speed))


def scaled_clock_for(fast: float):
    """The clock for such a test: SYSTEM_CLOCK at speed 1, else a ScaledClock shared by the
    emulator, the link and the test's own waits (``clock.sleep``, ``real_seconds``)."""
    from igate.clock import SYSTEM_CLOCK, ScaledClock

    speed = fast_time_scale(fast)
    return SYSTEM_CLOCK if speed == 1.0 else ScaledClock(speed)
