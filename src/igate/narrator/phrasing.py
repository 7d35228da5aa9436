"""Constrained narration: the model chooses among true phrasings; it cannot write anything else.

For one decision, :func:`phrasebook` builds three slots, each a short tuple of
clauses that are true of the facts by construction (the same reasoning as the
template, in several wordings):

- ``what`` — what the drone does ("The drone hovers", "The drone moves left", ...);
- ``why``  — why, with its connective ("because the operator is not verified",
  "while the operator is verified (similarity 0.97)", ...);
- ``detail`` — one optional extra fact ("", "; battery 94%", "; after gesture control").

The sentence is ``what + " " + why + detail + "."``.  How the choice is enforced
depends on the backend:

- llama.cpp (``xllamacpp``): a GBNF grammar (:meth:`Phrasebook.gbnf`) — the
  sampler masks every token that would leave the grammar, so no other string can
  be produced;
- OpenAI-compatible endpoints: ``response_format`` with a JSON schema whose three
  properties are ``enum`` s of the clauses (:meth:`Phrasebook.response_format`);
  the reply is parsed back (:meth:`Phrasebook.parse`) and rejected if the server
  ignored the schema.

Numbers, places and entities therefore come only from the facts: an invented
distance or place is not reachable.  The fact guard still checks the result
(defence in depth; a phrasing bug would show up there and in the tests).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from typing import Any

from igate.narrator.facts import DecisionFacts
from igate.narrator.template import MODE_NAME

_PREV = MODE_NAME  # the template's names of the modes: one table
_DIRECTION = {"LEFT": "left", "RIGHT": "right", "UP": "up", "DOWN": "down", "FORWARD": "forward", "BACK": "back"}


def _pct(v: float) -> str:
    return f"{v:.0f}%" if float(v).is_integer() else f"{v:.1f}%"


def _verified(f: DecisionFacts) -> tuple[str, ...]:
    """True clauses about the operator's identity."""
    if not f.authorized:
        return ("the operator is not verified", "the identity gate is closed")
    if f.similarity is None:
        return ("the operator is verified",)
    return ("the operator is verified", f"the operator is verified (similarity {f.similarity:.2f})")


def _what(f: DecisionFacts) -> tuple[str, ...]:
    m, g = f.mode, f.gesture
    if m in ("BATTERY_FAILSAFE", "LINK_LOST"):
        return ("The drone is landing", "The drone lands")
    if m == "VIDEO_STALE":
        return ("The drone hovers", "The drone holds its position")
    if m == "GESTURE":
        if not f.authorized:  # the release hold: still GESTURE, command zero
            if g is None:
                return ("The drone stays still",)
            return ("The drone stays still", f"The {g} gesture is ignored")
        if g is None:
            return ("Gesture control continues",)
        if g in _DIRECTION:
            d = _DIRECTION[g]
            return (f"The drone moves {d}", f"The {g} gesture moves the drone {d}", f"The {g} gesture is admitted")
        return (f"The {g} gesture is admitted",)
    if m == "FACE_FOLLOW":
        if not f.authorized:
            return ("Face following continues",)
        return ("The drone follows the face", "The drone follows the verified face")
    if m == "SEARCH":
        return ("The drone runs the search sweep", "The drone is searching")
    # HOVER
    if g is not None and not f.authorized:
        return ("The drone hovers", f"The {g} gesture is ignored", f"The drone ignores the {g} gesture")
    return ("The drone hovers", "The drone holds its position")


