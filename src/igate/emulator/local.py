"""A loopback emulator for `igate fly --drone emulator`, the demo and the tests."""

from __future__ import annotations

import socket
from typing import Any

from igate.clock import SYSTEM_CLOCK, Clock


def free_udp_port(ip: str = "127.0.0.1") -> int:
    """A currently free UDP port on ``ip`` (for a loopback emulator's state/video)."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind((ip, 0))
        return int(s.getsockname()[1])


def start_local_emulator(*, clock: Clock = SYSTEM_CLOCK, ip: str = "127.0.0.2", **kw: Any):
    """An emulator on loopback ``ip`` with an ephemeral command port and free
    state/video ports on 127.0.0.1 (so several can run side by side)."""
    from igate.emulator.server import Emulator

    kw.setdefault("state_port", free_udp_port())
    kw.setdefault("video_port", free_udp_port())
    emu = Emulator(ip=ip, command_port=0, clock=clock, **kw)
    emu.start()
    return emu
