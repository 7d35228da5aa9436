"""DecisionFacts: validation with typed errors naming the field, and the shared vocabulary."""

from __future__ import annotations

import pytest

from igate.errors import UserError
from igate.narrator import MODES, DecisionFacts, FactsError
from igate.narrator.prompt import build_messages, clean_reply, facts_text


def test_normalises_modes_and_gestures(make_facts):
    f = make_facts(mode="gesture", prev_mode="", gesture="left")
    assert (f.mode, f.prev_mode, f.gesture) == ("GESTURE", None, "LEFT")
    assert make_facts(gesture="none").gesture is None
    assert make_facts(gesture="").gesture is None


@pytest.mark.parametrize(
    "field,value,needle",
    [
        ("mode", "TAKEOFF", "mode"),
        ("mode", None, "mode"),
        ("prev_mode", "FLY", "prev_mode"),
        ("gesture", "WAVE", "gesture"),
        ("battery_pct", 140, "battery_pct"),
        ("battery_pct", "94", "battery_pct"),
        ("failsafe_pct", float("nan"), "failsafe_pct"),
        ("similarity", 1.5, "similarity"),
        ("authorized", 1, "authorized"),
        ("reason", "has spaces in it", "reason"),
        ("reason", "", "reason"),
    ],
)
def test_bad_fields_raise_a_typed_error_naming_the_field(make_facts, field, value, needle):
    with pytest.raises(FactsError, match=needle) as ei:
        make_facts(**{field: value})
    assert isinstance(ei.value, UserError) and isinstance(ei.value, ValueError)


def test_battery_low_is_at_or_below_the_threshold(make_facts):
    assert make_facts(battery_pct=15.0).battery_low is True
    assert make_facts(battery_pct=15.5).battery_low is False
    assert make_facts(battery_pct=None).battery_low is None


def test_from_mapping_accepts_the_decisions_table_names():
    f = DecisionFacts.from_mapping(
        {"t": 3.0, "mode": "HOVER", "reason": "hold", "authorized": False, "failsafe_threshold_pct": 20}
    )
    assert (f.t_s, f.failsafe_pct, f.battery_pct) == (3.0, 20.0, None)
    with pytest.raises(FactsError, match="missing"):
        DecisionFacts.from_mapping({"mode": "HOVER"})
    with pytest.raises(FactsError, match="mapping"):
        DecisionFacts.from_mapping(["HOVER"])  # type: ignore[arg-type]


def test_every_control_mode_is_accepted():
    modes = pytest.importorskip("igate.control.modes", reason="igate.control.modes not written yet")
    assert {m.value for m in modes.Mode} == set(MODES)
    for m in modes.Mode:  # a StrEnum member is accepted as is
        assert DecisionFacts(
            t_s=0.0, mode=m, prev_mode=m, reason="x", authorized=False, similarity=None,
            gesture=None, battery_pct=50, failsafe_pct=15,
        ).mode == m.value


def test_prompt_states_the_facts_and_the_derived_battery_flag(make_facts):
    f = make_facts(mode="GESTURE", prev_mode="HOVER", authorized=True, similarity=0.968,
                   gesture="LEFT", battery_pct=94)
    text = facts_text(f)
    for needle in ("gesture control", "previous mode: hover", "operator verified: yes",
                   "0.97", "gesture: LEFT", "battery: 94%", "battery low: no", "threshold 15%"):
        assert needle in text
    msgs = build_messages(f)
    assert [m["role"] for m in msgs] == ["system", "user"] and text in msgs[1]["content"]


def test_clean_reply_keeps_the_first_sentence():
    assert clean_reply("  The drone hovers.\nmode: HOVER") == "The drone hovers."
    assert clean_reply('"Similarity 0.97. More"') == '"Similarity 0.97.'
    assert clean_reply("'The drone hovers.'") == "The drone hovers."
    assert clean_reply("\n\n") == ""
