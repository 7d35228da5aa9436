"""The frame contract: what every camera hands the flight step (issue 15.3).

One module, imported by the drone's video path, the file and webcam sources,
perception and the runtime, so none of them owns it:

* :class:`Frame` — one decoded image with its ``seq`` (increasing per source, never
  reused), arrival time ``t_rx`` and decoder cost;
* :class:`FrameRead` — what a consumer gets: the frame, its age at hand-out and the
  hand-out time ``t_consumed``;
* :class:`LatestFrameBuffer` — the depth-1 buffer between a producer thread and the
  consumer (a newer frame replaces an unconsumed one: staleness is bounded);
* :class:`FrameSource` — the lifecycle every source implements: ``start()``,
  ``stop()`` (idempotent; ``close()`` is the same), ``with source:``, ``get()`` and
  ``exhausted``.  Implementations: :class:`igate.drone.source.DroneFrameSource`
  (the link's video), :class:`igate.camera.file.VideoFileSource`,
  :class:`igate.camera.webcam.WebcamSource`, and :class:`ScriptedFrameSource`
  (given frames; tests and replays).  ``tests/test_frames_contract.py`` runs one
  contract suite against them, the drone's on the real link to the emulator.

The rules of ``get(newer_than_seq=s, timeout_s=t)``: a frame with ``seq > s`` (any
frame if ``s`` is None) or None once ``t`` seconds of clock time passed; the
frame's ``t_rx <= t_consumed`` and ``age_s == t_consumed - t_rx``; after ``stop()``
it returns None without waiting.  Times are on the source's injected clock.
"""

from __future__ import annotations

import threading
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from igate.clock import SYSTEM_CLOCK, Clock, real_seconds


@dataclass(frozen=True, slots=True)
class Frame:
    """One decoded video frame as handed out by the latest-frame buffer."""

    seq: int  # monotonically increasing per link (never reused, even across decoder reopens)
    image_bgr: np.ndarray  # H x W x 3 uint8, BGR (OpenCV order)
    t_rx: float  # arrival of the last datagram of this frame
    t_decoded: float  # when decoding finished
    decode_ms: float  # decoder cost for this frame

    @property
    def height_px(self) -> int:
        return int(self.image_bgr.shape[0])

    @property
    def width_px(self) -> int:
        return int(self.image_bgr.shape[1])


@dataclass(frozen=True, slots=True)
class FrameRead:
    """What the consumer gets: the newest frame and how old it was when handed out."""

    frame: Frame
    age_s: float  # now - frame.t_rx at hand-out
    t_consumed: float


class LatestFrameBuffer:
    """Single-slot (depth 1) frame buffer: a newer frame replaces an unconsumed one.

    Bounding the depth to one bounds staleness: the consumer always gets the newest
    decoded frame, never a backlog.  Thread-safe.
    """

    def __init__(self, *, clock: Clock = SYSTEM_CLOCK) -> None:
        self._clock = clock
        self._cond = threading.Condition()
        self._frame: Frame | None = None
        self._consumed = True
        self.frames_put = 0
        self.frames_taken = 0
        self.frames_dropped = 0  # overwritten before anyone consumed them

    def put(self, frame: Frame) -> None:
        with self._cond:
            if self._frame is not None and not self._consumed:
                self.frames_dropped += 1
            self._frame = frame
            self._consumed = False
            self.frames_put += 1
            self._cond.notify_all()

    def peek(self) -> Frame | None:
        """The newest frame without consuming it (may be one already handed out)."""
        with self._cond:
            return self._frame

    def get(self, *, newer_than_seq: int | None = None, timeout_s: float = 0.0) -> FrameRead | None:
        """The newest frame if its seq is > ``newer_than_seq`` (any frame if None).

        Waits up to ``timeout_s`` of clock time (real seconds divided by a scaled
        clock's speed) for one (0 = do not wait) and returns None if there is none.
        Marks the frame consumed.
        """

        def ready() -> bool:
            return self._frame is not None and (newer_than_seq is None or self._frame.seq > newer_than_seq)

        with self._cond:
            if not ready() and timeout_s > 0:
                self._cond.wait_for(ready, timeout=real_seconds(self._clock, timeout_s))
            if not ready():
                return None
            frame = self._frame
            assert frame is not None
            if not self._consumed:
                self.frames_taken += 1
            self._consumed = True
        now = self._clock.now()
        return FrameRead(frame, now - frame.t_rx, now)

    def clear(self) -> None:
        with self._cond:
            self._frame = None
            self._consumed = True


@runtime_checkable
class FrameSource(Protocol):
    """A camera as the flight step sees it (see the module docstring for the rules)."""

    def start(self) -> None: ...

    def stop(self) -> None: ...

    def get(self, *, newer_than_seq: int | None = None, timeout_s: float = 0.0) -> FrameRead | None: ...

    @property
    def exhausted(self) -> bool: ...

    def __enter__(self) -> "FrameSource": ...

    def __exit__(self, *exc: object) -> None: ...


class SourceLifecycle:
    """``with source:``, ``close()`` as ``stop()``: the shared half of the lifecycle."""

    def start(self) -> None:  # pragma: no cover - overridden
        raise NotImplementedError

    def stop(self) -> None:  # pragma: no cover - overridden
        raise NotImplementedError

    def close(self) -> None:
        self.stop()

    def __enter__(self):
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()


class ScriptedFrameSource(SourceLifecycle):
    """Given frames, handed out in order, each once, with their recorded consumption times.

    ``items`` are ``(frame, t_consumed)`` pairs (``t_consumed >= frame.t_rx``); the
    clock is not moved (a replay sets it itself).  Exhausted after the last one.
    """

    def __init__(self, items: Iterable[tuple[Frame, float]]) -> None:
        self._items = iter(items)
        self._next: tuple[Frame, float] | None = None
        self._started = False
        self._stopped = False
        self._done = False
        self.frames_read = 0

    def start(self) -> None:
        self._started = True
        self._stopped = False
        self._fill()

    def stop(self) -> None:
        self._stopped = True

    def _fill(self) -> None:
        if self._next is None and not self._done:
            self._next = next(self._items, None)
            self._done = self._next is None

    @property
    def exhausted(self) -> bool:
        return self._started and self._done and self._next is None

    def get(self, *, newer_than_seq: int | None = None, timeout_s: float = 0.0) -> FrameRead | None:
        if not self._started or self._stopped:
            return None
        while self._next is not None and newer_than_seq is not None and self._next[0].seq <= newer_than_seq:
            self._next = None
            self._fill()
        if self._next is None:
            return None
        frame, t = self._next
        self._next = None
        self._fill()
        self.frames_read += 1
        return FrameRead(frame, t - frame.t_rx, t)
