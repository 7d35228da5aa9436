"""Tello video: raw H.264 over UDP → access units → PyAV decode → latest-frame buffer.

Pipeline (one receiver thread, so the consumer never waits on decoding)::

    UDP datagrams ──AnnexBReassembler──► AccessUnit ──H264Decoder──► BGR ndarray
         (t_rx of the last datagram)                 (decode_ms)         │
                                                                         ▼
                                         LatestFrameBuffer (depth 1) ◄── Frame(seq, t_rx, ...)

Contracts
---------
* **Access-unit boundaries.**  The Tello cuts each encoded frame into 1460-byte
  datagrams and the last one is shorter; a short datagram therefore closes the
  access unit (AU) *the moment it arrives* — no waiting for the next frame, which is
  what costs FFmpeg's parser (and djitellopy) one frame interval, ~33 ms at 30 fps.
  A short datagram only closes an AU that already holds a slice (VCL NAL), because
  the Tello sends SPS (13 B) and PPS (8 B) alone in their own short datagrams
  before each IDR.  Fallbacks for a frame whose size is an exact multiple of
  1460 B (no short datagram): (a) a datagram that *starts* a new AU (start code +
  AUD/SPS/PPS/SEI, or a slice with ``first_mb_in_slice == 0``) closes the pending
  one first; (b) ``poll(now)`` closes a pending AU after ``idle_close_s`` without
  datagrams (default 20 ms, under one 33 ms frame interval).
* **Sync.**  Nothing is decoded until SPS, PPS and an IDR have been seen (a
  decoder joined mid-stream otherwise spews "non-existing PPS" errors).  SPS/PPS
  are cached, so an IDR whose parameter sets were lost or not repeated after an
  encoder restart is still decodable when its stream's parameters are unchanged.
* **Decoding** uses a PyAV ``CodecContext`` fed one complete AU per packet, slice
  threading with ``thread_count=1`` and ``LOW_DELAY``: frame threading would hold
  one extra frame.  Corrupt data becomes a counted decode error, never an exception.
* **Latest-frame buffer**: depth 1.  Each frame carries a per-receiver sequence
  number that never repeats (not even across decoder reopens), ``t_rx`` (arrival
  of its last datagram) and its decode cost; the consumer gets the newest frame and
  its age; frames overwritten before consumption are counted as dropped.
* **Watchdog**: no new decoded frame for ``watchdog_s`` reopens the decoder and
  resets the reassembler (``video_reconnects``); an ``on_stall`` callback lets the
  link re-handshake (``command``/``streamon``).
* **Source-port latch** (issue 18 item 4): the first datagram from ``source_ip``
  after ``arm()`` (at ``streamon``) latches its source port; datagrams from any other
  port are dropped and counted (``wrong_port_datagrams``), so a spoofer on the
  Tello's address cannot inject video.  A watchdog reconnect re-arms the latch: an
  encoder that restarted from a new source port is silent to us for ``watchdog_s``,
  then the next datagram (the old port's, if it is still alive, else the new one's)
  latches, and decoding resumes at the next IDR (``relatches`` counts port changes).
"""

from __future__ import annotations

import logging
import socket
import threading
from dataclasses import dataclass
from typing import Callable

import av
import numpy as np
from av.codec.context import Flags as _CodecFlags

from igate.threads import join_bounded
from igate.clock import SYSTEM_CLOCK, Clock, real_seconds
from igate.frames import Frame, FrameRead, LatestFrameBuffer  # noqa: F401  (re-exported: the contract lives in igate.frames)

log = logging.getLogger(__name__)

TELLO_VIDEO_MTU_B = 1460  # the Tello's video datagram payload size; the last one of a frame is shorter
NAL_SLICE = 1
NAL_IDR = 5
NAL_SEI = 6
NAL_SPS = 7
NAL_PPS = 8
NAL_AUD = 9
_VCL_TYPES = frozenset(range(1, 6))
_AU_START_TYPES = frozenset((NAL_AUD, NAL_SPS, NAL_PPS, NAL_SEI))
# An AU larger than this without any closing datagram is garbage (a 960x720 IDR of
# pure noise from libx264 ultrafast is ~680 kB; real Tello keyframes are ~35 kB).
MAX_AU_B = 2_000_000


