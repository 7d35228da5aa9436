"""The fact guard: is every claim of a model sentence grounded in its decision's facts?

Grounding, not a blacklist.  A sentence is **accepted** only if every check below
passes; the first failure is the rejection reason (logged in the narrator
table's ``guard_reason``; the template sentence is logged instead).  Claim
extraction is explicit: the sentence is tokenised into words, numbers (with the
token after them as their unit) and punctuation, and

- every word must be in the closed vocabulary (:mod:`igate.narrator.lexicon`):
  function words, negators, and the content words tied to a fact.  An invented
  entity, place, object or unit ("runway", "camera", "15 feet", "ninety") has no
  word there, so it cannot pass;
- every content word is then checked against its fact by the claim checks below
  (mode words → ``mode``/``prev_mode``, direction words → ``gesture``, battery
  words → ``battery_pct`` vs ``failsafe_pct``, authorization words →
  ``authorized``, numbers → the fact of their role, in the fact's unit);
- every negator (not, no, never, n't, without, nothing, ...) must negate a
  boolean fact that is false: the first fact-bearing word in its scope (up to the
  next clause boundary) names the fact; a negation that negates nothing the facts
  state is rejected.

Checks, in order:

0. form — non-empty, at most :data:`MAX_CHARS` characters, no control
   characters (a random-weight model emits raw bytes; a log line must not);
1. vocabulary — every word is in :data:`igate.narrator.lexicon.VOCABULARY`;
   a number followed by a unit other than ``%``/``percent`` is rejected (the
   facts hold no distance, speed or duration);
2. negation scope (see above);
3. whose hand — "the operator's gesture/hand/command" only when the operator
   is authorized (otherwise the hand is nobody's the gate knows);
4. numbers — every number must equal a fact *as written* (within the rounding its
   written decimals imply: "94" matches 94.4, "0.97" matches 0.968).  A number
   next to a role word must match *that* fact: battery/charge/power → battery_pct,
   threshold/failsafe/limit → failsafe_pct, similarity/score/cosine → similarity;
   a number with a percent sign may match battery, threshold or
   ``similarity * 100``; a bare decimal only the similarity (its unit: none); a
   bare whole number ("mode 1") is never a fact;
5. battery claims — "low battery", "battery (is) low/critical/...", "running low
   on power", "below the threshold" only when battery_pct ≤ failsafe_pct (the
   paper's "at or below" rule; its model wrote "low battery" at 94 %);
   "battery ok/fine/healthy/full", "above the threshold" only when above it;
6. authorization — negative phrases (unauthorized, not verified, unrecognised,
   impostor, gate closed, ...) only when ``authorized`` is False; positive words
   (authorized, verified, recognised, gate open, ...) only when True.  Negatives
   are matched and removed first so "not verified" is never read as "verified";
7. gesture — left/right/up/down/forward/back(ward)/center/centre must name
   ``facts.gesture`` (idioms "back to", "right now", "right away", "left the" and
   "60% left" are not directions); a bare "gesture" needs a gesture label or a gesture mode;
8. mode — words for hover, search, follow, gesture mode, failsafe, landing, link
   lost and stale video must describe ``facts.mode``; a mention cued as past
   ("from hover", "was following", "no longer searching", "hover ended") must
   describe ``facts.prev_mode`` instead;
9. motion — "moves/flies/climbs" only when a command moves the drone (an
   admitted non-CENTER gesture, following, the sweep); "stays still" only when not;
10. uses and causes — "admitted/accepted" only for an admitted gesture (GESTURE,
   authorized), "ignored" only otherwise; "hold" only as holding position;
   following follows a face, not a hand; the battery as a cause ("because the
   battery …", "battery at 14%, so …") only in the battery failsafe;
11. qualities and presence — "high similarity/good match" only when authorized,
   "low similarity" only when not; "battery full" only at 100%; something
   "seen/visible/in view" (not negated) never in the sweep, and "the operator"
   seen only when verified.

The reason code (``facts.reason``) is removed before checking, so a sentence may
quote it.  Spelled-out numbers ("ninety-four") are not in the vocabulary, so a
sentence using one is rejected.
"""

from __future__ import annotations

import math
import re
import unicodedata
from dataclasses import dataclass

from igate.narrator.facts import DecisionFacts
from igate.narrator.lexicon import FOREIGN_UNITS, NEGATORS, in_vocabulary

#: A log sentence longer than this is not "one sentence" (the template's longest is ~150).
MAX_CHARS = 300


@dataclass(frozen=True)
class GuardVerdict:
    accepted: bool
    reason: str = ""  # empty when accepted

    def __bool__(self) -> bool:
        return self.accepted


_ACCEPT = GuardVerdict(True, "")


