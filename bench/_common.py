"""Shared helpers of the benchmarks: statistics, host facts, the emulator child process,
and one full ``run_fly`` session against it.

The emulator always runs in a **separate process** (like a real drone, its renderer
and x264 encoder do not share our GIL); it still shares this machine's 2 cores, which
a real drone would not, so host figures here are pessimistic by the emulator's CPU
share (its encode cost is reported beside them).
"""

from __future__ import annotations

import json
import os
import platform
import socket
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, Callable, Iterable

import numpy as np

REPO = Path(__file__).resolve().parents[1]
RESULTS = REPO / "bench" / "results"
EMU_IP = "127.0.0.2"
HOST_IP = "127.0.0.1"


# --------------------------------------------------------------------------- statistics


def stats_ms(values_ms: Iterable[float | None]) -> dict[str, Any]:
    """n, median, p95, p99, mean, max of millisecond samples (None/NaN dropped)."""
    a = np.asarray([v for v in values_ms if v is not None and np.isfinite(v)], dtype=float)
    if a.size == 0:
        return {"n": 0}
    return {"n": int(a.size), "median_ms": round(float(np.median(a)), 3),
            "p95_ms": round(float(np.percentile(a, 95)), 3), "p99_ms": round(float(np.percentile(a, 99)), 3),
            "mean_ms": round(float(a.mean()), 3), "max_ms": round(float(a.max()), 3)}


def per_call_ms(fn: Callable[[Any], Any], xs: list[Any], *, repeats: int, warmup: int = 20) -> list[float]:
    """Wall time of ``fn(x)`` per call over ``repeats`` calls cycling through ``xs``."""
    for x in xs[:warmup]:
        fn(x)
    out = []
    for k in range(repeats):
        x = xs[k % len(xs)]
        t0 = time.perf_counter()
        fn(x)
        out.append((time.perf_counter() - t0) * 1e3)
    return out


def host_info() -> dict[str, Any]:
    cpu = platform.processor() or ""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return {"hostname": socket.gethostname(), "cpu": cpu, "cpus": os.cpu_count(),
            "machine": platform.machine(), "python": platform.python_version(),
            "loadavg": list(os.getloadavg())}


def write_json(path: str | Path | None, obj: Any) -> None:
    if path is None:
        return
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    p.write_text(json.dumps(obj, indent=2, default=_json_default) + "\n")


def _json_default(o: Any) -> Any:
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, Path):
        return str(o)
    return str(o)


def free_port(ip: str) -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind((ip, 0))
        return int(s.getsockname()[1])


# --------------------------------------------------------------------------- emulator child


@dataclass
class _DroneAddr:
    state_port: int
    video_port: int


def _sched_idle() -> None:
    """In the child before exec: the SCHED_IDLE policy (inherited by every thread it starts)."""
    os.sched_setscheduler(0, os.SCHED_IDLE, os.sched_param(0))


