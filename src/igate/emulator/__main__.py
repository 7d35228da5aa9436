"""``python -m igate.emulator``: run the Tello emulator in the foreground.

(The lead's ``igate emulator`` CLI command wraps :func:`run_emulator` the same way.)
Example, inside a network namespace holding 192.168.10.1::

    python -m igate.emulator --ip 192.168.10.1 --duration 60 --log-dir /tmp/emu
"""

from __future__ import annotations

import argparse
import sys

from igate.emulator.faults import FaultConfig
from igate.emulator.server import run_emulator


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m igate.emulator", description=__doc__.splitlines()[0])
    p.add_argument("--ip", default="192.168.10.1", help="address to bind and send from")
    p.add_argument("--command-port", type=int, default=8889)
    p.add_argument("--state-port", type=int, default=8890, help="client port for state")
    p.add_argument("--video-port", type=int, default=11111, help="client port for video")
    p.add_argument("--fps", type=float, default=30.0, help="frame rate cap, 4..30")
    p.add_argument("--idr-interval-s", type=float, default=1.0)
    p.add_argument("--battery-pct", type=float, default=100.0)
    p.add_argument("--duration", type=float, default=None, help="seconds to run (default: until Ctrl-C)")
    p.add_argument("--log-dir", default=None, help="mirror the log as JSONL files here")
    p.add_argument("--seed", type=int, default=0, help="fault-injection seed")
    p.add_argument("--reply-loss", type=float, default=0.0)
    p.add_argument("--state-loss", type=float, default=0.0)
    p.add_argument("--video-burst", type=float, default=0.0)
    a = p.parse_args(argv)
    try:
        faults = FaultConfig(seed=a.seed, reply_loss=a.reply_loss, state_loss=a.state_loss, video_burst=a.video_burst)
        print(f"emulator on {a.ip}:{a.command_port}", file=sys.stderr, flush=True)
        run_emulator(ip=a.ip, command_port=a.command_port, state_port=a.state_port, video_port=a.video_port,
                     fps=a.fps, idr_interval_s=a.idr_interval_s, battery_pct=a.battery_pct,
                     duration_s=a.duration, log_dir=a.log_dir, faults=faults)
    except (ValueError, OSError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