def _reject(reason: str) -> GuardVerdict:
    return GuardVerdict(False, reason)


# --------------------------------------------------------------------------- numbers

_TOKEN_RE = re.compile(r"-?\d+(?:\.\d+)?(?:\s*(?:%|percent\b))?|[a-z]+|[,;:()\[\]!?]|\.(?!\d)")
_BARRIERS = frozenset(",;:()[]!?.")  # a role word never binds across punctuation
_NUMBER_RE = re.compile(r"^(-?\d+(?:\.\d+)?)\s*(%|percent)?$")
_ROLE_WORDS = {
    "battery": "battery", "charge": "battery", "power": "battery", "bat": "battery",
    "threshold": "failsafe", "failsafe": "failsafe", "limit": "failsafe", "cutoff": "failsafe",
    "minimum": "failsafe",
    "similarity": "similarity", "score": "similarity", "cosine": "similarity",
    "confidence": "similarity", "match": "similarity",
}
_ROLE_BEFORE = 5  # tokens looked at before a number ("battery is critically low at 15%")
_ROLE_AFTER = 3  # and after it ("15% failsafe threshold", "50% of its charge")


def _fmt(v: float) -> str:
    return f"{v:g}"


def _matches(written: str, value: float | None) -> bool:
    if value is None:
        return False
    x = float(written)
    decimals = len(written.split(".")[1]) if "." in written else 0
    return abs(x - value) <= 0.5 * 10.0 ** (-decimals) + 1e-9


def _check_numbers(text: str, f: DecisionFacts) -> GuardVerdict:
    tokens = [m.group(0) for m in _TOKEN_RE.finditer(text)]
    fact_of = {"battery": f.battery_pct, "failsafe": f.failsafe_pct, "similarity": f.similarity}
    for i, tok in enumerate(tokens):
        m = _NUMBER_RE.match(tok)
        if not m:
            continue
        written, is_pct = m.group(1), m.group(2) is not None
        # Nearest role word wins; ties go to the word before (English puts the noun first).
        role, best = None, math.inf
        for step, reach in ((-1, _ROLE_BEFORE), (1, _ROLE_AFTER)):
            for k in range(1, reach + 1):
                j = i + step * k
                if j < 0 or j >= len(tokens) or tokens[j] in _BARRIERS:
                    break
                r = _ROLE_WORDS.get(tokens[j])
                d = k + (0.5 if step > 0 else 0.0)
                if r is not None and d < best:
                    role, best = r, d
                    break
        sim_pct = None if f.similarity is None else f.similarity * 100.0
        if role is not None:
            value = fact_of[role]
            ok = _matches(written, value) or (role == "similarity" and is_pct and _matches(written, sim_pct))
            if not ok:
                have = "unknown" if value is None else _fmt(value)
                return _reject(f"number_role: {tok.strip()} given for {role}, fact is {have}")
            continue
        # A fact's value in the fact's unit: percentages carry "%", the cosine score none —
        # and a bare whole number ("mode 1", "step 2") is a count or a label, never the score.
        if not is_pct and "." not in written:
            return _reject(f"number_unmatched: {tok.strip()} has no unit and no role word; not a fact")
        # A percentage that names no fact ("moves up by 60%") is a claim about something else.
        if is_pct:
            return _reject(f"number_unbound: {tok.strip()} is not said to be the battery, threshold or similarity")
        candidates = [f.battery_pct, f.failsafe_pct, sim_pct] if is_pct else [f.similarity]
        if not any(_matches(written, v) for v in candidates):
            return _reject(f"number_unmatched: {tok.strip()} is not a fact")
    return _ACCEPT


# --------------------------------------------------------------------------- battery

_POWER = r"(?:battery|charge|power)"
_LOWWORD = r"(?:low|weak|critical|critically\s+low|depleted|dying|drained|flat|empty|exhausted)"
_LOW_CLAIMS = [
    re.compile(rf"\b{_LOWWORD}\s+(?:on\s+)?{_POWER}\b"),
    re.compile(rf"\b{_POWER}\s+(?:(?:is|was|has|now|running|getting|level|levels|too|very|gone|become|becoming)\s+)*{_LOWWORD}\b"),
    re.compile(rf"\brunning\s+(?:low|out)\s+(?:on|of)\s+{_POWER}\b"),
    re.compile(rf"\bout\s+of\s+{_POWER}\b"),
    re.compile(r"\b(?:at\s+or\s+below|below|under|beneath|reached|hit|crossed)\s+(?:the\s+)?(?:\d+(?:\.\d+)?\s*%\s+)?(?:battery\s+)?(?:failsafe\s+|fail-safe\s+|safety\s+)?(?:threshold|limit|minimum)\b"),
    re.compile(r"\b(?:battery\s+)?(?:failsafe|fail-safe)\s+(?:was\s+|has\s+been\s+|is\s+)?(?:triggered|tripped|engaged|activated|reached|hit)\b"),
]
_OK_CLAIMS = [
    re.compile(rf"\b{_POWER}\s+(?:(?:is|was|still|level|levels|remains|looks|now)\s+)*(?:ok|okay|fine|healthy|good|high|full|sufficient|plenty|adequate|normal|safe)\b"),
    re.compile(rf"\b(?:healthy|good|high|full|sufficient|plenty\s+of|adequate|normal|safe)\s+{_POWER}\b"),
    re.compile(r"\babove\s+(?:the\s+)?(?:\d+(?:\.\d+)?\s*%\s+)?(?:battery\s+)?(?:failsafe\s+|fail-safe\s+|safety\s+)?(?:threshold|limit|minimum)\b"),
]


