"""The video receiver in its own process (opt-in: ``link.video_receiver = "process"``).

For applications whose main thread runs pure Python.  Why: a Python receiver thread needs the GIL once per datagram (a 960x720 frame is
8-25 datagrams of 1460 B).  Measured here (``bench/stream_latency.py --load``): with
a main thread that runs pure Python, the in-process receiver's stream latency went
from a median 6.6 ms to 43 ms (p95 9 -> 86 ms), because every datagram waited for
the busy thread to hit CPython's 5 ms switch interval.  In a child process the
datagrams, the Annex-B reassembly, the PyAV decode and the BGR conversion never
touch this process's GIL; this process takes the GIL once per *frame*, in a reader
thread that copies the picture out of shared memory into the same single-slot
:class:`~igate.drone.video.LatestFrameBuffer` the thread receiver uses.  Measured
in the same bench: the median fell from 43 to 26 ms (p95 86 -> 46 ms; the consumer
itself still needs the GIL).  It is not the default because with IGate's own
pipeline, whose MediaPipe calls release the GIL, the extra process on 2 cores cost
+1.5 ms camera-to-command and +0.9 ms frame age (``bench/e2e.py``, alternating runs).

The child runs the unchanged :class:`~igate.drone.video.VideoReceiver` (watchdog,
decoder reopen, every counter), on the same clock: CLOCK_MONOTONIC is shared by the
processes of one host, and a :class:`~igate.clock.ScaledClock` is rebuilt in the child
with the parent's origin and speed.  A ManualClock cannot cross a process boundary;
:class:`~igate.drone.link.TelloLink` uses the thread receiver for it.

Transport: ``SLOTS`` frame slots in one shared-memory block, each ``[int64 seq][BGR
bytes]``, written round-robin by the child; a pipe carries one small message per
frame (seq, slot, shape, t_rx, t_decoded, decode_ms), access units for the raw-video
tap (only when a tap is set), "stall" (the watchdog asks the link to re-handshake)
and a stats snapshot every 0.1 s.  The slot's seq is a seqlock: the child sets it to
-1, writes, then sets the frame's seq; the reader copies only when the seq matches
before *and* after the copy, so a reader delayed past ``SLOTS - 1`` frames drops that
frame (counted in ``frames_dropped``) instead of handing out a torn picture.

Lifecycle: ``start()`` spawns the child (``spawn`` context: MediaPipe's threads and
``fork`` do not mix), which binds the port and reports "ready" or the bind error
(raised here as :class:`~igate.drone.video.VideoError`) before ``streamon`` is sent.
The child ignores SIGINT (Ctrl-C belongs to the parent, which lands) and exits when
the pipe closes, so it never outlives the parent.  A child that dies while streaming
is restarted (``receiver_restarts``); frames resume at the next IDR.
"""

from __future__ import annotations

import logging
import multiprocessing as mp
import threading
import time
from dataclasses import fields, replace
from multiprocessing import shared_memory
from typing import Any, Callable

import numpy as np

from igate.clock import SYSTEM_CLOCK, Clock, clock_from_spec, clock_spec
from igate.drone.video import AccessUnit, LatestFrameBuffer, VideoError, VideoStats
from igate.perception.types import Frame
from igate.threads import join_bounded, pump_child_messages, reap_process

log = logging.getLogger(__name__)

#: Frame slots in shared memory: the reader may lag up to SLOTS - 1 frames (66 ms at 30 fps).
SLOTS = 3
#: Largest picture a slot holds (the Tello sends 960x720; 1920x1080 leaves room for other cameras).
MAX_FRAME_B = 1920 * 1080 * 3
_SLOT_B = 8 + MAX_FRAME_B
#: How often the child sends its counters.
STATS_PERIOD_S = 0.1
#: spawn + importing PyAV and numpy take ~1 s here; allow for a loaded machine.
START_TIMEOUT_S = 30.0
_ZERO_STATS = VideoStats(*([0] * len(fields(VideoStats))))


class _ShmPublisher:
    """The child's stand-in for LatestFrameBuffer: frames go to a slot and a pipe message."""

    def __init__(self, shm: shared_memory.SharedMemory, send: Callable[[tuple], None]) -> None:
        self._shm = shm
        self._send = send
        self._next = 0
        self.frames_dropped = 0  # the parent's buffer counts overwrites

    def put(self, frame: Frame) -> None:
        img = np.ascontiguousarray(frame.image_bgr)
        if img.nbytes > MAX_FRAME_B:
            log.error("video: a %s frame exceeds the %d B slot; dropped", img.shape, MAX_FRAME_B)
            return
        slot = self._next
        self._next = (slot + 1) % SLOTS
        off = slot * _SLOT_B
        seqv = np.ndarray((1,), np.int64, buffer=self._shm.buf, offset=off)
        seqv[0] = -1  # writing
        np.ndarray(img.shape, np.uint8, buffer=self._shm.buf, offset=off + 8)[...] = img
        seqv[0] = frame.seq
        self._send(("frame", frame.seq, slot, img.shape, frame.t_rx, frame.t_decoded, frame.decode_ms))


