"""The soak and the big fuzz run (issue 11); not part of CI.

    python bench/soak.py                 # 30 min: 10 cycles of the mixed fault schedule, then the failsafe
    python bench/soak.py --cycles 1      # the 3-minute version (also in CI: tests/faults/test_faults_soak.py)
    python bench/soak.py --fuzz-only     # >= 100,000 fuzz cases per target (state, reply, Annex-B)

The schedule, the rig and the fuzzers live in ``tests/faults/`` (faults_soak.py,
faults_rig.py, faults_fuzzing.py) so CI and this bench run the same code.  The soak
is bounded: the session has a ``max_duration_s`` of cycles x 180 s + 120 s and every
wait in the driver is bounded.  Results go to ``bench/results/soak.json`` (and
``fuzz.json``).  Exit status 1 if an invariant fails.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent / "tests" / "faults"))
RESULTS = HERE / "results"


def fuzz(n_cases: int) -> dict:
    from faults_fuzzing import fuzz_annexb, fuzz_parser

    out = {}
    for target in ("state", "reply"):
        r = fuzz_parser(target, n_cases=n_cases, seed=2026, time_cap_s=1e9)
        out[target] = dict(cases=r.cases, accepted=r.accepted, rejected=r.rejected, elapsed_s=round(r.elapsed_s, 1))
        print(f"fuzz {target}: {out[target]}", flush=True)
    r = fuzz_annexb(n_cases=n_cases, seed=2026, time_cap_s=1e9, decode_every=25)
    out["annexb"] = dict(cases=r.cases, elapsed_s=round(r.elapsed_s, 1), **r.extra)
    print(f"fuzz annexb: {out['annexb']}", flush=True)
    return out


def soak(cycles: int) -> tuple[dict, bool]:
    from faults_rig import (assert_no_gesture_without_gate, assert_no_motion_twice, assert_seqs_once,
                            assert_telemetry_complete, load_tables, takeoffs_after)
    from faults_soak import run_soak

    t0 = time.monotonic()
    with tempfile.TemporaryDirectory(prefix="igate-soak-") as tmp:
        res = run_soak(Path(tmp), cycles=cycles, say=lambda m: print(m, flush=True))
        t = load_tables(res.run_dir)
        checks: dict[str, str] = {}

        def check(name: str, fn) -> None:
            try:
                v = fn()
                checks[name] = "ok" if v is None or v is True else f"ok ({v})"
            except AssertionError as e:
                checks[name] = f"FAIL: {e}"

        try:
            growth, peak = rss_growth_mb(res.rss)  # sustained (the floor's rise) and peak, MB
        except ValueError:
            growth = peak = float("nan")
        check("rss_growth_le_50MB", lambda: growth <= 50.0 or (_ for _ in ()).throw(AssertionError(growth)))
        check("seqs_once", lambda: len(assert_seqs_once(t)))
        check("telemetry_complete", lambda: assert_telemetry_complete(res.rig, t))
        check("no_gesture_without_gate", lambda: assert_no_gesture_without_gate(res.rig, t))
        check("no_motion_twice", lambda: assert_no_motion_twice(res.rig.emu))
        check("nothing_takes_off_after_failsafe",
              lambda: not takeoffs_after(res.rig.emu, res.t_failsafe) or (_ for _ in ()).throw(AssertionError("takeoff")))
        storms = [n1 - n0 for _, _, n0, n1 in res.storms]
        check("reconnects_ge_48_per_storm", lambda: min(storms) >= 48 or (_ for _ in ()).throw(AssertionError(storms)))
        check("no_leaked_threads", lambda: not res.threads_after or (_ for _ in ()).throw(AssertionError(res.threads_after)))
        check("no_leaked_processes", lambda: not res.children_after or (_ for _ in ()).throw(AssertionError(res.children_after)))
        c = res.rig.emu.log.counts()
        out = dict(
            cycles=cycles, wall_s=round(time.monotonic() - t0, 1), rss_mb=[(round(a, 1), round(b, 1)) for a, b in res.rss],
            rss_growth_after_first_minute_mb=round(growth, 1), rss_peak_after_first_minute_mb=round(peak, 1),
            reconnects_per_storm=storms,
            frames_consumed=len(t["frames"]), decisions=len(t["decisions"]), telemetry_rows=len(t["telemetry"]),
            emulator_counts=c, link_counters=res.rig.link.counters(), checks=checks,
        )
    ok = all(v.startswith("ok") for v in checks.values())
    return out, ok


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--cycles", type=int, default=10, help="180 s fault cycles (10 = the 30-minute soak)")
    ap.add_argument("--fuzz-cases", type=int, default=100_000)
    ap.add_argument("--fuzz-only", action="store_true")
    ap.add_argument("--no-fuzz", action="store_true")
    a = ap.parse_args(argv)
    if a.cycles < 1 or a.cycles > 40:
        print("--cycles: expected 1..40 (each is 180 s)", file=sys.stderr)
        return 2
    RESULTS.mkdir(exist_ok=True)
    rc = 0
    if not a.no_fuzz:
        (RESULTS / "fuzz.json").write_text(json.dumps(fuzz(a.fuzz_cases), indent=2))
    if not a.fuzz_only:
        out, ok = soak(a.cycles)
        (RESULTS / "soak.json").write_text(json.dumps(out, indent=2, default=str))
        for k, v in out["checks"].items():
            print(f"  {k}: {v}")
        print(f"rss growth after the first minute: {out['rss_growth_after_first_minute_mb']} MB; "
              f"reconnects per storm: {out['reconnects_per_storm']}")
        rc = 0 if ok else 1
    return rc


if __name__ == "__main__":
    raise SystemExit(main())
