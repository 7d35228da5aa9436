"""Video faults in an armed session, judged on the emulator's logs.

One session: burst loss, fps capped at 4, an encoder restart WITHOUT SPS/PPS
(the receiver's cached parameter sets must carry it), then a 6 s stall — beyond
control.link_lost_land_s = 5 s: hover (VIDEO_STALE, zeros on the wire) then land
(LINK_LOST), and nothing takes off after.

Every bound here is in scenario seconds (4 s windows at 30 fps and at the 4 fps cap, the
1 s stale verdict, the 5 s LINK_LOST limit), and the pipeline's CPU cost is not: beside a
CPU hog the decoder and MediaPipe fell behind real time and the windows came up short.
So, as the people timeline does (tests/load_scale.py), the whole session runs on one
ScaledClock below real time when the machine is contended: the test's pauses are
scenario seconds on that clock (``clock.sleep``), its polling bounds are converted with
``rig.real_s``, and each scenario second gets 1/speed real seconds of CPU.  What is
asserted does not change.  Cost: ~40 s at speed 1; x2, x4 or x10 under load.
"""

from __future__ import annotations

import pytest

from faults_rig import (SessionRig, assert_no_gesture_without_gate, assert_no_motion_twice, assert_seqs_once,
                        assert_telemetry_complete, load_tables, takeoffs_after, wait_until)

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def video_run(tmp_path_factory):
    from load_scale import load_time_scale

    from igate.clock import SYSTEM_CLOCK, ScaledClock

    speed = load_time_scale()
    clock = SYSTEM_CLOCK if speed == 1.0 else ScaledClock(speed)
    rig = SessionRig(tmp_path_factory.mktemp("video"), max_duration_s=120.0, clock=clock).start(
        timeout_s=120.0 / speed)
    emu = rig.emu
    now = emu.clock.now
    sleep = clock.sleep  # scenario seconds
    m: dict[str, float] = {}
    try:
        rig.wait_airborne()
        rig.stand_operator()
        assert wait_until(lambda: rig.session.counters.frames > 0, rig.real_s(20.0))
        m["burst"] = now()
        emu.set_faults(seed=4, video_burst=0.02)
        sleep(4.0)
        emu.set_faults(video_burst=0.0)
        # The last burst may have cut the reference chain.  At 30 fps the next IDR
        # (idr_interval_s = 1 s, a GOP of 30 encoded frames) repairs it within 1 s; at the
        # 4 fps cap that GOP lasts 7.5 s, past the 2 s watchdog and the 5 s LINK_LOST limit.
        # Where the last burst falls depends on how many datagrams were sent (a frame
        # skipped on a loaded host shifts the seeded loss pattern: beside load the capped
        # window came up empty and the session landed early), so the cap starts only once
        # the decoder is producing frames again.
        n_decoded = rig.session.counters.frames
        assert wait_until(lambda: rig.session.counters.frames >= n_decoded + 3, rig.real_s(3.0)), \
            "video did not recover within 3 s of the burst loss ending"
        emu.set_faults(fps_cap=4.0)
        m["fps4"] = now()
        sleep(4.0)
        emu.set_faults(fps_cap=None)
        m["restart_nosps"] = now()
        emu.restart_encoder(send_parameter_sets=False)
        sleep(4.0)
        m["stall"] = now()
        emu.stall_video(6.0)
        assert wait_until(lambda: emu.log.commands(name="land"), rig.real_s(12.0)), "no land after the 6 s stall"
        assert wait_until(lambda: emu.flight.phase.value == "ground", rig.real_s(10.0))
        sleep(2.0)
        m["end"] = now()
    finally:
        run_dir = rig.finish()
    return rig, m, load_tables(run_dir)


def _win(rows, a, b, key):
    return [r for r in rows if a <= float(r[key]) < b]


def test_frames_survive_burst_loss_fps_cap_and_restart_without_parameter_sets(video_run) -> None:
    rig, m, t = video_run
    fr = t["frames"]
    assert len(_win(fr, m["burst"], m["fps4"], "t_rx")) >= 20
    capped = _win(fr, m["fps4"] + 0.5, m["restart_nosps"], "t_rx")
    assert 8 <= len(capped) <= 20  # ~4 fps for 3.5 s
    # frames keep coming after a restart that sent no SPS/PPS (cached parameter sets)
    assert len(_win(fr, m["restart_nosps"] + 1.0, m["stall"], "t_rx")) >= 20
    sent_nosps = [f for f in rig.emu.log.frames() if f["t_sent"] >= m["restart_nosps"] and f["idr"]]
    assert sent_nosps and not any(f["parameter_sets"] for f in sent_nosps if f["t_sent"] < m["stall"])
    assert sum(f["dropped"] for f in rig.emu.log.frames()) > 0
    assert_seqs_once(t)


def test_six_second_stall_hovers_then_lands(video_run) -> None:
    rig, m, t = video_run
    dec = _win(t["decisions"], m["stall"], m["end"], "t")
    modes = [d["mode"] for d in dec]
    assert "VIDEO_STALE" in modes and "LINK_LOST" in modes
    i_stale, i_lost = modes.index("VIDEO_STALE"), modes.index("LINK_LOST")
    assert i_stale < i_lost
    t_stale, t_lost = float(dec[i_stale]["t"]), float(dec[i_lost]["t"])
    assert t_stale - m["stall"] <= 1.0 and t_lost - m["stall"] >= 4.8
    assert dec[i_lost]["reason"] == "link_lost_video"
    # hover: zeros on the wire between the stale verdict and the landing
    wire = _win(rig.emu.log.rc_commands(), t_stale + 0.2, t_lost, "t")
    assert wire and all((w["a"], w["b"], w["c"], w["d"]) == (0, 0, 0, 0) for w in wire)
    lands = rig.emu.log.commands(name="land", outcome="executed")
    assert len(lands) == 1 and lands[0]["t"] >= t_lost
    assert not takeoffs_after(rig.emu, m["stall"])
    assert_no_motion_twice(rig.emu)


def test_tables_and_gate(video_run) -> None:
    rig, _, t = video_run
    assert_telemetry_complete(rig, t)
    assert_no_gesture_without_gate(rig, t)
