"""``python -m igate.emulator``: run the Tello emulator in the foreground.

(The lead's ``igate emulator`` CLI command wraps :func:`run_emulator` the same way.)
Example, inside a network namespace holding 192.168.10.1::

    python -m igate.emulator --ip 192.168.10.1 --duration 60 --log-dir /tmp/emu
"""

from __future__ import annotations

import argparse
import math
import sys

from igate.emulator.faults import FaultConfig
from igate.emulator.server import run_emulator


class _ArgError(Exception):
    pass


class _Parser(argparse.ArgumentParser):
    """argparse prints a usage block before its error; we want one line (and no exit here)."""

    def error(self, message: str):  # type: ignore[override]
        raise _ArgError(message)


def _port(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: expected a UDP port, an integer from 0 (any free port) to 65535") from None
    if not 0 <= v <= 65535:
        raise argparse.ArgumentTypeError(f"{v}: expected a UDP port, an integer from 0 (any free port) to 65535")
    return v


def _ip(text: str) -> str:
    import ipaddress

    try:
        return str(ipaddress.ip_address(text))
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: expected an IP address to bind, e.g. 127.0.0.2") from None


def _real(lo: float, hi: float, *, lo_open: bool = False, what: str = "a number"):
    def parse(text: str) -> float:
        try:
            v = float(text)
        except ValueError:
            v = math.nan
        ok = math.isfinite(v) and (v > lo if lo_open else v >= lo) and v <= hi
        if not ok:
            rng = f"{'above' if lo_open else 'from'} {lo:g}" + ("" if math.isinf(hi) else f" to {hi:g}")
            raise argparse.ArgumentTypeError(f"{text!r}: expected {what} {rng}")
        return v
    return parse


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="igate emulator", description=__doc__.splitlines()[0])
    p.add_argument("--ip", type=_ip, default="192.168.10.1", help="address to bind and send from")
    p.add_argument("--command-port", type=_port, default=8889)
    p.add_argument("--state-port", type=_port, default=8890, help="client port for state")
    p.add_argument("--video-port", type=_port, default=11111, help="client port for video")
    p.add_argument("--fps", type=_real(4.0, 30.0, what="a frame rate"), default=30.0, help="frame rate cap, 4..30")
    p.add_argument("--idr-interval-s", type=_real(0.0, math.inf, lo_open=True, what="seconds"), default=1.0)
    p.add_argument("--battery-pct", type=_real(0.0, 100.0, what="a percentage"), default=100.0)
    p.add_argument("--duration", type=_real(0.0, math.inf, lo_open=True, what="seconds"), default=None,
                   help="seconds to run (default: until Ctrl-C)")
    p.add_argument("--log-dir", default=None, help="mirror the log as JSONL files here")
    p.add_argument("--seed", type=int, default=0, help="fault-injection seed")
    p.add_argument("--reply-loss", type=_real(0.0, 1.0, what="a probability"), default=0.0)
    p.add_argument("--state-loss", type=_real(0.0, 1.0, what="a probability"), default=0.0)
    p.add_argument("--video-burst", type=_real(0.0, 1.0, what="a probability"), default=0.0)
    return p


def main(argv: list[str] | None = None) -> int:
    p = build_parser()
    try:
        a = p.parse_args(argv)
    except _ArgError as exc:  # one line naming the option (argparse's message does: "argument --fps: ...")
        print(f"igate emulator: error: {exc}", file=sys.stderr)
        return 2
    try:
        faults = FaultConfig(seed=a.seed, reply_loss=a.reply_loss, state_loss=a.state_loss, video_burst=a.video_burst)
        print(f"emulator on {a.ip}:{a.command_port}", file=sys.stderr, flush=True)
        run_emulator(ip=a.ip, command_port=a.command_port, state_port=a.state_port, video_port=a.video_port,
                     fps=a.fps, idr_interval_s=a.idr_interval_s, battery_pct=a.battery_pct,
                     duration_s=a.duration, log_dir=a.log_dir, faults=faults)
    except (ValueError, OSError) as exc:
        print(f"igate emulator: error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
