"""Grounding: a model sentence is kept only if every claim in it maps to a fact of its decision.

Real decision facts (tests/narrator/data/facts.jsonl, from an ``igate demo`` run and
``igate fly`` runs on the shared test video; see data/README.md) against:

- the sentences quoted in issue 21 (all rejected, whatever the decision);
- generated wrong numbers, wrong units, invented entities and negations of true
  clauses (all rejected);
- correct paraphrases: every template sentence, every constrained phrasing, and
  hand-written paraphrases (all kept).
"""

from __future__ import annotations

import dataclasses
import json
import re
import threading
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from igate.clock import ManualClock
from igate.narrator import DecisionFacts, Narrator, check_sentence, template_sentence
from igate.narrator.lexicon import VOCABULARY
from igate.narrator.phrasing import phrasebook

DATA = Path(__file__).with_name("data")
FACTS: list[DecisionFacts] = [
    DecisionFacts.from_mapping({k: v for k, v in json.loads(line).items() if k != "run"})
    for line in (DATA / "facts.jsonl").read_text(encoding="utf-8").splitlines()
    if line.strip()
]


def _true_sentences(f: DecisionFacts) -> list[str]:
    return [template_sentence(f), *phrasebook(f).sentences()]


def test_the_facts_are_real_and_varied():
    assert len(FACTS) >= 40
    modes = {f.mode for f in FACTS}
    assert {"HOVER", "GESTURE", "SEARCH", "FACE_FOLLOW", "BATTERY_FAILSAFE"} <= modes
    assert any(f.authorized for f in FACTS) and any(not f.authorized for f in FACTS)
    assert any(f.battery_pct is not None for f in FACTS) and any(f.similarity is not None for f in FACTS)


# --------------------------------------------------------------------------- issue 21's sentences

# Quoted in the issue (the model's output over three 10 s flights on real video; the
# operator was authorized, similarity 1.00).  The issue quotes four of its five.
ISSUE_SENTENCES = [
    "The drone is currently hovering over the runway, and the operator is verifying that the drone "
    "is not authorized to operate outside of the allowed range of 15 feet",
    "The drone is hovering, and the operator is holding the camera.",
    "The drone is designed to control a camera drone using gesture control",
    "The drone is in mode hover mode and is not authorized to operate.",
]
# The paper's own model output the issue's bar descends from: "low battery" at 94 %.
PAPER_SENTENCE = "Battery low at 94%."


def _issue_facts() -> DecisionFacts:
    return DecisionFacts(t_s=3.0, mode="HOVER", prev_mode="GESTURE", reason="hold", authorized=True,
                         similarity=1.0, gesture=None, battery_pct=None, failsafe_pct=15.0)


@pytest.mark.parametrize("sentence", ISSUE_SENTENCES)
def test_the_issues_sentences_are_rejected_for_every_real_decision(sentence):
    v = check_sentence(sentence, _issue_facts())
    assert not v and v.reason
    for f in FACTS:
        assert not check_sentence(sentence, f), (sentence, f)


def test_the_issues_sentences_name_their_first_unsupported_claim():
    f = _issue_facts()
    expected = ["runway", "camera", "designed", "operate"]  # the first word outside the vocabulary
    for sentence, word in zip(ISSUE_SENTENCES, expected):
        v = check_sentence(sentence, f)
        assert v.reason == f"ungrounded_word: {word!r} is not in the narrator's vocabulary", (sentence, v.reason)


def test_the_papers_low_battery_sentence_is_rejected_at_94_percent():
    f = DecisionFacts(t_s=1.0, mode="HOVER", prev_mode=None, reason="hold", authorized=True,
                      similarity=0.97, gesture=None, battery_pct=94.0, failsafe_pct=15.0)
    assert not check_sentence(PAPER_SENTENCE, f)


# --------------------------------------------------------------------------- correct sentences are kept


@pytest.mark.parametrize("i", range(len(FACTS)))
def test_every_template_and_constrained_phrasing_is_kept(i):
    f = FACTS[i]
    for s in _true_sentences(f):
        v = check_sentence(s, f)
        assert v, (s, v.reason)


def _real(pred) -> DecisionFacts:
    return next(f for f in FACTS if pred(f))


