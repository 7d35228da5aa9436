"""The fact guard on a hand-labelled corpus, plus: every template sentence passes it."""

from __future__ import annotations

from collections import Counter
from pathlib import Path

import pytest
import yaml
from hypothesis import given, settings
from hypothesis import strategies as st

from igate.gesture.labels import GESTURES
from igate.narrator import MODES, DecisionFacts, check_sentence, template_sentence

CORPUS = Path(__file__).with_name("guard_corpus.yaml")


def _corpus():
    data = yaml.safe_load(CORPUS.read_text(encoding="utf-8"))
    facts = {name: DecisionFacts.from_mapping(row) for name, row in data["facts"].items()}
    return facts, data["sentences"]


def test_corpus_is_large_and_balanced():
    _, sentences = _corpus()
    assert len(sentences) >= 40
    labels = Counter(s["accept"] for s in sentences)
    assert labels[True] >= 20 and labels[False] >= 20
    topics = Counter(s["topic"] for s in sentences)
    for topic in ("number", "threshold", "battery", "authorization", "gesture", "mode"):
        assert topics[topic] >= 4, topic


def test_zero_false_accepts_and_zero_false_rejects():
    facts, sentences = _corpus()
    false_accepts, false_rejects = [], []
    for s in sentences:
        v = check_sentence(s["text"], facts[s["facts"]])
        if v.accepted and not s["accept"]:
            false_accepts.append(s["text"])
        if not v.accepted and s["accept"]:
            false_rejects.append((s["text"], v.reason))
        if not v.accepted:
            assert v.reason, s["text"]  # every rejection says why
    assert false_accepts == [] and false_rejects == []


def test_the_papers_low_battery_at_94_percent_is_rejected(make_facts):
    f = make_facts(battery_pct=94, failsafe_pct=15)
    v = check_sentence("Battery low at 94%.", f)
    assert not v and v.reason.startswith("low_battery_claim")
    assert check_sentence("Battery low at 14%.", make_facts(battery_pct=14, failsafe_pct=15))


def test_numbers_match_within_their_written_rounding(make_facts):
    f = make_facts(authorized=True, similarity=0.9649, battery_pct=94.4)
    assert check_sentence("Similarity 0.96 with the battery at 94%.", f)
    assert check_sentence("Similarity 0.965, battery 94.4%.", f)
    assert not check_sentence("Similarity 0.97.", f)
    assert not check_sentence("Battery at 95%.", f)


def test_reason_code_may_be_quoted_but_other_numbers_not(make_facts):
    f = make_facts(reason="nothing_seen_10s", mode="SEARCH")
    assert check_sentence("The drone is searching (nothing_seen_10s).", f)
    assert not check_sentence("The drone is searching after 10 s.", f)


_facts = st.builds(
    DecisionFacts,
    t_s=st.floats(0, 1e5),
    mode=st.sampled_from(MODES),
    prev_mode=st.none() | st.sampled_from(MODES),
    reason=st.from_regex(r"[a-z][a-z0-9_]{0,20}", fullmatch=True),
    authorized=st.booleans(),
    similarity=st.none() | st.floats(-1, 1),
    gesture=st.none() | st.sampled_from(GESTURES),
    battery_pct=st.none() | st.integers(0, 100).map(float) | st.floats(0, 100),
    failsafe_pct=st.sampled_from([10.0, 15.0, 20.0]) | st.floats(0, 100),
)


@settings(max_examples=300, deadline=None)
@given(_facts)
def test_every_template_sentence_passes_the_guard(f):
    s = template_sentence(f)
    v = check_sentence(s, f)
    assert v, (s, v.reason)


@pytest.mark.parametrize("bad", [None, 42, "   "])
def test_non_text_and_blank_are_rejected(make_facts, bad):
    assert not check_sentence(bad, make_facts())  # type: ignore[arg-type]