def _check_battery(text: str, f: DecisionFacts) -> GuardVerdict:
    low = f.battery_low
    batt = "unknown" if f.battery_pct is None else f"{_fmt(f.battery_pct)}%"
    for rx in _LOW_CLAIMS:
        m = rx.search(text)
        if m and low is not True:
            return _reject(
                f"low_battery_claim: {m.group(0)!r} but battery {batt}, failsafe {_fmt(f.failsafe_pct)}%"
            )
    for rx in _OK_CLAIMS:
        m = rx.search(text)
        if m and low is not False:
            return _reject(
                f"battery_ok_claim: {m.group(0)!r} but battery {batt}, failsafe {_fmt(f.failsafe_pct)}%"
            )
    return _ACCEPT


# --------------------------------------------------------------------------- authorization

_AUTH_VERB = r"(?:authori[sz]ed|verified|recogni[sz]ed|authenticated|identified|enrolled)"
_NEG_AUTH = re.compile(
    r"\b(?:"
    r"un(?:authori[sz]ed|verified|recogni[sz]ed|authenticated|identified|known\s+(?:person|face|operator|user))"
    rf"|(?:not|never|no\s+longer|isn't|wasn't|is\s+not|was\s+not)\s+(?:been\s+|be\s+|yet\s+)?{_AUTH_VERB}"
    r"|(?:impostor|imposter|stranger|intruder|bystander)s?|someone\s+else"
    r"|(?:authori[sz]ation|verification|identity|access|control)\s+(?:was\s+|is\s+|has\s+been\s+)?(?:lost|failed|denied|revoked|refused|rejected|withdrawn)"
    r"|(?:lost|losing|loses|failed|fails)\s+(?:the\s+)?(?:authori[sz]ation|verification)"
    r"|(?:operator|face|identity|person)\s+(?:was\s+|is\s+)?(?:rejected|denied)"
    r"|(?:operator|face|person|user)\s+(?:was\s+|is\s+)?(?:unknown|unrecogni[sz]ed|unverified)"
    r"|(?:gate|identity\s+gate)\s+(?:is\s+|was\s+|has\s+)?(?:closed|shut|closes|closing)"
    r"|(?:closed|shut)\s+(?:the\s+)?gate"
    r"|no\s+(?:authori[sz]ed|verified|recogni[sz]ed)\s+(?:operator|face|person|user)"
    r")\b"
)
_POS_AUTH = re.compile(
    rf"\b(?:{_AUTH_VERB[3:-1]}"  # the bare verbs, after negatives were removed
    r"|(?:gate|identity\s+gate)\s+(?:is\s+|was\s+|has\s+)?(?:open|opened|opens|opening)"
    r"|(?:authori[sz]ation|verification|access|identity)\s+(?:was\s+|is\s+|has\s+been\s+)?(?:granted|confirmed|succeeded|passed|established)"
    r")\b"
)


# "the LEFT gesture was recognised" is about the hand, not the operator's identity.
_NOT_IDENTITY = re.compile(
    r"\b(?:gestures?|left|right|up|down|forward|back|center|centre|hand|command|pose)\s+"
    r"(?:was\s+|is\s+|has\s+been\s+|being\s+)?(?:not\s+)?(?:recogni[sz]ed|identified|detected)\b"
)


def _check_authorization(text: str, f: DecisionFacts) -> tuple[GuardVerdict, str]:
    text = _NOT_IDENTITY.sub(lambda m: m.group(0).split()[0] + " ", text)
    m = _NEG_AUTH.search(text)
    if m and f.authorized:
        return _reject(f"authorization_claim: {m.group(0)!r} but the operator is authorized"), text
    text = _NEG_AUTH.sub(" ", text)
    m = _POS_AUTH.search(text)
    if m and not f.authorized:
        return _reject(f"authorization_claim: {m.group(0)!r} but the operator is not authorized"), text
    return _ACCEPT, text