class VideoError(RuntimeError):
    """The video receiver could not be set up (e.g. the port cannot be bound)."""


# --------------------------------------------------------------------------- Annex-B


def iter_nal_units(data: bytes) -> list[tuple[int, int]]:
    """(offset of the NAL header byte, nal_unit_type) for each NAL in an Annex-B buffer."""
    out: list[tuple[int, int]] = []
    i = data.find(b"\x00\x00\x01")
    n = len(data)
    while i != -1 and i + 3 < n:
        out.append((i + 3, data[i + 3] & 0x1F))
        i = data.find(b"\x00\x00\x01", i + 3)
    return out


def nal_types(data: bytes) -> tuple[int, ...]:
    """The nal_unit_type of every NAL unit in an Annex-B buffer, in order."""
    return tuple(t for _, t in iter_nal_units(data))


def _start_code_len(data: bytes) -> int:
    if data[:4] == b"\x00\x00\x00\x01":
        return 4
    if data[:3] == b"\x00\x00\x01":
        return 3
    return 0


def starts_access_unit(datagram: bytes) -> bool:
    """True when a datagram begins with the first NAL of a new access unit.

    That is a start code followed by an AUD, SPS, PPS or SEI, or by a slice whose
    ``first_mb_in_slice`` is 0 (ue(v) 0 is the single bit '1', so the byte after the
    NAL header has its top bit set).  Slices 2..n of a multi-slice frame start with a
    non-zero first_mb and do not count.
    """
    k = _start_code_len(datagram)
    if k == 0 or len(datagram) <= k:
        return False
    t = datagram[k] & 0x1F
    if t in _AU_START_TYPES:
        return True
    if t in _VCL_TYPES:
        return len(datagram) > k + 1 and bool(datagram[k + 1] & 0x80)
    return False


@dataclass(frozen=True, slots=True)
class AccessUnit:
    """One complete encoded frame (plus any parameter sets sent before it)."""

    data: bytes
    t_rx: float  # arrival of the last datagram that belongs to it
    n_datagrams: int
    nal_types: tuple[int, ...]
    close_reason: str  # 'short' | 'next_start' | 'idle'

    @property
    def is_idr(self) -> bool:
        return NAL_IDR in self.nal_types


class AnnexBReassembler:
    """Joins video datagrams into access units (see the module docstring for the rules).

    Pure and clock-free: the caller passes arrival times.  ``feed`` returns the AUs
    the datagram completed (0, 1 or 2: a pending AU closed by the start of the next
    one, and the new one if it is itself complete).
    """

    def __init__(self, *, mtu_b: int = TELLO_VIDEO_MTU_B, idle_close_s: float = 0.02) -> None:
        if mtu_b <= 0:
            raise ValueError(f"AnnexBReassembler: mtu_b must be > 0, got {mtu_b}")
        if idle_close_s <= 0:
            raise ValueError(f"AnnexBReassembler: idle_close_s must be > 0, got {idle_close_s}")
        self.mtu_b = mtu_b
        self.idle_close_s = idle_close_s
        self._buf = bytearray()
        self._n = 0
        self._has_vcl = False
        self._t_last = 0.0
        # counters
        self.datagrams = 0
        self.orphan_datagrams = 0  # data with no start code and no AU to append to (mid-frame join, loss)
        self.oversize_drops = 0
        self.closed_short = 0
        self.closed_next_start = 0
        self.closed_idle = 0

    @property
    def pending(self) -> bool:
        """True when a started AU holding a slice waits for its end."""
        return bool(self._buf) and self._has_vcl

    @property
    def t_last_datagram(self) -> float:
        return self._t_last

    def reset(self) -> None:
        self._buf = bytearray()
        self._n = 0
        self._has_vcl = False

    def _close(self, reason: str) -> AccessUnit:
        data = bytes(self._buf)
        au = AccessUnit(data, self._t_last, self._n, nal_types(data), reason)
        if reason == "short":
            self.closed_short += 1
        elif reason == "next_start":
            self.closed_next_start += 1
        else:
            self.closed_idle += 1
        self.reset()
        return au

    def feed(self, datagram: bytes, t_rx: float) -> list[AccessUnit]:
        out: list[AccessUnit] = []
        self.datagrams += 1
        if not datagram:
            return out
        starts = starts_access_unit(datagram)
        if starts and self._has_vcl and self._buf:
            # Fallback (a): the previous AU ended on an exact multiple of the MTU.
            out.append(self._close("next_start"))
        if not self._buf and _start_code_len(datagram) == 0:
            self.orphan_datagrams += 1
            return out
        self._buf += datagram
        self._n += 1
        self._t_last = t_rx
        if not self._has_vcl:
            self._has_vcl = any(t in _VCL_TYPES for t in nal_types(datagram))
        if len(self._buf) > MAX_AU_B:
            self.oversize_drops += 1
            self.reset()
            return out
        if len(datagram) < self.mtu_b and self._has_vcl:
            out.append(self._close("short"))
        return out

    def poll(self, now: float) -> AccessUnit | None:
        """Fallback (b): close a pending AU after ``idle_close_s`` with no datagram."""
        if self.pending and now - self._t_last >= self.idle_close_s:
            return self._close("idle")
        return None


