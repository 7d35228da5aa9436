"""The template narrator: one deterministic sentence from the facts.

Always available, instant, and true by construction — every sentence it writes
passes the fact guard (a property test checks this over generated facts).  It is
the default backend and the fallback whenever a model is missing, late, failing or
rejected.
"""

from __future__ import annotations

from igate.narrator.facts import DecisionFacts

#: How a sentence names each mode (the keys: igate.vocab.MODES, all of them; tests/test_vocab.py).
MODE_NAME = {
    "BATTERY_FAILSAFE": "the battery failsafe",
    "LINK_LOST": "the link-lost landing",
    "VIDEO_STALE": "the stale-video hover",
    "GESTURE": "gesture control",
    "FACE_FOLLOW": "face following",
    "SEARCH": "the search sweep",
    "HOVER": "hover",
}

_MOTION = {
    "LEFT": "moves left",
    "RIGHT": "moves right",
    "UP": "moves up",
    "DOWN": "moves down",
    "FORWARD": "moves forward",
    "BACK": "moves back",
}


def _pct(v: float) -> str:
    return f"{v:.0f}%" if float(v).is_integer() else f"{v:.1f}%"


def _operator(f: DecisionFacts) -> str:
    if not f.authorized:
        return "the operator is not verified"
    if f.similarity is None:
        return "the operator is verified"
    return f"the operator is verified (similarity {f.similarity:.2f})"


def _main_clause(f: DecisionFacts) -> str:
    m = f.mode
    if m == "BATTERY_FAILSAFE":
        if f.battery_pct is None:
            return "The battery failsafe is in force, so the drone is landing"
        if f.battery_low:
            return (
                f"Battery at {_pct(f.battery_pct)} is at or below the {_pct(f.failsafe_pct)} "
                "failsafe threshold, so the drone is landing"
            )
        # Latched for the arming: the reading may recover a little after the trip.
        return (
            f"The battery failsafe stays latched for this flight (battery now {_pct(f.battery_pct)}, "
            f"threshold {_pct(f.failsafe_pct)}), so the drone is landing"
        )
    if m == "LINK_LOST":
        return "The link to the drone was lost, so it is landing"
    if m == "VIDEO_STALE":
        return "No new video frame arrived in time, so the drone hovers"
    if m == "GESTURE":
        if not f.authorized:
            # The release hold (0.8 s): the mode is still GESTURE but the command is zero.
            ignored = f"The {f.gesture} gesture is ignored and t" if f.gesture is not None else "T"
            return f"{ignored}he drone stays still because {_operator(f)}"
        if f.gesture is None:
            return f"Gesture control continues because {_operator(f)}"
        if f.gesture in _MOTION:
            return f"The {f.gesture} gesture is admitted because {_operator(f)}, so the drone {_MOTION[f.gesture]}"
        return f"The {f.gesture} gesture is admitted because {_operator(f)}"
    if m == "FACE_FOLLOW":
        if not f.authorized:
            return f"Face following continues while {_operator(f)}"
        return f"The drone follows the face because {_operator(f)}"
    if m == "SEARCH":
        return "Nothing has been seen for a while, so the drone runs the search sweep"
    # HOVER
    if f.gesture is not None and not f.authorized:
        return f"The {f.gesture} gesture is ignored because {_operator(f)}, so the drone hovers"
    op = _operator(f)
    return f"{op[0].upper()}{op[1:]} and the drone hovers"


def template_sentence(facts: DecisionFacts) -> str:
    """One sentence: what the drone does and why, then the previous mode, battery and reason code."""
    main = _main_clause(facts)
    tail = []
    if facts.prev_mode is not None and facts.prev_mode != facts.mode:
        tail.append(f"after {MODE_NAME[facts.prev_mode]}")
    if facts.battery_pct is not None and facts.mode != "BATTERY_FAILSAFE":
        tail.append(f"battery {_pct(facts.battery_pct)}")
    tail.append(f"reason {facts.reason}")
    return f"{main} ({'; '.join(tail)})."
