"""Face and hand tracks: detections on successive frames → tracks with stable ids.

Pure and deterministic: a :class:`Tracker` is a state machine of (detections, ``now``); no
clock inside, no I/O.  ``now`` is the frame's ``t_rx`` (seconds, the injected clock).

The rule (constants in ``config.tracking``, sizes in the detection's own size so the
limits do not depend on range: face-box width for faces, palm length wrist→middle MCP
for hands):

1. **Association.**  Every (track, detection) pair inside the limits costs
   ``centre distance / track size + (1 - IoU)``; ``scipy.optimize.linear_sum_assignment``
   picks the cheapest one-to-one matching.  A pair outside the limits is never matched.
2. **Limits (fail closed against tracker mistakes).**  A pair is inside the limits when
   the centre moved at most ``max_jump_sizes`` track sizes and the size changed by at most
   ``max_scale_ratio`` (either way).  A detection beyond them starts a new track: a jump
   never carries an id (and whatever lives on the track: authorization, binding, EMA).
   A track left unmatched on an update on which a new track starts ends at once
   (``jump``): the tracker cannot tell a jump or a swap from a newcomer, so the old id does
   not coast beside its possible successor (fail closed: at worst a real newcomer costs the
   operator one re-verification, tau_on again).
3. **Ambiguity (fail closed).**  A matched pair is refused when a rival could be it too: another
   live track whose limits also allow the detection, or another detection its track's limits
   allow, at a centre distance (in that track's sizes) no more than ``ambiguity_ratio`` times
   the pair's own.  The detection then starts a new track and the track ends (``ambiguous``):
   the assignment's pick between two near-equal explanations is a coin flip, and the loser's
   id (and her authorization) must not ride on the winner's face.  Measured in the demo
   (session 6): as the operator left the side-by-side step, her face (cosine 0.99) moved
   0.9 fw from her track and landed 0.71 fw from the bystander's; the assignment gave it to
   the bystander's track, which then held her authorization for 0.6 s.  With the default 2.0
   two faces 1.2 fw apart still keep their ids (each detection ~0.05 fw from its own track,
   the other outside the 1.0 fw limit), and crossing faces keep theirs while the runner-up is
   more than twice as far.
4. **Gaps.**  A track unmatched for longer than ``max_gap_s`` ends (checked on every
   :meth:`Tracker.update` and :meth:`Tracker.expire`).  Time running backwards (a new
   stream) ends every track.
5. **Ids are never reused.**  Ended tracks never come back; a person who leaves and
   returns, or a detection the limits refuse, is a new id.  Ids count up from 1 per tracker.

Per-track state (the gesture rule's EMA and hold timers, a binding) lives on its track in
:attr:`Track.state`, a dict owned by the caller: it ends with the track.

Tracks are updated only on frames where the detector ran (a throttled stage is not a miss).
A track that coasts (unmatched, within its gap) keeps its id and state, but
:attr:`TrackUpdate.seen` leaves it out: bind hands only to faces seen on the latest face
update, so a hand never binds to where a face used to be.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Callable, Generic, Iterable, Sequence, TypeVar

import numpy as np
from scipy.optimize import linear_sum_assignment

from igate.config import TrackingConfig
from igate.perception.types import FaceDetection, HandReading

__all__ = [
    "END_AMBIGUOUS",
    "END_GAP",
    "END_JUMP",
    "END_RESET",
    "Geometry",
    "Track",
    "TrackLimits",
    "TrackUpdate",
    "Tracker",
    "face_geometry",
    "face_tracker",
    "hand_geometry",
    "hand_tracker",
    "live_ids",
    "palm_length_px",
]

T = TypeVar("T")

END_GAP = "gap"  # unmatched for longer than max_gap_s
END_RESET = "reset"  # time went backwards (a new stream) or reset() was called
END_JUMP = "jump"  # unmatched while a new track started on the same update (a jump, a swap or a newcomer)
END_AMBIGUOUS = "ambiguous"  # its match had a rival within ambiguity_ratio (rule 3)

# Pairs outside the limits get this cost so the assignment can still be square; they are
# dropped after the assignment (a finite stand-in for +inf, which scipy refuses).
_FORBIDDEN = 1e9


@dataclass(frozen=True, slots=True)
class Geometry:
    """Where a detection is, in pixels: centre, size (its unit of length) and box (x0, y0, x1, y1)."""

    centre_px: tuple[float, float]
    size_px: float
    box_px: tuple[float, float, float, float]


@dataclass(frozen=True, slots=True)
class TrackLimits:
    max_gap_s: float
    max_jump_sizes: float
    max_scale_ratio: float
    ambiguity_ratio: float = 0.0  # rule 3; 0 = off (the configured trackers always set it)

    def __post_init__(self) -> None:
        if not (self.max_gap_s > 0 and self.max_jump_sizes > 0 and self.max_scale_ratio > 1.0
                and self.ambiguity_ratio >= 0.0):
            raise ValueError("TrackLimits: need max_gap_s > 0, max_jump_sizes > 0, max_scale_ratio > 1, "
                             f"ambiguity_ratio >= 0; got {self}")

    def allows(self, prev: Geometry, new: Geometry) -> bool:
        """Is ``new`` a plausible next detection of a track last seen at ``prev``?"""
        if not (prev.size_px > 0 and new.size_px > 0):
            return False
        ratio = new.size_px / prev.size_px
        if ratio > self.max_scale_ratio or ratio < 1.0 / self.max_scale_ratio:
            return False
        d = math.hypot(new.centre_px[0] - prev.centre_px[0], new.centre_px[1] - prev.centre_px[1])
        return d <= self.max_jump_sizes * prev.size_px


@dataclass(slots=True)
class Track(Generic[T]):
    """One tracked face or hand.  ``last`` is its latest detection; ``state`` is the caller's slot."""

    id: int
    kind: str
    last: T
    geometry: Geometry
    first_t: float
    last_t: float
    n_obs: int = 1
    state: dict[str, Any] = field(default_factory=dict)

    def age_s(self, now: float) -> float:
        return now - self.first_t


