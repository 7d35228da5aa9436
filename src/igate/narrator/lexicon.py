"""The narrator's closed vocabulary: every word a kept model sentence may use.

The fact guard (:mod:`igate.narrator.guard`) tokenises a sentence into words and
numbers and keeps it only if **every** word is one of these (after the decision's
reason code is removed).  A word outside the list is an unsupported claim by
definition — "runway", "camera", "feet", "designed", "range", "ninety" — and the
sentence falls back to the template.  This is grounding by construction, not a
blacklist: nothing the facts cannot support can be said, because there is no word
for it.

Three kinds of words, each checked differently:

- :data:`FUNCTION_WORDS` — grammar (articles, prepositions, auxiliaries,
  conjunctions, pronouns).  They carry no claim.  Negators are listed separately
  (:data:`NEGATORS`): each one must negate a boolean fact that is false;
- :data:`CONTENT_WORDS` — the words for the facts of a decision: the drone and
  its operator, the mode names (one source: :data:`igate.narrator.facts.MODES`),
  the gesture labels (:data:`igate.gesture.labels.GESTURES`), authorization and
  similarity, battery and threshold, and the few verbs that say what the drone
  does.  Each is tied to a fact by a claim check in the guard (mode words must
  name the decision's mode, direction words its gesture, "low" battery must be
  at or below the threshold, ...);
- :data:`UNIT_WORDS` — what may follow a number: ``%``/``percent`` only.  The
  facts hold percentages (battery, threshold) and a unitless cosine score; the
  prompt states no distance, speed or duration, so a number with any other unit
  is not a fact.

Mode and gesture words are derived from the shared name lists so a new mode or
label cannot be silently unnarratable; the list is deliberately small otherwise
(a 135 M model's paraphrase that needs a word outside it is *rejected*, which
costs a template sentence, never a wrong log line).
"""

from __future__ import annotations

from igate.gesture.labels import GESTURES
from igate.narrator.facts import MODES

# Grammar only: no claim about the decision can be made with these words alone.
FUNCTION_WORDS: frozenset[str] = frozenset(
    """
    a an the this that these those its it it's their his her its itself which who whose what
    and or but so because since as while then thus hence therefore also too yet still now
    currently again just only already even
    of to in on at by for from into onto with within via per than
    after before until once when where whereas though although
    is are was were be been being am has have had having does do did will would can could
    keeps keep keeping remains remain remaining stays stay staying continues continue
    continued continuing goes went going gets got getting
    there here any all each every some one's
    very more less much
    since instead
    """.split()
)

#: Words that negate what follows; the guard checks each against a false fact.
NEGATORS: frozenset[str] = frozenset(
    "not no never without nor neither isn't wasn't aren't weren't doesn't don't didn't "
    "hasn't haven't hadn't cannot can't won't nothing nobody none".split()
)

_MODE_WORDS = {w for m in MODES for w in m.lower().split("_")}  # battery, failsafe, link, lost, ...

_GESTURE_WORDS = {g.lower() for g in GESTURES} | {
    "upward", "upwards", "downward", "downwards", "forwards", "backward", "backwards", "centre",
}

CONTENT_WORDS: frozenset[str] = frozenset(
    _MODE_WORDS
    | _GESTURE_WORDS
    | set(
        """
        drone drone's it aircraft
        operator operator's operators person person's user user's pilot pilot's
        face faces face's hand hands hand's
        gesture gestures gesture's command commands sign signal pose
        identity gate verified verification verify authorized authorised authorization
        authorisation authenticated recognized recognised identified enrolled
        unverified unauthorized unauthorised unrecognized unrecognised unidentified unknown
        stranger impostor imposter intruder bystander someone else
        similarity score cosine confidence match matched matches
        open opened closed shut granted confirmed denied rejected revoked
        battery charge power level threshold fail safe limit minimum safety flight
        low lower critical critically depleted drained ok okay fine healthy good high full
        sufficient adequate normal above below under reached reaches
        triggered engaged active latched
        mode modes control controlled controls state
        hover hovers hovering hovered holds hold holding position place stationary
        search searches searching searched sweep sweeps sweeping scan scans scanning looking
        follow follows following followed tracking tracks tracked track
        land lands landing landed
        connection telemetry
        video frame frames stale frozen arrived arrives arriving new time runs run
        seen visible view shown shows showed showing show
        moves move moving moved flies fly flying climbs climb climbing descends descend
        descending
        admitted admits accepted accepts ignored ignores ignoring acted obeys obeyed executes
        executed carries carried out
        switched switches switching changed changes entered enters returned returns
        started starts stopped stops ended ends leaves left exited
        away pointed points pointing raised
        reason code longer over makes make made force gives give giving
        previous previously last
        percent
        """.split()
    )
)

#: What may follow a number (a percentage); anything else is not a fact's unit.
UNIT_WORDS: frozenset[str] = frozenset({"%", "percent"})

#: Units the guard names in its rejection reason (a number then one of these).
FOREIGN_UNITS: frozenset[str] = frozenset(
    """
    s sec secs second seconds ms millisecond milliseconds min minute minutes h hour hours
    m metre metres meter meters cm centimetres km ft foot feet inch inches yard yards mile miles
    mph kph km/h m/s degrees deg ° volts v mah frames fps hz times x
    """.split()
)

VOCABULARY: frozenset[str] = FUNCTION_WORDS | NEGATORS | CONTENT_WORDS | UNIT_WORDS


def in_vocabulary(word: str) -> bool:
    """True if ``word`` (lower case) is a word a kept sentence may use."""
    return word in VOCABULARY
