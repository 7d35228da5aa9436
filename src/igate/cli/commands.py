"""Subcommands that wrap the system's parts.  Heavy imports happen inside each command."""

from __future__ import annotations

from typing import Annotated, Optional

import typer

from igate.cli.common import ConfigOpt, SetOpt, resolve
from igate.cli.main import app


def _progress(msg: str) -> None:
    typer.echo(f"igate: {msg}", err=True)


@app.command("fly")
def fly(
    drone: Annotated[str, typer.Option(help="tello (a real Tello at link.drone_ip), emulator (starts one), or none")] = "tello",
    camera: Annotated[str, typer.Option(help="drone | webcam[:N] | a video FILE (replayed through the same pipeline)")] = "drone",
    classifier: Annotated[Optional[str], typer.Option(help="rule | svm (default: gesture.classifier)")] = None,
    model: Annotated[Optional[str], typer.Option(help="SVM artifact (.npz) for --classifier svm")] = None,
    model_sha256: Annotated[Optional[str], typer.Option("--model-sha256", help="refuse the artifact unless it hashes to HEX")] = None,
    no_takeoff: Annotated[bool, typer.Option("--no-takeoff", help="run everything on the ground")] = False,
    hover_lock: Annotated[bool, typer.Option("--hover-lock", help="log commands as computed, transmit zeros")] = False,
    headless: Annotated[bool, typer.Option("--headless", help="no overlay window")] = False,
    realtime: Annotated[bool, typer.Option("--realtime", help="replay a FILE in wall time instead of its own timestamps")] = False,
    prereg: Annotated[Optional[str], typer.Option(help="preregistration file; its SHA-256 goes into the manifest")] = None,
    enrol_from: Annotated[Optional[str], typer.Option("--enrol-from", help="video file to enrol the operator from")] = None,
    duration: Annotated[Optional[float], typer.Option(help="stop after this many seconds")] = None,
    drone_ip: Annotated[Optional[str], typer.Option("--drone-ip", help="override link.drone_ip")] = None,
    config: ConfigOpt = None,
    set_: SetOpt = None,
) -> None:
    """Fly: connect, enrol the operator, take off, and control by gesture until Ctrl-C (which lands).

    Every stage is logged per frame into a new run directory under run.runs_dir.
    """
    from igate.runtime.fly import FlyOptions, run_fly

    cfg = resolve(config, set_)
    opts = FlyOptions(drone=drone, camera=camera, classifier=classifier, model_path=model,
                      model_sha256=model_sha256, no_takeoff=no_takeoff, hover_lock=hover_lock,
                      headless=headless, realtime=realtime, prereg=prereg, enrol_from=enrol_from,
                      max_duration_s=duration, drone_ip=drone_ip)
    path = run_fly(cfg, opts, progress=_progress)
    typer.echo(str(path))
