"""Link-level faults: TelloLink against the emulator over loopback UDP.

Reply loss 10/30/50 %, replies later than the timeout, duplicated and reordered
replies, an out-of-sequence ``forced stop``, and ``emergency`` with no reply.
Verdicts come from the emulator's own log: how often each motion command was
received and executed, and where the aircraft truly was when the link said a
takeoff or land had finished.  Real time, every wait bounded by the link's own
timeouts; nothing asserts a duration.
"""

from __future__ import annotations

import threading

import pytest

from faults_rig import assert_no_motion_twice, executions, grounded_at_end, link_rig, received, takeoffs_after, wait_until
from igate.drone.link import CommandTimeout, LinkError, MotionUnverified
from igate.emulator import DroneBehaviour, FaultConfig

# ~80 s of real-time UDP scenarios: in CI (the full suite), not in the quick loop.
pytestmark = pytest.mark.slow

FAST = dict(read_timeout_s=0.4, command_timeout_s=2.0, takeoff_timeout_s=12.0, rehandshake_after_s=30.0)
BATTERY = 73  # distinct from sdk? (20) so a shifted reply shows
EXPECTED = {"battery?": str(BATTERY), "sdk?": "20", "sn?": "0TQDG7BEDB0E9P"}


def _reads(link, rounds: int) -> tuple[int, int, int]:
    """(correct, wrong, timed out) over ``rounds`` x 3 different reads."""
    good = wrong = lost = 0
    for _ in range(rounds):
        for name, want in EXPECTED.items():
            try:
                r = link.send_command(name)
            except CommandTimeout:
                lost += 1
                continue
            good += r.text == want
            wrong += r.text != want
    return good, wrong, lost


def _fly_and_land(emu, link) -> None:
    """takeoff, one cw, land; the true pose must agree each time the link reports completion."""
    link.takeoff()
    z = emu.pose().z_m
    assert z >= 0.2, f"takeoff reported done at a true height of {z:.2f} m"
    try:
        link.send_command("cw", 45)
    except MotionUnverified:
        pass  # its reply was lost: outcome unknown, and it must not have been re-sent
    except LinkError as e:  # e.g. 'error' because a late reply was read as its answer: refused, not re-sent
        assert "cw" in str(e)
    link.land()
    z = emu.pose().z_m
    assert z < 0.05, f"land reported done at a true height of {z:.2f} m"


@pytest.mark.parametrize("loss", [0.1, 0.3, 0.5])
def test_reply_loss(loss: float) -> None:
    with link_rig(link_kw=FAST) as (emu, link):
        emu.set_battery(BATTERY)
        emu.set_faults(seed=7, reply_loss=loss)
        good, wrong, lost = _reads(link, 4)
        _fly_and_land(emu, link)
        assert grounded_at_end(emu)
        dropped = emu.log.counts().get("replies_dropped", 0)
    assert wrong == 0, "a reply was taken for another command's answer"
    assert good + lost == 12 and good >= 8
    assert dropped >= 1  # the fault was really injected
    # the emulator received and executed each motion once: nothing was re-sent blindly
    for name in ("takeoff", "cw", "land"):
        assert received(emu, name) == 1 and executions(emu, name) == 1, (name, emu.log.commands(name=name))


def test_duplicated_replies_never_answer_the_next_command() -> None:
    with link_rig(link_kw=FAST) as (emu, link):
        emu.set_battery(BATTERY)
        emu.set_faults(seed=1, reply_duplicate=1.0)
        good, wrong, lost = _reads(link, 6)
        _fly_and_land(emu, link)
        assert grounded_at_end(emu)
        stale = link.stale_replies
    # found by this test: a takeoff 'ok' duplicated 50 ms later used to complete the
    # following 'land' at 0.77 m; the link now waits a 0.1 s guard after each reply.
    assert (good, wrong, lost) == (18, 0, 0)
    assert stale >= 18  # the duplicates were seen and discarded
    assert_no_motion_twice(emu)


