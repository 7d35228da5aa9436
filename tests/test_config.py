"""The configuration: the paper's defaults, validation messages, overrides, TOML."""

from __future__ import annotations

import tomllib

import pytest
from hypothesis import given, strategies as st

from igate.config import Config, ConfigError, iter_specs, load_config, parse_override, to_toml


def test_defaults_are_the_papers_values() -> None:
    c = Config()
    # Table II and §III of the paper, plus the detector settings.
    assert c.perception.hands_every_n == 2
    assert c.perception.faces_every_n == 4
    assert c.perception.max_num_hands == 2  # the paper ran 1; issue 16 tracks up to two hands (binding decides whose)
    assert c.perception.hand_model_complexity == 1
    assert c.perception.face_model_selection == 1
    assert c.gesture.ema_alpha == 0.35
    assert c.gesture.theta_dir == 0.10
    assert c.gesture.theta_scale == 0.18
    assert c.gesture.scale_divide_by_dt is False
    assert c.gesture.svm_C == 10.0
    assert c.gesture.svm_gamma == "scale"
    assert c.gesture.test_fraction == 0.25
    assert c.gesture.split_seed == 42
    assert c.identity.enrol_n == 20
    assert c.identity.k == 3
    assert c.identity.max_crop_age_s == 0.35
    assert c.identity.gate_absence_close_s == 2.0
    assert (c.identity.arcface_onnx.tau_on, c.identity.arcface_onnx.tau_off) == (0.55, 0.45)
    assert (c.identity.dlib.tau_on, c.identity.dlib.tau_off) == (0.95, 0.93)
    assert c.identity.embedder == "dlib"
    assert c.identity.thresholds() == (0.95, 0.93)
    assert c.control.face_hold_s == 2.0
    assert c.control.mode_hold_s == 1.2
    assert c.control.mode_release_s == 0.8
    assert c.control.search_after_s == 10.0
    assert c.control.search_duration_s == 28.0
    assert c.control.search_yaw_rate_deg_s == 13.0
    assert c.control.battery_failsafe_pct == 15.0
    assert c.control.rc_rate_hz == 10.0
    assert c.control.follow_target_area_frac == 0.075
    assert c.link.rc_ttl_s == 0.3


def test_gesture_speed_gives_3_9_m_in_6_s() -> None:
    c = Config().control
    rc = c.gesture_rc()
    distance_m = rc / 100.0 * c.rc_full_scale_m_s * 6.0
    assert distance_m == pytest.approx(3.9, abs=0.05)


def test_search_sweep_is_one_rotation() -> None:
    c = Config().control
    sweep_deg = c.search_yaw_rc() / 100.0 * c.rc_full_scale_yaw_deg_s * c.search_duration_s
    assert 330 <= sweep_deg <= 400


def test_thresholds_follow_the_selected_embedder() -> None:
    c = load_config(overrides=["identity.embedder=arcface_onnx"])
    assert c.identity.thresholds() == (0.55, 0.45)


@pytest.mark.parametrize(
    "override, fragments",
    [
        ("control.battery_failsafe_pct=150", ["control.battery_failsafe_pct", "150", "[0.0, 100.0]"]),
        ("gesture.classifier=cnn", ["gesture.classifier", "'cnn'", "'rule', 'svm'"]),
        ("identity.k=0", ["identity.k", "0", "[1, 100]"]),
        ("identity.k=2.5", ["identity.k", "2.5", "integer"]),
        ("gesture.ema_alpha=0", ["gesture.ema_alpha", "0", "(0.0, 1.0]"]),
        ("perception.hands_every_n=true", ["perception.hands_every_n", "True", "integer"]),
        ("control.mode_hold_s=abc", ["control.mode_hold_s", "'abc'", "number"]),
        ("gesture.svm_gamma=-1", ["gesture.svm_gamma", "'scale'"]),
        ("control.bogus=1", ["unknown configuration key", "control.bogus", "mode_hold_s"]),
        ("bogus.key=1", ["unknown configuration key", "bogus"]),
        ("identity.dlib.tau_off=0.99", ["tau_off", "tau_on", "identity.dlib"]),
        ("narrator.backend=cloud", ["narrator.backend", "'cloud'", "openai:URL"]),
        ("novalue", ["--set", "section.key=value"]),
    ],
)
def test_bad_values_name_key_value_and_allowed(override: str, fragments: list[str]) -> None:
    with pytest.raises(ConfigError) as ei:
        load_config(overrides=[override])
    msg = str(ei.value)
    for f in fragments:
        assert f in msg, (f, msg)


def test_toml_file_and_overrides_precedence(tmp_path) -> None:
    p = tmp_path / "c.toml"
    p.write_text('[control]\nmode_hold_s = 1.5\n[identity.dlib]\ntau_on = 0.96\n')
    c = load_config(p, ["control.mode_hold_s=2.0"])
    assert c.control.mode_hold_s == 2.0  # --set wins over the file
    assert c.identity.dlib.tau_on == 0.96
    assert c.identity.dlib.tau_off == 0.93  # untouched sibling keeps its default


def test_bad_toml_file_is_named(tmp_path) -> None:
    p = tmp_path / "broken.toml"
    p.write_text("[control\nmode_hold_s = ")
    with pytest.raises(ConfigError, match="broken.toml"):
        load_config(p)
    with pytest.raises(ConfigError, match="cannot read"):
        load_config(tmp_path / "missing.toml")


def test_show_round_trips_through_toml() -> None:
    c = load_config(overrides=["gesture.classifier=svm", "identity.k=5"])
    again = load_config(base=tomllib.loads(to_toml(c)))
    assert again == c


def test_every_key_has_a_doc_and_its_default_validates() -> None:
    specs = iter_specs()
    assert len(specs) > 60
    for key, spec, default in specs:
        assert spec.doc, key
    # Setting each key to its own default through --set must be accepted unchanged.
    for key, spec, default in specs:
        if isinstance(default, str):
            continue
        v = str(default).lower() if isinstance(default, bool) else repr(default)
        assert load_config(overrides=[f"{key}={v}"]).get(key) == default


@given(st.floats(allow_nan=False, allow_infinity=False))
def test_failsafe_range_property(x: float) -> None:
    ok = 0.0 <= x <= 100.0
    try:
        c = load_config(overrides=[f"control.battery_failsafe_pct={x!r}"])
        assert ok and c.control.battery_failsafe_pct == x
    except ConfigError as e:
        assert not ok and "control.battery_failsafe_pct" in str(e)


def test_parse_override_values() -> None:
    assert parse_override("a.b=1") == (["a", "b"], 1)
    assert parse_override("a.b=1.5") == (["a", "b"], 1.5)
    assert parse_override("a.b=true") == (["a", "b"], True)
    assert parse_override("a.b=svm") == (["a", "b"], "svm")
    assert parse_override('a.b="x y"') == (["a", "b"], "x y")
