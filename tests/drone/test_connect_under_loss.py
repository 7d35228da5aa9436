"""Issue 18, "also measured": connecting under 50 % reply loss refused to arm in 3 of 5
sessions (``streamon`` or ``battery?`` unanswered after 3 tries although video already
flowed).  Connect now gets ``link.connect_attempts`` attempts and completes from the
evidence the Tello gives anyway (telemetry for ``command`` and ``battery?``, video for
``streamon``).  Measured over 20 seeded sessions against the emulator, the same
sequence ``igate fly`` runs before arming (connect, battery, streamon, one frame)."""

from __future__ import annotations

import pytest

from igate.emulator.faults import FaultConfig
from test_link_integration import collect_frames, flight_rig

SEEDS = range(20)


def _session(seed: int) -> str | None:
    """None if the session could arm, else why not."""
    from igate.drone.link import LinkError

    try:
        with flight_rig(faults=FaultConfig(seed=seed, reply_loss=0.5),
                        link_kw=dict(rc_sender="thread")) as (emu, link):
            bat = link.battery_pct()
            assert 0 < bat <= 100
            link.streamon()
            if not collect_frames(link, 1, timeout_s=10.0):
                return "no frame"
    except LinkError as e:
        return str(e)
    return None


@pytest.mark.slow  # ~20 sessions x 2-4 s = 50-80 s on the 2-core host
def test_connect_arms_in_20_of_20_seeded_sessions_under_50pct_reply_loss():
    failures = {seed: why for seed in SEEDS if (why := _session(seed)) is not None}
    assert not failures, f"{len(failures)}/20 sessions refused to arm: {failures}"


def test_streamon_and_battery_complete_from_evidence_when_every_reply_is_lost():
    """100 % reply loss after `command`: only the evidence can complete battery? and streamon."""
    with flight_rig(link_kw=dict(rc_sender="thread", connect_attempts=2, read_timeout_s=0.5)) as (emu, link):
        emu.set_faults(reply_loss=1.0)
        assert link.battery_pct() == 100  # the emulator's battery, read from telemetry
        link.streamon()
        assert collect_frames(link, 1, timeout_s=10.0)
        assert link.completed_by_evidence == 2 and link.counters()["completed_by_evidence"] == 2
