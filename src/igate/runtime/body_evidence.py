"""Body evidence for binding, off the flight loop: MediaPipe Pose and the close-up face re-check on a thread.

Binding (:mod:`igate.binding`) needs body evidence for every *new* hand → person binding;
once bound, a hand track keeps its binding while both tracks live (the temporal rule).
Pose costs 50-230 ms per face region on the 2-core Xeon and the re-check ~10-20 ms per face
(``igate eval binding``, bench/binding.py): run inline, one side-by-side frame with two
candidate faces stalled the 10 Hz loop for ~0.5 s (the 2026-12-18 demo: hand frames 1.1 s
apart in the side-by-side step).  So the live flight hands the frame to this worker and
goes on: the hand stays unbound (no command, fail closed) until the evidence arrives, and
the binding it yields is adopted as the hand track's *previous* binding, so the temporal
rule keeps it only while both tracks still live and the face is still a candidate.

One job at a time (the latest wins: a job submitted while one runs replaces the waiting
one), its own Pose graph and its own face detector (MediaPipe graphs are not shared
across threads).  Replays and tests use the synchronous path of
:class:`igate.runtime.provenance.TrackProvenance` instead, so their decisions are
reproducible frame by frame.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np

from igate.binding import BindResult, FaceRef, HandRef, PoseEvidence
from igate.perception.evidence import gather_evidence

__all__ = ["BodyJob", "BodyResult", "BodyEvidenceWorker"]


@dataclass(frozen=True)
class BodyJob:
    """One frame's request: the faces to run Pose on (and to re-check) for these hands."""

    t_rx: float
    image_bgr: np.ndarray  # a copy: the worker reads it after the loop has moved on
    hands: tuple[HandRef, ...]
    faces: tuple[FaceRef, ...]
    pose_faces: tuple[int, ...]
    recheck_faces: tuple[int, ...]
    # TrackProvenance's count of operator-status changes at submission: a binding this job
    # yields is adopted only if its face track has not changed status since (None: never)
    status_epoch: int | None = None


@dataclass(frozen=True)
class BodyResult:
    job: BodyJob
    result: BindResult  # binding on the job's own frame, with its body evidence (no temporal rule)
    pose: dict[int, PoseEvidence] = field(default_factory=dict)
    pose_calls: int = 0
    recheck_calls: int = 0
    error: str | None = None


class BodyEvidenceWorker:
    """A thread that answers :class:`BodyJob` with :class:`BodyResult` (module docstring).

    ``pose_factory()`` builds the Pose probe and ``face_detector_factory()`` the re-check's
    face detector, both on the worker thread at its first job.  ``submit`` never blocks;
    ``poll`` returns the finished results and clears them.
    """

    def __init__(self, cfg: Any, *, pose_factory: Callable[[], Any],
                 face_detector_factory: Callable[[], Any] | None = None,
                 hidden_detector_factory: Callable[[], Any] | None = None) -> None:
        self.cfg = cfg
        self._pose_factory = pose_factory
        self._fd_factory = face_detector_factory
        # the re-check's detector for faces hidden beside a candidate's (perception.pose.faces_near)
        self._hidden_factory = hidden_detector_factory
        self._cv = threading.Condition()
        self._pending: BodyJob | None = None
        self._done: list[BodyResult] = []
        self._busy = False
        self._closed = False
        self.jobs_submitted = 0
        self.jobs_replaced = 0  # waiting jobs a newer one replaced
        self.jobs_done = 0
        self._thread = threading.Thread(target=self._run, name="igate-body-evidence", daemon=True)
        self._thread.start()

    # ------------------------------------------------------------------ loop side
    def submit(self, job: BodyJob) -> None:
        with self._cv:
            if self._closed:
                return
            if self._pending is not None:
                self.jobs_replaced += 1
            self._pending = job
            self.jobs_submitted += 1
            self._cv.notify()

    def poll(self) -> list[BodyResult]:
        with self._cv:
            out, self._done = self._done, []
        return out

    @property
    def idle(self) -> bool:
        with self._cv:
            return self._pending is None and not self._busy

    def wait_idle(self, timeout_s: float) -> bool:
        """Tests: block until no job waits or runs (at most ``timeout_s`` real seconds)."""
        with self._cv:
            return self._cv.wait_for(lambda: self._pending is None and not self._busy, timeout=timeout_s)

    def close(self) -> None:
        with self._cv:
            self._closed = True
            self._pending = None
            self._cv.notify_all()
        self._thread.join(timeout=5.0)

    # ------------------------------------------------------------------ worker side
    def _run(self) -> None:
        pose: Any = None
        fd: Any = None
        hfd: Any = None
        _lower_priority(self.cfg.binding.pose_worker_nice)
        try:
            while True:
                with self._cv:
                    self._cv.wait_for(lambda: self._pending is not None or self._closed)
                    if self._closed:
                        return
                    job, self._pending = self._pending, None
                    self._busy = True
                try:
                    if pose is None:
                        pose = self._pose_factory()
                    if fd is None and self._fd_factory is not None and job.recheck_faces:
                        fd = self._fd_factory()
                    if hfd is None and self._hidden_factory is not None and job.recheck_faces:
                        hfd = self._hidden_factory()
                    res = self._answer(job, pose, fd, hfd)
                except Exception as e:  # noqa: BLE001 - no evidence is no binding: fail closed, say why
                    res = BodyResult(job=job, result=BindResult(bindings=()), error=f"{type(e).__name__}: {e}")
                with self._cv:
                    self._done.append(res)
                    self.jobs_done += 1
                    self._busy = False
                    self._cv.notify_all()
        finally:
            for g in (pose, fd, hfd):
                if g is not None and hasattr(g, "close"):
                    g.close()

    def _answer(self, job: BodyJob, pose: Any, fd: Any, hfd: Any = None) -> BodyResult:
        from igate.perception.pose import faces_near, recheck_geometry  # noqa: PLC0415

        faces = list(job.faces)
        recheck = None
        if fd is not None:
            geo = recheck_geometry(self.cfg)

            def recheck(img: np.ndarray, f: FaceRef) -> list[FaceRef]:
                return faces_near(fd, img, f, self.cfg.binding, tracked=faces, hidden_detector=hfd, geometry=geo)
        # the job's own frame only: no temporal rule here (the loop applies it to the result)
        got = gather_evidence(job.image_bgr, job.hands, faces, cfg=self.cfg.binding, probe=pose, recheck=recheck,
                              pose_faces=job.pose_faces, recheck_faces=job.recheck_faces, previous={})
        return BodyResult(job=job, result=got.result, pose=got.pose, pose_calls=got.pose_calls,
                          recheck_calls=got.recheck_calls)


def _lower_priority(nice: int) -> None:
    """Raise this thread's nice value (Linux: per thread, inherited by the threads MediaPipe
    starts from it), so that on a loaded 2-core host the flight loop wins the CPU and the
    evidence waits: in the 2026-12-18 demo at load 3-4, Pose every 0.5 s for a bystander's
    hand slowed face detection to one update per 0.6 s and face tracks ended on the gap."""
    import os  # noqa: PLC0415

    if nice <= 0 or not hasattr(os, "setpriority"):
        return
    try:
        os.setpriority(os.PRIO_PROCESS, threading.get_native_id(), os.getpriority(os.PRIO_PROCESS, 0) + int(nice))
    except OSError:
        pass  # not permitted here: the evidence competes at the loop's priority
