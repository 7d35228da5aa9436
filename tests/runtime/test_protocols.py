"""Cued holds (42 holds, trials, hold-records CSV) and scripted trials, on a fake timeline."""

from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from igate.analysis.gesture_eval import load_hold_records, score_cued_holds
from igate.gesture.labels import GESTURES
from igate.runtime.protocols import CuedHoldProtocol, ProtocolError, ScriptedTrials, load_trial_script


class Rows:
    def __init__(self) -> None:
        self.rows: list[tuple[str, dict]] = []

    def write(self, table: str, row: dict) -> None:
        self.rows.append((table, row))


def test_cued_holds_42_trials_and_records(tmp_path: Path) -> None:
    run = Rows()
    said: list[str] = []
    p = CuedHoldProtocol(seed=3, classes=GESTURES, say=said.append)
    assert len(p.holds) == 42 and p.duration_s == pytest.approx(42 * 11.0)
    t0 = 50.0
    p.start(run, t0)
    hand = SimpleNamespace(landmarks_norm=np.zeros((21, 3)))
    seq = 0
    t = t0
    while not p.done(t):
        p.on_step(run, t)
        seq += 1
        # the "operator" shows the cued class on every other frame, nothing in between
        h = p.holds[p._next - 1]
        p.on_frame(seq=seq, t_rx=t, hands_ran=seq % 2 == 0, hand=hand if seq % 4 else None, prediction=h.cue)
        t += 1 / 30
    trials = [r for tb, r in run.rows if tb == "trials"]
    assert len(trials) == 42 and len(said) == 42
    assert all(r["kind"] == "cued_hold" for r in trials)
    # six rounds, each class once per round, in randomised order
    cues = [r["cue"] for r in trials]
    assert all(sorted(cues[7 * k: 7 * k + 7]) == sorted(GESTURES) for k in range(6))
    assert cues[:7] != cues[7:14]
    assert trials[0]["t_start"] == pytest.approx(t0 + 5.0) and trials[0]["t_end"] == pytest.approx(t0 + 11.0)
    out = p.write_holds_csv(tmp_path / "holds.csv")
    rec = load_hold_records(out)
    assert len(set(rec.hold_id.tolist())) == 42
    # every recorded row lies in its hold's window on a Hands frame; a missed hand is 'none'
    assert all(t0 + p.holds[int(r["hold_id"])].record_start_s <= r["t_rx"] <= t0 + p.holds[int(r["hold_id"])].record_end_s
               for r in p.records)
    assert (~rec.hand_detected).sum() > 0
    scored = score_cued_holds(rec)
    assert scored is not None


def test_cue_text() -> None:
    p = CuedHoldProtocol(seed=0, classes=("LEFT", "RIGHT"), rounds=1)
    run = Rows()
    p.start(run, 0.0)
    p.on_step(run, 0.0)
    first = p.holds[0].cue
    assert p.cue_text(1.0) == f"CUE {first}: form it (4.0 s)"
    assert p.cue_text(6.0) == f"RECORDING {first} (5.0 s left)"


def test_trial_script(tmp_path: Path) -> None:
    f = tmp_path / "t.yaml"
    f.write_text("- {id: a, kind: flight, cue: point left, start_s: 2, end_s: 8, expected: HOVER -> GESTURE}\n"
                 "- {id: b, kind: ground, start_s: 0, end_s: 1}\n")
    trials = load_trial_script(f)
    assert trials[0].expected == "HOVER->GESTURE" and trials[1].expected == ""
    run = Rows()
    s = ScriptedTrials(trials)
    s.start(run, 10.0)
    rows = [r for _, r in run.rows]
    assert rows[0] == {"trial_id": "a", "kind": "flight", "cue": "point left", "t_start": 12.0, "t_end": 18.0,
                       "expected_transition": "HOVER->GESTURE", "notes": "scripted"}
    assert s.cue_text(13.0).startswith("TRIAL a: point left")


@pytest.mark.parametrize("text, match", [
    ("- {id: a, start_s: 3, end_s: 1}", "start_s < end_s"),
    ("- {id: a, start_s: 0, end_s: 1, expected: HOVER->FLYING}", "modes among"),
    ("- {id: a, kind: space, start_s: 0, end_s: 1}", "kind 'space'"),
    ("- {start_s: 0, end_s: 1}", "'id' is required"),
    ("- {id: a, start_s: 0, end_s: 1, colour: red}", "unknown key"),
    ("- {id: a, start_s: 0, end_s: 1}\n- {id: a, start_s: 0, end_s: 1}", "duplicate id"),
    ("{}", "non-empty list"),
    ("- [unclosed", "not valid YAML"),
])
def test_bad_trial_scripts_are_named(tmp_path: Path, text: str, match: str) -> None:
    f = tmp_path / "bad.yaml"
    f.write_text(text)
    with pytest.raises(ProtocolError, match=match):
        load_trial_script(f)
