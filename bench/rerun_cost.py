"""What recording a flight for Rerun costs the control loop (issue 19): camera-to-command with
the Rerun sink on and off, interleaved windows in one session (the same load drift for both).

The sink is the deployed one (``igate fly --rerun PATH``): every run-table row, every H.264
access unit and every frame's perception result go to its queue; one thread logs them. The off
windows pause the sink (its producers return at once), so the difference is the recording's
whole cost on the loop: the queue puts plus the GIL the sink thread takes.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from bench._common import host_info, run_session, sleep_until, write_json
from bench._runstats import load, window_figures


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m bench.rerun_cost")
    ap.add_argument("--quick", action="store_true", help="1 pair of 5 s windows (smoke run)")
    ap.add_argument("--json-out", default=None)
    args = ap.parse_args(sys.argv[1:] if argv is None else argv)
    window_s, pairs = (5.0, 1) if args.quick else (12.0, 3)
    windows: list[tuple[str, float, float]] = []
    rrd = Path(tempfile.mkdtemp(prefix="igate-bench-rerun-")) / "bench.rrd"

    def controller(session: Any, emu: Any) -> None:
        sink = getattr(session.on_frame, "__self__", None)
        sink = getattr(sink, "viewer", None)
        if sink is None:
            raise RuntimeError("the session has no Rerun sink (rerun_path not passed?)")
        sleep_until(time.monotonic() + 3.0, session._stop)  # warm-up
        try:
            for _ in range(pairs):
                for label, paused in (("rerun_on", False), ("rerun_off", True)):
                    sink.paused = paused
                    t0 = time.monotonic() + 0.5
                    t1 = t0 + window_s
                    sleep_until(t1, session._stop)
                    windows.append((label, t0, t1))
        finally:
            sink.paused = False

    run_dir, emu = run_session(scene={"kind": "faces", "n": 1, "hand": True, "hand_on_s": 2.0, "hand_period_s": 6.0},
                               controller=controller, max_duration_s=3.0 + pairs * 2 * (window_s + 0.5) + 20.0,
                               rerun_path=str(rrd))
    run = load(run_dir)
    emu_frames = emu.frame_log()
    per = {lab: [window_figures(run, t0, t1, emu_frames=emu_frames) for l2, t0, t1 in windows if l2 == lab]
           for lab in ("rerun_on", "rerun_off")}
    result = {"bench": "rerun_cost", "host": host_info(), "window_s": window_s, "pairs": pairs,
              "rrd_bytes": rrd.stat().st_size if rrd.exists() else None, "windows": per}
    write_json(args.json_out, result)
    for lab, ws in per.items():
        print(lab, [w.get("camera_to_command") for w in ws])
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
