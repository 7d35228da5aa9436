"""Identity per face track: one Schmitt trigger per track, at most one operator track.

The frame-level gate (:mod:`igate.identity.gate`) authorizes the *presence* of the
operator's face; this module authorizes a *track*.  Each live face track
(:mod:`igate.perception.tracks`) gets its own :class:`~igate.identity.gate.SchmittGate`
(the same Eq. 2 + Δmax freshness code, one instance per track), fed only with the cosine
scores of crops of that track.  The rules, in order, per :meth:`TrackIdentity.update`:

1. **Tracks, not frames.**  A score is applied to the gate of the track its crop was
   cut from, and only while that track lives.  An ended track's state is dropped at once:
   nothing it authorized carries over, and ids are never reused, so a new or rejoined
   track (a person stepping in, a detection the tracker refused to join) starts closed
   and must reach tau_on again.  This closes both leaks of issue 16: an impostor's scored
   crop can no longer restart the operator's absence timer (it is another track's crop),
   and an impostor scoring inside [tau_off, tau_on) after a hand-over holds nothing open
   (her new track never reached tau_on).
2. **Freshness (Δmax = identity.max_crop_age_s, 0.35 s)** as in the frame gate: a stale,
   future or out-of-order score changes nothing.
3. **Re-verification bound (tracking.operator_confirm_max_age_s, 2.0 s).**  Authorization
   rides on the track between embeddings, but lapses when the track's last fresh score
   >= tau_on is older than the bound: the track is closed and must reach tau_on again.
   Scores in the band hold a_t (Eq. 2) but do not confirm, so a swap the tracker merges
   (an impostor stepping into her place within the jump limits) keeps her authorization
   for at most 2.0 s even if the impostor scores in the band, and k = 3 crops below
   tau_off close it sooner.  A slow embedder therefore costs re-verification rate, and
   only beyond 2.0 s between confirming crops, authorization.
4. **Exactly one operator.**  The operator track is the one live track whose gate is
   open.  Two open tracks at once (the operator cannot be in two places: one is an
   impostor or a photograph) is ambiguity: no track is the operator's until only one is
   open (reason ``ambiguous_operator``).

Pure: a state machine of (live track ids, scores, ``now``); time is an argument.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Iterable

from igate.config import Config
from igate.identity.gate import R_OPEN, SchmittGate, ScoredCrop

__all__ = [
    "R_AMBIGUOUS",
    "R_LAPSED",
    "R_NO_OPERATOR",
    "R_OPERATOR",
    "IdentityState",
    "TrackAuth",
    "TrackIdentity",
    "TrackScore",
]

R_OPERATOR = "operator"  # exactly one live track is authorized
R_NO_OPERATOR = "no_operator"  # no live track is authorized
R_AMBIGUOUS = "ambiguous_operator"  # more than one live track is authorized: none counts
R_LAPSED = "confirm_lapsed"  # per track: no fresh score >= tau_on for operator_confirm_max_age_s


@dataclass(frozen=True, slots=True)
class TrackScore:
    """The cosine score of a crop of face track ``track_id``, with that detection's t_rx."""

    track_id: int
    score: float
    t_rx: float
    seq: int = -1


@dataclass(frozen=True, slots=True)
class TrackAuth:
    """One live face track after an update (record-ready)."""

    track_id: int
    authorized: bool  # this track's own gate (the operator additionally needs to be the only one)
    reason: str  # a SchmittGate reason (igate.identity.gate.R_*) or R_LAPSED
    score: float | None  # the score applied this update, None if none was fresh
    last_confirm_t_rx: float | None  # t_rx of its last fresh score >= tau_on

    def to_record(self) -> dict[str, Any]:
        return {"id": self.track_id, "similarity": self.score, "authorized": self.authorized, "reason": self.reason}


@dataclass(frozen=True, slots=True)
class IdentityState:
    operator_track_id: int | None  # the authorized track, None when none or ambiguous
    reason: str  # R_OPERATOR | R_NO_OPERATOR | R_AMBIGUOUS
    tracks: tuple[TrackAuth, ...]
    changed: bool  # operator_track_id differs from the previous update's

    @property
    def authorized(self) -> bool:
        return self.operator_track_id is not None

    def track(self, track_id: int) -> TrackAuth | None:
        for t in self.tracks:
            if t.track_id == track_id:
                return t
        return None