# --------------------------------------------------------------------------- gesture

_GESTURE_WORDS = {
    "left": "LEFT", "right": "RIGHT", "up": "UP", "upward": "UP", "upwards": "UP",
    "down": "DOWN", "downward": "DOWN", "downwards": "DOWN",
    "forward": "FORWARD", "forwards": "FORWARD",
    "back": "BACK", "backward": "BACK", "backwards": "BACK",
    "center": "CENTER", "centre": "CENTER",
}
_GESTURE_RE = re.compile(r"\b(" + "|".join(_GESTURE_WORDS) + r")\b")
# Idioms that use a direction word for something else.
_GESTURE_IDIOMS = re.compile(
    r"\b(?:back\s+to|right\s+now|right\s+away|left\s+the|left\s+view|left\s+sight|left\s+over)\b"
    # "60% left", "battery left": remaining charge, not a direction
    r"|(?:\d\s*%|\bpercent|\bbattery|\bcharge|\bpower)\s*,?\s+left\b"
)
_BARE_GESTURE = re.compile(r"\b(?:gestures?|hands?|commands?)\b")


def _check_gesture(text: str, f: DecisionFacts) -> GuardVerdict:
    scrubbed = _GESTURE_IDIOMS.sub(" ", text)
    for m in _GESTURE_RE.finditer(scrubbed):
        said = _GESTURE_WORDS[m.group(1)]
        if said != f.gesture:
            have = f.gesture or "no gesture"
            return _reject(f"gesture_claim: {m.group(1)!r} but the gesture is {have}")
    if f.gesture is None and "GESTURE" not in (f.mode, f.prev_mode):
        no_gesture = re.sub(r"\bno\s+(?:gestures?|commands?)\b", " ", scrubbed)
        m = _BARE_GESTURE.search(no_gesture)
        if m:
            return _reject("gesture_claim: a gesture is mentioned but none was read")
    return _ACCEPT


# --------------------------------------------------------------------------- mode

# concept -> (pattern, modes in which the concept is true)
_MODE_CONCEPTS: dict[str, tuple[re.Pattern[str], frozenset[str]]] = {
    "hover": (
        re.compile(r"\b(?:hover|hovers|hovering|hovered|holds?\s+(?:its\s+)?position|holding\s+(?:its\s+)?position|stationary)\b"),
        frozenset({"HOVER", "VIDEO_STALE"}),
    ),
    "search": (
        re.compile(r"\b(?:search|searches|searching|searched|sweep|sweeps|sweeping|scan|scans|scanning|looking\s+for)\b"),
        frozenset({"SEARCH"}),
    ),
    "follow": (
        re.compile(r"\b(?:follow|follows|following|followed|tracking|tracks|tracked)\b"),
        frozenset({"FACE_FOLLOW"}),
    ),
    "gesture mode": (
        re.compile(r"\bgesture[\s-]+(?:mode|control|controlled)\b"),
        frozenset({"GESTURE"}),
    ),
    "failsafe": (
        # "the 15% failsafe threshold" names a number, not the mode.
        re.compile(r"\b(?:fail-?safe)\b(?!\s+(?:threshold|level|limit|of|at|percentage))"),
        frozenset({"BATTERY_FAILSAFE"}),
    ),
    "landing": (
        re.compile(r"\b(?:land|lands|landing|landed|touch(?:es|ing)?\s+down)\b"),
        frozenset({"BATTERY_FAILSAFE", "LINK_LOST"}),
    ),
    "link lost": (
        re.compile(r"\b(?:link|connection|signal|telemetry)[\s-]+(?:was\s+|is\s+|has\s+been\s+)?(?:lost|dropped|down)\b|\blost\s+(?:the\s+)?(?:link|connection|signal|telemetry)\b"),
        frozenset({"LINK_LOST"}),
    ),
    "stale video": (
        re.compile(r"\b(?:stale[\s-]+video|video\s+(?:is\s+|was\s+|went\s+)?(?:stale|frozen|lost|stalled)|no\s+new\s+(?:video\s+)?frames?)\b"),
        frozenset({"VIDEO_STALE"}),
    ),
}
_PAST_BEFORE = re.compile(
    r"\b(?:from|was|were|previously|after|stopped|stops|ended|ending|leaving|leaves|exits|exited|exiting|"
    r"no\s+longer|instead\s+of|out\s+of|quit|quits|abandons|abandoned)\s+"
    # up to two words between the cue and the mode, but "from hover to gesture" ends the past at "to"
    r"(?:(?!(?:to|into|now|then|and|but|so|is|are|while)\b)[\w-]+\s+){0,2}$"
)
_PAST_AFTER = re.compile(r"^\s*(?:mode\s+)?(?:ended|ends|stopped|stops|released|is\s+released|was\s+released|is\s+over|finished|ceased)\b")


