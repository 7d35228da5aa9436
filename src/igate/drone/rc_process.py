"""The RC sender in its own process (``link.rc_sender = "process"``).

Why: in-process, the sender thread needs this process's GIL twice per send (to wake
and, after ``sendto()``, to return), and CPython hands the GIL over only every switch
interval (5 ms) while another thread runs Python.  In the full pipeline that put the
send jitter's p99 at 4.5-5.8 ms against a 5 ms target (bench/e2e.py), with single
sends up to 20 ms late.  A child process has its own GIL: its wake-up waits only for
the OS scheduler.

The child runs the unchanged :class:`~igate.drone.rc.RcSender` decision (TTL, hover
lock, pause) on the same :class:`~igate.drone.rc.DeadlinePacer` grid, on a duplicate
of the link's command socket (the datagrams leave from the same local address and
port, so the Tello sees one client).  The parent writes the setpoint and the flags
into a small shared array under a seqlock (``_SharedState``): the writer bumps the
sequence to odd, writes, bumps it to even; the child copies only a snapshot whose
sequence was even and unchanged before and after, so it never transmits a torn
setpoint (roll from one setpoint, yaw from the next).  Each send's
:class:`~igate.drone.rc.RcSendRecord` comes back over a pipe, and a reader thread
here keeps ``records`` and the counters and calls ``on_record`` exactly as the thread
sender does, so the run log is the same.

Safety: the TTL is evaluated in the child at send time, against the setpoint's own
``t_setpoint`` (CLOCK_MONOTONIC, shared by the processes of one host), so a stalled or
dead parent pipeline yields zeros after ``ttl_s`` as before.  The child exits when the
parent's pipe closes or the parent process is gone (checked on every wake, <= 0.1 s),
so it never keeps a Tello alive for a dead host: the 15 s auto-land then applies, as
with the thread.  A *live* but hung parent (SIGSTOPped, deadlocked) is caught by the
heartbeat rule of :class:`~igate.drone.rc.RcSender` (see there for why it goes silent
rather than sending ``land``): the parent's heartbeat time (every setpoint, ``hover``
and ``heartbeat()``, in CLOCK_MONOTONIC) is one more field of the shared array, and
the child stops transmitting once it is older than ``heartbeat_timeout_s``; each
silence and each resumption come back over the pipe (``heartbeat_trips``,
``on_heartbeat``), read when the parent runs again.  It ignores SIGINT (Ctrl-C belongs to the parent, which lands).  A
child that dies while the link is connected is restarted (``sender_restarts``).

A ManualClock cannot cross a process boundary: :class:`~igate.drone.link.TelloLink`
uses the thread sender for it (and the ``tick()``/``run_until()`` test entry points
exist only on the thread sender).
"""

from __future__ import annotations

import collections
import logging
import multiprocessing as mp
import os
import select
import socket
import threading
import time
from typing import Any, Callable

from igate.clock import SYSTEM_CLOCK, Clock, clock_from_spec, clock_spec, real_seconds
from igate.drone.rc import DeadlinePacer, RcSender, RcSendRecord, RcSetpoint
from igate.threads import join_bounded, pump_child_messages, reap_process

log = logging.getLogger(__name__)

#: spawn + importing igate.drone take ~0.3 s here; allow for a loaded machine.
START_TIMEOUT_S = 30.0
#: Longest the child sleeps between checks that its parent still exists.
PARENT_CHECK_S = 0.1
#: The child's nice value when the OS allows it (see _raise_priority).
SENDER_NICE = -10

# shared array layout (doubles)
_SEQ, _ROLL, _PITCH, _THROTTLE, _YAW, _T_SETPOINT, _HAS_SETPOINT, _PAUSED, _SUPPRESSED, _HEARTBEAT = range(10)
_N_FIELDS = 10


