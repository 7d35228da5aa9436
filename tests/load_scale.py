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
