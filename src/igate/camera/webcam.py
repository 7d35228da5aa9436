"""A webcam as a frame source (the paper's webcam harness), via OpenCV.

A named daemon thread reads frames into a single-slot latest-frame buffer with
``t_rx`` taken at capture; ten consecutive read failures end the source.
"""

from __future__ import annotations

import threading

from igate.clock import SYSTEM_CLOCK, Clock
from igate.errors import UserError
from igate.frames import Frame, FrameRead, LatestFrameBuffer, SourceLifecycle

#: consecutive failed reads before the webcam is declared gone (~0.3 s at 30 fps)
MAX_CONSECUTIVE_FAILURES = 10


class WebcamError(UserError):
    """A webcam that cannot be opened."""


class WebcamSource(SourceLifecycle):
    def __init__(self, index: int = 0, *, clock: Clock = SYSTEM_CLOCK, width_px: int = 960, height_px: int = 720) -> None:
        self.index = index
        self._clock = clock
        self._size = (width_px, height_px)
        self._buffer = LatestFrameBuffer(clock=clock)
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._cap = None
        self._seq = 0
        self._exhausted = False

    def start(self) -> None:
        import cv2

        cap = cv2.VideoCapture(self.index)
        if not cap.isOpened():
            raise WebcamError(f"webcam {self.index} cannot be opened (is a camera connected? try --camera webcam:N)")
        cap.set(cv2.CAP_PROP_FRAME_WIDTH, self._size[0])
        cap.set(cv2.CAP_PROP_FRAME_HEIGHT, self._size[1])
        self._cap = cap
        self._thread = threading.Thread(target=self._run, name=f"igate-webcam-{self.index}", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        failures = 0
        assert self._cap is not None
        while not self._stop.is_set():
            t0 = self._clock.now()
            ok, img = self._cap.read()
            t = self._clock.now()
            if not ok or img is None:
                failures += 1
                if failures >= MAX_CONSECUTIVE_FAILURES:
                    self._exhausted = True
                    return
                continue
            failures = 0
            self._seq += 1
            self._buffer.put(Frame(self._seq, img, t, t, (t - t0) * 1000.0))

    @property
    def exhausted(self) -> bool:
        return self._exhausted

    def get(self, *, newer_than_seq: int | None = None, timeout_s: float = 0.0) -> FrameRead | None:
        if self._stop.is_set():
            return None
        return self._buffer.get(newer_than_seq=newer_than_seq, timeout_s=timeout_s)

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
        if self._cap is not None:
            self._cap.release()
            self._cap = None
