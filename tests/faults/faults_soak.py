"""The soak: an armed session on the emulator under a repeating mixed fault schedule.

One 180 s cycle (repeated for longer soaks; ``bench/soak.py`` runs 10 = 30 min):

====== ===================================================================
  0 s   battery set to 90 % (the emulator drains ~9 %/min of flight)
  2 s   reconnect storm: a 0.45 s video stall every 0.9 s for 50 s (watchdog 0.3 s)
 60 s   state loss bursts (P 0.03 per packet, 5-20 packets) + reply loss 30 %
 65 s   battery jumps 90 -> 40 -> 85 % (above the 15 % failsafe)
 75 s   telemetry frozen 3 s (the last packet repeated)
 85 s   encoder restart WITHOUT SPS/PPS; 88 s restart with them
 90 s   fps capped at 4 for 5 s
 95 s   video burst loss (P 0.01 per datagram, 3-40 datagrams) for 13 s
120 s   the operator leaves for 8 s (the gate closes), then returns
====== ===================================================================

The storm comes first: each decoder reopen allocates a fresh libavcodec context
and the allocator's high-water mark rises by ~28 MB steps during the first storm
(measured: 441 -> 523 MB, falling back to 467 MB between bursts); later storms
reuse it.  Memory is judged after the first minute, so the 3-minute CI soak
measures the steady state of everything after one full storm, and the 30-minute
bench repeats the storm 10 times (a leak would grow per cycle).

The emulator (the test instrument, in the same process) keeps its per-frame and
pose rows in 2,000-row windows during the soak, and rc-command rows only in its
``rc`` stream, so its own log does not count as the stack's memory growth
(unslimmed it grows ~2 MB/min); clean/damaged frame totals are counted on the way in.

After the last cycle the battery jumps to 12 %: the failsafe must land and
nothing may take off.  Resident memory (VmRSS from /proc/self/status) is
sampled every 5 s.
"""

from __future__ import annotations

import multiprocessing
import threading
import time
from dataclasses import dataclass, field
from typing import Any

from faults_rig import SessionRig, wait_until

CYCLE_S = 180.0
OVERRIDES = ("link.video_watchdog_s=0.3",)
EMU_KW = dict(idr_interval_s=0.25)


def rss_mb() -> float:
    with open("/proc/self/status", encoding="ascii") as fh:
        for line in fh:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    raise RuntimeError("VmRSS not found in /proc/self/status")


#: Samples before this are start-up (models loading, buffers filling), not growth.
SETTLE_S = 60.0


