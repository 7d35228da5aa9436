"""The authorization gate a_t: the Schmitt trigger of the paper's Eq. 2, plus two time rules.

Per frame the caller hands the gate the cosine scores that became available (each
with its detection's ``t_rx``) and the current time.  The rules, in order:

1. **Freshness (the paper's Delta_max).**  A score counts only if its detection is
   younger than ``max_crop_age_s`` (0.35 s) when applied: ``now - t_rx <= max_crop_age_s``.
   Re-embedding a stale box feeds the network whatever now occupies that region.  A
   score whose ``t_rx`` is older than the newest already applied (out of order) or
   lies in the future is ignored the same way.  Ignored scores change nothing.
2. **Several fresh faces:** the highest cosine is this frame's S_t (one scored crop).
3. **Eq. 2:** open when S_t >= tau_on; S_t < tau_off increments a run counter and the
   gate closes when the run reaches k consecutive scored crops; tau_off <= S_t < tau_on
   holds the state and breaks the run.  A frame with no fresh score holds a_t and
   does not touch the run counter (k counts *scored crops*, not frames).
4. **Absence (an IGate addition, not in the paper):** the gate closes when no crop has
   been scored for ``absence_close_s`` (2.0 s, matching the arbiter's face hold);
   measured from the ``t_rx`` of the last scored crop (the last time the operator was
   verifiably seen; conservative by at most Delta_max).  Without it an operator who
   walks away leaves the gate open for anyone's hand.

The gate is a deterministic state machine of (inputs, now): no clock inside, no I/O.
Each :meth:`SchmittGate.update` returns a :class:`GateState` holding everything a
per-frame record needs (a_t, S_t, face count, detection age, reason).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Iterable

if TYPE_CHECKING:
    from igate.config import IdentityConfig

# Reasons (stable strings: they go into per-frame records).
R_OPEN = "open"  # S_t >= tau_on: opened or stayed open
R_HOLD_BAND = "hold_band"  # tau_off <= S_t < tau_on: a_t held, run reset
R_BELOW = "below_off"  # S_t < tau_off, run < k: a_t held
R_CLOSE_K = "closed_k_below"  # the k-th consecutive S_t < tau_off closed the gate
R_NO_SCORE = "no_fresh_score"  # nothing fresh this frame: a_t held
R_STALE = "stale_only"  # only stale / out-of-order scores this frame: a_t held
R_ABSENT = "absent"  # no scored crop for absence_close_s: closed


@dataclass(frozen=True, slots=True)
class ScoredCrop:
    """One cosine score S with its detection's receive time (and frame seq)."""

    score: float
    t_rx: float
    seq: int = -1


@dataclass(frozen=True, slots=True)
class GateState:
    """The gate after one update (one per control frame; all fields are record-ready).

    authorized        a_t
    score             S_t used this frame (max fresh cosine), or None if none was fresh
    n_faces           faces on the frame (as given by the caller; default: scores offered)
    n_fresh           scores that passed the freshness test
    detection_age_s   age (now - t_rx) of the score used, else of the newest offered, else None
    reason            one of the R_* strings above
    below_run         consecutive scored crops below tau_off so far
    last_scored_t_rx  t_rx of the last scored crop (None: never)
    changed           a_t differs from the previous update's
    """

    authorized: bool
    score: float | None
    n_faces: int
    n_fresh: int
    detection_age_s: float | None
    reason: str
    below_run: int
    last_scored_t_rx: float | None
    changed: bool

    def to_record(self) -> dict[str, Any]:
        return {
            "gate_authorized": self.authorized,
            "gate_score": self.score,
            "gate_n_faces": self.n_faces,
            "gate_n_fresh": self.n_fresh,
            "gate_detection_age_s": self.detection_age_s,
            "gate_reason": self.reason,
            "gate_below_run": self.below_run,
        }


