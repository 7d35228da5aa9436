"""A video file as a frame source.

Two pacing modes:

- **deterministic** (default): the file's own timestamps drive the injected
  ``ManualClock``.  ``get()`` advances the clock to the next frame's presentation
  time when that falls inside the caller's wait, and returns every frame exactly
  once (no drops), so a replay is reproducible and runs as fast as the pipeline.
  ``t_rx`` is the presentation time; frame age at consumption is therefore 0.
- **realtime** (``--realtime``): a thread decodes at the file's frame rate on the
  system clock into a single-slot latest-frame buffer, exactly like the drone's
  video path (frames may be dropped when the consumer is slower).
"""

from __future__ import annotations

import threading
from fractions import Fraction
from pathlib import Path
from typing import Iterator

import numpy as np

from igate.clock import SYSTEM_CLOCK, Clock, ManualClock
from igate.errors import UserError
from igate.frames import Frame, FrameRead, LatestFrameBuffer, SourceLifecycle


class VideoFileError(UserError):
    """A video file that cannot be opened or decoded."""


def _open(path: Path):  # -> av.container.InputContainer
    import av

    if not path.is_file():
        raise VideoFileError(f"video file {str(path)!r} does not exist")
    try:
        container = av.open(str(path))
    except (av.error.FFmpegError, OSError) as e:  # type: ignore[attr-defined]
        raise VideoFileError(f"video file {str(path)!r} cannot be opened as video: {e}") from None
    if not container.streams.video:
        container.close()
        raise VideoFileError(f"video file {str(path)!r} has no video stream")
    return container


def check_video_file(path: str | Path) -> None:
    """Raise :class:`VideoFileError` unless ``path`` opens and decodes at least one frame
    (one frame's cost: callers check before they create anything, e.g. a run directory)."""
    frames = iter_video_frames(path)
    try:
        next(frames)
    except StopIteration:  # pragma: no cover - iter_video_frames raises on zero frames
        raise VideoFileError(f"video file {str(path)!r} contains no decodable video frame") from None
    finally:
        frames.close()


def iter_video_frames(path: str | Path) -> Iterator[tuple[float, np.ndarray]]:
    """(presentation time in s from the start, BGR image) for every decodable frame.

    Raises :class:`VideoFileError` when the file cannot be opened or yields no
    frame at all; a corrupt packet in the middle is skipped (counted by callers
    via the gap in frames), as a player would.
    """
    import av

    p = Path(path)
    container = _open(p)
    stream = container.streams.video[0]
    stream.thread_type = "AUTO"
    rate = stream.average_rate or Fraction(25, 1)
    n = 0
    t0: float | None = None
    try:
        try:
            for frame in container.decode(stream):
                if frame.pts is not None and frame.time_base is not None:
                    t = float(frame.pts * frame.time_base)
                else:
                    t = n / float(rate)
                if t0 is None:
                    t0 = t
                n += 1
                yield t - t0, frame.to_ndarray(format="bgr24")
        except av.error.FFmpegError as e:  # type: ignore[attr-defined]
            if n == 0:
                raise VideoFileError(f"video file {str(p)!r} cannot be decoded: {e}") from None
            # A damaged tail: stop like a player would, after the good frames.
    finally:
        container.close()
    if n == 0:
        raise VideoFileError(f"video file {str(p)!r} contains no decodable video frame")


class VideoFileSource(SourceLifecycle):
    """Frames of a file, deterministic on a ManualClock or paced in real time."""

    def __init__(self, path: str | Path, *, clock: Clock, realtime: bool = False) -> None:
        self.path = Path(path)
        self._clock = clock
        self.realtime = realtime
        if not realtime and not isinstance(clock, ManualClock):
            raise ValueError("deterministic file replay needs a ManualClock (the file's timestamps drive it)")
        self._iter: Iterator[tuple[float, np.ndarray]] | None = None
        self._pending: Frame | None = None
        self._seq = 0
        self._t_base = 0.0
        self._exhausted = False
        self._buffer = LatestFrameBuffer(clock=clock) if realtime else None
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self.frames_read = 0
        self.error: BaseException | None = None

    # ------------------------------------------------------------------ lifecycle
    def start(self) -> None:
        # Open now so a bad file fails before anything else starts.
        self._iter = iter_video_frames(self.path)
        first = next(self._iter)  # raises VideoFileError on an unreadable file
        self._t_base = self._clock.now()
        self._pending = self._make(first)
        if self.realtime:
            self._thread = threading.Thread(target=self._run, name="igate-file-source", daemon=True)
            self._thread.start()

    def _make(self, item: tuple[float, np.ndarray]) -> Frame:
        t_s, img = item
        self._seq += 1
        t = self._t_base + t_s
        return Frame(seq=self._seq, image_bgr=img, t_rx=t, t_decoded=t, decode_ms=0.0)

    def _advance(self) -> None:
        assert self._iter is not None
        try:
            self._pending = self._make(next(self._iter))
        except StopIteration:
            self._pending = None
            self._exhausted = True

    def _run(self) -> None:
        assert self._buffer is not None
        try:
            while not self._stop.is_set() and self._pending is not None:
                f = self._pending
                wait = f.t_rx - self._clock.now()
                if wait > 0 and self._stop.wait(wait):
                    break
                now = self._clock.now()
                self._buffer.put(Frame(f.seq, f.image_bgr, now, now, f.decode_ms))
                self.frames_read += 1
                self._advance()
        except BaseException as e:  # surfaced to the consumer via .error
            self.error = e
            self._exhausted = True

    @property
    def exhausted(self) -> bool:
        if self.realtime:
            return self._exhausted and (self._buffer is None or self._buffer.peek() is None
                                        or self._buffer.frames_taken + self._buffer.frames_dropped
                                        >= self._buffer.frames_put)
        return self._exhausted and self._pending is None

    def get(self, *, newer_than_seq: int | None = None, timeout_s: float = 0.0) -> FrameRead | None:
        if self._stop.is_set() or self._iter is None:  # stopped, or never started
            return None
        if self.realtime:
            assert self._buffer is not None
            return self._buffer.get(newer_than_seq=newer_than_seq, timeout_s=timeout_s)
        clock = self._clock
        assert isinstance(clock, ManualClock)
        f = self._pending
        now = clock.now()
        if f is None:
            clock.advance(max(0.0, timeout_s))
            return None
        if f.t_rx <= now + timeout_s:
            if f.t_rx > now:
                clock.set(f.t_rx)
            self.frames_read += 1
            self._advance()
            t = clock.now()
            return FrameRead(f, t - f.t_rx, t)
        clock.advance(max(0.0, timeout_s))
        return None

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
