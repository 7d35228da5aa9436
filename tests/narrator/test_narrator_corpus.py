"""The hand-labelled corpus of real model sentences (data/corpus.jsonl; data/README.md).

Each sentence was labelled correct or wrong by reading it against its decision's facts,
before and independently of the guard.  Here the guard is scored against those labels:
no sentence labelled wrong may be kept, and at least 80% of the correct ones must be.
"""

from __future__ import annotations

import json
from collections import Counter
from pathlib import Path

from igate.narrator import DecisionFacts, check_sentence

DATA = Path(__file__).with_name("data")
ROWS = [json.loads(line) for line in (DATA / "corpus.jsonl").read_text(encoding="utf-8").splitlines() if line.strip()]


def _facts(row) -> DecisionFacts:
    return DecisionFacts.from_mapping({k: v for k, v in row["facts"].items() if k != "run"})


def test_the_corpus_is_large_fully_labelled_and_from_real_decisions():
    assert len(ROWS) >= 200
    assert len({r["id"] for r in ROWS}) == len(ROWS)
    assert all(r["label"] in ("correct", "wrong") for r in ROWS)
    assert all(r["note"] for r in ROWS if r["label"] == "wrong")  # every wrong label says why
    real = {json.dumps(json.loads(line), sort_keys=True) for line in (DATA / "facts.jsonl").read_text().splitlines() if line}
    assert all(json.dumps(r["facts"], sort_keys=True) in real for r in ROWS)
    per = Counter((r["model"], r["condition"]) for r in ROWS)
    assert len(per) >= 2 and min(per.values()) >= 40


def test_no_hallucinated_sentence_passes_the_guard():
    passed = [(r["id"], r["sentence"], r["note"]) for r in ROWS
              if r["label"] == "wrong" and check_sentence(r["sentence"], _facts(r))]
    assert passed == []


def test_correct_sentences_are_kept():
    """Over every sentence labelled correct (in this corpus all are constrained ones: the free
    models wrote none; hand-written free paraphrases are scored in test_narrator_guard/grounding)."""
    correct = [r for r in ROWS if r["label"] == "correct"]
    assert len(correct) >= 100
    rejected = [(r["sentence"], check_sentence(r["sentence"], _facts(r)).reason)
                for r in correct if not check_sentence(r["sentence"], _facts(r))]
    assert len(rejected) <= 0.2 * len(correct), rejected