class _SharedState:
    """Seqlock over a shared array of doubles: writers here (serialised by a lock), one reader (the child).

    Aligned 8-byte stores are atomic on the hosts we run on (x86-64, aarch64), and
    each element access is a separate ctypes call, so stores happen in program order.
    """

    def __init__(self, arr: Any) -> None:
        self.arr = arr
        self._lock = threading.Lock()

    def write(self, **values: float) -> None:
        a = self.arr
        with self._lock:
            a[_SEQ] += 1.0  # odd: writing
            for name, v in values.items():
                a[_FIELD_INDEX[name]] = float(v)
            a[_SEQ] += 1.0  # even: consistent

    def read(self) -> tuple[float, ...] | None:
        """A consistent snapshot, or None if a write was in progress both times tried."""
        a = self.arr
        for _ in range(2):
            s0 = a[_SEQ]
            if int(s0) % 2:
                time.sleep(0)  # a writer is mid-update (a few microseconds)
                continue
            snap = tuple(a[i] for i in range(_N_FIELDS))
            if a[_SEQ] == s0:
                return snap
        return None


_FIELD_INDEX = {"roll": _ROLL, "pitch": _PITCH, "throttle": _THROTTLE, "yaw": _YAW,
                "t_setpoint": _T_SETPOINT, "has_setpoint": _HAS_SETPOINT, "paused": _PAUSED,
                "suppressed": _SUPPRESSED, "heartbeat": _HEARTBEAT}


def _apply(sender: RcSender, snap: tuple[float, ...]) -> None:
    """Mirror the parent's state into the child's RcSender before a tick."""
    if snap[_HAS_SETPOINT]:
        sender.set_setpoint(roll=int(snap[_ROLL]), pitch=int(snap[_PITCH]), throttle=int(snap[_THROTTLE]),
                            yaw=int(snap[_YAW]), t_setpoint=snap[_T_SETPOINT])
    if snap[_PAUSED]:
        sender.pause()
    else:
        sender.resume()
    sender.suppress_transmit(bool(snap[_SUPPRESSED]))
    # The parent's heartbeat, not this child's set_setpoint(); 0 = none yet (the rule is not armed).
    sender.mirror_heartbeat(snap[_HEARTBEAT] if snap[_HEARTBEAT] > 0 else None)


def _raise_priority(nice: int) -> None:
    """Lower this process's nice value if allowed (root or CAP_SYS_NICE; else keep 0).

    Why: with the pipeline running, 9 % of sends woke ~2.9 ms late, the emulator's
    x264 encode (3.4 ms median per frame) holding both cores at the RC deadline, which
    falls at the same phase of every third 30 fps frame.  A negative nice makes the
    woken sender preempt CFS tasks of nice 0; it runs ~0.1 ms per 100 ms, so it cannot
    starve anyone.
    """
    if nice >= 0:
        return
    try:
        os.setpriority(os.PRIO_PROCESS, 0, nice)
    except (PermissionError, OSError) as e:
        log.debug("rc: could not set nice %d (%s); sending at the default priority", nice, e)


