"""Fault injection: seeded determinism, per-channel independence, rates, validation."""

from __future__ import annotations

import pytest

from igate.emulator.faults import FaultConfig, FaultInjector


def decisions(cfg: FaultConfig, n: int = 500):
    inj = FaultInjector(cfg)
    return (
        [inj.plan_reply() for _ in range(n)],
        [inj.drop_state() for _ in range(n)],
        [inj.drop_video_datagram() for _ in range(n)],
    )


LOSSY = FaultConfig(seed=11, reply_loss=0.3, reply_delay=0.2, reply_duplicate=0.1, reply_reorder=0.1,
                    state_loss=0.1, state_burst=0.02, video_burst=0.01)


def test_same_seed_same_decisions():
    assert decisions(LOSSY) == decisions(LOSSY)


def test_different_seed_different_decisions():
    assert decisions(LOSSY) != decisions(LOSSY.replace(seed=12))


def test_channels_are_independent():
    # Drawing on the video channel must not shift the reply channel's decisions.
    a = FaultInjector(LOSSY)
    b = FaultInjector(LOSSY)
    for _ in range(100):
        b.drop_video_datagram()
        b.drop_state()
    assert [a.plan_reply() for _ in range(200)] == [b.plan_reply() for _ in range(200)]


def test_rates_are_roughly_as_configured():
    plans, states, videos = decisions(LOSSY, n=5000)
    lost = sum(1 for p in plans if not p.delays_s) / len(plans)
    assert 0.27 < lost < 0.33
    delivered = [p for p in plans if p.delays_s]
    dup = sum(1 for p in delivered if len(p.delays_s) == 2) / len(delivered)
    assert 0.07 < dup < 0.13
    delayed = [p for p in delivered if p.delays_s[0] > 0]
    assert all(0.5 <= p.delays_s[0] <= 3.0 for p in delayed)
    assert 0.1 < sum(states) / len(states) < 0.6  # independent loss + bursts of 5-30
    assert 0.05 < sum(videos) / len(videos) < 0.5


def test_bursts_are_runs():
    inj = FaultInjector(FaultConfig(seed=3, state_burst=0.05, state_burst_len=(10, 10)))
    seq = [inj.drop_state() for _ in range(2000)]
    runs, cur = [], 0
    for d in seq + [False]:
        if d:
            cur += 1
        elif cur:
            runs.append(cur)
            cur = 0
    if seq[-1]:
        runs.pop()  # a burst cut off by the end of the sample
    assert len(runs) > 10 and all(r % 10 == 0 for r in runs)  # back-to-back bursts merge


def test_no_faults_by_default():
    plans, states, videos = decisions(FaultConfig(), n=300)
    assert all(p.delays_s == (0.0,) and not p.hold and p.forced_stop_after_s is None for p in plans)
    assert not any(states) and not any(videos)


def test_schedules():
    inj = FaultInjector(FaultConfig(video_stalls=((2.0, 6.0),), state_freezes=((1.0, 0.5),)))
    assert not inj.video_stalled(1.9) and inj.video_stalled(2.0) and inj.video_stalled(7.9)
    assert not inj.video_stalled(8.0)
    assert inj.state_frozen(1.2) and not inj.state_frozen(1.5)


@pytest.mark.parametrize(
    "kw,match",
    [
        (dict(reply_loss=1.5), "reply_loss"),
        (dict(state_loss=-0.1), "state_loss"),
        (dict(fps_cap=3), "fps_cap"),
        (dict(fps_cap=31), "fps_cap"),
        (dict(reply_delay_s=(2.0, 1.0)), "reply_delay_s"),
        (dict(battery_jumps=((1.0, 120.0),)), "battery_jumps"),
        (dict(video_stalls=((-1.0, 2.0),)), "video_stalls"),
    ],
)
def test_validation(kw, match):
    with pytest.raises(ValueError, match=match):
        FaultConfig(**kw)


def test_replace_rejects_unknown_fields():
    with pytest.raises(ValueError, match="no field"):
        FaultConfig().replace(reply_los=0.1)
    assert FaultConfig().replace(fps_cap=4).fps_cap == 4
