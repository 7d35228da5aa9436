"""A scripted UDP drone for the link's command-channel edge cases.

Not an emulator: each test scripts exactly which replies are sent, lost or late,
and the telemetry height, so desync and retry rules can be checked precisely over
real loopback sockets.  (The protocol-faithful emulator is exercised by
test_link_integration.py.)
"""

from __future__ import annotations

import socket
import threading
import time
from typing import Callable

from igate.drone.protocol import TelloState, format_state


def free_udp_port(ip: str) -> int:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind((ip, 0))
    port = s.getsockname()[1]
    s.close()
    return port


def state(**kw) -> TelloState:
    base = dict(mid=-1, x=0, y=0, z=0, mpry=(0, 0, 0), pitch=0, roll=0, yaw=0, vgx=0, vgy=0, vgz=0,
                templ=40, temph=42, tof=10, h=0, bat=87, baro=17.84, time=0, agx=0.0, agy=0.0, agz=-1000.0)
    base.update(kw)
    return TelloState(**base)


# A handler gets (stub, text) and returns the replies to send: a list of (delay_s, bytes).
Handler = Callable[["StubDrone", str], list]


class StubDrone:
    def __init__(self, ip: str = "127.0.0.2", *, host_ip: str = "127.0.0.1", state_port: int,
                 handler: Handler) -> None:
        self.ip, self.host_ip, self.state_port = ip, host_ip, state_port
        self.handler = handler
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind((ip, 0))
        self.sock.settimeout(0.05)
        self.port = self.sock.getsockname()[1]
        self.state_sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.state_sock.bind((ip, 0))
        self.received: list[str] = []
        self.h_cm = 0
        self.motor_s = 0
        self.vgz = 0
        self.state_on = False
        self._stop = threading.Event()
        self._threads = [threading.Thread(target=self._rx, daemon=True),
                         threading.Thread(target=self._tx_state, daemon=True)]
        self._timers: list[threading.Timer] = []

    def __enter__(self) -> "StubDrone":
        for t in self._threads:
            t.start()
        return self

    def __exit__(self, *exc) -> None:
        self._stop.set()
        for tm in self._timers:
            tm.cancel()
        for t in self._threads:
            t.join(timeout=2.0)
        self.sock.close()
        self.state_sock.close()

    def count(self, text: str) -> int:
        return sum(1 for r in self.received if r == text)

    def send_later(self, delay_s: float, data: bytes, addr) -> None:
        if delay_s <= 0:
            self.sock.sendto(data, addr)
            return
        tm = threading.Timer(delay_s, lambda: self._stop.is_set() or self.sock.sendto(data, addr))
        tm.daemon = True
        self._timers.append(tm)
        tm.start()

    def climb(self, to_cm: int, *, over_s: float) -> None:
        """Move h to to_cm linearly in a background thread (vgz set meanwhile)."""

        def run():
            h0, t0 = self.h_cm, time.monotonic()
            self.vgz = 1 if to_cm > h0 else -1
            while not self._stop.is_set():
                f = min(1.0, (time.monotonic() - t0) / over_s)
                self.h_cm = int(round(h0 + f * (to_cm - h0)))
                if f >= 1.0:
                    break
                time.sleep(0.02)
            self.vgz = 0

        threading.Thread(target=run, daemon=True).start()

    def _rx(self) -> None:
        while not self._stop.is_set():
            try:
                data, addr = self.sock.recvfrom(2048)
            except (socket.timeout, OSError):
                continue
            text = data.decode("ascii", "replace")
            self.received.append(text)
            if text == "command":
                self.state_on = True
            for delay_s, reply in self.handler(self, text) or []:
                self.send_later(delay_s, reply, addr)

    def _tx_state(self) -> None:
        while not self._stop.is_set():
            if self.state_on:
                st = state(h=self.h_cm, tof=10 + self.h_cm, vgz=self.vgz, time=self.motor_s)
                try:
                    self.state_sock.sendto(format_state(st), (self.host_ip, self.state_port))
                except OSError:
                    pass
            time.sleep(0.05)  # 20 Hz: faster than the Tello so short test timeouts see enough samples
