"""``igate demo --speed``: ``auto`` (the default) picks the time scale from the load and says so."""

from __future__ import annotations

import pytest

from igate.demo.run import DemoError, _resolve_speed


def test_auto_is_real_time_on_a_machine_with_a_free_cpu() -> None:
    said: list[str] = []
    assert _resolve_speed("auto", said.append, load_1min=1.5, n_cpu=2) == 1.0
    assert said == []  # nothing to explain


def test_auto_slows_the_scenario_on_a_loaded_machine_and_says_why() -> None:
    said: list[str] = []
    assert _resolve_speed("AUTO", said.append, load_1min=6.0, n_cpu=2) == 0.25
    assert len(said) == 1 and "load average 6.0 on 2 CPUs" in said[0] and "--speed 1 forces real time" in said[0]


def test_a_number_is_taken_as_given_whatever_the_load() -> None:
    assert _resolve_speed("0.5", lambda _m: None, load_1min=100.0, n_cpu=2) == 0.5
    assert _resolve_speed(2.0, lambda _m: None) == 2.0


def test_anything_else_is_a_one_line_error() -> None:
    with pytest.raises(DemoError, match=r"--speed 'quick': expected a time scale from 0.1 to 4.0"):
        _resolve_speed("quick", lambda _m: None)
