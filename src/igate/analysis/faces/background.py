"""The background population: scores of face detections on person-free frames.

Why it exists (the paper, Sec. V-C): beyond the authorization envelope the detector
returns false positives on the backdrop and the gate embeds them; the paper told those
scores apart from a receding operator by comparing them with the scores of detections
on frames with **nobody** in view, "the background population identified at
0.193 +- 0.033".  The same comparison separates "the operator is too far to verify"
from "the gate is verifying wallpaper".

Definition used here
--------------------
* Input: person-free frames (a folder of images or a video), each run through the
  same detector/crop/embedder as the evaluation, every embedded detection scored
  against the operator's template (**all** detections count, not only the highest:
  on a person-free frame each one is a backdrop false positive).
* Population: mean and sample standard deviation (ddof = 1) of those scores.
* A score is **inside** the population when ``|s - mean| <= z * sd`` (default
  z = 1.96, the central ~95 % of a normal population).  ``share_inside`` reports the
  share of a score set inside it with a Wilson interval.
* The detector may find nothing at all on person-free frames (MediaPipe's full-range
  model found no face on 108 rendered empty-room views or 17 scikit-image photos of
  objects here): the population is then **empty**, which is itself the result
  ("no backdrop false positives"); ``share_inside`` is then undefined (None), as it
  is with a single score (no spread to compare against).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Sequence

import numpy as np

from igate.identity.embedder import IdentityError

DEFAULT_Z = 1.96


class BackgroundError(IdentityError):
    """Bad background-population input (e.g. a non-positive z, NaN scores)."""


@dataclass(frozen=True)
class BackgroundPopulation:
    """Scores of detections on person-free frames, summarised (see the module docstring)."""

    n_frames: int  # person-free frames examined
    n_frames_with_detections: int  # of those, frames where the detector fired
    scores: tuple[float, ...] = field(repr=False)
    z: float = DEFAULT_Z

    def __post_init__(self) -> None:
        if not (self.z > 0 and np.isfinite(self.z)):
            raise BackgroundError(f"background population: z must be a positive number, got {self.z!r}")
        if not np.all(np.isfinite(np.asarray(self.scores, dtype=float))):
            raise BackgroundError("background population: scores contain NaN or infinite values")

    @classmethod
    def from_scores(
        cls, scores: Sequence[float], *, n_frames: int, n_frames_with_detections: int | None = None, z: float = DEFAULT_Z
    ) -> "BackgroundPopulation":
        s = tuple(float(v) for v in scores)
        nd = n_frames_with_detections if n_frames_with_detections is not None else min(n_frames, len(s))
        return cls(n_frames=int(n_frames), n_frames_with_detections=int(nd), scores=s, z=float(z))

    @property
    def n_scores(self) -> int:
        return len(self.scores)

    @property
    def mean(self) -> float | None:
        return float(np.mean(self.scores)) if self.scores else None

    @property
    def sd(self) -> float | None:
        return float(np.std(self.scores, ddof=1)) if len(self.scores) >= 2 else None

    @property
    def defined(self) -> bool:
        """Mean and spread are known (at least 2 scores)."""
        return self.sd is not None

    @property
    def interval(self) -> tuple[float, float] | None:
        """(mean - z sd, mean + z sd), or None when undefined."""
        if not self.defined:
            return None
        m, s = self.mean, self.sd
        assert m is not None and s is not None
        return m - self.z * s, m + self.z * s

    def contains(self, scores: Sequence[float] | np.ndarray) -> np.ndarray:
        """Boolean mask: which ``scores`` lie inside the population (all False if undefined)."""
        x = np.asarray(scores, dtype=float)
        iv = self.interval
        if iv is None:
            return np.zeros(x.shape, dtype=bool)
        return (x >= iv[0]) & (x <= iv[1])

    def share_inside(self, scores: Sequence[float] | np.ndarray) -> dict[str, Any] | None:
        """{'k', 'n', 'rate', 'ci95'} of ``scores`` inside the population; None when the
        population is undefined or ``scores`` is empty."""
        from igate.analysis.stats import wilson_interval

        x = np.asarray(scores, dtype=float)
        if not self.defined or x.size == 0:
            return None
        k = int(np.sum(self.contains(x)))
        lo, hi = wilson_interval(k, int(x.size), confidence=0.95)
        return {"k": k, "n": int(x.size), "rate": k / x.size, "ci95": [lo, hi]}

    def to_dict(self) -> dict[str, Any]:
        iv = self.interval
        return {
            "n_frames": self.n_frames,
            "n_frames_with_detections": self.n_frames_with_detections,
            "n_scores": self.n_scores,
            "mean": self.mean,
            "sd": self.sd,
            "z": self.z,
            "interval": list(iv) if iv is not None else None,
            "note": None
            if self.defined
            else ("the detector found no face on the person-free frames" if self.n_scores == 0 else "one score: no spread"),
        }


def detection_scores(probe: Any, template: Any) -> np.ndarray:
    """Cosines of every embedded face of an evaluation probe (empty when none)."""
    faces = getattr(probe, "faces", None)
    if faces is None or not faces.acquired:
        return np.zeros(0)
    return np.atleast_1d(np.asarray(template.cosine(faces.embeddings), dtype=float))


def background_population(probes: Sequence[Any], template: Any, *, z: float = DEFAULT_Z) -> BackgroundPopulation:
    """The population from evaluation probes of person-free frames (see module docstring)."""
    per = [detection_scores(p, template) for p in probes]
    return BackgroundPopulation.from_scores(
        [float(s) for arr in per for s in arr],
        n_frames=len(probes),
        n_frames_with_detections=sum(1 for a in per if a.size),
        z=z,
    )