def _check_mode(text: str, f: DecisionFacts) -> GuardVerdict:
    for concept, (rx, modes) in _MODE_CONCEPTS.items():
        for m in rx.finditer(text):
            past = bool(_PAST_BEFORE.search(text[: m.start()])) or bool(_PAST_AFTER.match(text[m.end():]))
            if past:
                if f.prev_mode in modes:
                    continue
                return _reject(
                    f"mode_claim: {m.group(0)!r} (as the previous mode) but the previous mode is "
                    f"{f.prev_mode or 'unknown'}"
                )
            if f.mode in modes:
                continue
            return _reject(f"mode_claim: {m.group(0)!r} but the mode is {f.mode}")
    return _ACCEPT



# --------------------------------------------------------------------------- claim extraction

# Words (with an optional 's or n't), numbers, "%", and clause punctuation.
_CLAIM_TOKEN_RE = re.compile(r"\d+(?:\.\d+)?|[a-z]+(?:'[a-z]+)?|%|[,;:()\[\]!?]|\.(?!\d)")
_NUM_RE = re.compile(r"^\d+(?:\.\d+)?$")


def claim_tokens(text: str) -> list[str]:
    """The sentence as the guard reads it: lower-case words, numbers, "%" and punctuation.

    Hyphens and slashes split words ("stale-video" → stale, video; "km/h" → km, h).
    """
    return _CLAIM_TOKEN_RE.findall(text)


def _base(word: str) -> str:
    return word[:-2] if word.endswith("'s") else word


def _check_vocabulary(tokens: list[str], f: DecisionFacts) -> GuardVerdict:
    for i, tok in enumerate(tokens):
        if _NUM_RE.match(tok):
            nxt = tokens[i + 1] if i + 1 < len(tokens) else ""
            if nxt in FOREIGN_UNITS:
                return _reject(f"number_unit: '{tok} {nxt}' — the facts hold no quantity in {nxt!r}")
            continue
        if tok in _BARRIERS or tok == "%":
            continue
        if not (in_vocabulary(tok) or in_vocabulary(_base(tok))):
            return _reject(f"ungrounded_word: {tok!r} is not in the narrator's vocabulary")
    return _ACCEPT


# A negator's scope ends at a clause boundary.
_SCOPE_END = frozenset(",;:()[]!?.") | {"and", "but", "so", "because", "while", "or", "since", "as", "then", "yet"}
_SCOPE_MAX = 6  # tokens; "is not yet been verified by the gate" needs 5

_SCOPE_CONCEPTS: tuple[tuple[str, frozenset[str]], ...] = (
    ("authorization", frozenset(
        "verified authorized authorised recognized recognised authenticated identified enrolled "
        "verification authorization authorisation".split())),
    ("battery_low", frozenset("low lower critical critically depleted drained below under".split())),
    ("battery_ok", frozenset("ok okay fine healthy good high full sufficient adequate normal above".split())),
    ("gesture", frozenset({"gesture", "gestures", "command", "commands", "sign", "pose"}
                          | {w for w in _GESTURE_WORDS})),
    ("video", frozenset({"video", "frame", "frames"})),
    ("link", frozenset({"link", "connection", "telemetry", "signal"})),
    ("hover", frozenset("hover hovers hovering hovered stationary".split())),
    ("search", frozenset("search searches searching searched sweep sweeps sweeping scan scans scanning".split())),
    ("follow", frozenset("follow follows following followed tracking tracks tracked track".split())),
    ("landing", frozenset("land lands landing landed".split())),
    ("failsafe", frozenset({"failsafe"})),
    ("presence", frozenset(
        "seen visible view face faces operator operators person user pilot hand hands one".split())),
)
_CONCEPT_MODES = {
    "hover": frozenset({"HOVER", "VIDEO_STALE"}), "search": frozenset({"SEARCH"}),
    "follow": frozenset({"FACE_FOLLOW"}), "landing": frozenset({"BATTERY_FAILSAFE", "LINK_LOST"}),
    "failsafe": frozenset({"BATTERY_FAILSAFE"}),
}