def rss_growth_mb(rss: list[tuple[float, float]], *, settle_s: float = SETTLE_S) -> tuple[float, float]:
    """(sustained, peak) resident-memory growth after ``settle_s``, in MB.

    sustained = the Theil-Sen slope (median of all pairwise slopes) of the samples after
    settling, times their span: a leak is a steady rise and shows in full, while a
    transient (a decoder reopened in a reconnect storm, a glibc arena grown by a
    receiver thread, a plateau that comes back down) moves the median slope little --
    in one CI run a single sample stood 60 MB above an otherwise flat series.
    peak = the highest sample minus the first one after settling (runaway transients).
    """
    later = [(t, mb) for t, mb in rss if t >= settle_s]
    if len(later) < 2:
        raise ValueError(f"rss_growth_mb: need >= 2 samples after {settle_s:g} s, got {len(later)}")
    slopes = sorted((b[1] - a[1]) / (b[0] - a[0]) for k, a in enumerate(later) for b in later[k + 1:]
                    if b[0] > a[0])
    n = len(slopes)
    median = slopes[n // 2] if n % 2 else 0.5 * (slopes[n // 2 - 1] + slopes[n // 2])
    return median * (later[-1][0] - later[0][0]), max(mb for _, mb in later) - later[0][1]


@dataclass
class SoakResult:
    rig: SessionRig
    run_dir: Any
    t_loop0: float
    t_failsafe: float
    rss: list[tuple[float, float]] = field(default_factory=list)  # (t since loop start, MB)
    storms: list[tuple[float, float, int, int]] = field(default_factory=list)  # (t0, t1, reconnects before, after)
    threads_before: set[int] = field(default_factory=set)
    threads_after: list[str] = field(default_factory=list)
    children_after: list[Any] = field(default_factory=list)
    log: list[str] = field(default_factory=list)
    frames_clean: int = 0  # emulator frames sent with every datagram
    frames_damaged: int = 0  # emulator frames with >= 1 datagram dropped by the faults


def slim_emulator_log(emu: Any, res: SoakResult) -> None:
    """Bound the instrument's own log (see the module docstring); count frames on the way in."""
    import collections

    log = emu.log
    with log._lock:
        for stream in ("frames", "pose"):
            log._rows[stream] = collections.deque(log._rows[stream], maxlen=2000)
    add = log.add

    def slim_add(stream: str, **row: Any) -> None:
        if stream == "frames":
            if row.get("dropped"):
                res.frames_damaged += 1
            else:
                res.frames_clean += 1
        elif stream == "commands" and row.get("name") == "rc":
            return  # every rc is in the 'rc' stream already
        add(stream, **row)

    log.add = slim_add


def run_soak(tmp_path: Any, *, cycles: int = 1, say=lambda m: None) -> SoakResult:
    before = {t.ident for t in threading.enumerate()}
    rig = SessionRig(tmp_path, overrides=OVERRIDES, max_duration_s=cycles * CYCLE_S + 120.0, **EMU_KW).start()
    emu, s = rig.emu, rig.script
    clock = emu.clock
    res = SoakResult(rig, None, 0.0, 0.0, threads_before=before)
    slim_emulator_log(emu, res)
    stop_sampling = threading.Event()

    def sample() -> None:
        while not stop_sampling.wait(5.0):
            res.rss.append((clock.now() - res.t_loop0, rss_mb()))

    sampler = threading.Thread(target=sample, name="soak-rss", daemon=True)
    try:
        rig.wait_airborne()
        rig.stand_operator()
        assert wait_until(lambda: rig.session.counters.frames > 0, 20.0)
        res.t_loop0 = clock.now()
        res.rss.append((0.0, rss_mb()))
        sampler.start()
        for c in range(cycles):
            t0 = clock.now()

            def at(t_s: float) -> None:
                dt = t0 + t_s - clock.now()
                if dt > 0:
                    time.sleep(dt)

            say(f"soak cycle {c + 1}/{cycles}")
            emu.set_battery(90.0)
            at(2.0)
            n0 = rig.link.video_reconnects
            ts = clock.now()
            k = 0
            while clock.now() - ts < 50.0:
                emu.stall_video(0.45)
                k += 1
                at(2.0 + 0.9 * k)
            at(54.0)
            res.storms.append((ts, clock.now(), n0, rig.link.video_reconnects))
            at(60.0)
            emu.set_faults(seed=101 + c, state_burst=0.03, state_burst_len=(5, 20), reply_loss=0.3)
            at(65.0)
            emu.set_battery(40.0)
            at(66.0)
            emu.set_battery(85.0)
            at(75.0)
            emu.set_faults(state_burst=0.0, reply_loss=0.0)
            emu.freeze_state(3.0)
            at(85.0)
            emu.restart_encoder(send_parameter_sets=False)
            at(88.0)
            emu.restart_encoder(send_parameter_sets=True)
            at(90.0)
            emu.set_faults(fps_cap=4.0)
            at(95.0)
            emu.set_faults(fps_cap=None, video_burst=0.01)
            at(108.0)
            emu.set_faults(video_burst=0.0)
            at(120.0)
            s.operator.visible = False
            at(128.0)
            s.operator.visible = True
            at(CYCLE_S)
        res.t_failsafe = clock.now()
        emu.set_battery(12.0)
        assert wait_until(lambda: emu.log.commands(name="land", outcome="executed"), 15.0), "failsafe did not land"
        assert wait_until(lambda: emu.flight.phase.value == "ground", 10.0)
        time.sleep(2.0)
    finally:
        stop_sampling.set()
        res.run_dir = rig.finish()
    time.sleep(0.5)  # bounded joins inside finish(); let daemon threads exit
    res.threads_after = [f"{t.name}" for t in threading.enumerate() if t.ident not in before and t.is_alive()]
    res.children_after = multiprocessing.active_children()
    return res