# --------------------------------------------------------------------------- decoder


@dataclass(frozen=True, slots=True)
class DecodedImage:
    image_bgr: np.ndarray
    decode_ms: float


class H264Decoder:
    """PyAV H.264 decoder with the SPS/PPS/IDR sync gate; never raises on bad data.

    ``clock`` times the decode cost (perf-style monotonic seconds).
    """

    def __init__(self, *, clock: Clock = SYSTEM_CLOCK) -> None:
        self._clock = clock
        self._ctx: av.CodecContext | None = None
        self._sps: bytes | None = None
        self._pps: bytes | None = None
        self.synced = False
        self.decode_errors = 0
        self.dropped_unsynced = 0  # AUs dropped before SPS+PPS+IDR
        self.param_sets_reused = 0  # IDRs decoded with cached SPS/PPS prepended
        self.frames_decoded = 0
        self.opens = 0
        self.open()

    def open(self) -> None:
        """(Re)create the codec context; decoding waits for the next IDR again."""
        ctx = av.CodecContext.create("h264", "r")
        # Slice threading with one thread: frame threading would buffer a frame (~33 ms).
        ctx.thread_type = "SLICE"
        ctx.thread_count = 1
        ctx.flags |= _CodecFlags.low_delay
        self._ctx = ctx
        self.synced = False
        self.opens += 1

    def close(self) -> None:
        self._ctx = None

    @staticmethod
    def _split_nals(data: bytes) -> list[tuple[int, bytes]]:
        """(type, bytes incl. start code) per NAL unit."""
        starts: list[int] = []
        i = data.find(b"\x00\x00\x01")
        while i != -1:
            s = i - 1 if i > 0 and data[i - 1] == 0 else i
            starts.append(s)
            i = data.find(b"\x00\x00\x01", i + 3)
        out = []
        for k, s in enumerate(starts):
            e = starts[k + 1] if k + 1 < len(starts) else len(data)
            nal = data[s:e]
            hdr = nal.find(b"\x00\x00\x01") + 3
            if hdr < len(nal):
                out.append((nal[hdr] & 0x1F, nal))
        return out

    def decode(self, au: AccessUnit) -> list[DecodedImage]:
        data = au.data
        types = set(au.nal_types)
        if NAL_SPS in types or NAL_PPS in types:
            for t, nal in self._split_nals(data):
                if t == NAL_SPS:
                    self._sps = nal
                elif t == NAL_PPS:
                    self._pps = nal
        if not self.synced:
            if NAL_IDR not in types or self._sps is None or self._pps is None:
                self.dropped_unsynced += 1
                return []
            if NAL_SPS not in types or NAL_PPS not in types:
                data = self._sps + self._pps + data
                self.param_sets_reused += 1
            self.synced = True
        if self._ctx is None:
            self.open()
        t0 = self._clock.now()
        out: list[DecodedImage] = []
        try:
            frames = self._ctx.decode(av.Packet(data))  # type: ignore[union-attr]
            images = [f.to_ndarray(format="bgr24") for f in frames]
        except (av.FFmpegError, ValueError) as e:
            self.decode_errors += 1
            log.debug("video: decode error (%d so far): %s", self.decode_errors, e)
            return out
        dt_ms = (self._clock.now() - t0) * 1000.0
        for img in images:
            self.frames_decoded += 1
            out.append(DecodedImage(img, dt_ms / max(1, len(images))))
        return out