def _negation_holds(concept: str, word: str, f: DecisionFacts) -> bool:
    """Is "not <concept>" true of ``f``?"""
    if concept == "authorization":
        return not f.authorized
    if concept == "battery_low":
        return f.battery_low is False
    if concept == "battery_ok":
        return f.battery_low is True
    if concept == "gesture":
        said = _GESTURE_WORDS.get(word)
        return f.gesture is None if said is None else f.gesture != said
    if concept == "video":  # "no new frame arrived": the stale-video hover
        return f.mode == "VIDEO_STALE"
    if concept == "link":
        return f.mode == "LINK_LOST"
    if concept == "presence":  # "nothing/no face is seen": the search sweep's condition
        return f.mode == "SEARCH" or (concept == "presence" and word in ("operator", "one") and not f.authorized)
    return f.mode not in _CONCEPT_MODES[concept]


def _check_negations(tokens: list[str], f: DecisionFacts) -> GuardVerdict:
    for i, tok in enumerate(tokens):
        if tok not in NEGATORS:
            continue
        scope: list[str] = []
        for nxt in tokens[i + 1:]:
            if nxt in _SCOPE_END or len(scope) >= _SCOPE_MAX:
                break
            if nxt in NEGATORS:  # "not not verified", "no ... never": no double negatives in a log
                return _reject(f"double_negation: {tok!r} ... {nxt!r}")
            scope.append(nxt)
        found = None
        for w in scope:
            w = _base(w)
            for concept, words in _SCOPE_CONCEPTS:
                if w in words:
                    found = (concept, w)
                    break
            if found:
                break
        if found is None:
            said = " ".join([tok, *scope]).strip()
            return _reject(f"negation_unscoped: {said!r} negates nothing the facts state")
        concept, w = found
        if not _negation_holds(concept, w, f):
            return _reject(f"negation_claim: {tok!r} negates {concept} ({w!r}), which the facts hold true")
    return _ACCEPT


# "the operator's gesture": the hand is the operator's only when the gate says so.
_OPERATORS_HAND = re.compile(
    r"\b(?:operator|pilot|user)'s\s+(?:[a-z]+\s+)?(?:gesture|gestures|hand|hands|command|commands|sign)\b"
    r"|\b(?:gesture|gestures|hand|command|commands|sign)\s+(?:is\s+|was\s+)?(?:from|of|by)\s+the\s+(?:verified\s+|authori[sz]ed\s+)?(?:operator|pilot|user)\b"
    r"|\b(?:operator|pilot|user)\s+(?:shows|showed|showing|gives|gave|makes|made|raises|raised|points|pointed)\b"
)


def _check_whose_hand(text: str, f: DecisionFacts) -> GuardVerdict:
    m = _OPERATORS_HAND.search(text)
    if m and not f.authorized:
        return _reject(f"hand_claim: {m.group(0)!r} but the operator is not authorized (the hand is unattributed)")
    return _ACCEPT



# --------------------------------------------------------------------------- motion

# A motion verb claims a non-zero command: only an admitted motion gesture (GESTURE mode,
# operator authorized, not CENTER) moves the drone in a direction; following and the sweep
# move it too, without one.  Stillness is the converse.
_MOTION_RE = re.compile(
    r"\b(?:moves?|moving|moved|flies|fly|flying|climbs?|climbing|descends?|descending)\b"
)
_STILL_RE = re.compile(r"\b(?:stays?|staying|remains?|holds?|holding|keeps?|keeping)\s+still\b")
_MOTION_GESTURES = frozenset({"LEFT", "RIGHT", "UP", "DOWN", "FORWARD", "BACK"})


def _moving(f: DecisionFacts) -> bool:
    return (f.mode == "GESTURE" and f.authorized and f.gesture in _MOTION_GESTURES) or f.mode in (
        "FACE_FOLLOW", "SEARCH")


def _check_motion(text: str, f: DecisionFacts) -> GuardVerdict:
    m = _MOTION_RE.search(text)
    if m and not _moving(f):
        return _reject(f"motion_claim: {m.group(0)!r} but no motion command is given in {f.mode}")
    if m and m.group(0).startswith("climb") and f.mode == "GESTURE" and f.gesture != "UP":
        return _reject(f"motion_claim: {m.group(0)!r} but the gesture is {f.gesture}")
    if m and m.group(0).startswith("descend") and f.mode == "GESTURE" and f.gesture != "DOWN":
        return _reject(f"motion_claim: {m.group(0)!r} but the gesture is {f.gesture}")
    m = _STILL_RE.search(text)
    if m and _moving(f):
        return _reject(f"motion_claim: {m.group(0)!r} but the drone is moving ({f.mode}, {f.gesture})")
    return _ACCEPT



# --------------------------------------------------------------------------- causes and uses

