"""The structured decision summary the narrator explains: :class:`DecisionFacts`.

This is the *only* input the narrator has about a decision.  The same object is
rendered into the model's prompt (:func:`igate.narrator.prompt.build_messages`),
into the template sentence, and is what the fact guard checks a model sentence
against — so a sentence can only be accepted if it agrees with what the model was
told.

Field vocabulary (mirrors the run record's ``decisions`` table, without importing
``igate.control``: the narrator must not depend on control):

- ``mode`` / ``prev_mode``: one of :data:`MODES` (the arbiter's mode names; a
  ``StrEnum`` member of the same value is accepted as is);
- ``gesture``: one of the seven labels of :mod:`igate.gesture.labels`, or ``None``
  (``"none"`` and ``""`` are read as ``None``);
- ``battery_pct`` / ``failsafe_pct``: percent, 0..100; ``battery_pct`` may be
  ``None`` before the first telemetry packet;
- ``similarity``: the cosine score S_t in [-1, 1] behind ``authorized``, or ``None``
  when no crop was scored;
- ``t_s``: the decision time on the run's monotonic clock (seconds).
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from typing import Any, Mapping

from igate.gesture.labels import GESTURES
from igate.narrator.errors import FactsError

#: The arbiter's modes, highest priority first: the one vocabulary (igate.vocab).
from igate.vocab import MODES  # noqa: E402

_REASON_RE = re.compile(r"^[A-Za-z0-9_.:\-]{1,64}$")


def _mode(value: Any, where: str, *, optional: bool) -> str | None:
    if value is None or (optional and value == ""):
        if optional:
            return None
        raise FactsError(f"{where}: missing; expected one of {', '.join(MODES)}")
    text = str(value).strip().upper()
    if text not in MODES:
        raise FactsError(f"{where}: unknown mode {value!r}; expected one of {', '.join(MODES)}")
    return text


def _gesture(value: Any) -> str | None:
    if value is None:
        return None
    text = str(value).strip().upper()
    if text in ("", "NONE", "OTHER"):  # OTHER: a hand that is not a gesture (issue 17), no command
        return None
    if text not in GESTURES:
        raise FactsError(
            f"gesture: unknown label {value!r}; expected one of {', '.join(GESTURES)} or None"
        )
    return text


def _number(value: Any, where: str, lo: float, hi: float, *, optional: bool) -> float | None:
    if value is None and optional:
        return None
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise FactsError(f"{where}: {value!r} is not a number; expected a number in [{lo}, {hi}]")
    v = float(value)
    if not math.isfinite(v) or v < lo or v > hi:
        raise FactsError(f"{where}: {value!r} is out of range; expected a number in [{lo}, {hi}]")
    return v


@dataclass(frozen=True)
class DecisionFacts:
    """One arbiter decision, as the narrator may describe it.  Validated on construction."""

    t_s: float
    mode: str
    prev_mode: str | None
    reason: str
    authorized: bool
    similarity: float | None
    gesture: str | None
    battery_pct: float | None
    failsafe_pct: float

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        t = _number(self.t_s, "t_s", -math.inf, math.inf, optional=False)
        if t is None or not math.isfinite(t):  # pragma: no cover - _number rejects non-finite
            raise FactsError(f"t_s: {self.t_s!r}; expected finite seconds")
        set_(self, "t_s", t)
        set_(self, "mode", _mode(self.mode, "mode", optional=False))
        set_(self, "prev_mode", _mode(self.prev_mode, "prev_mode", optional=True))
        reason = "" if self.reason is None else str(self.reason).strip()
        if not _REASON_RE.match(reason):
            raise FactsError(
                f"reason: {self.reason!r}; expected a machine-readable code of 1-64 characters "
                "from [A-Za-z0-9_.:-]"
            )
        set_(self, "reason", reason)
        if not isinstance(self.authorized, bool):
            raise FactsError(f"authorized: {self.authorized!r}; expected True or False")
        set_(self, "similarity", _number(self.similarity, "similarity", -1.0, 1.0, optional=True))
        set_(self, "gesture", _gesture(self.gesture))
        set_(self, "battery_pct", _number(self.battery_pct, "battery_pct", 0.0, 100.0, optional=True))
        set_(self, "failsafe_pct", _number(self.failsafe_pct, "failsafe_pct", 0.0, 100.0, optional=False))

    # ------------------------------------------------------------------ derived facts

    @property
    def battery_low(self) -> bool | None:
        """battery ≤ failsafe threshold (the paper's rule: *at or below* lands); None if unknown."""
        if self.battery_pct is None:
            return None
        return self.battery_pct <= self.failsafe_pct

    def to_dict(self) -> dict[str, Any]:
        return {
            "t_s": self.t_s,
            "mode": self.mode,
            "prev_mode": self.prev_mode,
            "reason": self.reason,
            "authorized": self.authorized,
            "similarity": self.similarity,
            "gesture": self.gesture,
            "battery_pct": self.battery_pct,
            "failsafe_pct": self.failsafe_pct,
        }

    @classmethod
    def from_mapping(cls, row: Mapping[str, Any]) -> "DecisionFacts":
        """Build from a dict with the field names above (e.g. a corpus or a decisions row).

        ``failsafe_threshold_pct`` (the decisions table's name) is accepted for
        ``failsafe_pct`` and ``t`` for ``t_s``.
        """
        if not isinstance(row, Mapping):
            raise FactsError(f"decision facts: {type(row).__name__} given; expected a mapping")
        data = dict(row)
        if "failsafe_pct" not in data and "failsafe_threshold_pct" in data:
            data["failsafe_pct"] = data.pop("failsafe_threshold_pct")
        if "t_s" not in data and "t" in data:
            data["t_s"] = data.pop("t")
        known = {
            "t_s", "mode", "prev_mode", "reason", "authorized", "similarity", "gesture",
            "battery_pct", "failsafe_pct",
        }
        missing = sorted(k for k in ("t_s", "mode", "reason", "authorized", "failsafe_pct") if k not in data)
        if missing:
            raise FactsError(f"decision facts: missing field(s) {missing}; expected {sorted(known)}")
        kwargs = {k: data.get(k) for k in known}
        return cls(**kwargs)