def _sender_main(spec: dict[str, Any], sock: socket.socket, arr: Any, conn: Any) -> None:
    """Child process: transmit on the grid until 'stop', the pipe closes or the parent is gone."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's: it lands the aircraft
    _raise_priority(int(spec["nice"]))
    clock = clock_from_spec(spec["clock"])
    address = tuple(spec["address"])
    parent_pid = int(spec["parent_pid"])
    shared = _SharedState(arr)

    def transmit(text: str) -> None:
        sock.sendto(text.encode("ascii"), address)

    def on_record(rec: RcSendRecord) -> None:
        conn.send(("rec", rec.t_sent, rec.sent, rec.commanded, rec.t_setpoint, rec.ttl_zeroed, rec.suppressed,
                   rec.late_s))

    def on_heartbeat(silent: bool, t: float) -> None:
        conn.send(("hb", bool(silent), float(t)))

    sender = RcSender(transmit, clock=clock, rate_hz=spec["rate_hz"], ttl_s=spec["ttl_s"], max_records=1,
                      on_record=on_record, heartbeat_timeout_s=spec["heartbeat_timeout_s"],
                      on_heartbeat=on_heartbeat)
    first = shared.read()
    if first is not None:
        sender.mirror_heartbeat(first[_HEARTBEAT] if first[_HEARTBEAT] > 0 else None)
    # Start on the parent's grid (a restarted child keeps the phase of the first one).
    pacer = DeadlinePacer(sender.period_s, start_s=float(spec["grid_start_s"]))
    pacer.advance(clock.now() - sender.period_s)  # skip the slots that passed while spawning
    torn = 0
    try:
        conn.send(("ready", os.getpid()))
        while True:
            now = clock.now()
            if pacer.due(now):
                snap = shared.read()
                if snap is None:
                    torn += 1  # keep the previous snapshot for this one send
                else:
                    _apply(sender, snap)
                sender.tick(now, deadline_s=pacer.deadline_s)
                pacer.advance(clock.now())
                continue
            wait_s = min(real_seconds(clock, pacer.wait_s(now)), PARENT_CHECK_S)
            # select(): microsecond timeout (multiprocessing's poll() rounds to whole ms),
            # and the pipe becomes readable at once on 'stop' or when the parent exits.
            readable, _, _ = select.select([conn], [], [], max(0.0, wait_s))
            if readable:
                try:
                    msg = conn.recv()
                except (EOFError, OSError):
                    break  # the parent is gone
                if msg and msg[0] == "stop":
                    break
            if os.getppid() != parent_pid:
                break
    except (BrokenPipeError, EOFError, OSError):
        pass  # the parent is gone
    finally:
        try:
            conn.send(("bye", sender.sends, sender.transmit_errors, torn))
        except (OSError, ValueError):
            pass
        sock.close()
        conn.close()


class ProcessRcSender:
    """Drop-in for :class:`~igate.drone.rc.RcSender` as the link uses it (``set_setpoint``,
    ``hover``, ``setpoint``, ``suppress_transmit``, ``pause``/``resume``, ``start``/``stop``,
    ``records``, the counters, ``on_record``), transmitting from a child process."""

    def __init__(
        self,
        sock_provider: Callable[[], socket.socket | None],
        address: tuple[str, int],
        *,
        clock: Clock = SYSTEM_CLOCK,
        rate_hz: float = 10.0,
        ttl_s: float = 0.3,
        max_records: int = 200_000,  # ~5.5 h at 10 Hz
        on_record: Callable[[RcSendRecord], None] | None = None,
        start_timeout_s: float = START_TIMEOUT_S,
        nice: int = SENDER_NICE,
        heartbeat_timeout_s: float | None = None,
        on_heartbeat: Callable[[bool, float], None] | None = None,
    ) -> None:
        if rate_hz <= 0:
            raise ValueError(f"ProcessRcSender: rate_hz must be > 0, got {rate_hz}")
        if ttl_s <= 0:
            raise ValueError(f"ProcessRcSender: ttl_s must be > 0, got {ttl_s}")
        self._clock_spec = clock_spec(clock)  # TypeError for a ManualClock: use RcSender
        self._clock = clock
        self._sock_provider = sock_provider
        self.address = (str(address[0]), int(address[1]))
        self.rate_hz = rate_hz
        self.period_s = 1.0 / rate_hz
        self.ttl_s = ttl_s
        self.start_timeout_s = start_timeout_s
        self.nice = int(nice)
        if heartbeat_timeout_s is not None and not heartbeat_timeout_s > 0:
            raise ValueError(f"ProcessRcSender: heartbeat_timeout_s must be > 0 or None, got {heartbeat_timeout_s}")
        self.heartbeat_timeout_s = heartbeat_timeout_s
        self.on_heartbeat = on_heartbeat
        self.heartbeat_trips = 0
        self.silenced = False
        self._on_record = on_record
        ctx = mp.get_context("spawn")  # MediaPipe's threads and fork() do not mix
        self._ctx = ctx
        self._shared = _SharedState(ctx.RawArray("d", _N_FIELDS))
        self._setpoint: RcSetpoint | None = None
        self._paused = False
        self._suppress_flag = False
        self.records: collections.deque[RcSendRecord] = collections.deque(maxlen=max_records)
        self.sends = 0
        self.ttl_zeroed = 0
        self.suppressed_sends = 0
        self.transmit_errors = 0
        self.sender_restarts = 0
        self.torn_reads = 0
        self._grid_start_s: float | None = None
        self._proc: Any = None
        self._conn: Any = None
        self._reader: threading.Thread | None = None
        self._stopping = threading.Event()
        self._life_lock = threading.Lock()  # stop() vs a restart publishing a new child

    # ---- inputs (same contract as RcSender)

    def set_setpoint(self, *, roll: int, pitch: int, throttle: int, yaw: int, t_setpoint: float) -> None:
        sp = RcSetpoint(roll, pitch, throttle, yaw, float(t_setpoint))  # validates -100..100
        self._setpoint = sp
        self._shared.write(roll=sp.roll, pitch=sp.pitch, throttle=sp.throttle, yaw=sp.yaw,
                           t_setpoint=sp.t_setpoint, has_setpoint=1.0, heartbeat=self._clock.now())

    def heartbeat(self, *, t_s: float | None = None) -> None:
        """The pipeline is alive (see :class:`~igate.drone.rc.RcSender`); setpoints count too."""
        self._shared.write(heartbeat=self._clock.now() if t_s is None else float(t_s))

    @property
    def t_heartbeat(self) -> float:
        return float(self._shared.arr[_HEARTBEAT])

    def hover(self) -> None:
        self.set_setpoint(roll=0, pitch=0, throttle=0, yaw=0, t_setpoint=self._clock.now())

    @property
    def setpoint(self) -> RcSetpoint | None:
        return self._setpoint

    @property
    def on_record(self) -> Callable[[RcSendRecord], None] | None:
        """Called once per transmission with its record (any thread); settable."""
        return self._on_record

    @on_record.setter
    def on_record(self, cb: Callable[[RcSendRecord], None] | None) -> None:
        self._on_record = cb

    def suppress_transmit(self, on: bool) -> None:
        self._suppress_flag = bool(on)
        self._shared.write(suppressed=1.0 if on else 0.0)

    def pause(self) -> None:
        self._paused = True
        self._shared.write(paused=1.0)

    def resume(self) -> None:
        self._paused = False
        self._shared.write(paused=0.0)

    @property
    def paused(self) -> bool:
        return self._paused

    # ---- lifecycle

    def start(self, *, gil_switch_interval_s: float | None = None) -> None:
        """Spawn the child (``gil_switch_interval_s`` is accepted for RcSender parity and
        ignored: the child's GIL is its own)."""
        if self._proc is not None:
            return
        self._stopping.clear()
        if self._grid_start_s is None:
            self._grid_start_s = self._clock.now()
        if self.t_heartbeat > 0:  # a restart after stop(): starting is a sign of life
            self.heartbeat(t_s=max(self.t_heartbeat, self._clock.now()))
        self._proc, self._conn = self._spawn()
        self._reader = threading.Thread(target=self._read_loop, name="igate-rc-proc-reader", daemon=True)
        self._reader.start()

    def _spawn(self) -> tuple[Any, Any]:
        """Start a child and wait for its 'ready'; returns (process, parent end of the pipe)."""
        sock = self._sock_provider()
        if sock is None:
            raise RuntimeError("ProcessRcSender: no command socket to send from (connect the link first)")
        parent, child = self._ctx.Pipe(duplex=True)
        spec = dict(clock=self._clock_spec, address=self.address, parent_pid=os.getpid(), rate_hz=self.rate_hz,
                    ttl_s=self.ttl_s, grid_start_s=self._grid_start_s, nice=self.nice,
                    heartbeat_timeout_s=self.heartbeat_timeout_s)
        proc = self._ctx.Process(target=_sender_main, args=(spec, sock, self._shared.arr, child),
                                 name="igate-rc-sender", daemon=True)
        proc.start()
        child.close()
        deadline = time.monotonic() + self.start_timeout_s
        try:
            while True:
                if parent.poll(0.1):
                    try:
                        msg = parent.recv()
                    except EOFError:
                        proc.join(1.0)
                        raise RuntimeError(
                            f"the RC sender process exited at start-up (exit code {proc.exitcode})") from None
                    if msg[0] == "ready":
                        break
                if not proc.is_alive():
                    raise RuntimeError(f"the RC sender process exited at start-up (exit code {proc.exitcode})")
                if time.monotonic() > deadline:
                    raise RuntimeError(f"the RC sender process did not start within {self.start_timeout_s:.0f} s")
        except BaseException:
            parent.close()
            reap_process(proc, 1.0)
            raise
        return proc, parent

    def stop(self, *, join_timeout_s: float = 1.0) -> None:
        """Stop the child (bounded: stop message, then terminate, then kill) and the reader."""
        with self._life_lock:  # a restart in progress sees this and stops its new child
            self._stopping.set()
            proc, conn = self._proc, self._conn
        if conn is not None:
            try:
                conn.send(("stop",))
            except (OSError, ValueError):
                pass
        if proc is not None:
            reap_process(proc, join_timeout_s)
        join_bounded(self._reader, timeout_s=join_timeout_s, what="rc: process reader thread")
        if conn is not None:
            conn.close()
        self._proc = self._conn = self._reader = None

    @property
    def running(self) -> bool:
        return self._proc is not None and self._proc.is_alive()

    @property
    def pid(self) -> int | None:
        return None if self._proc is None else self._proc.pid

    # ---- the reader thread (one message per send)

    def _read_loop(self) -> None:
        pump_child_messages(lambda: self._conn, self._handle, self._restart, self._stopping, what="rc")

    def _handle(self, msg: tuple) -> None:
        if msg[0] == "rec":
            rec = RcSendRecord(*msg[1:])
            self.sends += 1
            self.ttl_zeroed += rec.ttl_zeroed
            self.suppressed_sends += rec.suppressed
            self.records.append(rec)
            cb = self._on_record
            if cb is not None:
                try:
                    cb(rec)
                except Exception:
                    log.exception("rc: on_record callback failed")
        elif msg[0] == "hb":
            _, silent, t = msg
            self.silenced = bool(silent)
            self.heartbeat_trips += bool(silent)
            cb = self.on_heartbeat
            if cb is not None:
                try:
                    cb(bool(silent), float(t))
                except Exception:
                    log.exception("rc: on_heartbeat callback failed")
        elif msg[0] == "bye":
            _, _sends, errors, torn = msg
            self.transmit_errors += int(errors)
            self.torn_reads += int(torn)

    def _restart(self) -> None:
        """The child died while the link is connected: count it and start another."""
        proc = self._proc
        code = proc.exitcode if proc is not None else None
        log.error("rc: the sender process died (exit code %s); restarting it", code)
        if self._conn is not None:
            self._conn.close()
        self.sender_restarts += 1
        while not self._stopping.is_set():
            try:
                proc, conn = self._spawn()
            except (RuntimeError, OSError) as e:
                log.error("rc: restarting the sender process failed: %s", e)
                self._stopping.wait(0.5)
                continue
            with self._life_lock:
                if not self._stopping.is_set():
                    self._proc, self._conn = proc, conn
                    return
            # stop() ran while this child was starting: it holds a duplicate of the
            # command socket and would keep sending, so it must not outlive stop().
            try:
                conn.send(("stop",))
            except (OSError, ValueError):
                pass
            reap_process(proc, 1.0)
            conn.close()
            return

