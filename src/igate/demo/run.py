"""``igate demo``: the whole system, hardware-free, in one command.

The emulator (real UDP, real H.264 of the rendered scene) flies on loopback; the
host runs the real link, MediaPipe, the dlib embedder process, the gate, the
arbiter and the 10 Hz RC loop through ``igate fly``'s code path.  The scene script
stages the seven steps (``igate.demo.scene``); success is decided afterwards by ``igate audit`` with the
shipped ``demo`` claims over the run directory (plus the emulator's own logs,
copied into ``<run>/emulator/``), then ``igate check`` and ``igate report`` run
and a summary prints.
"""

from __future__ import annotations

import json
import logging
import os
import threading
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

from igate.clock import SYSTEM_CLOCK, ScaledClock, speed_for_load
from igate.config import Config
from igate.errors import UserError

log = logging.getLogger(__name__)


class DemoError(UserError):
    pass


@dataclass
class DemoOptions:
    headless: bool = True
    seed: int = 0
    speed: float | str = "auto"  # a time scale, or "auto": igate.clock.speed_for_load at start
    out: str | None = None
    classifier: str = "rule"
    max_duration_s: float = 300.0
    rerun_path: str | None = None  # --rerun PATH.rrd
    view: bool = False  # --view


def _train_svm_from_bundled(out_dir: Path, say: Callable[[str], None]) -> Path:
    """Train the SVM on MediaPipe landmarks of the bundled real hand photos."""
    from igate.demo.training import train_demo_svm

    say("--classifier svm: training on MediaPipe landmarks of the bundled real hand photos "
        "(rotations and crops of real photos; no synthetic jitter)")
    return train_demo_svm(out_dir / "demo-svm.npz")


def _resolve_speed(speed: float | str, say: Callable[[str], None], *,
                   load_1min: float | None = None, n_cpu: int | None = None) -> float:
    """``--speed``: a number, or ``auto`` — real time on a machine with a free CPU, slower as the
    load average per CPU grows (:func:`igate.clock.speed_for_load`), said in one line."""
    if isinstance(speed, str):
        text = speed.strip().lower()
        if text != "auto":
            try:
                return float(text)
            except ValueError:
                raise DemoError(f"--speed {speed!r}: expected a time scale from {ScaledClock.MIN_SPEED} "
                                f"to {ScaledClock.MAX_SPEED} (1.0 = real time), or 'auto'") from None
        load = os.getloadavg()[0] if load_1min is None else load_1min
        cpus = (os.cpu_count() or 1) if n_cpu is None else n_cpu
        chosen = speed_for_load(load_1min=load, n_cpu=cpus)
        if chosen != 1.0:
            say(f"--speed auto: load average {load:.1f} on {cpus} CPUs, so the scenario runs at {chosen:g}x real time "
                "(the face embedder must keep up with the 0.35 s crop freshness; --speed 1 forces real time)")
        return chosen
    return float(speed)


