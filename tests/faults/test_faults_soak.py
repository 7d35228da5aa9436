"""The 3-minute soak (one cycle of faults_soak.py's schedule; bench/soak.py runs 30 min).

Judged on the emulator's logs and the run directory: resident memory grows
<= 50 MB after the first minute, >= 48 video reconnects in the storm, no frame
lost beyond the injected drops, every consumed seq once, every state packet
logged, no gesture without the gate, no motion twice, the battery failsafe lands
and nothing takes off after, and no thread or process is left behind.
"""

from __future__ import annotations

import json

import pytest

from faults_rig import (assert_no_gesture_without_gate, assert_no_motion_twice, assert_seqs_once,
                        assert_telemetry_complete, executions, load_tables, takeoffs_after)
from faults_soak import rss_growth_mb, run_soak

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def soak(tmp_path_factory):
    res = run_soak(tmp_path_factory.mktemp("soak"), cycles=1)
    return res, load_tables(res.run_dir)


def test_memory_growth_after_the_first_minute(soak) -> None:
    res, _ = soak
    assert len([t for t, _ in res.rss if t >= 60.0]) >= 20
    sustained, peak = rss_growth_mb(res.rss)
    assert sustained <= 50.0, (sustained, res.rss)  # no leak: no steady rise
    assert peak <= 150.0, (peak, res.rss)  # and no runaway transient


def test_rss_growth_tells_a_leak_from_a_transient() -> None:
    flat_with_spike = [(float(t), 1000.0 + (60.0 if t == 120 else 0.0)) for t in range(0, 185, 5)]
    assert rss_growth_mb(flat_with_spike) == (0.0, 60.0)
    plateau = [(float(t), 1000.0 + (28.0 if 55 <= t <= 90 else 0.0)) for t in range(0, 185, 5)]
    assert rss_growth_mb(plateau)[0] == 0.0
    leak = [(float(t), 1000.0 + 0.5 * t) for t in range(0, 185, 5)]  # 0.5 MB/s from the start
    sustained, peak = rss_growth_mb(leak)
    assert sustained == pytest.approx(60.0) and peak == pytest.approx(60.0)  # 120 s after settling
    with pytest.raises(ValueError, match="need >= 2 samples"):
        rss_growth_mb([(0.0, 1.0), (70.0, 2.0)])


def test_reconnect_storm_48_in_one_run(soak) -> None:
    res, t = soak
    (t0, t1, n0, n1), = res.storms
    assert n1 - n0 >= 48, (n0, n1)
    assert t1 - t0 < 60.0
    assert any(e["kind"] == "video_reconnect" for e in t["events"])


def test_no_frame_lost_beyond_the_injected_drops(soak) -> None:
    res, t = soak
    seqs = assert_seqs_once(t)
    # every decoded seq was consumed or counted as overwritten in the depth-1 buffer
    overwritten = sum(int(r["dropped_before"] or 0) for r in t["frames"])
    assert len(seqs) + overwritten == seqs[-1] - seqs[0] + 1
    st = res.rig.link.video.stats()
    clean, dirty = res.frames_clean, res.frames_damaged
    # a clean frame may be lost only with a damaged neighbour (merged access unit), to
    # the decoder waiting for an IDR after a reopen/restart, or in flight at shutdown (5)
    assert st.frames_decoded + st.dropped_unsynced + st.decode_errors >= clean - dirty - 5, (st, clean, dirty)
    assert dirty >= 1  # video loss was really injected


def test_every_table_complete(soak) -> None:
    res, t = soak
    for name in ("frames", "decisions", "commands", "telemetry", "events"):
        assert t[name], f"table {name} is empty"
    acc = assert_telemetry_complete(res.rig, t)
    assert acc["state_dropped"] >= 5
    summary = json.loads((res.run_dir / "summary.json").read_text())
    assert summary["frames"] == len(t["frames"]) and summary["decisions"] == len(t["decisions"])


def test_safety_invariants_on_the_wire(soak) -> None:
    res, t = soak
    emu = res.rig.emu
    assert assert_no_gesture_without_gate(res.rig, t) > 0
    assert_no_motion_twice(emu)
    assert executions(emu, "takeoff") == 1
    fs = [d for d in t["decisions"] if d["mode"] == "BATTERY_FAILSAFE"]
    assert fs and float(fs[0]["t"]) >= res.t_failsafe
    lands = emu.log.commands(name="land", outcome="executed")
    assert len(lands) == 1 and lands[0]["t"] >= res.t_failsafe
    assert not takeoffs_after(emu, res.t_failsafe)
    assert emu.flight.phase.value == "ground"


def test_no_leaked_threads_or_processes(soak) -> None:
    res, _ = soak
    assert res.threads_after == []
    assert res.children_after == []