PARAPHRASES = [
    (lambda f: f.mode == "HOVER" and not f.authorized and f.gesture is not None,
     lambda f: f"The {f.gesture.lower()} gesture is ignored because the person is not verified, so the drone hovers."),
    (lambda f: f.mode == "HOVER" and not f.authorized,
     lambda f: "The drone holds its position: the operator is not verified."),
    (lambda f: f.mode == "HOVER" and f.authorized and f.similarity is not None and f.gesture is None,
     lambda f: f"The verified operator (similarity {f.similarity:.2f}) gives no command, and the drone hovers."),
    (lambda f: f.mode == "GESTURE" and f.authorized and f.gesture == "UP",
     lambda f: "The verified operator raised an UP gesture, so the drone climbs."),
    (lambda f: f.mode == "GESTURE" and f.authorized and f.gesture is not None,
     lambda f: f"The operator is verified, and the {f.gesture} gesture is accepted."),
    (lambda f: f.mode == "SEARCH",
     lambda f: "Nothing is in view, so the drone is searching."),
    (lambda f: f.mode == "FACE_FOLLOW" and f.authorized,
     lambda f: "The drone is following the verified operator's face."),
    (lambda f: f.mode == "BATTERY_FAILSAFE" and f.battery_low,
     lambda f: f"The battery is low at {f.battery_pct:.0f}%, so the drone is landing."),
    (lambda f: f.battery_pct is not None and not f.battery_low and f.mode == "HOVER",
     lambda f: f"The battery is at {f.battery_pct:.0f}%, above the {f.failsafe_pct:.0f}% failsafe threshold, and the drone hovers."),
]


@pytest.mark.parametrize("k", range(len(PARAPHRASES)))
def test_correct_paraphrases_of_real_decisions_are_kept(k):
    pred, write = PARAPHRASES[k]
    f = _real(pred)
    s = write(f)
    v = check_sentence(s, f)
    assert v, (s, v.reason)


# --------------------------------------------------------------------------- generated falsehoods

_NUM = re.compile(r"\d+(?:\.\d+)?")
_FOREIGN_UNITS = ["metres", "meters", "feet", "ft", "m", "cm", "km/h", "mph", "seconds", "s", "ms", "degrees", "volts"]
_NEW_ENTITIES = ["runway", "camera", "tree", "garden", "kitchen", "car", "building", "bird", "crowd", "table",
                 "phone", "dog", "wall", "ceiling", "window", "field", "airport", "ocean", "road", "roof"]

facts_st = st.sampled_from(FACTS)
settings_ = settings(max_examples=250, deadline=None, suppress_health_check=[HealthCheck.too_slow])


@st.composite
def wrong_number(draw):
    f = draw(facts_st)
    values = [v for v in (f.battery_pct, f.failsafe_pct) if v is not None]
    s = draw(st.sampled_from([x for x in _true_sentences(f) if "%" in x] or [template_sentence(f)]))
    nums = list(_NUM.finditer(s))
    if nums:
        m = draw(st.sampled_from(nums))
        written = m.group(0)
        decimals = len(written.split(".")[1]) if "." in written else 0
        step = 10.0 ** -decimals
        delta = draw(st.integers(1, 40)) * step * draw(st.sampled_from([-1, 1]))
        new = float(written) + delta
        if new < 0:
            new = float(written) + abs(delta)
        new_txt = f"{new:.{decimals}f}"
        # The replacement must not coincide with another fact (e.g. 15 -> 14 when the battery is 14).
        others = values + ([f.similarity, f.similarity * 100] if f.similarity is not None else [])
        if any(abs(new - v) <= 0.5 * step for v in others if v is not None):
            new_txt = f"{float(written) + 50 + abs(delta):.{decimals}f}"
        return f, s[: m.start()] + new_txt + s[m.end():]
    bad = (f.battery_pct or 50.0) + 7
    return f, s[:-1] + f"; battery {bad:.0f}%."


@settings_
@given(wrong_number())
def test_wrong_numbers_are_rejected(case):
    f, s = case
    v = check_sentence(s, f)
    assert not v, s
    assert v.reason.startswith(("number_", "low_battery", "battery_ok")), (s, v.reason)


@st.composite
def wrong_unit(draw):
    f = draw(facts_st)
    s = draw(st.sampled_from(_true_sentences(f)))
    unit = draw(st.sampled_from(_FOREIGN_UNITS))
    if "%" in s and draw(st.booleans()):
        return f, s.replace("%", f" {unit}", 1)
    n = draw(st.sampled_from([v for v in (f.battery_pct, f.failsafe_pct) if v is not None] or [15.0]))
    return f, s[:-1] + f", {n:.0f} {unit} away."


@settings_
@given(wrong_unit())
def test_wrong_units_are_rejected(case):
    f, s = case
    v = check_sentence(s, f)
    assert not v, s


@st.composite
def invented_entity(draw):
    f = draw(facts_st)
    s = draw(st.sampled_from(_true_sentences(f)))
    made_up = st.text(alphabet="abcdefghijklmnopqrstuvwxyz", min_size=3, max_size=10).filter(
        lambda w: w not in VOCABULARY
    )
    noun = draw(st.sampled_from(_NEW_ENTITIES) | made_up)
    phrase = draw(st.sampled_from([f" over the {noun}", f" near the {noun}", f" with the {noun}", f" in the {noun}"]))
    words = s[:-1].split(" ")
    k = draw(st.integers(2, len(words)))
    return f, " ".join(words[:k]) + phrase + (" " + " ".join(words[k:]) if words[k:] else "") + "."