def run_demo(cfg: Config, opts: DemoOptions, *, progress: Callable[[str], None] | None = None) -> int:
    say = progress or (lambda m: log.info(m))
    # Every option is checked before anything starts (the emulator, a training run, a directory).
    if opts.classifier not in ("rule", "svm"):
        raise DemoError(f"--classifier {opts.classifier!r}: expected 'rule' or 'svm'")
    runs_dir = Path(opts.out) if opts.out else Path(cfg.run.runs_dir)
    what = "--out" if opts.out else "run.runs_dir"
    if runs_dir.exists() and not runs_dir.is_dir():
        raise DemoError(f"{what} {str(runs_dir)!r}: exists and is not a directory; expected a runs directory")
    if not opts.headless:
        from igate.runtime.overlay_window import check_display

        check_display()  # no display: a one-line error before the emulator starts
    speed = _resolve_speed(opts.speed, say)
    clock: Any = SYSTEM_CLOCK
    if speed != 1.0:
        try:
            clock = ScaledClock(speed)
        except ValueError as e:
            raise DemoError(f"--speed {speed!r}: expected a time scale from {ScaledClock.MIN_SPEED} "
                            f"to {ScaledClock.MAX_SPEED} (1.0 = real time), or 'auto'") from e
        say(f"--speed {speed:g}: the emulator and the host share one clock running {speed:g}x real time "
            "(latencies in the record are in scenario time; stage costs stay in real ms)"
            + ("; above 1 this host may fall behind, and the audit decides" if speed > 1 else ""))
    try:
        runs_dir.mkdir(parents=True, exist_ok=True)
        probe = runs_dir / f".igate-write-probe-{os.getpid()}"
        probe.touch()  # root ignores directory modes: a real write is the only sure test
        probe.unlink()
    except OSError as e:
        raise DemoError(f"{what} {str(runs_dir)!r}: cannot write ({e.strerror}); expected a writable directory") from None
    from dataclasses import replace

    from igate.analysis.audit import main_audit
    from igate.analysis.check import main_check
    from igate.analysis.report import main_report
    from igate.demo.scene import build_scene
    from igate.emulator.local import start_local_emulator
    from igate.runtime.fly import FlyOptions, run_fly

    cfg = replace(cfg, run=replace(cfg.run, runs_dir=str(runs_dir), seed=opts.seed))
    model_path = None
    if opts.classifier == "svm":
        model_path = str(_train_svm_from_bundled(runs_dir, say))
        # The manifest's config says which classifier flew (`igate check` compares the two;
        # before session 6 it read 'rule' here and check failed every SVM demo).
        cfg = replace(cfg, gesture=replace(cfg.gesture, classifier="svm", model_path=model_path))
    holder: dict[str, Any] = {}
    done = threading.Event()

    def on_step(step) -> None:
        run = holder.get("run")
        if run is None:
            return
        run.write("trials", {"trial_id": step.name, "kind": step.kind, "cue": step.cue,
                             "t_start": step.t_start, "t_end": step.t_end,
                             "expected_transition": step.expected, "notes": "demo scenario step"})

    def on_done() -> None:
        done.set()
        s = holder.get("session")
        if s is not None:
            s.stop()

    scene, script = build_scene(clock=clock, on_step=on_step, on_done=on_done, progress=say)
    say("step 1: starting the emulator (loopback 127.0.0.2) with the operator and a bystander, whole people")
    emu = start_local_emulator(clock=clock, scene=scene)
    script.emulator = emu

    def hook(session) -> None:
        holder["session"] = session
        holder["run"] = session.run

    try:
        run_dir = run_fly(
            cfg,
            FlyOptions(drone="emulator", camera="drone", classifier=opts.classifier, model_path=model_path,
                       headless=opts.headless, emulator=emu, max_duration_s=opts.max_duration_s, clock=clock,
                       rerun_path=opts.rerun_path, view=opts.view, command_line=["igate", "demo"]),
            progress=say, session_hook=hook,
        )
    finally:
        emu.stop()
    _dump_emulator_log(emu, Path(run_dir) / "emulator")
    if not done.is_set():
        say(f"the scenario did not complete within {opts.max_duration_s:.0f} s (stopped in phase {script.phase!r})")
    say("auditing the run with the shipped demo claims")
    audit_rc = main_audit("demo", [str(run_dir)])
    say("auditing the side-by-side step with the shipped binding claims (issue 16)")
    audit_rc = max(audit_rc, main_audit("demo_binding", [str(run_dir)]))
    check_rc = main_check(str(run_dir))
    main_report([str(run_dir)])
    _summary(run_dir, say, audit_rc=audit_rc, check_rc=check_rc)
    return 0 if (audit_rc == 0 and check_rc == 0 and done.is_set()) else 1


def _dump_emulator_log(emu: Any, out: Path) -> None:
    """The emulator's own record of the wire and the true pose, as JSON Lines."""
    from igate.emulator.log import STREAMS

    out.mkdir(parents=True, exist_ok=True)
    for stream in STREAMS:
        rows = emu.log.rows(stream)
        with open(out / f"{stream}.jsonl", "w", encoding="utf-8") as fh:
            for r in rows:
                fh.write(json.dumps(r, default=str) + "\n")


def _summary(run_dir: Path, say: Callable[[str], None], *, audit_rc: int, check_rc: int) -> None:
    import numpy as np

    from igate.runlog import load_run

    run = load_run(run_dir)
    dec = run.tables["decisions"]
    frames = run.tables["frames"]
    c2c = [d["camera_to_command_ms"] for d in dec if d.get("camera_to_command_ms") is not None]
    ages = [f["frame_age_ms"] for f in frames if f.get("frame_age_ms") is not None]
    auth = [f["authorized"] for f in frames if f.get("authorized") is not None]
    t = [f["t_rx"] for f in frames]
    fps = (len(t) - 1) / (t[-1] - t[0]) if len(t) > 1 and t[-1] > t[0] else float("nan")
    say("summary:")
    for tr in run.tables["trials"]:
        say(f"  step {tr['trial_id']}: {tr['t_end'] - tr['t_start']:.1f} s")
    if c2c:
        say(f"  camera-to-command median {np.median(c2c):.1f} ms, p95 {np.percentile(c2c, 95):.1f} ms")
    if ages:
        say(f"  frame age median {np.median(ages):.1f} ms; consumed fps {fps:.1f}")
    if auth:
        say(f"  authorized on {100 * np.mean(auth):.0f}% of frames")
    say(f"  audit: {'PASS' if audit_rc == 0 else 'FAIL'}; check: {'PASS' if check_rc == 0 else 'FAIL'}")
    say(f"  report: {run_dir / 'report' / 'report.md'}")