@dataclass(frozen=True, slots=True)
class TrackUpdate(Generic[T]):
    """The result of one update: the live tracks (matched or coasting) and what changed.

    ``assignment[i]`` is the track id detection ``i`` went to (every detection gets one).
    """

    tracks: tuple[Track[T], ...]
    matched: tuple[int, ...]
    started: tuple[int, ...]
    ended: tuple[tuple[int, str], ...]
    assignment: tuple[int, ...]

    def track(self, track_id: int) -> Track[T] | None:
        for t in self.tracks:
            if t.id == track_id:
                return t
        return None

    @property
    def seen(self) -> tuple[Track[T], ...]:
        """The tracks matched on this update (not coasting)."""
        m = set(self.matched) | set(self.started)
        return tuple(t for t in self.tracks if t.id in m)


def _iou(a: tuple[float, float, float, float], b: tuple[float, float, float, float]) -> float:
    ix = max(0.0, min(a[2], b[2]) - max(a[0], b[0]))
    iy = max(0.0, min(a[3], b[3]) - max(a[1], b[1]))
    inter = ix * iy
    ua = (a[2] - a[0]) * (a[3] - a[1]) + (b[2] - b[0]) * (b[3] - b[1]) - inter
    return inter / ua if ua > 0 else 0.0


class Tracker(Generic[T]):
    """Detections of one kind → tracks (see the module docstring for the rule)."""

    def __init__(self, *, kind: str, limits: TrackLimits, geometry: Callable[[T], Geometry]) -> None:
        self.kind = str(kind)
        self.limits = limits
        self._geometry = geometry
        self._tracks: list[Track[T]] = []
        self._next_id = 1
        self._last_now: float | None = None

    @property
    def tracks(self) -> tuple[Track[T], ...]:
        return tuple(self._tracks)

    @property
    def next_id(self) -> int:
        return self._next_id

    def reset(self) -> tuple[tuple[int, str], ...]:
        """End every track (ids still never reused)."""
        ended = tuple((t.id, END_RESET) for t in self._tracks)
        self._tracks = []
        self._last_now = None
        return ended

    def expire(self, now: float) -> tuple[tuple[int, str], ...]:
        """End the tracks unmatched for longer than ``max_gap_s`` at ``now`` (no detections)."""
        if self._last_now is not None and now < self._last_now:
            return self.reset()
        keep, ended = [], []
        for t in self._tracks:
            if now - t.last_t > self.limits.max_gap_s:
                ended.append((t.id, END_GAP))
            else:
                keep.append(t)
        self._tracks = keep
        return tuple(ended)

    def _ambiguous(self, dist: np.ndarray, i: int, j: int) -> bool:
        """Rule 3: does another track (column j) or another detection (row i) rival the pair (i, j)?"""
        r = self.limits.ambiguity_ratio
        if r <= 0.0:
            return False
        bound = r * dist[i, j]
        col = np.delete(dist[:, j], i)
        row = np.delete(dist[i, :], j)
        return bool((col <= bound).any() or (row <= bound).any())

    def update(self, detections: Sequence[T], *, now: float) -> TrackUpdate[T]:
        """Apply the detections of one frame on which the detector ran, at ``now`` (its t_rx)."""
        if not math.isfinite(now):
            raise ValueError(f"Tracker.update: now must be finite, got {now!r}")
        ended = list(self.expire(now))
        self._last_now = now
        geos = [self._geometry(d) for d in detections]
        n_t, n_d = len(self._tracks), len(geos)
        assignment: list[int] = [-1] * n_d
        matched: list[int] = []
        ambiguous_ids: set[int] = set()
        if n_t and n_d:
            cost = np.full((n_t, n_d), _FORBIDDEN)
            dist = np.full((n_t, n_d), np.inf)  # centre distance in the track's sizes, allowed pairs only
            for i, t in enumerate(self._tracks):
                for j, g in enumerate(geos):
                    if self.limits.allows(t.geometry, g):
                        d = math.hypot(g.centre_px[0] - t.geometry.centre_px[0], g.centre_px[1] - t.geometry.centre_px[1])
                        dist[i, j] = d / t.geometry.size_px
                        cost[i, j] = dist[i, j] + (1.0 - _iou(t.geometry.box_px, g.box_px))
            rows, cols = linear_sum_assignment(cost)
            for i, j in zip(rows, cols):
                if cost[i, j] >= _FORBIDDEN:
                    continue
                if self._ambiguous(dist, i, j):
                    ambiguous_ids.add(self._tracks[i].id)
                    continue  # the detection starts a new track below; the track ends there
                t = self._tracks[i]
                t.last, t.geometry, t.last_t = detections[j], geos[j], now
                t.n_obs += 1
                assignment[j] = t.id
                matched.append(t.id)
        # A track left unmatched while a detection it could not take starts a new track: the
        # tracker cannot tell a jump (or a swap) from a new person, so the old id ends now
        # instead of coasting next to its possible successor.
        if any(a == -1 for a in assignment):
            m = set(matched)
            ended += [(t.id, END_AMBIGUOUS if t.id in ambiguous_ids else END_JUMP)
                      for t in self._tracks if t.id not in m]
            self._tracks = [t for t in self._tracks if t.id in m]
        started: list[int] = []
        for j, g in enumerate(geos):
            if assignment[j] != -1:
                continue
            t = Track(id=self._next_id, kind=self.kind, last=detections[j], geometry=g, first_t=now, last_t=now)
            self._next_id += 1
            self._tracks.append(t)
            assignment[j] = t.id
            started.append(t.id)
        return TrackUpdate(
            tracks=tuple(self._tracks),
            matched=tuple(matched),
            started=tuple(started),
            ended=tuple(ended),
            assignment=tuple(assignment),
        )


