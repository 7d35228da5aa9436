"""Enrolment: N accepted face crops -> the template E_auth (held in memory only).

``enrol()`` reads frames until ``n`` crops pass the quality rules, embeds them and
returns the re-normalised mean of the unit embeddings (the paper's N = 20; the network
is frozen, enrolment only averages).  A frame's crop is accepted when:

* exactly one face is detected (two faces at enrolment = ambiguous operator);
* the box's shorter side is >= ``min_face_px`` and the detection score >= ``min_score``;
* the crop is sharp: variance of the Laplacian of the chip >= ``min_sharpness``
  (motion blur and defocus collapse it; see ``align.sharpness_laplacian_var``);
* the crop can be made at all (keypoints/box inside the frame).

**The template lives in memory only.**  :class:`Template` prints no components, refuses
to be pickled or deep-copied (so it cannot reach a queue, a cache, ``np.save`` or a run
directory by accident) and is not JSON-serialisable.  ``scan.scan_for_template`` checks
a run directory for leaks after the fact.

Enrolment is a blocking start-up phase (before take-off), so it calls the embedder in
this process; pass the same embedder kind the worker uses so ids match.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Iterable, Protocol

if TYPE_CHECKING:
    from igate.config import IdentityConfig

import cv2
import numpy as np

from igate.clock import SYSTEM_CLOCK, Clock
from igate.identity.align import sharpness_laplacian_var
from igate.identity.embedder import CropError, Embedder, IdentityError, l2_normalise
from igate.perception.types import FaceDetection, Frame


class EnrolmentError(IdentityError):
    """Enrolment could not collect enough acceptable crops (timeout or end of input)."""


class FaceDetectorLike(Protocol):
    def detect(self, frame: Frame) -> list[FaceDetection]: ...


class Template:
    """The enrolled operator's unit embedding.  In memory only: no repr of components,
    no pickling, no deep copy, no JSON.  ``cosine`` gives S_t for one or many embeddings."""

    __slots__ = ("_vector", "embedder_id", "n_samples", "stats", "_samples")

    def __init__(
        self,
        vector: np.ndarray,
        *,
        embedder_id: str,
        n_samples: int,
        stats: "EnrolmentStats | None" = None,
        samples: np.ndarray | None = None,
    ) -> None:
        v = l2_normalise(np.asarray(vector))[0]
        v.setflags(write=False)
        self._vector = v
        self.embedder_id = str(embedder_id)
        self.n_samples = int(n_samples)
        self.stats = stats
        self._samples = samples

    @classmethod
    def from_embeddings(
        cls, embeddings: np.ndarray, *, embedder_id: str, stats: "EnrolmentStats | None" = None, keep_samples: bool = False
    ) -> "Template":
        """Mean of the unit embeddings, re-normalised (rows are normalised first)."""
        e = np.asarray(embeddings)
        if e.ndim != 2 or len(e) == 0:
            raise EnrolmentError(f"Template.from_embeddings: expected (n >= 1, dim) embeddings, got shape {e.shape}")
        unit = l2_normalise(e)
        samples = None
        if keep_samples:
            samples = unit.copy()
            samples.setflags(write=False)
        return cls(unit.astype(np.float64).mean(axis=0), embedder_id=embedder_id, n_samples=len(unit), stats=stats, samples=samples)

    @property
    def dim(self) -> int:
        return int(self._vector.shape[0])

    @property
    def vector(self) -> np.ndarray:
        """Read-only view of the unit template vector (memory only: never write it out)."""
        return self._vector

    @property
    def samples(self) -> np.ndarray | None:
        """The unit enrolment embeddings, only if enrolled with keep_samples=True (tests, scans)."""
        return self._samples

    def cosine(self, embeddings: np.ndarray) -> np.ndarray | float:
        """S = <phi(c), E_auth> for a (dim,) unit vector (-> float) or (n, dim) rows (-> (n,))."""
        e = np.asarray(embeddings, dtype=np.float32)
        if e.shape[-1] != self.dim:
            raise ValueError(f"Template.cosine: embedding dim {e.shape[-1]} != template dim {self.dim}")
        s = e @ self._vector
        return float(s) if e.ndim == 1 else s.astype(np.float64)

    def __repr__(self) -> str:
        return f"Template(embedder_id={self.embedder_id!r}, dim={self.dim}, n_samples={self.n_samples})"

    __str__ = __repr__

    def __reduce_ex__(self, protocol: Any) -> Any:
        raise TypeError("Template refuses to be pickled or copied: the enrolled template lives in memory only")

    def __reduce__(self) -> Any:
        raise TypeError("Template refuses to be pickled or copied: the enrolled template lives in memory only")

    def __getstate__(self) -> Any:
        raise TypeError("Template refuses to be pickled: the enrolled template lives in memory only")

    def __deepcopy__(self, memo: Any) -> Any:
        raise TypeError("Template refuses to be deep-copied: the enrolled template lives in memory only")


@dataclass
class EnrolmentStats:
    """What enrolment saw (scalars only: safe to log)."""

    frames_seen: int = 0
    accepted: int = 0
    rejected: Counter = field(default_factory=Counter)  # reason -> count
    elapsed_s: float = 0.0
    min_sample_cosine: float | None = None  # the least typical accepted crop vs the template
    mean_sample_cosine: float | None = None

    def to_dict(self) -> dict[str, Any]:
        return {
            "frames_seen": self.frames_seen,
            "accepted": self.accepted,
            "rejected": dict(self.rejected),
            "elapsed_s": self.elapsed_s,
            "min_sample_cosine": self.min_sample_cosine,
            "mean_sample_cosine": self.mean_sample_cosine,
        }


def _as_frame(item: Any, index: int, clock: Clock) -> Frame:
    if isinstance(item, Frame):
        return item
    img = np.asarray(item)
    if img.dtype != np.uint8 or img.ndim != 3 or img.shape[2] != 3:
        raise EnrolmentError(f"enrol: frame {index} must be a Frame or an H x W x 3 uint8 BGR image, got {img.dtype} {img.shape}")
    t = clock.now()
    return Frame(seq=index, image_bgr=img, t_rx=t, t_decoded=t, decode_ms=0.0)


def check_crop_quality(
    detections: list[FaceDetection],
    *,
    min_face_px: float,
    min_score: float,
) -> str | None:
    """None if the frame's detections pass the geometric rules, else the rejection reason."""
    if len(detections) == 0:
        return "no_face"
    if len(detections) > 1:
        return "several_faces"
    d = detections[0]
    _, _, w, h = d.box_px
    if min(w, h) < min_face_px:
        return "too_small"
    if d.score < min_score:
        return "low_score"
    return None


