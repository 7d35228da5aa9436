import pytest

from igate.control.failsafe import FailsafeRearmError, battery_low, check_rearm_threshold, link_health
from igate.errors import UserError


def test_battery_threshold_is_inclusive_and_blind_without_reading():
    assert battery_low(15.0, threshold_pct=15.0)
    assert battery_low(3, threshold_pct=15.0)
    assert not battery_low(15.1, threshold_pct=15.0)
    assert not battery_low(None, threshold_pct=15.0)


def test_rearm_only_lowers():
    assert check_rearm_threshold(current_pct=15.0, new_pct=10) == 10.0
    for bad in (15.0, 20.0, -1.0, float("nan"), "5"):
        with pytest.raises(FailsafeRearmError) as e:
            check_rearm_threshold(current_pct=15.0, new_pct=bad)
        assert isinstance(e.value, UserError) and "re-arm" in str(e.value)


def kw(**over):
    d = dict(now_s=100.0, armed_s=90.0, video_t_s=99.9, telemetry_t_s=99.9, expect_telemetry=True,
             video_stale_s=0.5, lost_s=5.0)
    d.update(over)
    return d


def test_link_health_verdicts():
    h = link_health(**kw())
    assert not h.video_stale and h.lost_cause is None and h.video_age_s == pytest.approx(0.1)
    assert link_health(**kw(video_t_s=99.4)).video_stale
    assert not link_health(**kw(video_t_s=99.5)).video_stale  # "> 0.5 s", not ">="
    assert link_health(**kw(video_t_s=94.9)).lost_cause == "video"
    assert link_health(**kw(telemetry_t_s=94.9)).lost_cause == "telemetry"
    assert link_health(**kw(telemetry_t_s=94.9, video_t_s=94.0)).lost_cause == "telemetry"
    # Never received: age counts from arming.
    assert link_health(**kw(telemetry_t_s=None)).telemetry_age_s == pytest.approx(10.0)
    # --drone none: telemetry is not expected, so it cannot be lost.
    h = link_health(**kw(telemetry_t_s=None, expect_telemetry=False))
    assert h.telemetry_age_s is None and h.lost_cause is None
    # A frame stamped after now (another thread) is age 0, not negative.
    assert link_health(**kw(video_t_s=100.02)).video_age_s == 0.0