# --------------------------------------------------------------------------- latest-frame buffer



# --------------------------------------------------------------------------- receiver


@dataclass(frozen=True, slots=True)
class VideoStats:
    datagrams: int
    foreign_datagrams: int
    access_units: int
    frames_decoded: int
    frames_dropped: int
    decode_errors: int
    dropped_unsynced: int
    video_reconnects: int
    orphan_datagrams: int
    closed_short: int
    closed_next_start: int
    closed_idle: int
    wrong_port_datagrams: int = 0  # from source_ip but not the latched source port (dropped)
    relatches: int = 0  # the latched source port changed (after a watchdog reconnect)


class VideoReceiver:
    """Receives the Tello's video datagrams and publishes decoded frames.

    ``process_datagram`` / ``poll`` / ``check_watchdog`` carry all the logic and
    take ``now`` explicitly, so tests drive them on a ``ManualClock`` without sockets;
    ``start()`` binds the UDP port (bind *before* sending ``streamon``) and runs
    them in a daemon thread on ``clock.now()``.
    """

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
    ) -> None:
        if watchdog_s <= 0:
            raise ValueError(f"VideoReceiver: watchdog_s must be > 0, got {watchdog_s}")
        self.local_ip = local_ip
        self.port = port
        self.source_ip = source_ip
        self.watchdog_s = watchdog_s
        self._clock = clock
        self._on_stall = on_stall
        self._rcvbuf_b = rcvbuf_b
        self.reassembler = AnnexBReassembler(idle_close_s=idle_close_s)
        self.decoder = H264Decoder(clock=clock)
        self.buffer = LatestFrameBuffer(clock=clock)
        self._seq = 0
        self._t_last_frame: float | None = None
        self._t_armed: float | None = None
        self.access_units = 0
        self.foreign_datagrams = 0
        self.wrong_port_datagrams = 0
        self.relatches = 0
        self.source_port: int | None = None
        self._latch_armed = True
        self.video_reconnects = 0
        self._sock: socket.socket | None = None
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._lock = threading.Lock()  # serialises the logic against watchdog calls from tests
        # Raw-video tap (``igate fly --record-video``): called from the receive path with every
        # access unit as reassembled, the seqs of the frames it decoded to (empty if none) and
        # the decoder's open count (a watchdog reopen changes it), so a recording can be
        # decoded again to the same frames with the same seqs.
        self.on_access_unit: Callable[[AccessUnit, tuple[int, ...], int], None] | None = None

    # ---- logic (clock passed in)

    def arm(self, now: float) -> None:
        """Start the no-new-frame watchdog and arm the source-port latch (called at streamon)."""
        self._t_armed = now
        self._latch_armed = True

    def _publish(self, aus: list[AccessUnit]) -> None:
        for au in aus:
            self.access_units += 1
            opens = self.decoder.opens
            seqs: list[int] = []
            for img in self.decoder.decode(au):
                self._seq += 1
                seqs.append(self._seq)
                t_dec = self._clock.now()
                self.buffer.put(Frame(self._seq, img.image_bgr, au.t_rx, t_dec, img.decode_ms))
                self._t_last_frame = t_dec
            tap = self.on_access_unit
            if tap is not None:
                try:
                    tap(au, tuple(seqs), opens)
                except Exception:  # recording must never stop the stream
                    log.exception("video: on_access_unit tap failed")

    def process_datagram(self, data: bytes, now: float, *, source_ip: str | None = None,
                         source_port: int | None = None) -> None:
        if self.source_ip is not None and source_ip is not None and source_ip != self.source_ip:
            self.foreign_datagrams += 1
            return
        if source_port is not None:
            if self._latch_armed:
                if self.source_port is not None and source_port != self.source_port:
                    self.relatches += 1
                    log.warning("video: stream re-latched from port %d to %d", self.source_port, source_port)
                self.source_port, self._latch_armed = source_port, False
            elif source_port != self.source_port:
                self.wrong_port_datagrams += 1
                if self.wrong_port_datagrams <= 5 or self.wrong_port_datagrams % 1000 == 0:
                    log.warning("video: datagram #%d from port %d dropped (the stream is latched to port %s)",
                                self.wrong_port_datagrams, source_port, self.source_port)
                return
        with self._lock:
            self._publish(self.reassembler.feed(data, now))

    def poll(self, now: float) -> None:
        with self._lock:
            au = self.reassembler.poll(now)
            if au is not None:
                self._publish([au])

    def check_watchdog(self, now: float) -> bool:
        """Reopen the decoder when no frame was decoded for ``watchdog_s``; True if it tripped."""
        with self._lock:
            if self._t_armed is None:
                return False
            ref = self._t_armed if self._t_last_frame is None else max(self._t_armed, self._t_last_frame)
            if now - ref <= self.watchdog_s:
                return False
            self.decoder.open()
            self.reassembler.reset()
            self.video_reconnects += 1
            self._t_armed = now
            self._latch_armed = True  # an encoder restarted from a new port is taken up here
        log.warning("video: no new frame for %.1f s; decoder reopened (video_reconnects=%d)",
                    now - ref, self.video_reconnects)
        if self._on_stall is not None:
            try:
                self._on_stall()
            except Exception:  # the callback must not kill the video thread
                log.exception("video: on_stall callback failed")
        return True

    @property
    def t_last_frame(self) -> float | None:
        return self._t_last_frame

    def stats(self) -> VideoStats:
        r, d = self.reassembler, self.decoder
        return VideoStats(
            datagrams=r.datagrams, foreign_datagrams=self.foreign_datagrams,
            access_units=self.access_units, frames_decoded=d.frames_decoded,
            frames_dropped=self.buffer.frames_dropped, decode_errors=d.decode_errors,
            dropped_unsynced=d.dropped_unsynced, video_reconnects=self.video_reconnects,
            orphan_datagrams=r.orphan_datagrams, closed_short=r.closed_short,
            closed_next_start=r.closed_next_start, closed_idle=r.closed_idle,
            wrong_port_datagrams=self.wrong_port_datagrams, relatches=self.relatches,
        )

    # ---- thread

    def bind(self) -> None:
        """Bind the video port (idempotent).  Must happen before ``streamon``."""
        if self._sock is not None:
            return
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            # A 960x720 keyframe is ~25 datagrams; 4 MB absorbs a decode hiccup of
            # several hundred ms without kernel drops.
            s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, self._rcvbuf_b)
            s.bind((self.local_ip, self.port))
        except OSError as e:
            s.close()
            raise VideoError(
                f"cannot bind the video port {self.local_ip}:{self.port}: {e.strerror or e}"
            ) from None
        self._sock = s

    def start(self) -> None:
        self.bind()
        if self._thread is not None:
            return
        self._stop.clear()
        self.arm(self._clock.now())
        self._thread = threading.Thread(target=self._run, name="igate-video-rx", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        sock = self._sock
        assert sock is not None
        while not self._stop.is_set():
            now = self._clock.now()
            if self.reassembler.pending:
                wait_s = max(0.001, self.reassembler.idle_close_s - (now - self.reassembler.t_last_datagram))
            else:
                wait_s = 0.1  # bounds close() latency and the watchdog's resolution
            try:
                sock.settimeout(real_seconds(self._clock, wait_s))
                data, addr = sock.recvfrom(65536)
            except (socket.timeout, BlockingIOError):
                data, addr = None, None
            except OSError:
                if self._stop.is_set():
                    break
                log.exception("video: socket error")
                self._stop.wait(0.05)
                continue
            now = self._clock.now()
            try:
                if data is not None:
                    self.process_datagram(data, now, source_ip=addr[0] if addr else None,
                                          source_port=addr[1] if addr else None)
                else:
                    self.poll(now)
                self.check_watchdog(now)
            except Exception:  # never let one bad datagram kill the stream
                log.exception("video: unexpected error while processing a datagram")

    def stop(self, *, join_timeout_s: float = 1.0) -> None:
        """Stop the thread (bounded join) and close the socket.  Never hangs."""
        self._stop.set()
        join_bounded(self._thread, timeout_s=join_timeout_s, what="video: receiver thread")
        self._thread = None
        if self._sock is not None:
            self._sock.close()
            self._sock = None
        self._t_armed = None
