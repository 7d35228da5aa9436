"""Smoke run of ``python -m bench.e2e``: the bench drives the session's internals
(``session.step.perception.hand_detector``), which a refactor broke silently once
(session 5: ``session.perception`` moved).  One short window per condition; no speed is
judged here (speed belongs in bench/), only that every condition produced commands.
Costs ~13 s (emulator boot; on the ground, `--no-takeoff`), so the full suite only.
"""

from __future__ import annotations

import json

import pytest

pytestmark = pytest.mark.slow


def test_bench_e2e_runs_every_condition(tmp_path) -> None:
    from bench import e2e

    out = tmp_path / "e2e.json"
    assert e2e.main(["--window-s", "1", "--pairs", "1", "--warmup-s", "0.5", "--no-takeoff", "--json-out", str(out)]) == 0
    res = json.loads(out.read_text())
    assert set(res["conditions"]) == {"gil_default", "gil_short", "hands_lite"}
    for label, fig in res["conditions"].items():
        assert fig["camera_to_command"]["n"] > 0, (label, fig["camera_to_command"])
        assert fig["hand_model_complexity"] == (0 if label == "hands_lite" else 1)
    assert [w["label"] for w in res["windows"]] == ["gil_default", "gil_short", "hands_lite"]
