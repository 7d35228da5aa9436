"""``igate eval binding``: bins, the summary's arithmetic, bad input, and one small real run.

Cost: < 1 s without the slow test; the slow one (~40-90 s) composites 1 pair of real
people at 10 distances and a hand on the face and runs the real detectors and Pose.
"""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from igate.analysis.binding_eval import HAND_ON_FACE, HandOutcome, bin_order, distance_bin, summarize
from shared_testdata import MEDIAPIPE_WARNINGS, data_path

pytestmark = MEDIAPIPE_WARNINGS


def test_bins_include_one_face_width_and_hand_on_face() -> None:
    assert distance_bin(0.8) == distance_bin(1.0) == "<= 1 fw"
    assert distance_bin(1.01) == "(1, 2] fw" and distance_bin(100.0) == "> 7 fw"
    assert bin_order()[0] == "<= 1 fw" and bin_order()[-1] == HAND_ON_FACE


def _o(bin_, op, owner, bound, unamb=True):
    return HandOutcome(composite=0, bin=bin_, operator=op, owner=owner, operator_face_found=True, bound_to=bound,
                       detail="pose", unambiguous=unamb)


def test_summary_counts_bystander_leaks_and_operator_recall_per_bin() -> None:
    b = "<= 1 fw"
    outs = [_o(b, 0, 1, 0), _o(b, 0, 1, None), _o(b, 0, 0, 0), _o(b, 0, 0, None, unamb=False), _o(b, 1, 1, 1)]
    row = next(r for r in summarize(outs, min_count=2) if r["bin"] == b)
    assert row["bystander_hands"] == 2 and row["bystander_bound_to_operator"] == 1 and row["bystander_rate"] == 0.5
    assert row["operator_hands"] == 3 and row["operator_bound_rate"] == pytest.approx(2 / 3)
    assert row["operator_unambiguous_hands"] == 2 and row["operator_unambiguous_bound_rate"] == 1.0
    assert row["min_count_met"] is True
    assert next(r for r in summarize(outs, min_count=2) if r["bin"] == HAND_ON_FACE)["bystander_rate"] is None


def test_bad_input_is_one_line_and_non_zero(tmp_path) -> None:
    r = subprocess.run([sys.executable, "-m", "igate", "eval", "binding", str(tmp_path / "nope")],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode != 0 and "Traceback" not in r.stderr
    assert "expected a directory of photos" in r.stderr
    (tmp_path / "empty").mkdir()
    r = subprocess.run([sys.executable, "-m", "igate", "eval", "binding", str(tmp_path / "empty")],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode != 0 and "found none" in r.stderr and "Traceback" not in r.stderr


@pytest.mark.slow
def test_a_small_real_run_writes_table_and_plot_and_binds_no_bystander(tmp_path) -> None:
    from igate.analysis.binding_eval import run_binding_eval
    from igate.config import Config

    s = run_binding_eval([data_path("images", "hagrid_sample")], out_dir=tmp_path, cfg=Config(), max_pairs=1,
                         triples=0, min_count=1)
    assert s["people"] >= 3 and s["composites"] >= 11  # 10 distances + a hand on the face per hand of the 2nd person
    assert (tmp_path / "binding_eval.md").read_text().startswith("# Hand")
    assert (tmp_path / "binding_eval.png").stat().st_size > 1000
    assert json.loads((tmp_path / "binding_eval.json").read_text())["bins"]
    assert s["bystander_bound_to_operator_total"] == 0
    assert s["bind_ms_median"] is not None and s["bind_ms_median"] < 5.0  # generous: a loaded 2-core machine


def test_the_validation_split_shares_no_pair_or_triple_with_the_tuning_set() -> None:
    """Cost: ~10 ms (plans only, no pixels).  Split 0 is the documented tuning set (40 pairs x 10
    distances + a hand on the face per hand, 20 triples); split 1 takes other pairs, jitters placement."""
    from igate.analysis.binding_eval import DISTANCES_FW, composite_plan
    from igate.errors import UserError

    hands = [1, 2] * 8  # 16 people, as on the shared photos
    tune = composite_plan(hands, max_pairs=40, triples=20, seed=0)
    val = composite_plan(hands, max_pairs=100, triples=20, seed=0, split=1)
    pairs = lambda p: {c.people for c in p if len(c.people) == 2}  # noqa: E731
    triples = lambda p: {frozenset(c.people) for c in p if len(c.people) == 3}  # noqa: E731
    assert len(pairs(tune)) == 40 and len(pairs(val)) == 100 and not pairs(tune) & pairs(val)
    assert len(triples(val)) == 20 and not triples(tune) & triples(val)  # (the tuning set drew one triple twice)
    assert all(c.face_width_px is None and c.rise_fw is None for c in tune)  # split 0: one line, 100 px faces
    sbs = [c for c in val if c.scenario == "side_by_side" and len(c.people) == 2]
    assert sorted({round(c.distance_fw, 3) for c in sbs}) != sorted(DISTANCES_FW)
    assert all(90 <= c.face_width_px <= 110 and abs(c.rise_fw[1]) <= 0.3 for c in sbs)
    assert composite_plan(hands, max_pairs=40, triples=20, seed=0) == tune  # reproducible
    with pytest.raises(UserError, match="inside the tuning set"):
        composite_plan(hands, max_pairs=20, triples=0, seed=0, split=1)
    with pytest.raises(UserError, match="ordered pairs"):
        composite_plan(hands, max_pairs=100, triples=0, seed=0, split=2)