class EmulatorProcess:
    """The emulator in a child process (``python -m bench._emuchild``).

    Quacks like the in-process ``Emulator`` as far as ``run_fly(FlyOptions(emulator=...))``
    needs (``ip``, ``command_address``, ``drone.state_port/video_port``, ``stop()``).
    ``send(line)`` forwards a scene command to the child's stdin (``faces N``, ``hand on|off``).
    ``sched_idle``: run the child (and every thread it starts) under Linux's ``SCHED_IDLE`` policy,
    so it takes only CPU the host stack leaves.  The emulator renders and encodes the drone's
    video (36% of one core at 30 fps here), work a real Tello does on board; beside one busy
    process at normal priority two parallel hand-model passes cost 1.8x one, at nice 19 still
    1.52x, under ``SCHED_IDLE`` 1.05x (2026-12-18, kernel 6.18 on this 2-vCPU KVM guest: the nice
    value does not protect the branches here, the policy does).
    Its frame log (``frames.jsonl``: counter, t_encode_start, t_sent) lands in ``log_dir``.
    """

    def __init__(self, *, scene: dict[str, Any], fanout: list[tuple[str, int]] = (), fps: float = 30.0,
                 start_timeout_s: float = 60.0, sched_idle: bool = False) -> None:
        self.ip = EMU_IP
        self.log_dir = tempfile.mkdtemp(prefix="igate-bench-emu-")
        cmd_port = free_port(EMU_IP)
        self.command_address = (EMU_IP, cmd_port)
        self.drone = _DroneAddr(free_port(HOST_IP), free_port(HOST_IP))
        spec = {"command_port": cmd_port, "state_port": self.drone.state_port, "video_port": self.drone.video_port,
                "fanout": [list(a) for a in fanout], "fps": fps, "log_dir": self.log_dir, "scene": scene}
        self.sched_idle = bool(sched_idle) and hasattr(os, "SCHED_IDLE")
        self._proc = subprocess.Popen([sys.executable, "-m", "bench._emuchild", json.dumps(spec)], cwd=str(REPO),
                                      stdin=subprocess.PIPE, text=True,
                                      preexec_fn=_sched_idle if self.sched_idle else None)
        deadline = time.monotonic() + start_timeout_s
        while not Path(self.log_dir, "ready").exists():
            if self._proc.poll() is not None or time.monotonic() > deadline:
                self.stop()
                raise RuntimeError("the emulator child process did not start")
            time.sleep(0.05)
        self._lock = threading.Lock()

    def send(self, line: str) -> None:
        with self._lock:
            if self._proc.poll() is None and self._proc.stdin is not None:
                self._proc.stdin.write(line.strip() + "\n")
                self._proc.stdin.flush()

    def stop(self) -> None:
        if self._proc.poll() is None:
            try:
                if self._proc.stdin is not None:
                    self._proc.stdin.close()  # EOF = stop
            except OSError:
                pass
            try:
                self._proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self._proc.terminate()
                try:
                    self._proc.wait(timeout=5)
                except subprocess.TimeoutExpired:
                    self._proc.kill()

    def frame_log(self) -> list[dict[str, Any]]:
        p = Path(self.log_dir, "frames.jsonl")
        if not p.exists():
            return []
        with open(p) as fh:
            return [json.loads(line) for line in fh if line.strip()]


# --------------------------------------------------------------------------- a fly session


def run_session(*, scene: dict[str, Any], controller: Callable[[Any, EmulatorProcess], None],
                max_duration_s: float, cfg_overrides: dict[str, Any] | None = None,
                takeoff: bool = True, rerun_path: str | None = None,
                emulator_sched_idle: bool = False) -> tuple[Path, EmulatorProcess]:
    """One ``run_fly(drone=emulator, camera=drone)`` session with the emulator in a child.

    ``controller(session, emu)`` runs on its own thread once the loop consumes frames
    (after takeoff); it changes the scene or the GIL interval and returns when done,
    which stops the session.  ``max_duration_s`` bounds the loop regardless.
    Returns (run directory, emulator process (already stopped)).
    """
    from igate.config import load_config
    from igate.runtime.fly import FlyOptions, run_fly

    cfg = load_config(base=cfg_overrides or {})
    runs = Path(tempfile.mkdtemp(prefix="igate-bench-runs-"))
    cfg = replace(cfg, run=replace(cfg.run, runs_dir=str(runs)))
    emu = EmulatorProcess(scene=scene, sched_idle=emulator_sched_idle)
    box: dict[str, Any] = {}

    def drive() -> None:
        s = box["session"]
        t_end = time.monotonic() + max_duration_s + 60
        while s.counters.frames == 0 and time.monotonic() < t_end and not s._stop.is_set():
            time.sleep(0.05)
        try:
            controller(s, emu)
        except Exception as e:  # a broken controller must not leave the session flying forever
            box["error"] = repr(e)
        finally:
            s.stop()

    def hook(session: Any) -> None:
        box["session"] = session
        threading.Thread(target=drive, name="bench-controller", daemon=True).start()

    try:
        run_dir = run_fly(cfg, FlyOptions(drone="emulator", camera="drone", headless=True, emulator=emu,
                                          no_takeoff=not takeoff, max_duration_s=max_duration_s,
                                          rerun_path=rerun_path,
                                          command_line=["python", "-m", "bench"]),
                          progress=lambda m: print(f"  [fly] {m}", flush=True), session_hook=hook)
    finally:
        emu.stop()
    if "error" in box:
        raise RuntimeError(f"bench controller failed: {box['error']}")
    return Path(run_dir), emu


def sleep_until(t_s: float, stop: threading.Event | None = None) -> None:
    while True:
        d = t_s - time.monotonic()
        if d <= 0:
            return
        if stop is not None and stop.wait(min(d, 0.2)):
            return
        if stop is None:
            time.sleep(min(d, 0.2))
