"""The clock interface injected into everything timed.

Convention (fixed once for the whole code base): **float seconds on a monotonic
time base**.  Float seconds keep arithmetic readable (``now - t_rx > 0.35``) and a
double resolves well under a microsecond for any realistic uptime (2**52 ns is
~52 days of ns resolution; at seconds scale the ulp at 1e6 s is ~0.1 ns).  Wall
time (``time.time()``) is never used for deadlines; it only appears in run
directory names and manifests.

Everything that waits takes a ``Clock`` and calls ``clock.sleep()`` so a
``ManualClock`` advances time instantly and deterministically: the product's
deterministic runs (``igate replay`` on the logged times, ``igate fly --camera FILE``
on the file's timestamps, the demo's scene steps) as well as the tests.
"""

from __future__ import annotations

import threading
import time
from typing import Callable, Protocol, runtime_checkable


@runtime_checkable
class Clock(Protocol):
    """Monotonic time in float seconds, plus a matching sleep."""

    def now(self) -> float:
        """Current monotonic time in seconds."""
        ...

    def sleep(self, duration_s: float) -> None:
        """Block (or, for a manual clock, advance) for ``duration_s`` seconds."""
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


class ManualClock:
    """A manually advanced clock: deterministic replays and file runs, and tests.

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
            raise ValueError(f"ManualClock.advance: duration_s must be >= 0, got {duration_s}")
        with self._cond:
            self._t += duration_s
            self._cond.notify_all()
            return self._t

    def set(self, t_s: float) -> None:
        with self._cond:
            if t_s < self._t:
                raise ValueError(f"ManualClock.set: time may not go backwards ({t_s} < {self._t})")
            self._t = float(t_s)
            self._cond.notify_all()

    def sleep(self, duration_s: float) -> None:
        if duration_s > 0:
            self.advance(duration_s)

    def __repr__(self) -> str:
        return f"ManualClock(t={self.now():.6f})"


SYSTEM_CLOCK = SystemClock()


class ScaledClock:
    """Monotonic time running ``speed`` times as fast as the real clock (``igate demo --speed``).

    ``now()`` is anchored to the real monotonic time at construction, so a timestamp
    taken just after creation is close to ``time.monotonic()``, and thereafter
    advances ``speed`` seconds per real second; ``sleep(d)`` blocks ``d / speed``
    real seconds.  The emulator and the host share one instance, so every time
    constant of the system (30 fps, 10 Hz RC, the 1.2 s mode hold, the 15 s
    auto-land, the 0.35 s crop freshness) keeps its value in *scaled* seconds while
    the wall-clock duration of a run divides by ``speed``.  What does not scale is
    the CPU: a stage that costs 15 ms of real time costs ``15 * speed`` scaled ms,
    so above 1.0 a slow host falls behind (the single-slot buffer drops frames) and
    the audit says whether the run still meets its claims.  Perception stage costs
    and the embedder's job cost in the run record stay in real milliseconds
    (``perf_counter``); everything taken as a difference of ``now()`` (decode cost,
    camera-to-command, frame age, transmit wait) is in scaled time.

    ``monotonic`` and ``real_sleep`` are injectable so tests check the arithmetic
    without waiting; ``origin_real`` rebuilds another process's clock (the same
    anchor gives the same time).
    """

    #: 0.1x keeps a 2-minute demo under 20 minutes; 4x gives MediaPipe ~4 real ms per
    #: scaled 16 ms, beyond which nothing of the pipeline keeps up on a 2-core host.
    MIN_SPEED = 0.1
    MAX_SPEED = 4.0

    def __init__(self, speed: float, *, monotonic: Callable[[], float] = time.monotonic,
                 real_sleep: Callable[[float], None] = time.sleep, origin_real: float | None = None) -> None:
        speed = float(speed)
        if not (self.MIN_SPEED <= speed <= self.MAX_SPEED):  # also refuses NaN
            raise ValueError(f"time scale (speed) {speed!r}: expected {self.MIN_SPEED} to {self.MAX_SPEED}")
        self.speed = speed
        self._monotonic = monotonic
        self._real_sleep = real_sleep
        self._origin_real = monotonic() if origin_real is None else float(origin_real)

    def now(self) -> float:
        return self._origin_real + (self._monotonic() - self._origin_real) * self.speed

    def sleep(self, duration_s: float) -> None:
        if duration_s > 0:
            self._real_sleep(duration_s / self.speed)

    @property
    def origin_real(self) -> float:
        """The real monotonic time at which this clock read the same as the real one."""
        return self._origin_real

    def __repr__(self) -> str:
        return f"ScaledClock(speed={self.speed})"


def speed_for_load(*, load_1min: float, n_cpu: int) -> float:
    """The time scale for a run that judges behaviour in scenario seconds on a contended host
    (``igate demo --speed auto``, and the suite's end-to-end tests): 1.0 while the 1-minute
    load average is at most the CPU count, 0.5 up to twice it, 0.25 up to four times it, else
    ScaledClock's minimum 0.1.  Why: the per-frame CPU cost does not scale with the clock, and
    dlib's ~100 ms per face must fit the 0.35 s crop freshness; measured on this 2-core host,
    the demo at speed 1 at load 6 starved its face updates to ~2 Hz and failed 4 binding claims
    (fail closed), and passed at 0.5; at load 20, 0.25 still starved the embedder."""
    if not (load_1min >= 0.0 and n_cpu >= 1):  # also refuses NaN
        raise ValueError(f"load {load_1min!r} on {n_cpu!r} CPUs: expected a load >= 0 and >= 1 CPU")
    ratio = load_1min / n_cpu
    if ratio <= 1.0:
        return 1.0
    if ratio <= 2.0:
        return 0.5
    return 0.25 if ratio <= 4.0 else ScaledClock.MIN_SPEED


def real_seconds(clock: Clock, duration_s: float) -> float:
    """How long ``duration_s`` of ``clock`` time lasts in real seconds: what a real
    blocking wait (``Event.wait``, a socket timeout) must be given."""
    speed = getattr(clock, "speed", 1.0)
    return duration_s / speed


def is_real_time(clock: Clock) -> bool:
    """True when ``clock`` follows real time (possibly scaled), so blocking primitives
    (``Event.wait``) can stand in for ``clock.sleep``; False for a ManualClock."""
    return isinstance(clock, (SystemClock, ScaledClock))


def clock_spec(clock: Clock) -> tuple:
    """How to rebuild ``clock`` in a child process (real-time clocks only).

    CLOCK_MONOTONIC is shared by the processes of one host, so a SystemClock is the
    same clock everywhere and a ScaledClock is rebuilt with the parent's origin and
    speed.  A ManualClock cannot cross a process boundary.
    """
    if isinstance(clock, ScaledClock):
        return ("scaled", clock.speed, clock.origin_real)
    if isinstance(clock, SystemClock):
        return ("system",)
    raise TypeError(f"{clock!r} cannot be shared with a child process (use the in-process thread)")


def clock_from_spec(spec: tuple) -> Clock:
    """The clock :func:`clock_spec` described (in the child)."""
    if spec[0] == "scaled":
        return ScaledClock(spec[1], origin_real=spec[2])  # the parent's anchor: the same time
    if spec[0] == "system":
        return SYSTEM_CLOCK
    raise ValueError(f"clock spec {spec!r}: expected ('system',) or ('scaled', speed, origin_real)")