def _why(f: DecisionFacts) -> tuple[str, ...]:
    m = f.mode
    if m == "BATTERY_FAILSAFE":
        if f.battery_pct is None:
            return ("because the battery failsafe is in force",)
        if f.battery_low:
            b, t = _pct(f.battery_pct), _pct(f.failsafe_pct)
            return (
                f"because the battery at {b} is at or below the {t} failsafe threshold",
                "because the battery is low",
                f"because the battery is at {b}",
            )
        return ("because the battery failsafe stays latched for this flight",)
    if m == "LINK_LOST":
        return ("because the link to the drone was lost", "because the connection was lost")
    if m == "VIDEO_STALE":
        return ("because no new video frame arrived in time",)
    if m == "GESTURE" or (m == "FACE_FOLLOW" and f.authorized):
        return tuple(f"because {c}" for c in _verified(f))
    if m == "FACE_FOLLOW":
        return tuple(f"while {c}" for c in _verified(f))
    if m == "SEARCH":
        return ("because nothing has been seen for a while",)
    # HOVER: not authorized → the reason; authorized → a circumstance, not a cause.
    if not f.authorized:
        return tuple(f"because {c}" for c in _verified(f))
    return tuple(f"while {c}" for c in _verified(f))


def _detail(f: DecisionFacts) -> tuple[str, ...]:
    out = [""]
    if f.prev_mode is not None and f.prev_mode != f.mode:
        out.append(f", after {_PREV[f.prev_mode]}")
    if f.battery_pct is not None and f.mode != "BATTERY_FAILSAFE":
        out.append(f"; battery {_pct(f.battery_pct)}")
    return tuple(out)


@dataclass(frozen=True)
class Phrasebook:
    """The true clauses for one decision; the model may only choose among them."""

    what: tuple[str, ...]
    why: tuple[str, ...]
    detail: tuple[str, ...]

    SLOTS = ("what", "why", "detail")

    def render(self, what: str, why: str, detail: str) -> str:
        return f"{what} {why}{detail}."

    def sentences(self) -> list[str]:
        """Every sentence the constraint allows (a few dozen at most)."""
        return [self.render(a, b, c) for a in self.what for b in self.why for c in self.detail]

    def max_chars(self) -> int:
        """The longest allowed sentence, in characters (~120 here)."""
        return len(self.render(max(self.what, key=len), max(self.why, key=len), max(self.detail, key=len)))

    # ------------------------------------------------------------------ llama.cpp

    def gbnf(self) -> str:
        """A GBNF grammar whose language is exactly :meth:`sentences`."""

        def alt(options: tuple[str, ...]) -> str:
            return " | ".join(json.dumps(o) for o in options)  # GBNF string literals are JSON-escaped

        return (
            f'root ::= what " " why detail "."\n'
            f"what ::= {alt(self.what)}\n"
            f"why ::= {alt(self.why)}\n"
            f"detail ::= {alt(self.detail)}\n"
        )

    # ------------------------------------------------------------------ OpenAI-compatible

    def json_schema(self) -> dict[str, Any]:
        return {
            "type": "object",
            "properties": {k: {"type": "string", "enum": list(getattr(self, k))} for k in self.SLOTS},
            "required": list(self.SLOTS),
            "additionalProperties": False,
        }

    def response_format(self) -> dict[str, Any]:
        return {"type": "json_schema", "json_schema": {"name": "narration", "strict": True, "schema": self.json_schema()}}

    # ------------------------------------------------------------------ reading the reply back

    def parse(self, reply: str) -> str | None:
        """The sentence a constrained reply stands for, or None if it is not one of the allowed ones.

        Accepts the grammar's plain sentence or the JSON object of the schema.
        """
        text = " ".join(str(reply).split())
        if text.startswith("{"):
            try:
                data = json.loads(reply)
            except json.JSONDecodeError:
                return None
            if not isinstance(data, dict):
                return None
            vals = [data.get(k) for k in self.SLOTS]
            if all(isinstance(v, str) and v in getattr(self, k) for k, v in zip(self.SLOTS, vals)):
                return self.render(*vals)  # type: ignore[arg-type]
            return None
        return text if text in set(self.sentences()) else None


def phrasebook(f: DecisionFacts) -> Phrasebook:
    """The constrained choices for ``f`` (every combination is true of ``f``)."""
    return Phrasebook(what=_what(f), why=_why(f), detail=_detail(f))

