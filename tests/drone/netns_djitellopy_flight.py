"""Fly the emulator with UNMODIFIED djitellopy 2.5.0 across a private veth (root only).

Run by tests/drone/test_djitellopy_netns.py as ``unshare -n python THIS_FILE``:
the outer ``unshare -n`` gives this process an empty network namespace, so
nothing here can reach a real network.  Inside it we build (notes §5.1)::

    [this netns]  vh 192.168.10.2/24  <== veth ==>  vd 192.168.10.1/24  [inner netns: emulator]

and djitellopy's default ``Tello()`` (host 192.168.10.1, binds 0.0.0.0:8889/8890,
video udp://@0.0.0.0:11111) talks to the emulator exactly as to a real drone.
Prints one JSON line ``RESULT {...}`` and exits 0 on success; any failure exits
non-zero with the reason on stderr.  Subcommand ``emulator`` is the inner side.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

DRONE_IP = "192.168.10.1"
HOST_IP = "192.168.10.2"


def sh(*args: str, check: bool = True) -> subprocess.CompletedProcess:
    return subprocess.run(list(args), check=check, capture_output=True, text=True, timeout=20)


def run_emulator(log_dir: str) -> int:
    """Inner-namespace side: serve 192.168.10.1 until SIGTERM, log to log_dir."""
    from igate.emulator import Emulator  # A1's emulator

    emu = Emulator(ip=DRONE_IP, log_dir=log_dir)
    stop = {"flag": False}
    signal.signal(signal.SIGTERM, lambda *a: stop.__setitem__("flag", True))
    emu.start()
    Path(log_dir, "ready").write_text("ok")
    try:
        while not stop["flag"]:
            time.sleep(0.05)
    finally:
        emu.stop()
        summary = {
            "takeoff_executed": len(emu.log.commands(name="takeoff", outcome="executed")),
            "land_executed": len(emu.log.commands(name="land", outcome="executed")),
            "rc_yaw_nonzero": sum(1 for r in emu.log.rc_commands() if r.get("d")),
            "commands": [c["text"] for c in emu.log.commands()][:200],
        }
        Path(log_dir, "summary.json").write_text(json.dumps(summary))
    return 0


def build_netns() -> subprocess.Popen:
    if os.geteuid() != 0:
        raise SystemExit("netns test needs root (CI runs as root)")
    sh("ip", "link", "set", "lo", "up")
    holder = subprocess.Popen(["unshare", "-n", "sleep", "infinity"])
    time.sleep(0.2)  # let unshare create the namespace before we look it up
    pid = str(holder.pid)
    sh("ip", "link", "add", "vh", "type", "veth", "peer", "name", "vd")
    sh("ip", "link", "set", "vd", "netns", pid)
    sh("ip", "addr", "add", f"{HOST_IP}/24", "dev", "vh")
    sh("ip", "link", "set", "vh", "up")
    sh("nsenter", "-t", pid, "-n", "ip", "addr", "add", f"{DRONE_IP}/24", "dev", "vd")
    sh("nsenter", "-t", pid, "-n", "ip", "link", "set", "vd", "up")
    sh("nsenter", "-t", pid, "-n", "ip", "link", "set", "lo", "up")
    return holder


def check_veth() -> None:
    out = sh("ip", "-4", "addr", "show", "dev", "vh").stdout
    if HOST_IP not in out or "UP" not in out.upper():
        raise SystemExit(f"veth vh is not up with {HOST_IP}: {out!r}")
    # the outer namespace must have no route anywhere but the veth and loopback
    routes = sh("ip", "-4", "route", "show").stdout
    if "default" in routes:
        raise SystemExit(f"unexpected default route in the private namespace: {routes!r}")


def fly(result: dict) -> None:
    import numpy as np
    from djitellopy import Tello

    tello = Tello()  # default host 192.168.10.1: the real-drone code path, unmodified
    try:
        tello.connect()
        result["battery"] = tello.get_battery()
        tello.streamon()
        reader = tello.get_frame_read()
        deadline = time.monotonic() + 15.0
        frame = reader.frame
        while time.monotonic() < deadline:
            frame = reader.frame
            if frame is not None and frame.shape == (720, 960, 3) and frame.any():
                break
            time.sleep(0.05)
        result["frame_shape"] = list(frame.shape)
        result["frame_mean"] = float(np.asarray(frame).mean())
        tello.takeoff()
        result["height_after_takeoff_cm"] = tello.get_height()
        yaw0 = tello.get_yaw()
        t_end = time.monotonic() + 1.5
        while time.monotonic() < t_end:
            tello.send_rc_control(0, 0, 0, 40)
            time.sleep(0.1)
        tello.send_rc_control(0, 0, 0, 0)
        time.sleep(0.5)
        result["yaw_change_deg"] = tello.get_yaw() - yaw0
        tello.land()
        time.sleep(0.3)
        result["height_after_land_cm"] = tello.get_height()
        tello.streamoff()
        result["ok"] = True
    finally:
        tello.end()


def main() -> int:
    if len(sys.argv) >= 3 and sys.argv[1] == "emulator":
        return run_emulator(sys.argv[2])
    import tempfile

    log_dir = tempfile.mkdtemp(prefix="igate-netns-")
    holder = build_netns()
    emu = None
    result: dict = {"ok": False}
    try:
        env = dict(os.environ)
        emu = subprocess.Popen(
            ["nsenter", "-t", str(holder.pid), "-n", sys.executable, os.path.abspath(__file__), "emulator", log_dir],
            env=env,
        )
        t_end = time.monotonic() + 30.0
        while not Path(log_dir, "ready").exists():
            if emu.poll() is not None or time.monotonic() > t_end:
                raise SystemExit(f"emulator did not start (exit {emu.poll()})")
            time.sleep(0.05)
        check_veth()
        fly(result)
    finally:
        if emu is not None:
            emu.send_signal(signal.SIGTERM)
            try:
                emu.wait(timeout=10)
            except subprocess.TimeoutExpired:
                emu.kill()
        holder.kill()
        holder.wait(timeout=5)
    summary_path = Path(log_dir, "summary.json")
    if summary_path.exists():
        result["emulator"] = json.loads(summary_path.read_text())
    print("RESULT " + json.dumps(result), flush=True)
    return 0 if result.get("ok") else 1


if __name__ == "__main__":
    raise SystemExit(main())
