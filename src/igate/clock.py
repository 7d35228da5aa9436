"""The clock interface injected into everything timed.

Convention (fixed once for the whole code base): **float seconds on a monotonic
time base**.  Float seconds keep arithmetic readable (``now - t_rx > 0.35``) and a
double resolves well under a microsecond for any realistic uptime (2**52 ns is
~52 days of ns resolution; at seconds scale the ulp at 1e6 s is ~0.1 ns).  Wall
time (``time.time()``) is never used for deadlines; it only appears in run
directory names and manifests.

Everything that waits takes a ``Clock`` and calls ``clock.sleep()`` so a
``FakeClock`` lets tests advance time instantly and deterministically.
"""

from __future__ import annotations

import threading
import time
from typing import Protocol, runtime_checkable


@runtime_checkable
class Clock(Protocol):
    """Monotonic time in float seconds, plus a matching sleep."""

    def now(self) -> float:
        """Current monotonic time in seconds."""
        ...

    def sleep(self, duration_s: float) -> None:
        """Block (or, for a fake clock, advance) for ``duration_s`` seconds."""
        ...


class SystemClock:
    """The real clock: ``time.monotonic()`` seconds.

    ``time.monotonic`` is CLOCK_MONOTONIC on Linux, the same base ``perf_counter``
    uses, so timestamps taken in different threads (and, on Linux, different
    processes on one host) are directly comparable.
    """

    def now(self) -> float:
        return time.monotonic()

    def sleep(self, duration_s: float) -> None:
        if duration_s > 0:
            time.sleep(duration_s)

    def __repr__(self) -> str:
        return "SystemClock()"


class FakeClock:
    """A manually advanced clock for tests.

    ``sleep`` advances time instead of blocking, so code under test that paces
    itself with ``clock.sleep`` runs instantly.  ``advance`` moves time forward
    from the test.  Thread-safe: several threads may read and advance it.
    """

    def __init__(self, start_s: float = 1000.0) -> None:
        # Start away from zero so code that treats 0.0 as "never" is exercised.
        self._t = float(start_s)
        self._lock = threading.Lock()
        self._cond = threading.Condition(self._lock)

    def now(self) -> float:
        with self._lock:
            return self._t

    def advance(self, duration_s: float) -> float:
        if duration_s < 0:
            raise ValueError(f"FakeClock.advance: duration_s must be >= 0, got {duration_s}")
        with self._cond:
            self._t += duration_s
            self._cond.notify_all()
            return self._t

    def set(self, t_s: float) -> None:
        with self._cond:
            if t_s < self._t:
                raise ValueError(f"FakeClock.set: time may not go backwards ({t_s} < {self._t})")
            self._t = float(t_s)
            self._cond.notify_all()

    def sleep(self, duration_s: float) -> None:
        if duration_s > 0:
            self.advance(duration_s)

    def __repr__(self) -> str:
        return f"FakeClock(t={self.now():.6f})"


SYSTEM_CLOCK = SystemClock()
