"""The embedder in a separate process, fed the freshest crops, never blocking the caller.

Why a process: dlib's descriptor (~100 ms per face here) holds the GIL; on a thread it
stalled a 1 ms sleep loop on the main thread by a median 104 ms (p95 169 ms).  The
child is started with the ``spawn`` context (MediaPipe's threads and ``fork`` do not
mix) and lowers its own priority (nice +5) so on 2 cores the control loop wins.

Transport: one shared-memory block holding up to ``max_faces`` chips plus a duplex
pipe for small messages (a job header of a few hundred bytes; results of n x dim
float32).  Chips are cut in the caller's process (``Cropper.prepare``, ~1 ms), so
frames never cross the process boundary.

Selection policy under load (exactly):

1. Per ``submit`` (one frame's detections): drop faces whose detection is older than
   ``max_crop_age_s`` now; of the fresh ones keep ``faces_per_job()``, **least recently
   embedded first** (faces matched across frames by box centre within 0.06 of the frame),
   then largest by box area (so with no history: the largest, as before).  The job size
   is ``floor(job_budget_ms / per-face cost)`` clipped to [1, ``max_faces``], the per-face
   cost being the child's own measured time per face (an EMA over jobs): a score reaches
   the gate only if its detection is <= 0.35 s old when applied, and a detection can wait
   one job in the pending slot and then take one job, so the budget (150 ms,
   ``identity.embed_job_budget_ms``) keeps 2 jobs + the detector's ~30 ms inside 0.35 s.
   With dlib's onnx backend (~15 ms per face alone, less in a batch) that is all 8 faces
   (``identity.max_faces_embedded``) in one batched call on every face-detection frame
   the child is free for (faces run every 4th frame: 7.5 Hz at 30 fps); on a loaded
   machine fewer per job, taking turns; with dlib-bin (~100 ms per face) one per job.
   ``job_budget_ms=0`` turns sizing off (always ``max_faces``; deterministic replays,
   where the wall-clock cost must not change which faces are scored).
2. At most **one job in flight**, one process with one onnxruntime thread
   (``identity.dlib.onnx_threads``): it owns one of the 2 cores; a second job or thread
   would take the core the control loop and MediaPipe need.  If the child is busy (or still starting), the
   submission goes into a single *pending* slot, replacing any older pending one
   (queue depth 1, latest wins; replacements are counted).  Pending submissions keep a
   reference to the frame and are cropped only when dispatched.
3. When a result arrives (in ``poll``), the pending submission is dispatched if its
   detections are still fresh, else dropped (counted).

``poll()`` is non-blocking (``Connection.poll(0)``) and returns :class:`EmbedResult`
objects carrying the detection's ``seq`` and ``t_rx``.  A dead or failed child never
raises from ``submit``/``poll``: the worker reports ``healthy == False`` and ``error``,
and no results arrive, so the gate closes by its absence rule.  Start-up errors
(corrupt model file, ...) raise :class:`EmbedderWorkerError` from ``start``/``wait_ready``.

Lifecycle (issue 18 items 3 and 7):

* **Death is never silent.**  ``poll()`` notices a child that exited after it was
  ready (killed, OOM, a crash in dlib): it reports ``embedder_died`` through
  ``on_event(kind, detail)``, drops the job in flight, and starts a new child (with
  a new shared-memory segment, as the RC sender is restarted) without blocking;
  ``embedder_restarted`` follows when the new one is ready.  After
  ``max_restarts`` consecutive deaths with no result in between it gives up:
  ``embedder_lost``, ``status == "lost"`` (shown on the overlay), the gate stays
  closed for the rest of the flight.  ``status`` is "starting" / "ok" /
  "restarting" / "lost"; ``restarts`` counts the children started after a death.
* **No segment outlives the processes.**  The face-chip segment is unlinked from
  /dev/shm as soon as both sides have it mapped (the child's "ready"), so a SIGKILL
  of the whole process group (systemd, docker) leaves no face crops behind; the
  mappings stay valid until each side closes them.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import time
from dataclasses import dataclass, field
from multiprocessing import shared_memory
from typing import TYPE_CHECKING, Any, Sequence

if TYPE_CHECKING:
    from igate.config import IdentityConfig

import numpy as np

from igate.clock import SYSTEM_CLOCK, Clock
from igate.identity.embedder import CropError, EmbedderSpec, EmbedderWorkerError
from igate.perception.types import FaceDetection


#: Two detections are the same face if their box centres are this close (fraction of the frame).
_SAME_FACE_NORM = 0.06
#: Faces not embedded for this long are forgotten (then they count as never embedded).
_FACE_MEMORY_S = 5.0
#: Weight of the newest job in the per-face cost estimate (about the last 3 jobs count).
_COST_EMA_ALPHA = 0.3


@dataclass(frozen=True)
class EmbedResult:
    """Embeddings of one dispatched submission (rows align with ``detections``)."""

    seq: int
    t_rx: float
    detections: tuple[FaceDetection, ...]
    embeddings: np.ndarray  # (n, dim) float32, unit rows
    t_submitted: float  # caller clock, when the chips were handed over
    t_result: float  # caller clock, when poll() received it
    compute_ms: float  # the child's own embedding time


@dataclass
class WorkerStats:
    submissions: int = 0
    dispatched: int = 0
    results: int = 0
    pending_replaced: int = 0  # a newer submission took the pending slot
    pending_dropped_stale: int = 0  # pending went stale before the child was free
    faces_stale: int = 0  # faces refused at submit for age > max_crop_age_s
    faces_beyond_max: int = 0  # fresh faces beyond the max_faces largest
    crop_errors: int = 0
    job_errors: int = 0
    compute_ms: list[float] = field(default_factory=list)


@dataclass
class _Pending:
    image_rgb: np.ndarray
    detections: tuple[FaceDetection, ...]
    seq: int
    t_rx: float


def _worker_main(spec: EmbedderSpec, shm_name: str, conn: Any) -> None:
    """Child process: build the embedder, then serve jobs until 'stop' or EOF."""
    try:
        os.nice(5)
    except OSError:
        pass
    shm = shared_memory.SharedMemory(name=shm_name, create=False)
    # No resource_tracker.unregister here: a spawned child shares the parent's tracker,
    # where the name is one set entry; the parent unregisters it once when it unlinks.
    # Mapped on both sides: the parent unlinks the name now, before the model loads (s).
    conn.send(("attached",))
    try:
        embedder = spec.build()
    except Exception as exc:  # report any start-up failure as text; the parent raises it typed
        conn.send(("error", f"{type(exc).__name__}: {exc}"))
        shm.close()
        conn.close()
        return
    conn.send(("ready", embedder.embedder_id, int(embedder.dim), int(embedder.chip_size_px)))
    try:
        while True:
            try:
                msg = conn.recv()
            except (EOFError, OSError):
                break
            if msg[0] == "stop":
                break
            if msg[0] == "job":
                _, job_id, n, size = msg
                try:
                    chips = np.ndarray((n, size, size, 3), dtype=np.uint8, buffer=shm.buf).copy()
                    t0 = time.perf_counter()
                    embs = embedder.embed_chips(chips)
                    conn.send(("result", job_id, embs, (time.perf_counter() - t0) * 1e3))
                except Exception as exc:
                    conn.send(("job_error", job_id, f"{type(exc).__name__}: {exc}"))
    finally:
        shm.close()
        conn.close()


class EmbedderWorker:
    """A child process embedding the freshest face chips (see the module docstring).

    Use as a context manager or call ``start()`` / ``close()``.
    """

    def __init__(
        self,
        spec: EmbedderSpec,
        *,
        max_faces: int = 2,
        max_crop_age_s: float = 0.35,
        job_budget_ms: float = 0.0,
        clock: Clock = SYSTEM_CLOCK,
        start_method: str = "spawn",
        max_restarts: int = 3,
    ) -> None:
        if start_method not in ("spawn", "forkserver"):
            raise ValueError(f"EmbedderWorker start_method: 'spawn' or 'forkserver' (never fork), got {start_method!r}")
        if int(max_faces) < 1:
            raise ValueError(f"EmbedderWorker max_faces must be >= 1, got {max_faces}")
        # Resolve here, in the parent: the child then loads exactly this (pinned) build, and
        # the manifest's implementation (EmbedderSpec.manifest_info) is the one that scores.
        self.spec = spec.resolved()
        self.max_faces = int(max_faces)
        self.max_crop_age_s = float(max_crop_age_s)
        if not (float(job_budget_ms) >= 0.0):
            raise ValueError(f"EmbedderWorker job_budget_ms must be >= 0 (0 = no sizing), got {job_budget_ms}")
        self.job_budget_ms = float(job_budget_ms)
        self.face_cost_ms: float | None = None  # EMA of the child's time per face
        self._last_embedded: list[list[float]] = []  # [cx, cy, t] of faces recently dispatched
        self.clock = clock
        self._ctx = mp.get_context(start_method)
        self._cropper = spec.build_cropper()
        self.chip_size_px = int(spec.chip_size_px)
        self.stats = WorkerStats()
        self.embedder_id: str | None = None
        self.dim: int | None = None
        self.error: str | None = None
        self._proc: Any = None
        self._conn: Any = None
        self._shm: shared_memory.SharedMemory | None = None
        self._ready = False
        self._in_flight: tuple[int, _Pending, float] | None = None  # (job_id, submission, t_submitted)
        self._pending: _Pending | None = None
        self._job_id = 0
        self.max_restarts = int(max_restarts)
        self.restarts = 0  # children started after a death
        self._deaths_in_a_row = 0  # reset by a result
        self._lost = False
        self._closing = False
        self._unlinked = False
        self.final_status: str | None = None
        # Called with (kind, detail) for embedder_died / embedder_restarted / embedder_lost
        # (``igate fly`` writes them as events); never raises into the caller.
        self.on_event: Any = None

    @classmethod
    def from_config(cls, ident: IdentityConfig, *, clock: Clock = SYSTEM_CLOCK, size_jobs: bool = True) -> "EmbedderWorker":
        """``size_jobs=False`` (deterministic replays): always ``max_faces_embedded`` per job."""
        return cls(
            EmbedderSpec.from_config(ident),
            max_faces=ident.max_faces_embedded,
            max_crop_age_s=ident.max_crop_age_s,
            job_budget_ms=float(ident.embed_job_budget_ms) if size_jobs else 0.0,
            clock=clock,
            max_restarts=ident.embedder_max_restarts,
        )

    # ------------------------------------------------------------------ lifecycle

    def start(self, *, wait: bool = True, timeout_s: float = 120.0) -> "EmbedderWorker":
        """Spawn the child.  With ``wait``, block until its models are loaded (start-up
        phase only; spawning + importing dlib takes a few seconds on this CPU)."""
        if self._proc is not None:
            return self
        self._closing = False
        nbytes = self.max_faces * self.chip_size_px * self.chip_size_px * 3
        self._shm = shared_memory.SharedMemory(create=True, size=nbytes)
        self._unlinked = False
        parent_conn, child_conn = self._ctx.Pipe(duplex=True)
        self._conn = parent_conn
        self._proc = self._ctx.Process(
            target=_worker_main, args=(self.spec, self._shm.name, child_conn), name="igate-embedder", daemon=True
        )
        self._proc.start()
        child_conn.close()
        if wait:
            self.wait_ready(timeout_s=timeout_s)
        return self

    def wait_ready(self, *, timeout_s: float = 120.0) -> None:
        """Block until the child reports ready; raise EmbedderWorkerError on its failure."""
        if self._proc is None:
            raise EmbedderWorkerError("EmbedderWorker.wait_ready: call start() first")
        deadline = time.monotonic() + timeout_s  # real time: a child process does not follow a manual clock
        while not self._ready:
            self._drain()
            if self.error is not None:
                raise EmbedderWorkerError(f"embedder process failed: {self.error}")
            if self._ready:
                break
            if time.monotonic() > deadline:
                raise EmbedderWorkerError(f"embedder process not ready after {timeout_s:.0f} s")
            self._conn.poll(0.05)

    @property
    def ready(self) -> bool:
        return self._ready

    @property
    def busy(self) -> bool:
        return self._in_flight is not None

    @property
    def waiting(self) -> bool:
        """A job in flight or one queued behind it (a synchronous caller waits for both)."""
        return self._in_flight is not None or self._pending is not None

    @property
    def healthy(self) -> bool:
        return self.error is None and self._proc is not None and self._proc.is_alive()

    @property
    def status(self) -> str:
        """'starting' | 'ok' | 'restarting' (a new child after a death) | 'lost' (gave up) | 'closed'."""
        if self._lost:
            return "lost"
        if self._closing:
            return "closed"
        if self._ready:
            return "ok"
        return "restarting" if self.restarts else "starting"

    @property
    def shm_name(self) -> str | None:
        return None if self._shm is None else self._shm.name

    def _event(self, kind: str, detail: str) -> None:
        cb = self.on_event
        if cb is None:
            return
        try:
            cb(kind, detail)
        except Exception:  # an event sink must never take the identity path down
            import logging  # noqa: PLC0415

            logging.getLogger(__name__).exception("embedder: on_event callback failed")

    def _unlink_shm(self) -> None:
        """Remove the segment's name from /dev/shm (both mappings stay valid)."""
        if self._shm is not None and not self._unlinked:
            self._unlinked = True
            try:
                self._shm.unlink()
            except FileNotFoundError:
                pass

    def _release_child(self) -> None:
        """Forget a dead child: reap it, close its pipe and its segment."""
        if self._proc is not None:
            self._proc.join(0.1)
            self._proc = None
        if self._conn is not None:
            self._conn.close()
            self._conn = None
        if self._shm is not None:
            self._unlink_shm()
            try:
                self._shm.close()
            except BufferError:
                pass
            self._shm = None
        self._ready = False
        self._in_flight = None

    def _check_alive(self) -> None:
        """Detect a child that died after start-up and restart it (or give up, loudly)."""
        if self._closing or self._lost or self._proc is None:
            return
        if self._proc.is_alive():
            return  # alive (a bad 'ready' or a job error is reported through error, not here)
        code = self._proc.exitcode
        was = "ready" if self._ready else "starting"
        self._deaths_in_a_row += 1
        detail = f"embedder process exited (code {code}) while {was}; identity is unavailable"
        self._event("embedder_died", detail)
        self._release_child()
        if self._deaths_in_a_row > self.max_restarts:
            self._lost = True
            self.error = f"embedder process lost after {self.restarts} restart(s) (last exit code {code})"
            self._event("embedder_lost", self.error + "; the gate stays closed for the rest of the flight")
            return
        self.restarts += 1
        self.error = None
        try:
            self.start(wait=False)
        except Exception as exc:  # noqa: BLE001 - cannot even spawn: give up loudly
            self._lost = True
            self.error = f"embedder process could not be restarted: {type(exc).__name__}: {exc}"
            self._event("embedder_lost", self.error)

    def close(self, *, timeout_s: float = 5.0) -> None:
        if not self._closing:
            self.final_status = self.status  # what the run's summary reports (ok / restarting / lost)
        self._closing = True
        if self._proc is not None:
            try:
                self._conn.send(("stop",))
            except (OSError, BrokenPipeError, ValueError):
                pass
            self._proc.join(timeout_s)
            if self._proc.is_alive():
                self._proc.terminate()
                self._proc.join(timeout_s)
            self._proc = None
        if self._conn is not None:
            self._conn.close()
            self._conn = None
        if self._shm is not None:
            self._shm.close()
            self._unlink_shm()
            self._shm = None
        self._ready = False
        self._in_flight = None
        self._pending = None

    def __enter__(self) -> "EmbedderWorker":
        return self.start()

    def __exit__(self, *exc: Any) -> None:
        self.close()

    # ------------------------------------------------------------------ hot path

    def faces_per_job(self) -> int:
        """How many faces the next job takes (see the module docstring, rule 1)."""
        if self.job_budget_ms <= 0.0 or self.face_cost_ms is None:
            return self.max_faces if self.job_budget_ms <= 0.0 else 1  # unmeasured: one face first
        return max(1, min(self.max_faces, int(self.job_budget_ms // max(self.face_cost_ms, 1e-3))))

    def _last_embedded_t(self, d: FaceDetection) -> float:
        cx, cy = d.centre_norm
        for e in self._last_embedded:
            if abs(e[0] - cx) <= _SAME_FACE_NORM and abs(e[1] - cy) <= _SAME_FACE_NORM:
                return e[2]
        return -float("inf")

    def select_faces(self, detections: Sequence[FaceDetection], *, now: float) -> tuple[FaceDetection, ...]:
        """Fresh faces (age <= max_crop_age_s), least recently embedded first, then the
        largest box area, at most ``faces_per_job()``."""
        fresh = [d for d in detections if 0.0 <= now - d.t_rx <= self.max_crop_age_s]
        self.stats.faces_stale += len(detections) - len(fresh)
        fresh.sort(key=lambda d: (self._last_embedded_t(d), -d.area_frac))
        n = self.faces_per_job()
        self.stats.faces_beyond_max += max(0, len(fresh) - n)
        return tuple(fresh[:n])

    def _note_embedded(self, dets: Sequence[FaceDetection], *, now: float) -> None:
        keep = [e for e in self._last_embedded if now - e[2] <= _FACE_MEMORY_S]
        for d in dets:
            cx, cy = d.centre_norm
            for e in keep:
                if abs(e[0] - cx) <= _SAME_FACE_NORM and abs(e[1] - cy) <= _SAME_FACE_NORM:
                    e[0], e[1], e[2] = cx, cy, now
                    break
            else:
                keep.append([cx, cy, now])
        self._last_embedded = keep

    def submit(self, image_rgb: np.ndarray, detections: Sequence[FaceDetection]) -> str:
        """Offer one frame's faces.  Never blocks.  Returns what happened:
        'dispatched' | 'pending' (child busy/starting; latest wins) | 'no_fresh_face' | 'unhealthy'."""
        if self._proc is None or self.error is not None:
            return "unhealthy"
        now = self.clock.now()
        chosen = self.select_faces(detections, now=now)
        if not chosen:
            return "no_fresh_face"
        self.stats.submissions += 1
        sub = _Pending(image_rgb=image_rgb, detections=chosen, seq=chosen[0].seq, t_rx=max(d.t_rx for d in chosen))
        if self._ready and self._in_flight is None:
            return "dispatched" if self._dispatch(sub, now=now) else "no_fresh_face"
        if self._pending is not None:
            self.stats.pending_replaced += 1
        self._pending = sub
        return "pending"

    def poll(self) -> list[EmbedResult]:
        """Results received since the last call (non-blocking); dispatches the pending job.
        Also the place a dead child is noticed and restarted (see the module docstring)."""
        results = self._drain()
        self._check_alive()
        if self._ready and self._in_flight is None and self._pending is not None:
            sub, self._pending = self._pending, None
            now = self.clock.now()
            if all(0.0 <= now - d.t_rx <= self.max_crop_age_s for d in sub.detections):
                self._dispatch(sub, now=now)
            else:
                self.stats.pending_dropped_stale += 1
        return results

    # ------------------------------------------------------------------ internals

    def _dispatch(self, sub: _Pending, *, now: float) -> bool:
        chips = []
        dets = []
        for d in sub.detections:
            try:
                chips.append(self._cropper.prepare(sub.image_rgb, d))
                dets.append(d)
            except CropError:
                self.stats.crop_errors += 1
        if not chips:
            return False
        assert self._shm is not None
        n, s = len(chips), self.chip_size_px
        view = np.ndarray((self.max_faces, s, s, 3), dtype=np.uint8, buffer=self._shm.buf)
        view[:n] = np.stack(chips)
        del view  # release the buffer export before anything else touches the block
        self._job_id += 1
        try:
            self._conn.send(("job", self._job_id, n, s))
        except (OSError, BrokenPipeError, ValueError) as exc:
            self.error = f"cannot reach the embedder process: {exc}"
            return False
        self._in_flight = (self._job_id, _Pending(sub.image_rgb, tuple(dets), sub.seq, sub.t_rx), now)
        self.stats.dispatched += 1
        self._note_embedded(dets, now=now)
        return True

    def _drain(self) -> list[EmbedResult]:
        out: list[EmbedResult] = []
        if self._conn is None:
            return out
        try:
            while self._conn.poll(0):
                msg = self._conn.recv()
                kind = msg[0]
                if kind == "attached":
                    # Both sides have the segment mapped: its name can go, so a SIGKILL of the
                    # whole process group leaves no face crops in /dev/shm (issue 18 item 7).
                    self._unlink_shm()
                elif kind == "ready":
                    _, self.embedder_id, self.dim, chip = msg
                    if chip != self.chip_size_px:
                        self.error = f"child chip size {chip} != expected {self.chip_size_px}"
                    self._ready = True
                    self._unlink_shm()  # (already done at 'attached'; idempotent)
                    if self.restarts:
                        self._event("embedder_restarted", f"embedder process #{self.restarts + 1} ready "
                                                          f"(pid {self._proc.pid if self._proc else '?'})")
                elif kind == "error":
                    self.error = msg[1]
                elif kind in ("result", "job_error"):
                    job_id = msg[1]
                    if self._in_flight is None or self._in_flight[0] != job_id:
                        continue
                    _, sub, t_sub = self._in_flight
                    self._in_flight = None
                    if kind == "job_error":
                        self.stats.job_errors += 1
                        continue
                    embs, compute_ms = msg[2], float(msg[3])
                    self._deaths_in_a_row = 0  # a child that produced a result was a working one
                    per_face = compute_ms / max(1, len(sub.detections))
                    self.face_cost_ms = per_face if self.face_cost_ms is None else (
                        _COST_EMA_ALPHA * per_face + (1.0 - _COST_EMA_ALPHA) * self.face_cost_ms)
                    self.stats.results += 1
                    self.stats.compute_ms.append(compute_ms)
                    out.append(
                        EmbedResult(
                            seq=sub.seq,
                            t_rx=sub.t_rx,
                            detections=sub.detections,
                            embeddings=np.asarray(embs, dtype=np.float32),
                            t_submitted=t_sub,
                            t_result=self.clock.now(),
                            compute_ms=compute_ms,
                        )
                    )
        except (EOFError, OSError) as exc:
            self.error = self.error or f"embedder process connection lost: {exc!r}"
        lost = self.error is None or self.error.startswith("embedder process connection lost")
        if lost and self._proc is not None and not self._proc.is_alive():
            self.error = f"embedder process exited (code {self._proc.exitcode})"
        return out

    def __repr__(self) -> str:
        return f"EmbedderWorker(spec={self.spec!r}, ready={self._ready}, busy={self.busy}, error={self.error!r})"