def _receiver_main(spec: dict[str, Any], shm_name: str, conn: Any) -> None:
    """Child process: run a VideoReceiver until 'stop' or the pipe closes."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's: it lands the aircraft
    from igate.drone.video import VideoReceiver

    lock = threading.Lock()

    def send(msg: tuple) -> None:
        with lock:
            conn.send(msg)

    shm = shared_memory.SharedMemory(name=shm_name, create=False)
    rx = VideoReceiver(local_ip=spec["local_ip"], port=spec["port"], clock=clock_from_spec(spec["clock"]),
                       source_ip=spec["source_ip"], watchdog_s=spec["watchdog_s"],
                       idle_close_s=spec["idle_close_s"], on_stall=lambda: send(("stall",)),
                       rcvbuf_b=spec["rcvbuf_b"])
    rx.buffer = _ShmPublisher(shm, send)  # type: ignore[assignment]
    if spec["tap"]:
        rx.on_access_unit = lambda au, seqs, opens: send(("au", au, seqs, opens))
    try:
        try:
            rx.bind()
        except VideoError as e:
            send(("error", str(e)))
            return
        rx.start()
        send(("ready",))
        while True:
            try:
                if conn.poll(STATS_PERIOD_S):
                    if conn.recv()[0] == "stop":
                        break
                send(("stats", rx.stats()))
            except (EOFError, OSError):  # the parent is gone
                break
    finally:
        rx.stop()
        try:
            send(("stats", rx.stats()))
        except (OSError, ValueError):
            pass
        shm.close()
        conn.close()


class ProcessVideoReceiver:
    """Drop-in for :class:`~igate.drone.video.VideoReceiver` (the part the link uses):
    ``start()``/``stop()``, ``buffer``, ``stats()``, ``video_reconnects``, ``on_access_unit``."""

    def __init__(
        self,
        *,
        local_ip: str,
        port: int,
        clock: Clock = SYSTEM_CLOCK,
        source_ip: str | None = None,
        watchdog_s: float = 2.0,
        idle_close_s: float = 0.02,
        on_stall: Callable[[], None] | None = None,
        rcvbuf_b: int = 4 * 1024 * 1024,
        start_timeout_s: float = START_TIMEOUT_S,
    ) -> None:
        if watchdog_s <= 0:
            raise ValueError(f"ProcessVideoReceiver: watchdog_s must be > 0, got {watchdog_s}")
        self._spec = dict(local_ip=local_ip, port=port, clock=clock_spec(clock), source_ip=source_ip,
                          watchdog_s=watchdog_s, idle_close_s=idle_close_s, rcvbuf_b=rcvbuf_b, tap=False)
        self.local_ip, self.port = local_ip, port
        self._clock = clock
        self._on_stall = on_stall
        self.start_timeout_s = start_timeout_s
        self.buffer = LatestFrameBuffer(clock=clock)
        self.on_access_unit: Callable[[AccessUnit, tuple[int, ...], int], None] | None = None
        self.receiver_restarts = 0
        self.torn_frames = 0  # slots overwritten before the reader copied them (dropped)
        self._stats = _ZERO_STATS
        self._base = _ZERO_STATS  # counters of children that died (restarts keep counting)
        self._proc: Any = None
        self._conn: Any = None
        self._shm: shared_memory.SharedMemory | None = None
        self._reader: threading.Thread | None = None
        self._stopping = threading.Event()
        self._t_last_frame: float | None = None

    # ---- lifecycle

    def start(self) -> None:
        if self._proc is not None:
            return
        self._stopping.clear()
        self._shm = shared_memory.SharedMemory(create=True, size=SLOTS * _SLOT_B)
        try:
            self._spawn()
        except BaseException:
            self._release_shm()
            raise
        self._reader = threading.Thread(target=self._read_loop, name="igate-video-proc-reader", daemon=True)
        self._reader.start()

    def _spawn(self) -> None:
        ctx = mp.get_context("spawn")
        parent, child = ctx.Pipe(duplex=True)
        spec = dict(self._spec, tap=self.on_access_unit is not None)
        assert self._shm is not None
        proc = ctx.Process(target=_receiver_main, args=(spec, self._shm.name, child),
                           name="igate-video-rx", daemon=True)
        proc.start()
        child.close()
        deadline = time.monotonic() + self.start_timeout_s
        try:
            while True:
                if parent.poll(0.1):
                    msg = parent.recv()
                    if msg[0] == "ready":
                        break
                    if msg[0] == "error":
                        raise VideoError(msg[1])
                if not proc.is_alive():
                    raise VideoError(f"the video receiver process exited at start-up (exit code {proc.exitcode})")
                if time.monotonic() > deadline:
                    raise VideoError(f"the video receiver process did not start within {self.start_timeout_s:.0f} s")
        except BaseException:
            parent.close()
            reap_process(proc, 1.0)
            raise
        self._proc, self._conn = proc, parent

    def stop(self, *, join_timeout_s: float = 1.0) -> None:
        """Stop the child (bounded: stop message, then terminate, then kill) and the reader."""
        self._stopping.set()
        proc, conn = self._proc, self._conn
        if conn is not None:
            try:
                conn.send(("stop",))
            except (OSError, ValueError):
                pass
        if proc is not None:
            reap_process(proc, join_timeout_s)
        join_bounded(self._reader, timeout_s=join_timeout_s, what="video: process reader thread")
        if conn is not None:
            conn.close()
        self._proc = self._conn = self._reader = None
        self._release_shm()

    def _release_shm(self) -> None:
        if self._shm is not None:
            try:
                self._shm.close()
                self._shm.unlink()
            except (FileNotFoundError, BufferError):
                pass
            self._shm = None

    # ---- the reader thread (one GIL acquisition per frame)

    def _read_loop(self) -> None:
        pump_child_messages(lambda: self._conn, self._handle, self._restart, self._stopping, what="video")

    def _handle(self, msg: tuple) -> None:
        kind = msg[0]
        if kind == "frame":
            _, seq, slot, shape, t_rx, t_dec, decode_ms = msg
            shm = self._shm
            if shm is None:
                return
            off = slot * _SLOT_B
            seqv = np.ndarray((1,), np.int64, buffer=shm.buf, offset=off)
            if int(seqv[0]) != seq:
                self.torn_frames += 1
                return
            img = np.ndarray(shape, np.uint8, buffer=shm.buf, offset=off + 8).copy()
            if int(seqv[0]) != seq:  # overwritten during the copy
                self.torn_frames += 1
                return
            self.buffer.put(Frame(seq, img, t_rx, t_dec, decode_ms))
            self._t_last_frame = t_dec
        elif kind == "stats":
            self._stats = msg[1]
        elif kind == "stall":
            if self._on_stall is not None:
                try:
                    self._on_stall()
                except Exception:
                    log.exception("video: on_stall callback failed")
        elif kind == "au":
            tap = self.on_access_unit
            if tap is not None:
                try:
                    tap(msg[1], msg[2], msg[3])
                except Exception:  # recording must never stop the stream
                    log.exception("video: on_access_unit tap failed")

    def _restart(self) -> None:
        """The child died while streaming: count it and start another (frames resume at the next IDR)."""
        proc = self._proc
        code = proc.exitcode if proc is not None else None
        log.error("video: the receiver process died (exit code %s); restarting it", code)
        self._base = _add(self._base, self._stats)
        self._stats = _ZERO_STATS
        if self._conn is not None:
            self._conn.close()
        self.receiver_restarts += 1
        while not self._stopping.is_set():
            try:
                self._spawn()
                return
            except VideoError as e:
                log.error("video: restarting the receiver process failed: %s", e)
                self._stopping.wait(0.5)

    # ---- what the link reads

    def stats(self) -> VideoStats:
        st = _add(self._base, self._stats)
        return replace(st, frames_dropped=self.buffer.frames_dropped + self.torn_frames)

    @property
    def video_reconnects(self) -> int:
        return self.stats().video_reconnects

    @property
    def t_last_frame(self) -> float | None:
        return self._t_last_frame

    @property
    def pid(self) -> int | None:
        return None if self._proc is None else self._proc.pid


def _add(a: VideoStats, b: VideoStats) -> VideoStats:
    return VideoStats(*(x + y for x, y in zip(_astuple(a), _astuple(b))))


def _astuple(s: VideoStats) -> tuple[int, ...]:
    return tuple(getattr(s, f.name) for f in fields(VideoStats))