class _PerTrack:
    __slots__ = ("gate", "last_confirm_t_rx")

    def __init__(self, gate: SchmittGate) -> None:
        self.gate = gate
        self.last_confirm_t_rx: float | None = None


class TrackIdentity:
    """Per-track authorization (see the module docstring)."""

    def __init__(
        self, *, tau_on: float, tau_off: float, k: int, max_crop_age_s: float, confirm_max_age_s: float
    ) -> None:
        if not (math.isfinite(confirm_max_age_s) and confirm_max_age_s > 0):
            raise ValueError(f"TrackIdentity: confirm_max_age_s must be > 0, got {confirm_max_age_s!r}")
        # Validates the thresholds once (same checks as every per-track gate).
        self._proto = dict(tau_on=float(tau_on), tau_off=float(tau_off), k=int(k), max_crop_age_s=float(max_crop_age_s),
                           absence_close_s=float(confirm_max_age_s))
        SchmittGate(**self._proto)
        self.tau_on = float(tau_on)
        self.confirm_max_age_s = float(confirm_max_age_s)
        self._tracks: dict[int, _PerTrack] = {}
        self._operator: int | None = None

    @classmethod
    def from_config(cls, cfg: Config) -> "TrackIdentity":
        """From a :class:`igate.config.Config` (identity thresholds of the selected embedder + tracking)."""
        tau_on, tau_off = cfg.identity.thresholds()
        return cls(tau_on=tau_on, tau_off=tau_off, k=cfg.identity.k, max_crop_age_s=cfg.identity.max_crop_age_s,
                   confirm_max_age_s=cfg.tracking.operator_confirm_max_age_s)

    @property
    def operator_track_id(self) -> int | None:
        return self._operator

    def update(self, *, live_track_ids: Iterable[int], scores: Iterable[TrackScore], now: float) -> IdentityState:
        """Apply this frame's scores at ``now``; ``live_track_ids`` are the face tracks alive now."""
        live = set(int(i) for i in live_track_ids)
        for tid in [t for t in self._tracks if t not in live]:
            del self._tracks[tid]  # the track ended: its authorization ends with it
        by_track: dict[int, list[ScoredCrop]] = {}
        for s in scores:
            if s.track_id in live:  # a crop of an ended track authorizes nothing
                by_track.setdefault(s.track_id, []).append(ScoredCrop(float(s.score), float(s.t_rx), int(s.seq)))
        out: list[TrackAuth] = []
        for tid in sorted(live):
            pt = self._tracks.get(tid)
            if pt is None:
                pt = self._tracks[tid] = _PerTrack(SchmittGate(**self._proto))
            st = pt.gate.update(by_track.get(tid, ()), now=now)
            reason = st.reason
            if st.reason == R_OPEN and st.score is not None and st.detection_age_s is not None:
                pt.last_confirm_t_rx = now - st.detection_age_s
            if pt.gate.authorized and (
                pt.last_confirm_t_rx is None or now - pt.last_confirm_t_rx >= self.confirm_max_age_s
            ):
                pt.gate.reset()  # must reach tau_on again
                pt.last_confirm_t_rx = None
                reason = R_LAPSED
            out.append(TrackAuth(track_id=tid, authorized=pt.gate.authorized, reason=reason, score=st.score,
                                 last_confirm_t_rx=pt.last_confirm_t_rx))
        open_ids = [a.track_id for a in out if a.authorized]
        prev = self._operator
        if len(open_ids) == 1:
            self._operator, reason = open_ids[0], R_OPERATOR
        elif not open_ids:
            self._operator, reason = None, R_NO_OPERATOR
        else:
            self._operator, reason = None, R_AMBIGUOUS
        return IdentityState(operator_track_id=self._operator, reason=reason, tracks=tuple(out),
                             changed=self._operator != prev)