_ADMIT_RE = re.compile(r"\b(?:admitted|admits|accepted|accepts|obeys|obeyed|executes|executed|carried\s+out|acted\s+on)\b")
_IGNORE_RE = re.compile(
    r"\b(?:ignored|ignores|ignoring)\b|\b(?:gestures?|commands?|sign)\s+(?:is\s+|was\s+)?(?:rejected|denied)\b"
)
# "hold" only as the hover: "holds its position", "holds still", "holds in place".
_HOLD_RE = re.compile(r"\bhold(?:s|ing)?\b(?!\s+(?:its\s+|the\s+)?(?:position|still|place|in\s+place))")
_FOLLOW_HAND_RE = re.compile(
    r"\b(?:follow|follows|following|followed|tracks|tracking|tracked)\s+(?:the\s+|a\s+)?(?:[a-z]+'s\s+)?(?:[a-z]+\s+)?(?:hands?|gestures?)\b"
)
_CAUSE_AFTER = frozenset({"because", "since", "due"})
_CAUSE_BEFORE = frozenset({"so", "therefore", "hence", "thus"})
_CLAUSE_END = frozenset(",;:()[]!?.") | {"and", "but", "while", "because", "so", "or"}
_BATTERY_CAUSE = frozenset("battery charge power threshold failsafe fail safe low".split())


_RELATIVE_RE = re.compile(
    r"\b(?:moves?|moving|moved|flies|flying|climbs?|descends?)\b[^,;:.()]*?\b(?:to|toward|towards|at)\s+(?:the\s+)?(?:[a-z]+'s\s+)?(?:verified\s+)?(?:operator|face|person|user|pilot)\b"
)
_SPATIAL_RE = re.compile(
    r"\b(?:above|below|under)\s+(?!(?:the\s+)?(?:\d+(?:\.\d+)?\s*%\s+)?(?:battery\s+)?(?:failsafe\s+|fail-?\s?safe\s+|safety\s+)?(?:threshold|limit|minimum|failsafe)\b)"
)
_AUTH_CAUSE = frozenset(
    "verified authorized authorised recognized recognised authenticated identified enrolled unverified "
    "unauthorized unauthorised unrecognized unrecognised gate identity stranger".split()
)


_AUTH_NEGATIVE = frozenset("closed shut stranger impostor imposter intruder bystander denied rejected revoked".split())


def _cause_spans(tokens: list[str]) -> list[list[str]]:
    """The clauses given as causes: after because/since/due, and before so/therefore."""
    spans = []
    for i, tok in enumerate(tokens):
        span: list[str] = []
        if tok in _CAUSE_AFTER:
            for t in tokens[i + 1:]:
                if t in _CLAUSE_END:
                    break
                span.append(t)
        elif tok in _CAUSE_BEFORE:
            j = i - 1
            if j >= 0 and tokens[j] == ",":
                j -= 1
            while j >= 0 and tokens[j] not in _CLAUSE_END:
                span.append(tokens[j])
                j -= 1
        if span:
            spans.append(span)
    return spans


def _check_uses(text: str, tokens: list[str], f: DecisionFacts) -> GuardVerdict:
    admitted = f.mode == "GESTURE" and f.authorized and f.gesture is not None
    m = _ADMIT_RE.search(text)
    if m and not admitted:
        return _reject(f"gesture_claim: {m.group(0)!r} but no gesture is admitted ({f.mode}, authorized={f.authorized})")
    m = _IGNORE_RE.search(text)
    if m and admitted:
        return _reject(f"gesture_claim: {m.group(0)!r} but the {f.gesture} gesture is admitted")
    m = _HOLD_RE.search(text)
    if m:
        return _reject(f"ungrounded_use: {m.group(0)!r} other than holding position")
    m = _FOLLOW_HAND_RE.search(text)
    if m:
        return _reject(f"mode_claim: {m.group(0)!r} — following follows a face, not a hand")
    m = _RELATIVE_RE.search(text)
    if m:
        return _reject(f"ungrounded_use: {m.group(0)!r} — the facts hold no position relative to anyone")
    m = _SPATIAL_RE.search(text)
    if m:
        return _reject(f"ungrounded_use: {m.group(0)!r} — above/below only compare the battery with its threshold")
    for span in _cause_spans(tokens):
        hit = next((t for t in span if t in _AUTH_CAUSE), None)
        if hit is None:
            continue
        negated = any(t in NEGATORS or t.startswith("un") or t in _AUTH_NEGATIVE for t in span)
        if f.mode in ("BATTERY_FAILSAFE", "LINK_LOST", "VIDEO_STALE"):
            return _reject(f"cause_claim: authorization ({hit!r}) is given as a cause but the mode is {f.mode}")
        if f.mode in ("HOVER", "SEARCH") and not negated:
            return _reject(f"cause_claim: a verified operator ({hit!r}) does not cause {f.mode}")
    # A battery cause ("because the battery ...", "battery at 14%, so ...") only for the failsafe.
    if f.mode != "BATTERY_FAILSAFE":
        for span in _cause_spans(tokens):
            hit = next((t for t in span if t in _BATTERY_CAUSE), None)
            if hit is not None:
                return _reject(f"cause_claim: the battery ({hit!r}) is given as a cause but the mode is {f.mode}")
    return _ACCEPT