# --------------------------------------------------------------------------- faces and hands


def face_geometry(face: FaceDetection) -> Geometry:
    """A face's box in pixels; its size is the box width."""
    x, y, w, h = face.box_px
    return Geometry(centre_px=(x + w / 2.0, y + h / 2.0), size_px=float(w), box_px=(x, y, x + w, y + h))


def palm_length_px(hand: HandReading, image_wh_px: tuple[int, int]) -> float:
    """Wrist (0) to middle-finger MCP (9) in pixels: a hand's size that does not change with the gesture."""
    w, h = image_wh_px
    lm = hand.landmarks_norm
    return float(math.hypot((lm[9, 0] - lm[0, 0]) * w, (lm[9, 1] - lm[0, 1]) * h))


def hand_geometry(hand: HandReading, image_wh_px: tuple[int, int]) -> Geometry:
    """A hand's wrist as its centre, its palm length as its size, its landmark box."""
    w, h = image_wh_px
    x0, y0, x1, y1 = hand.box_norm
    wrist = hand.landmarks_norm[0]
    return Geometry(
        centre_px=(float(wrist[0] * w), float(wrist[1] * h)),
        size_px=max(palm_length_px(hand, image_wh_px), 1e-6),
        box_px=(x0 * w, y0 * h, x1 * w, y1 * h),
    )


def _require_section(tc: Any) -> None:
    if not isinstance(tc, TrackingConfig):  # one source of truth: the typed section, never a look-alike
        raise TypeError(f"expected the config's tracking section (TrackingConfig), got {type(tc).__name__}")


def face_tracker(tc: TrackingConfig) -> Tracker[FaceDetection]:
    """Face tracks from the ``tracking`` section of the config."""
    _require_section(tc)
    return Tracker(
        kind="face",
        limits=TrackLimits(max_gap_s=tc.face_max_gap_s, max_jump_sizes=tc.face_max_jump_widths,
                           ambiguity_ratio=tc.face_ambiguity_ratio,
                           max_scale_ratio=tc.face_max_scale_ratio),
        geometry=face_geometry,
    )


def hand_tracker(tc: TrackingConfig, *, image_wh_px: tuple[int, int]) -> Tracker[HandReading]:
    """Hand tracks from the ``tracking`` section of the config; hands carry no image size, so give it."""
    _require_section(tc)
    wh = (int(image_wh_px[0]), int(image_wh_px[1]))
    return Tracker(
        kind="hand",
        limits=TrackLimits(max_gap_s=tc.hand_max_gap_s, max_jump_sizes=tc.hand_max_jump_sizes,
                           ambiguity_ratio=tc.hand_ambiguity_ratio,
                           max_scale_ratio=tc.hand_max_scale_ratio),
        geometry=lambda h: hand_geometry(h, wh),
    )


def live_ids(tracks: Iterable[Track[Any]]) -> frozenset[int]:
    return frozenset(t.id for t in tracks)