class SchmittGate:
    """a_t with hysteresis, freshness and absence rules (see the module docstring)."""

    def __init__(
        self,
        *,
        tau_on: float,
        tau_off: float,
        k: int,
        max_crop_age_s: float,
        absence_close_s: float,
    ) -> None:
        # No defaults: the paper's k = 3, Δmax = 0.35 s and the 2 s absence come from IdentityConfig.
        if not (math.isfinite(tau_on) and math.isfinite(tau_off)) or tau_off > tau_on:
            raise ValueError(f"SchmittGate: need finite tau_off <= tau_on, got tau_on={tau_on}, tau_off={tau_off}")
        if int(k) < 1:
            raise ValueError(f"SchmittGate: k must be >= 1, got {k}")
        if not (max_crop_age_s >= 0.0):
            raise ValueError(f"SchmittGate: max_crop_age_s must be >= 0, got {max_crop_age_s}")
        if not (absence_close_s > 0.0):
            raise ValueError(f"SchmittGate: absence_close_s must be > 0, got {absence_close_s}")
        self.tau_on = float(tau_on)
        self.tau_off = float(tau_off)
        self.k = int(k)
        self.max_crop_age_s = float(max_crop_age_s)
        self.absence_close_s = float(absence_close_s)
        self.reset()

    @classmethod
    def from_config(cls, ident: IdentityConfig) -> "SchmittGate":
        """Thresholds of the selected embedder."""
        tau_on, tau_off = ident.thresholds()
        return cls(
            tau_on=tau_on,
            tau_off=tau_off,
            k=ident.k,
            max_crop_age_s=ident.max_crop_age_s,
            absence_close_s=ident.gate_absence_close_s,
        )

    def reset(self) -> None:
        """Closed, no history (e.g. at re-enrolment)."""
        self._authorized = False
        self._below_run = 0
        self._last_scored_t_rx: float | None = None

    @property
    def authorized(self) -> bool:
        return self._authorized

    def snapshot(self) -> tuple[bool, int, float | None]:
        """The complete internal state (for tests and debugging)."""
        return (self._authorized, self._below_run, self._last_scored_t_rx)

    def is_fresh(self, t_rx: float, *, now: float) -> bool:
        age = now - t_rx
        return 0.0 <= age <= self.max_crop_age_s

    def update(
        self,
        scores: Iterable[ScoredCrop | tuple[float, float]],
        *,
        now: float,
        n_faces: int | None = None,
    ) -> GateState:
        """Apply this frame's scores at time ``now`` (seconds, the detections' clock)."""
        crops = [c if isinstance(c, ScoredCrop) else ScoredCrop(float(c[0]), float(c[1])) for c in scores]
        prev = self._authorized
        fresh: list[ScoredCrop] = []
        for c in crops:
            if not math.isfinite(c.score) or not math.isfinite(c.t_rx):
                continue
            if not self.is_fresh(c.t_rx, now=now):
                continue
            if self._last_scored_t_rx is not None and c.t_rx < self._last_scored_t_rx:
                continue  # out of order: an older detection than one already applied
            fresh.append(c)

        used: ScoredCrop | None = max(fresh, key=lambda c: c.score) if fresh else None
        if used is not None:
            s = used.score
            self._last_scored_t_rx = max(c.t_rx for c in fresh)
            if s >= self.tau_on:
                self._authorized = True
                self._below_run = 0
                reason = R_OPEN
            elif s < self.tau_off:
                self._below_run += 1
                if self._below_run >= self.k:
                    self._authorized = False
                    reason = R_CLOSE_K
                else:
                    reason = R_BELOW
            else:
                self._below_run = 0
                reason = R_HOLD_BAND
        else:
            reason = R_STALE if crops else R_NO_SCORE

        # Absence rule, evaluated every frame (also right after a scored crop: a crop
        # can be fresh yet its t_rx already absence_close_s old only if Delta_max >=
        # absence_close_s, a configuration the check still handles).
        if self._authorized and (
            self._last_scored_t_rx is None or now - self._last_scored_t_rx >= self.absence_close_s
        ):
            self._authorized = False
            self._below_run = 0
            reason = R_ABSENT

        if used is not None:
            age = now - used.t_rx
        elif crops:
            age = now - max(c.t_rx for c in crops)
        else:
            age = None
        return GateState(
            authorized=self._authorized,
            score=None if used is None else float(used.score),
            n_faces=len(crops) if n_faces is None else int(n_faces),
            n_fresh=len(fresh),
            detection_age_s=None if age is None else float(age),
            reason=reason,
            below_run=self._below_run,
            last_scored_t_rx=self._last_scored_t_rx,
            changed=self._authorized != prev,
        )

    def __repr__(self) -> str:
        return (
            f"SchmittGate(tau_on={self.tau_on}, tau_off={self.tau_off}, k={self.k}, "
            f"max_crop_age_s={self.max_crop_age_s}, absence_close_s={self.absence_close_s}, "
            f"authorized={self._authorized})"
        )


def per_frame_decisions(scores: Iterable[float | None], *, tau: float) -> list[bool]:
    """The no-hysteresis baseline: a_t = S_t >= tau per scored frame (None -> False)."""
    return [s is not None and s >= tau for s in scores]
