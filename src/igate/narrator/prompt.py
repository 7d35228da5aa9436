"""What the model is told (chat messages built from the facts) and how its reply is cleaned.

The user message lists exactly the facts the guard later checks against, with the
derived "battery low: yes/no" spelled out: a 0.5 B model cannot be trusted to
compare 94 with 15 (the paper's model wrote "low battery" at 94 %).
"""

from __future__ import annotations

import re

from igate.narrator.facts import DecisionFacts

SYSTEM_PROMPT = (
    "You write the flight log of a small camera drone. Reply with one short plain English "
    "sentence that says what the drone is doing and why, using only the facts given; do not "
    "invent numbers, directions or modes, and do not repeat the list. Call the battery low "
    "only if the facts say 'battery low: yes'."
)

_MODE_TEXT = {
    "BATTERY_FAILSAFE": "battery failsafe (landing)",
    "LINK_LOST": "link lost (landing)",
    "VIDEO_STALE": "stale video (hover)",
    "GESTURE": "gesture control",
    "FACE_FOLLOW": "face following",
    "SEARCH": "search sweep",
    "HOVER": "hover",
}


def _pct(v: float) -> str:
    return f"{v:.0f}%" if float(v).is_integer() else f"{v:.1f}%"


def facts_text(f: DecisionFacts) -> str:
    """The facts as the model sees them, one per line."""
    lines = [f"mode: {_MODE_TEXT[f.mode]}"]
    if f.prev_mode is not None and f.prev_mode != f.mode:
        lines.append(f"previous mode: {_MODE_TEXT[f.prev_mode]}")
    lines.append(f"reason code: {f.reason}")
    op = "operator verified: " + ("yes" if f.authorized else "no")
    if f.similarity is not None:
        op += f" (face similarity {f.similarity:.2f})"
    lines.append(op)
    lines.append(f"gesture: {f.gesture if f.gesture is not None else 'none'}")
    if f.battery_pct is None:
        lines.append(f"battery: unknown (failsafe threshold {_pct(f.failsafe_pct)})")
    else:
        lines.append(
            f"battery: {_pct(f.battery_pct)} (failsafe threshold {_pct(f.failsafe_pct)}; "
            f"battery low: {'yes' if f.battery_low else 'no'})"
        )
    return "\n".join(lines)


def build_messages(f: DecisionFacts) -> list[dict[str, str]]:
    """OpenAI-style chat messages; the runtime applies the model's own chat template."""
    return [
        {"role": "system", "content": SYSTEM_PROMPT},
        {"role": "user", "content": "Facts:\n" + facts_text(f) + "\nWrite the log sentence."},
    ]


_FIRST_SENTENCE = re.compile(r"^(.+?[.!?])(?=\s|$)")


def clean_reply(text: str) -> str:
    """The reply's first sentence, whitespace collapsed, surrounding quotes removed.

    Only this cleaned text is checked by the guard and logged.  ("0.97." ends a
    sentence; the "." inside "0.97" does not.)
    """
    line = " ".join(str(text).split())
    m = _FIRST_SENTENCE.match(line)
    if m:
        line = m.group(1)
    if len(line) >= 2 and line[0] in "\"'`" and line[-1] in "\"'`" and line[0] == line[-1]:
        line = line[1:-1].strip()
    return line