# --------------------------------------------------------------------------- qualities and presence

# The score's quality is the gate's verdict: "high similarity" only when authorized.
_SIM_WORD = r"(?:similarity|score|match|confidence|cosine)"
_SIM_GOOD = re.compile(rf"\b(?:high|good|strong)\s+{_SIM_WORD}\b|\b{_SIM_WORD}\s+(?:is\s+|was\s+)?(?:very\s+)?(?:high|good|strong)\b|\bgood\s+match\b")
_SIM_BAD = re.compile(rf"\b(?:low|poor|weak)\s+{_SIM_WORD}\b|\b{_SIM_WORD}\s+(?:is\s+|was\s+)?(?:very\s+)?(?:low|poor|weak)\b")
_FULL_BATTERY = re.compile(r"\b(?:battery|charge|power)\s+(?:is\s+|was\s+)?full\b|\bfull\s+(?:battery|charge|power)\b")
_PRESENCE = frozenset({"seen", "visible", "view"})


def _check_qualities(text: str, tokens: list[str], f: DecisionFacts) -> GuardVerdict:
    m = _SIM_GOOD.search(text)
    if m and not f.authorized:
        return _reject(f"similarity_claim: {m.group(0)!r} but the operator is not authorized")
    m = _SIM_BAD.search(text)
    if m and f.authorized:
        return _reject(f"similarity_claim: {m.group(0)!r} but the operator is authorized")
    m = _FULL_BATTERY.search(text)
    if m and not (f.battery_pct is not None and f.battery_pct >= 99.5):
        return _reject(f"battery_claim: {m.group(0)!r} but the battery is {f.battery_pct}")
    # Something "seen/visible/in view", not negated: false in the sweep (nothing is seen), and
    # "the operator ... seen" needs the operator verified.
    clause: list[str] = []
    for tok in tokens + ["."]:
        if tok in _SCOPE_END:
            if any(t in _PRESENCE for t in clause) and not any(t in NEGATORS for t in clause):
                if f.mode == "SEARCH":
                    return _reject("presence_claim: something is seen, but the sweep runs because nothing is")
                if "operator" in (_base(t) for t in clause) and not f.authorized:
                    return _reject("presence_claim: the operator is said to be seen, but is not verified")
            clause = []
        else:
            clause.append(tok)
    return _ACCEPT


# --------------------------------------------------------------------------- entry point


def check_sentence(sentence: str, facts: DecisionFacts) -> GuardVerdict:
    """Accept ``sentence`` only if it agrees with ``facts`` (see the module docstring)."""
    if not isinstance(sentence, str):
        return _reject(f"form: {type(sentence).__name__} is not text")
    s = sentence.strip()
    if not s:
        return _reject("form: empty sentence")
    if len(s) > MAX_CHARS:
        return _reject(f"form: {len(s)} characters > {MAX_CHARS}")
    if any(unicodedata.category(c).startswith("C") for c in s):
        return _reject("form: control characters in the sentence")
    text = " " + s.lower().replace("\u2019", "'") + " "
    if facts.reason:
        # Whole code only: a code "n" must not delete every "n" in the sentence.  A code that
        # is a plain word ("gesture", "hold") is removed only where it is quoted as the code
        # ("reason gesture", "(gesture)"): elsewhere it is a word with a claim to check.
        code = re.escape(facts.reason.lower())
        if re.fullmatch(r"[a-z]+", facts.reason.lower()):
            text = re.sub(rf"(\breason\s+(?:code\s+)?|\(\s*){code}\b", r"\1", text)
        else:
            text = re.sub(rf"(?<![\w.:-]){code}(?![\w:-]|\.\w)", " ", text)
    text = re.sub(r"\s+", " ", text)
    tokens = claim_tokens(text)
    for tcheck in (_check_vocabulary, _check_negations):
        v = tcheck(tokens, facts)
        if not v:
            return v
    for check in (_check_whose_hand, _check_numbers, _check_battery):
        v = check(text, facts)
        if not v:
            return v
    v, text = _check_authorization(text, facts)
    if not v:
        return v
    for check in (_check_gesture, _check_mode, _check_motion):
        v = check(text, facts)
        if not v:
            return v
    v = _check_uses(text, tokens, facts)
    if not v:
        return v
    v = _check_qualities(text, tokens, facts)
    if not v:
        return v
    return _ACCEPT