def enrol(
    frames: Iterable[Any],
    detector: FaceDetectorLike,
    embedder: Embedder,
    *,
    n: int = 20,
    min_face_px: float = 40,
    min_score: float = 0.6,
    min_sharpness: float = 10.0,
    timeout_s: float = 60.0,
    clock: Clock = SYSTEM_CLOCK,
    keep_samples: bool = False,
) -> Template:
    """Collect ``n`` accepted crops from ``frames`` (Frame or BGR arrays) -> Template.

    Raises :class:`EnrolmentError` (with the rejection counts) if the frames run out or
    ``timeout_s`` passes on ``clock`` first.  ``keep_samples`` keeps the unit enrolment
    embeddings on the template (memory only; for tests and leak scans).
    """
    if int(n) < 1:
        raise ValueError(f"enrol: n must be >= 1, got {n}")
    stats = EnrolmentStats()
    t0 = clock.now()
    chips: list[np.ndarray] = []
    for i, item in enumerate(frames):
        if clock.now() - t0 > timeout_s:
            break
        frame = _as_frame(item, i, clock)
        stats.frames_seen += 1
        dets = list(detector.detect(frame))
        reason = check_crop_quality(dets, min_face_px=min_face_px, min_score=min_score)
        if reason is None:
            rgb = cv2.cvtColor(frame.image_bgr, cv2.COLOR_BGR2RGB)
            try:
                chip = embedder.prepare(rgb, dets[0])
            except CropError:
                reason = "crop_failed"
            else:
                if sharpness_laplacian_var(chip) < min_sharpness:
                    reason = "blurred"
        if reason is not None:
            stats.rejected[reason] += 1
            continue
        chips.append(chip)
        if len(chips) >= n:
            break
    stats.elapsed_s = clock.now() - t0
    stats.accepted = len(chips)
    if len(chips) < n:
        why = "timed out" if stats.elapsed_s > timeout_s else "ran out of frames"
        raise EnrolmentError(
            f"enrolment {why}: {len(chips)}/{n} acceptable crops from {stats.frames_seen} frames "
            f"(rejected: {dict(stats.rejected) or 'none'}; need one face >= {min_face_px} px, "
            f"score >= {min_score}, sharpness >= {min_sharpness})"
        )
    embs = embedder.embed_chips(np.stack(chips))
    tpl = Template.from_embeddings(embs, embedder_id=embedder.embedder_id, stats=stats, keep_samples=keep_samples)
    cos = tpl.cosine(embs)
    stats.min_sample_cosine = float(np.min(cos))
    stats.mean_sample_cosine = float(np.mean(cos))
    stats.elapsed_s = clock.now() - t0
    return tpl


def enrol_from_config(frames: Iterable[Any], detector: FaceDetectorLike, embedder: Embedder, ident: IdentityConfig, *,
                      clock: Clock = SYSTEM_CLOCK) -> Template:
    """``enrol`` with the IdentityConfig's N and quality thresholds."""
    return enrol(
        frames,
        detector,
        embedder,
        n=ident.enrol_n,
        min_face_px=ident.enrol_min_face_px,
        min_score=ident.enrol_min_score,
        min_sharpness=ident.enrol_min_sharpness,
        timeout_s=ident.enrol_timeout_s,
        clock=clock,
    )