def test_replies_later_than_the_timeout() -> None:
    """Replies delayed 0.6-1.0 s against a 0.4 s read timeout (and 2.5-3 s against cw's 2 s)."""
    with link_rig(link_kw=FAST) as (emu, link):
        emu.set_battery(BATTERY)
        emu.set_faults(seed=3, reply_delay=0.5, reply_delay_s=(0.6, 1.0))
        good, wrong, lost = _reads(link, 4)
        emu.set_faults(reply_delay=1.0, reply_delay_s=(2.5, 3.0))
        link.takeoff()  # takeoff's reply is 2.5 s late: completion comes from telemetry
        with pytest.raises(MotionUnverified):
            link.send_command("cw", 30)  # cw's reply comes after its 2 s timeout
        emu.set_faults(reply_delay=0.0)
        link.land()  # the late cw 'ok' arrives meanwhile: it must not complete the land
        z_after_land = emu.pose().z_m
        assert grounded_at_end(emu)
    assert z_after_land < 0.05, f"land reported done at a true height of {z_after_land:.2f} m"
    # a late *value* can still be taken for the next read's value (documented limit,
    # docs/reliability.md); the count is recorded, not required to be zero
    assert good + wrong + lost == 12 and good >= 4
    for name in ("takeoff", "cw", "land"):
        assert received(emu, name) == 1, name


def test_reordered_replies() -> None:
    with link_rig(link_kw=FAST) as (emu, link):
        emu.set_battery(BATTERY)
        emu.set_faults(seed=5, reply_reorder=0.3, reply_reorder_max_s=0.6)
        good, wrong, lost = _reads(link, 4)
        _fly_and_land(emu, link)
        assert grounded_at_end(emu)
        held = len([r for r in emu.log.sent_replies() if r.get("kind") == "held"])
    assert held >= 1
    assert good + wrong + lost == 12
    assert_no_motion_twice(emu)
    for name in ("takeoff", "land"):
        assert received(emu, name) == 1


def test_forced_stop_out_of_sequence() -> None:
    with link_rig(link_kw=FAST) as (emu, link):
        emu.set_battery(BATTERY)
        emu.set_faults(seed=2, spurious_forced_stop=1.0)
        good, wrong, lost = _reads(link, 3)
        # and one injected by hand in the middle of the takeoff wait
        timer = threading.Timer(1.0, emu.send_forced_stop)
        timer.start()
        try:
            _fly_and_land(emu, link)
            assert grounded_at_end(emu)
        finally:
            timer.cancel()
        fs = [r for r in emu.log.sent_replies() if r["text"] == "forced stop"]
    assert (good, wrong, lost) == (9, 0, 0)
    assert len(fs) >= 10
    assert link.stale_replies >= len(fs) - 2  # all skipped (the last may still be in flight)
    assert_no_motion_twice(emu)


def test_emergency_with_no_reply_returns_at_once_and_stops_the_motors() -> None:
    with link_rig(link_kw=FAST, behaviour=DroneBehaviour(emergency_reply=False)) as (emu, link):
        link.takeoff()
        done = threading.Event()
        t = threading.Thread(target=lambda: (link.emergency(), done.set()), daemon=True)
        t.start()
        t.join(timeout=2.0)
        assert done.is_set(), "emergency() blocked"
        assert wait_until(lambda: emu.log.events("emergency"), 2.0)
        t_em = emu.log.events("emergency")[0]["t"]
        assert wait_until(lambda: emu.flight.phase.value == "ground", 3.0)
        # the link stays usable: the next read gets its own answer
        assert link.send_command("sdk?").text == "20"
        assert grounded_at_end(emu)
    emergencies = emu.log.commands(name="emergency")
    assert len(emergencies) == 2 and all(r["reply"] is None for r in emergencies)  # sent twice, never answered
    assert not takeoffs_after(emu, t_em)
