"""The body-evidence passes of one binding, in one place.

:func:`igate.binding.bind_hands` is pure: on geometry alone it names the faces it needs body
evidence for (``pose_needed``, ``recheck_needed``), and after a first look the faces whose
whole region Pose should see (``pose_whole_needed``).  :func:`gather_evidence` runs that
sequence on one frame:

1. MediaPipe Pose on each face in ``pose_faces``, on her own cell of the picture
   (:meth:`igate.perception.pose.PoseProbe.probe`);
2. the close-up face re-check around each face in ``recheck_faces``
   (:func:`igate.perception.pose.faces_near`), when a re-check is available;
3. bind with that evidence;
4. for one-candidate hands her cell's pose did not bind: Pose on her whole region (no cell
   split), and bind again.

Three callers share it, so they cannot drift apart: the inline flight path
(:class:`igate.runtime.provenance.TrackProvenance`: replays and manual-clock runs), the
body-evidence worker (:mod:`igate.runtime.body_evidence`: live flights) and ``igate eval
binding`` (:func:`igate.analysis.binding_eval.bind_composite`).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any, Callable, Collection, Mapping, Sequence

import numpy as np

from igate.binding import BindResult, FaceRef, HandRef, PoseEvidence, bind_hands
from igate.config import BindingConfig

__all__ = ["Evidence", "gather_evidence"]

# recheck(image_bgr, face) -> the faces found close up around ``face`` (faces_near, bound to a detector)
Recheck = Callable[[np.ndarray, FaceRef], Sequence[FaceRef]]


@dataclass(frozen=True)
class Evidence:
    """What one run of the passes gave: the binding with its evidence, and what it cost."""

    result: BindResult
    pose: dict[int, PoseEvidence] = field(default_factory=dict)  # face track -> Pose on her cell
    pose_whole: dict[int, PoseEvidence] = field(default_factory=dict)  # face track -> Pose on her whole region
    recheck: dict[int, list[FaceRef]] | None = None  # face track -> faces found close up; None: not run
    pose_calls: int = 0
    recheck_calls: int = 0
    bind_ms: float = 0.0  # time spent in bind_hands (both calls)


def gather_evidence(image_bgr: np.ndarray, hands: Sequence[HandRef], faces: Sequence[FaceRef], *, cfg: BindingConfig,
                    probe: Any, recheck: Recheck | None, pose_faces: Collection[int],
                    recheck_faces: Collection[int], previous: Mapping[int, int] | None = None,
                    timings: dict[str, list[float]] | None = None) -> Evidence:
    """Run the passes (module docstring) and return the binding they give.

    ``pose_faces`` / ``recheck_faces`` are a first :func:`bind_hands` call's ``pose_needed`` /
    ``recheck_needed``; ``cfg`` the config's binding section; ``probe`` a :class:`~igate.perception.pose.PoseProbe` (or one that
    answers ``probe`` alike); ``recheck`` None: no re-check evidence (binding then forms no new
    binding that needs it: fail closed); ``previous`` the temporal rule's bindings.
    ``timings`` (optional) gets one ``pose_ms`` entry per Pose call.
    """
    faces = list(faces)
    hands = list(hands)
    ev: dict[int, PoseEvidence] = {}
    for f in faces:
        if f.track_id in pose_faces:
            ev[f.track_id] = _probe(probe, image_bgr, f, cfg, faces, timings)
    found: dict[int, list[FaceRef]] | None = None
    if recheck_faces and recheck is not None:
        found = {f.track_id: list(recheck(image_bgr, f)) for f in faces if f.track_id in recheck_faces}
    kw: dict[str, Any] = {"recheck": found} if found is not None else {}
    t0 = time.perf_counter()
    res = bind_hands(hands, faces, cfg=cfg, previous=previous, pose=ev, **kw)
    bind_ms = (time.perf_counter() - t0) * 1e3
    whole: dict[int, PoseEvidence] = {}
    if res.pose_whole_needed:
        # one-candidate hands her cell's pose did not bind: Pose on her whole region
        for f in faces:
            if f.track_id in res.pose_whole_needed:
                whole[f.track_id] = _probe(probe, image_bgr, f, cfg, faces, timings, split_cells=False)
        t0 = time.perf_counter()
        res = bind_hands(hands, faces, cfg=cfg, previous=previous, pose=ev, pose_whole=whole, **kw)
        bind_ms += (time.perf_counter() - t0) * 1e3
    return Evidence(result=res, pose=ev, pose_whole=whole, recheck=found, pose_calls=len(ev) + len(whole),
                    recheck_calls=len(found or {}), bind_ms=bind_ms)


def _probe(probe: Any, image_bgr: np.ndarray, face: FaceRef, cfg: Any, faces: list[FaceRef],
           timings: dict[str, list[float]] | None, **kw: Any) -> PoseEvidence:
    t0 = time.perf_counter()
    out = probe.probe(image_bgr, face, cfg, other_faces=faces, **kw)
    if timings is not None:
        timings.setdefault("pose_ms", []).append((time.perf_counter() - t0) * 1e3)
    return out
