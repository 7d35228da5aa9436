"""MediaPipe Hands in a child process (``perception.hands_in_process``).

Why: MediaPipe's legacy ``process()`` re-acquires the GIL for its output callbacks,
so every other Python thread of the host (video receiver, RC sender, telemetry)
inflates the hand stage: measured here 12 ms isolated vs ~16 ms in the pipeline,
and 34 ms beside a thread spinning pure Python.  In a child process the graph has
no Python neighbours; the caller hands over the frame through one shared-memory
slot (~0.3 ms for 960x720x3) and blocks on the pipe (GIL released) for the readings.

The child runs the ordinary :class:`~igate.perception.hands.HandDetector`, so the
tracking policy (tracking mode, reset after a ``retrack_gap_s`` gap or time going
backwards) and the typed readings are the same.  One call in flight (the caller
waits), so the slot is never written while the child reads it.  A child that dies
or does not answer within ``call_timeout_s`` raises
:class:`~igate.perception._mp.PerceptionError` from ``detect`` and is restarted on
the next call, whose graph starts from palm detection.
"""

from __future__ import annotations

import multiprocessing as mp
from multiprocessing import shared_memory
from typing import Any

import numpy as np

from igate.perception._mp import PerceptionError
from igate.perception.types import Frame, HandReading

#: Largest frame the slot holds (1920x1080 BGR).
MAX_FRAME_B = 1920 * 1080 * 3
START_TIMEOUT_S = 60.0  # spawn + importing MediaPipe + building the graph, on a loaded machine


def _hands_main(kw: dict[str, Any], shm_name: str, conn: Any) -> None:
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C belongs to the parent (it lands)
    from igate.perception.hands import HandDetector

    shm = shared_memory.SharedMemory(name=shm_name, create=False)
    try:
        det = HandDetector(**kw)
    except Exception as exc:
        conn.send(("error", f"{type(exc).__name__}: {exc}"))
        shm.close()
        return
    conn.send(("ready",))
    try:
        while True:
            try:
                msg = conn.recv()
            except (EOFError, OSError):
                break
            if msg[0] == "stop":
                break
            if msg[0] == "reset":
                det.reset()
                continue
            _, seq, t_rx, t_dec, decode_ms, shape = msg
            img = np.ndarray(shape, np.uint8, buffer=shm.buf)
            try:
                out = det.detect(Frame(seq, img, t_rx, t_dec, decode_ms))
                conn.send(("ok", out, det.resets))
            except Exception as exc:
                conn.send(("fail", f"{type(exc).__name__}: {exc}"))
    finally:
        det.close()
        shm.close()
        conn.close()


class ProcessHandDetector:
    """Same ``detect(frame) -> list[HandReading]`` / ``reset()`` / ``close()`` as HandDetector."""

    def __init__(self, *, call_timeout_s: float = 5.0, **detector_kw: Any) -> None:
        self._kw = detector_kw
        self.call_timeout_s = call_timeout_s
        self.resets = 0
        self.restarts = 0
        self._shm: shared_memory.SharedMemory | None = shared_memory.SharedMemory(create=True, size=MAX_FRAME_B)
        self._proc: Any = None
        self._conn: Any = None
        try:
            self._spawn()
        except BaseException:
            self.close()
            raise

    @classmethod
    def from_config(cls, cfg: Any) -> "ProcessHandDetector":
        return cls(max_num_hands=cfg.max_num_hands, model_complexity=cfg.hand_model_complexity,
                   min_detection_confidence=cfg.min_hand_detection_confidence,
                   min_tracking_confidence=cfg.min_hand_tracking_confidence,
                   retrack_gap_s=getattr(cfg, "hand_retrack_gap_s", 0.5))

    def _spawn(self) -> None:
        ctx = mp.get_context("spawn")
        parent, child = ctx.Pipe(duplex=True)
        assert self._shm is not None
        proc = ctx.Process(target=_hands_main, args=(self._kw, self._shm.name, child), name="igate-hands", daemon=True)
        proc.start()
        child.close()
        if not parent.poll(START_TIMEOUT_S):
            proc.kill()
            raise PerceptionError(f"the hand detector process did not start within {START_TIMEOUT_S:.0f} s")
        try:
            msg = parent.recv()
        except EOFError:
            raise PerceptionError(f"the hand detector process exited at start-up (exit code {proc.exitcode})") from None
        if msg[0] != "ready":
            proc.join(2.0)
            raise PerceptionError(f"the hand detector process failed to start: {msg[1]}")
        self._proc, self._conn = proc, parent

    def _drop_child(self) -> None:
        if self._conn is not None:
            self._conn.close()
        if self._proc is not None:
            self._proc.kill()
            self._proc.join(2.0)
        self._proc = self._conn = None

    def detect(self, frame: Frame) -> list[HandReading]:
        if self._shm is None:
            raise PerceptionError("ProcessHandDetector is closed")
        img = np.ascontiguousarray(frame.image_bgr, dtype=np.uint8)
        if img.nbytes > MAX_FRAME_B:
            raise PerceptionError(f"frame {img.shape}: larger than the {MAX_FRAME_B} B hand-process slot")
        if self._conn is None:  # the previous child died: a fresh graph (palm detection first)
            self.restarts += 1
            self._spawn()
        np.ndarray(img.shape, np.uint8, buffer=self._shm.buf)[...] = img
        try:
            self._conn.send(("frame", frame.seq, frame.t_rx, frame.t_decoded, frame.decode_ms, img.shape))
            if not self._conn.poll(self.call_timeout_s):
                raise PerceptionError(f"the hand detector process did not answer within {self.call_timeout_s:.0f} s")
            msg = self._conn.recv()
        except (EOFError, OSError, PerceptionError) as exc:
            code = self._proc.exitcode if self._proc is not None else None
            self._drop_child()
            raise PerceptionError(f"the hand detector process failed ({exc or 'exit code ' + str(code)})") from None
        if msg[0] != "ok":
            raise PerceptionError(f"hand detection failed in the child: {msg[1]}")
        self.resets = msg[2]
        return list(msg[1])

    def reset(self) -> None:
        if self._conn is not None:
            self._conn.send(("reset",))

    @property
    def pid(self) -> int | None:
        return None if self._proc is None else self._proc.pid

    def close(self) -> None:
        if self._conn is not None:
            try:
                self._conn.send(("stop",))
            except (OSError, ValueError):
                pass
        if self._proc is not None:
            self._proc.join(2.0)
            if self._proc.is_alive():
                self._proc.kill()
                self._proc.join(2.0)
        if self._conn is not None:
            self._conn.close()
        self._proc = self._conn = None
        if self._shm is not None:
            try:
                self._shm.close()
                self._shm.unlink()
            except FileNotFoundError:
                pass
            self._shm = None

    def __enter__(self) -> "ProcessHandDetector":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