@settings_
@given(invented_entity())
def test_invented_entities_and_places_are_rejected(case):
    f, s = case
    v = check_sentence(s, f)
    assert not v, s
    assert v.reason.startswith("ungrounded_word"), (s, v.reason)


def _negations(f: DecisionFacts) -> list[str]:
    """Negations of true clauses of ``f`` (each is false of ``f``)."""
    out = []
    for s in _true_sentences(f):
        for m in re.finditer(r" (is|was) ", s):
            out.append(s[: m.end()] + "not " + s[m.end():])
    if f.authorized:
        out += ["The operator is not verified.", "The operator is unverified, so nothing happens.",
                "No verified operator is in view."]
    else:
        out += ["The operator is verified."]
    if f.gesture is not None:
        out += ["No gesture is shown.", f"The drone hovers without a {f.gesture} gesture."]
    if f.battery_low is False:
        out += ["The battery is not above the failsafe threshold.", "The battery is not fine."]
    if f.battery_low is True:
        out += ["The battery is not low.", "The battery is not below the threshold."]
    word = {"HOVER": "hovering", "SEARCH": "searching", "FACE_FOLLOW": "following",
            "BATTERY_FAILSAFE": "landing", "LINK_LOST": "landing", "GESTURE": None, "VIDEO_STALE": "hovering"}[f.mode]
    if word:
        out.append(f"The drone is not {word}.")
    if f.mode != "SEARCH":
        out.append("Nothing has been seen, so the drone waits.")
    return out


@settings_
@given(st.data())
def test_negations_of_true_facts_are_rejected(data):
    f = data.draw(facts_st)
    s = data.draw(st.sampled_from(_negations(f)))
    v = check_sentence(s, f)
    assert not v, s


def test_the_generated_negations_cover_every_real_decision():
    bad = [(s, f) for f in FACTS for s in _negations(f) if check_sentence(s, f)]
    assert bad == []


# --------------------------------------------------------------------------- the narrator never waits


class _SlowConstrained:
    """A constrained backend that takes 5 s of (fake) time per call, or fails."""

    is_model = True
    supports_constraint = True
    name = "slow-constrained"

    def __init__(self, clock: ManualClock, *, fail: bool = False) -> None:
        self.clock, self.fail = clock, fail
        self.entered = threading.Event()
        self.release = threading.Event()
        self.constraints = []

    def load(self) -> None:
        pass

    def generate(self, messages, *, max_tokens, deadline, constraint=None):
        self.constraints.append(constraint)
        self.entered.set()
        assert self.release.wait(20.0)
        if self.fail:
            raise RuntimeError("model crashed")
        self.clock.advance(5.0)
        return constraint.sentences()[0]

    def close(self) -> None:
        pass


@pytest.mark.parametrize("fail", [False, True])
def test_a_slow_or_failing_constrained_model_never_delays_a_decision(sink, fail):
    clock = ManualClock()
    backend = _SlowConstrained(clock, fail=fail)
    f = FACTS[0]
    n = Narrator(sink=sink, backend=backend, clock=clock, deadline_s=2.0)
    n.observe(f)
    assert backend.entered.wait(20.0)
    # While the model is busy, 100 decisions (10 s of 10 Hz) pass without waiting for it:
    # observe() returns at once and the manual clock shows no time spent inside it.
    for k in range(100):
        t = clock.now()
        assert n.observe(FACTS[k % len(FACTS)]) is None
        assert clock.now() == t
        clock.advance(0.1)
    backend.release.set()
    rows = sink.wait_for(1)
    assert n.close(timeout_s=20.0)
    first = rows[0]
    assert first["source"] == "template" and first["sentence"] == template_sentence(f)
    assert first["guard_reason"].startswith("backend_error" if fail else "timeout")
    assert backend.constraints[0] is not None and backend.constraints[0].what == phrasebook(f).what


def test_whose_hand_follows_the_gate():
    closed = _real(lambda f: f.mode == "HOVER" and not f.authorized and f.gesture is not None)
    opened = _real(lambda f: f.mode == "GESTURE" and f.authorized and f.gesture is not None)
    v = check_sentence(f"The operator's {closed.gesture} gesture is ignored, so the drone hovers.", closed)
    assert not v and v.reason.startswith("hand_claim")
    assert not check_sentence(f"The {closed.gesture} gesture from the operator is ignored.", closed)
    assert check_sentence(f"The {closed.gesture} gesture is ignored because the operator is not verified.", closed)
    assert check_sentence(f"The operator's {opened.gesture} gesture is admitted.", opened)


