import pytest
from dataclasses import replace

from igate.config import ControlConfig
from igate.control.search import SearchSweep

SWEEP = SearchSweep.from_config(ControlConfig())


def test_defaults_make_one_full_turn():
    assert (SWEEP.after_s, SWEEP.duration_s, SWEEP.yaw_rc) == (10.0, 28.0, 13)
    assert SWEEP.sweep_deg(full_scale_yaw_deg_s=100.0) == pytest.approx(364.0)
    c = SWEEP.command()
    assert c.yaw == 13 and (c.roll, c.pitch, c.throttle) == (0, 0, 0)


def test_due_needs_the_absence_and_an_unfinished_sweep():
    assert not SWEEP.due(now_s=9.9, last_seen_s=0.0, started_s=None)
    assert SWEEP.due(now_s=10.0, last_seen_s=0.0, started_s=None)
    assert SWEEP.due(now_s=37.9, last_seen_s=0.0, started_s=10.0)
    assert SWEEP.finished(now_s=38.0, started_s=10.0)
    assert not SWEEP.due(now_s=38.0, last_seen_s=0.0, started_s=10.0)
    assert not SWEEP.due(now_s=500.0, last_seen_s=0.0, started_s=10.0)  # once per episode


def test_bad_parameters():
    with pytest.raises(ValueError):
        replace(SearchSweep.from_config(ControlConfig()), after_s=-1.0)
    with pytest.raises(ValueError):
        replace(SearchSweep.from_config(ControlConfig()), yaw_rc=200)