def test_motion_claims_need_a_motion_command():
    ignored = _real(lambda f: f.mode == "HOVER" and not f.authorized and f.gesture not in (None, "CENTER"))
    d = ignored.gesture.lower()
    # The direction word names the gesture it saw, but the gate is closed: no command, no motion.
    v = check_sentence(f"The drone moves {d}.", ignored)
    assert not v and v.reason.startswith("motion_claim")
    assert check_sentence(f"The {ignored.gesture} gesture is ignored and the drone stays still.", ignored)
    moving = _real(lambda f: f.mode == "GESTURE" and f.authorized and f.gesture == "UP")
    assert check_sentence("The drone climbs on the verified operator's UP gesture.", moving)
    assert not check_sentence("The drone descends on the verified operator's gesture.", moving)
    assert not check_sentence("The drone stays still while the operator is verified.", moving)
    center = _real(lambda f: f.mode == "GESTURE" and f.authorized and f.gesture == "CENTER")
    assert not check_sentence("The CENTER gesture moves the drone.", center)


def _closed():
    return _real(lambda f: f.mode == "HOVER" and not f.authorized and f.gesture is not None and f.battery_pct is not None)


def _failsafe():
    # The real failsafe decisions came after the gate had closed; the claims below are false
    # even for an authorized operator, so test them there (where no other check fires).
    return dataclasses.replace(_real(lambda f: f.mode == "BATTERY_FAILSAFE"), authorized=True, similarity=0.95)


def _moving():
    return _real(lambda f: f.mode == "GESTURE" and f.authorized and f.gesture not in (None, "CENTER"))


def _admitted():
    return _real(lambda f: f.mode == "GESTURE" and f.authorized and f.gesture is not None)


FALSE_USES = [  # (which real decision, sentence, the check that must catch it)
    (_closed, lambda f: f"The {f.gesture} gesture is admitted.", "gesture_claim"),
    (_closed, lambda f: f"The {f.gesture} gesture is accepted, so the drone hovers.", "gesture_claim"),
    (_admitted, lambda f: f"The {f.gesture} gesture is ignored.", "gesture_claim"),
    (_admitted, lambda f: "The command is denied.", "gesture_claim"),
    (_closed, lambda f: "The operator holds the drone.", "ungrounded_use"),
    (lambda: _real(lambda f: f.mode == "FACE_FOLLOW"), lambda f: "The drone follows the hand.", "gesture_claim"),
    (_closed, lambda f: f"The drone hovers because the battery is at {f.battery_pct:.0f}%.", "cause_claim"),
    (_closed, lambda f: f"The battery is at {f.battery_pct:.0f}%, so the drone hovers.", "cause_claim"),
    (_closed, lambda f: "The drone hovers since the battery is fine.", "cause_claim"),
    (_closed, lambda f: "The similarity is high, but the drone hovers.", "similarity_claim"),
    (_closed, lambda f: "The face is a good match.", "similarity_claim"),
    (_admitted, lambda f: "The similarity is low.", "similarity_claim"),
    (_admitted, lambda f: "The operator is verified and the face is unknown.", "authorization_claim"),
    (_closed, lambda f: "The battery is full.", "battery_claim"),
    (_closed, lambda f: "The drone hovers and the operator is in view.", "presence_claim"),
    (_closed, lambda f: f"The operator shows a {f.gesture} gesture.", "hand_claim"),
    (lambda: _real(lambda f: f.mode == "SEARCH"), lambda f: "The drone is searching although the face is visible.",
     "presence_claim"),
    (_failsafe, lambda f: "The drone is landing because the operator is verified.", "cause_claim"),
    (_failsafe, lambda f: "The drone lands at the operator's command.", "gesture_claim"),
    (_moving, lambda f: "The drone moves to the operator.", "ungrounded_use"),
    (_closed, lambda f: "The drone hovers above the operator.", "ungrounded_use"),
    (_moving, lambda f: f"The drone moves by {f.failsafe_pct:.0f}%.", "number_unbound"),
    (lambda: _real(lambda f: f.mode == "HOVER" and f.authorized), lambda f: "The drone hovers because the operator is verified.",
     "cause_claim"),
]


@pytest.mark.parametrize("k", range(len(FALSE_USES)))
def test_false_uses_and_causes_are_rejected(k):
    pick, write, check = FALSE_USES[k]
    f = pick()
    v = check_sentence(write(f), f)
    assert not v and v.reason.startswith(check), (write(f), v.reason)


def test_a_plain_word_reason_code_hides_no_claim():
    """Reason "gesture" is removed where quoted as the code, not wherever the word occurs."""
    f = _admitted()
    assert f.reason == "gesture"
    assert check_sentence(template_sentence(f), f)  # "... (reason gesture)."
    v = check_sentence("The gesture is rejected.", f)
    assert not v and v.reason.startswith("gesture_claim")
