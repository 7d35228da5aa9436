"""Subcommands that wrap the system's parts.  Heavy imports happen inside each command."""

from __future__ import annotations

from typing import Annotated, Optional

import typer

from igate.cli.common import ConfigOpt, SetOpt, check_number, check_out_dir, check_out_file, resolve, writing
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
    record_video: Annotated[bool, typer.Option("--record-video", help="keep the raw H.264 + seq/t_rx index for igate replay (biometric data: faces)")] = False,
    protocol: Annotated[Optional[str], typer.Option(help="cued-holds: the cued-hold protocol (42 holds; in flight with --hover-lock)")] = None,
    trials: Annotated[Optional[str], typer.Option(help="YAML trial script: [{id, kind, cue, start_s, end_s, expected}], times from arming")] = None,
    rearm_step: Annotated[float, typer.Option("--rearm-step", help="the re-arm key lowers the battery failsafe threshold by this many %")] = 1.0,
    config: ConfigOpt = None,
    set_: SetOpt = None,
) -> None:
    """Fly: connect, enrol the operator, take off, and control by gesture until Ctrl-C (which lands).

    Every stage is logged per frame into a new run directory under run.runs_dir.
    Keys in the overlay window: l land, space/e emergency, q quit (lands),
    r re-arm the failsafe at a lower threshold, t take off.
    """
    from igate.runtime.fly import FlyOptions, run_fly

    cfg = resolve(config, set_)
    check_number("--duration", duration, lo=0.0, lo_open=True, what="seconds")
    check_number("--rearm-step", rearm_step, lo=0.0, hi=100.0, lo_open=True, what="a percentage")
    opts = FlyOptions(drone=drone, camera=camera, classifier=classifier, model_path=model,
                      model_sha256=model_sha256, no_takeoff=no_takeoff, hover_lock=hover_lock,
                      headless=headless, realtime=realtime, prereg=prereg, enrol_from=enrol_from,
                      max_duration_s=duration, drone_ip=drone_ip, record_video=record_video,
                      protocol=protocol, trials=trials, rearm_step_pct=rearm_step)
    path = run_fly(cfg, opts, progress=_progress)
    typer.echo(str(path))


@app.command("replay")
def replay(
    run: Annotated[str, typer.Argument(help="a run directory flown with --record-video")],
    set_: SetOpt = None,
    reembed: Annotated[bool, typer.Option("--reembed", help="re-enrol and re-embed every detection instead of applying the recorded scores")] = False,
    runs_dir: Annotated[Optional[str], typer.Option("--runs-dir", help="where the new run directory goes (default: run.runs_dir)")] = None,
) -> None:
    """Rerun perception -> gate -> arbiter on a recorded run under changed parameters (--set key=value).

    Writes a new run directory (manifest: replay_of, overrides) and prints the paired
    ablation figures, recorded vs replayed.  Unchanged parameters reproduce the
    recorded decisions exactly.
    """
    from igate.runlog import load_run
    from igate.runtime.replay import ablation_figures, compare_decisions, figures_table, replay_run, write_figures

    res = replay_run(run, list(set_ or []), runs_dir=runs_dir, reembed=reembed, progress=_progress)
    before, after = ablation_figures(run), ablation_figures(res.path)
    write_figures(res.path / "ablation.json", {"recorded": before, "replay": after})
    diffs = compare_decisions(load_run(run).tables["decisions"], load_run(res.path).tables["decisions"])
    typer.echo(figures_table(before, after))
    typer.echo(f"decisions: {res.decisions} replayed, "
               + ("identical to the recording" if not diffs else f"{len(diffs)}+ differ (first: {diffs[0]})"))
    typer.echo(str(res.path))


eval_app = typer.Typer(help="Offline evaluations: the gesture classifier and the face gate.", no_args_is_help=True)
app.add_typer(eval_app, name="eval")


@eval_app.command("gesture")
def eval_gesture(
    sessions: Annotated[Optional[list[str]], typer.Argument(help="session files (igate capture / dataset import)")] = None,
    out: Annotated[str, typer.Option(help="output directory (JSON, Markdown, PNG)")] = "eval-gesture",
    variant: Annotated[str, typer.Option(help="image | scale_invariant | kinivi2d | compare")] = "compare",
    holds: Annotated[Optional[list[str]], typer.Option("--holds", help="cued-hold record CSV (repeatable; two give the per-class gap)")] = None,
    seed: Annotated[int, typer.Option(help="split seed")] = 42,
    config: ConfigOpt = None,
    set_: SetOpt = None,
) -> None:
    """The paper's three protocols: within-session, leave-one-session-out/transfer, cued holds."""
    from igate.analysis.gesture_eval import run_gesture_eval

    from igate.gesture.features import FEATURE_VARIANTS

    cfg = resolve(config, set_)
    if variant not in (*FEATURE_VARIANTS, "compare"):
        raise typer.BadParameter(f"{variant!r}: expected compare or one of {', '.join(FEATURE_VARIANTS)}",
                                 param_hint="'--variant'")
    check_out_dir("--out", out)
    run_gesture_eval(sessions or [], out_dir=out, variant=variant, seed=seed, hold_records=holds or [],
                     gesture_cfg=cfg.gesture)
    typer.echo(f"{out}/gesture_eval.md")


@app.command("report")
def report(
    runs: Annotated[list[str], typer.Argument(help="run directories")],
    html: Annotated[bool, typer.Option("--html", help="one self-contained HTML file instead of Markdown + PNG")] = False,
    out: Annotated[Optional[str], typer.Option(help="output directory (default RUN/report, or ./report for several runs)")] = None,
) -> None:
    """Latency, fps, modes, authorization, RC, search coverage, battery, narrator and trials of runs."""
    from igate.analysis.report import main_report

    raise typer.Exit(main_report(runs, html=html, out=out))


@app.command("check")
def check(
    run: Annotated[str, typer.Argument(help="a run directory")],
    prereg: Annotated[Optional[str], typer.Option(help="preregistration file to compare with the manifest")] = None,
) -> None:
    """The regression test: fail when the manifest and the per-frame columns disagree."""
    from igate.analysis.check import main_check

    raise typer.Exit(main_check(run, prereg=prereg))


@app.command("audit")
def audit(
    claims: Annotated[str, typer.Argument(help="a YAML claims file, or the name of a shipped one (golden, demo)")],
    runs: Annotated[list[str], typer.Argument(help="run directories")],
) -> None:
    """Recompute every claimed figure from the logs; exit non-zero if any is not reproduced."""
    from igate.analysis.audit import main_audit

    raise typer.Exit(main_audit(claims, runs))


class _says_what_the_cache_holds:
    """After the command (also when it fails): one line saying what --cache-dir now holds."""

    def __init__(self, cache_dir: Optional[str]) -> None:
        self.cache_dir = cache_dir

    def __enter__(self) -> None:
        return None

    def __exit__(self, *exc: object) -> bool:
        if self.cache_dir is not None:
            from igate.identity.cache import describe_cache

            line = describe_cache(self.cache_dir)
            if line is not None:
                typer.echo(f"igate: {line}", err=True)
        return False


@eval_app.command("faces")
def eval_faces(
    positives: Annotated[list[str], typer.Option("--positives", help="operator images: a folder, image files or a video (repeatable)")],
    negatives: Annotated[list[str], typer.Option("--negatives", help="impostor images: a folder, image files or a video (repeatable)")],
    enrol_from: Annotated[Optional[str], typer.Option("--enrol-from", help="enrol on this folder/video (default: the head of the positives)")] = None,
    background: Annotated[Optional[list[str]], typer.Option("--background", help="person-free frames (folder/video, repeatable): the background population")] = None,
    sweep: Annotated[Optional[str], typer.Option("--sweep", help="cued distance sweep: a folder of marks named by distance (0.5m/, 1.5m.mp4), a CSV (distance_m,path[,frame_start,frame_end|t_start,t_end]) or a run directory with distance cues")] = None,
    run: Annotated[Optional[list[str]], typer.Option("--run", help="a recorded run directory with the operator present (repeatable): per-frame vs gate FRR")] = None,
    subjects: Annotated[bool, typer.Option("--subjects/--no-subjects", help="folder names label subjects: bootstrap over subjects")] = False,
    out: Annotated[str, typer.Option(help="output directory (JSON, Markdown, DET plot, histogram, sweep plot)")] = "eval-faces",
    cache_dir: Annotated[Optional[str], typer.Option("--cache-dir", help="keep an embedding cache (by image hash and embedder) in DIR, mode 0600; biometric data, so off unless named")] = None,
    workers: Annotated[Optional[int], typer.Option(help="embedding worker processes (default: up to 2)")] = None,
    frame_step: Annotated[int, typer.Option("--frame-step", help="use every Nth frame of videos")] = 1,
    config: ConfigOpt = None,
    set_: SetOpt = None,
) -> None:
    """Face verification: EER, FNMR at fixed FMR, Table IV, hysteresis cost, DET; optionally the
    background population, the distance sweep (envelope, standoff), recorded runs, a subject bootstrap."""
    from igate.identity.evaluate import evaluate_faces

    cfg = resolve(config, set_)
    check_number("--workers", workers, lo=1, what="a number of worker processes")
    check_number("--frame-step", frame_step, lo=1, what="a frame step")
    check_out_dir("--out", out)
    with _says_what_the_cache_holds(cache_dir):
        rep = evaluate_faces(positives, negatives, enrol_source=enrol_from, cfg=cfg, cache_dir=cache_dir,
                             workers=workers, frame_step=frame_step, background=background or None,
                             sweep=sweep, runs=run or (), subjects=subjects)
    paths = rep.write(out)
    for line in rep.summary_lines():
        typer.echo(line)
    for p in paths or []:
        typer.echo(str(p))


@app.command("calibrate-gate")
def calibrate_gate_cmd(
    operator: Annotated[list[str], typer.Option("--operator", help="the operator's images or video (repeatable)")],
    impostors: Annotated[list[str], typer.Option("--impostors", help="impostor images (repeatable)")],
    target_fmr: Annotated[float, typer.Option("--target-fmr", help="false-match rate to choose tau_on for")] = 1e-3,
    sweep: Annotated[Optional[str], typer.Option("--sweep", help="a cued distance sweep (see 'eval faces --sweep'): also report the envelope and the standoff rho* corresponds to")] = None,
    background: Annotated[Optional[list[str]], typer.Option("--background", help="person-free frames for the background population (with --sweep)")] = None,
    cache_dir: Annotated[Optional[str], typer.Option("--cache-dir", help="keep an embedding cache in DIR, mode 0600 (biometric data: off unless named)")] = None,
    frame_step: Annotated[int, typer.Option("--frame-step")] = 1,
    config: ConfigOpt = None,
    set_: SetOpt = None,
) -> None:
    """Choose the selected embedder's tau_on for a target FMR and report the FNMR there
    (and, with --sweep, the authorization envelope and the standoff calibration)."""
    import json

    from igate.identity.calibrate import calibrate_gate

    cfg = resolve(config, set_)
    check_number("--target-fmr", target_fmr, lo=0.0, hi=1.0, lo_open=True, what="a false-match rate")
    check_number("--frame-step", frame_step, lo=1, what="a frame step")
    with _says_what_the_cache_holds(cache_dir):
        cal, rep = calibrate_gate(operator, impostors, target_fmr=target_fmr, cfg=cfg, cache_dir=cache_dir,
                                  frame_step=frame_step, sweep=sweep, background=background or None)
    typer.echo(json.dumps(cal.to_dict(), indent=2))
    typer.echo("deploy with: " + " ".join(f"--set {s}" for s in cal.config_overrides(cfg.identity.embedder)))
    if rep.sweep is not None:
        typer.echo(json.dumps({"envelope_m": rep.sweep["envelope_m"], "standoff": rep.sweep["standoff"]}, indent=2))


@app.command("enrol")
def enrol_cmd(
    source: Annotated[str, typer.Argument(help="webcam[:N] or a video FILE (the drone path enrols at fly start-up)")],
    config: ConfigOpt = None,
    set_: SetOpt = None,
) -> None:
    """Try enrolment: collect N accepted face crops and report quality (the template is never saved)."""
    from igate.clock import FakeClock, SYSTEM_CLOCK
    from igate.identity.embedder import EmbedderSpec
    from igate.identity.enrol import enrol
    from igate.perception.faces import FaceDetector
    from igate.runtime.fly import _parse_camera, iter_frames

    cfg = resolve(config, set_)
    kind, cam = _parse_camera(source)
    if kind == "drone":
        raise typer.BadParameter("enrolment from the drone happens in 'igate fly'; give webcam[:N] or a FILE")
    if kind == "webcam":
        from igate.camera.webcam import WebcamSource

        clock = SYSTEM_CLOCK
        src = WebcamSource(cam, clock=clock)
    else:
        from igate.camera.file import VideoFileSource

        clock = FakeClock(start_s=0.0)
        src = VideoFileSource(cam, clock=clock)
    src.start()
    ident = cfg.identity
    try:
        with FaceDetector.from_config(cfg.perception) as det:
            tpl = enrol(iter_frames(src, clock=clock, limit_s=ident.enrol_timeout_s), det,
                        EmbedderSpec.from_config(ident).build(), n=ident.enrol_n,
                        min_face_px=ident.enrol_min_face_px, min_score=ident.enrol_min_score,
                        min_sharpness=ident.enrol_min_sharpness, timeout_s=ident.enrol_timeout_s, clock=clock)
    finally:
        src.close()
    typer.echo(f"enrolled {ident.enrol_n} crops with {tpl.embedder_id} (dim {tpl.dim}); the template stays in memory only")


dataset_app = typer.Typer(help="Gesture datasets: import other projects' formats.", no_args_is_help=True)
app.add_typer(dataset_app, name="dataset")


@dataset_app.command("import")
def dataset_import(
    csv: Annotated[str, typer.Argument(help="a Kazuhito00/kinivi keypoint.csv (x, y only, wrist-relative, max-scaled, mirrored)")],
    out: Annotated[str, typer.Option(help="session file to write (.npz)")],
    labels: Annotated[Optional[str], typer.Option(help="label CSV (default: keypoint_classifier_label.csv beside the CSV)")] = None,
    session_id: Annotated[Optional[str], typer.Option("--session-id")] = None,
) -> None:
    """Import a kinivi keypoint.csv as a session (labels mapped to IGate's vocabulary; trains a 2-D model)."""
    from igate.gesture.dataset import save_session
    from igate.gesture.importers import import_kinivi_csv

    check_out_file("--out", out)
    sess = import_kinivi_csv(csv, label_names=labels, session_id=session_id)
    with writing("--out", out):
        path = save_session(out, sess)
    typer.echo(f"{path}: {len(sess.labels)} samples")


@app.command("train")
def train(
    sessions: Annotated[list[str], typer.Argument(help="session files (.npz) or kinivi keypoint.csv files")],
    out: Annotated[str, typer.Option(help="artifact to write (.npz, with a .sha256 beside it)")] = "gesture-svm.npz",
    config: ConfigOpt = None,
    set_: SetOpt = None,
) -> None:
    """Fit the RBF-SVM (C 10, gamma 'scale', stratified 75/25 at seed 42) and save the artifact."""
    from igate.gesture.train import load_sessions, train_from_config

    cfg = resolve(config, set_)
    check_out_file("--out", out)
    loaded = load_sessions(sessions)
    variant = cfg.gesture.feature_variant
    if loaded and not any(s.has_depth for s in loaded) and variant != "kinivi2d":
        typer.echo("igate: sessions carry x, y only: training the 2-D kinivi2d variant", err=True)
        from dataclasses import replace

        cfg = replace(cfg, gesture=replace(cfg.gesture, feature_variant="kinivi2d"))
    with writing("--out", out):
        res = train_from_config(loaded, out, cfg.gesture)
    typer.echo(f"{res.path}  sha256 {res.sha256}")
    typer.echo(f"held-out accuracy {res.heldout_accuracy:.4f} ({res.n_test} of {res.n_train + res.n_test} samples, "
               f"variant {res.feature_variant})")


@app.command("capture")
def capture(
    source: Annotated[str, typer.Argument(help="drone (the Tello at link.drone_ip), webcam[:N] or a video FILE")],
    out: Annotated[str, typer.Option(help="session file to write (.npz)")],
    per_class: Annotated[Optional[int], typer.Option("--per-class", help="frames per class (default gesture.samples_per_class)")] = None,
    background: Annotated[str, typer.Option(help="session metadata: background")] = "unknown",
    illumination: Annotated[str, typer.Option(help="session metadata: illumination")] = "unknown",
    notes: Annotated[str, typer.Option(help="session metadata: free notes")] = "",
    headless: Annotated[bool, typer.Option("--headless", help="no preview window")] = False,
    config: ConfigOpt = None,
    set_: SetOpt = None,
) -> None:
    """Record a gesture session: cue each class, keep N frames with a hand per class (no-hand frames dropped)."""
    from igate.clock import SYSTEM_CLOCK, FakeClock
    from igate.gesture.capture import capture_session, video_frames, webcam_frames
    from igate.perception.hands import HandDetector
    from igate.runtime.fly import _parse_camera

    cfg = resolve(config, set_)
    check_number("--per-class", per_class, lo=1, what="a number of frames per class")
    check_out_file("--out", out)
    kind, cam = _parse_camera(source)
    link = None
    if kind == "drone":
        # The drone's own camera over the real link (a Tello at link.drone_ip; for the
        # emulator run 'igate emulator' and pass --set link.drone_ip=...); no takeoff.
        from igate.drone.link import TelloLink
        from igate.runtime.fly import iter_frames, _LinkSource

        clock = SYSTEM_CLOCK
        link = TelloLink.from_config(cfg, clock=clock)
        link.connect()
        link.streamon()
        frames = iter_frames(_LinkSource(link), clock=clock)
    elif kind == "webcam":
        clock = SYSTEM_CLOCK
        frames = webcam_frames(cam, clock=clock)
    else:
        clock = FakeClock(start_s=0.0)
        frames = video_frames(cam)
    show = None
    if not headless:
        import cv2

        def show(img) -> bool:
            cv2.imshow("igate capture", img)
            return (cv2.waitKey(1) & 0xFF) == ord("q")

    try:
        with HandDetector.from_config(cfg.perception) as det:
            rep = capture_session(frames, out, detector=det, clock=clock,
                                  n_per_class=per_class or cfg.gesture.samples_per_class,
                                  meta={"background": background, "illumination": illumination, "notes": notes,
                                        "source": source},
                                  show=show)
    finally:
        if link is not None:
            link.close()
    typer.echo(f"usable samples per class: {rep.usable}; dropped (no hand): {rep.dropped_no_hand}")
    if rep.session_path is not None:
        typer.echo(str(rep.session_path))


@app.command("demo")
def demo(
    headless: Annotated[bool, typer.Option("--headless/--window",
                                           help="no overlay window (the default); --window shows igate fly's overlay (needs a display)")] = True,
    seed: Annotated[int, typer.Option(help="seed recorded in the manifest")] = 0,
    speed: Annotated[float, typer.Option(help="time scale shared by the emulator and the host: 0.5 = half speed "
                                              "(for a slow host), 2 = twice as fast; 0.1 to 4")] = 1.0,
    out: Annotated[Optional[str], typer.Option(help="runs directory (default run.runs_dir)")] = None,
    classifier: Annotated[str, typer.Option(help="rule, or svm (trained first on the bundled hand photos)")] = "rule",
    config: ConfigOpt = None,
    set_: SetOpt = None,
) -> None:
    """The whole system against the emulator, no hardware: enrol, follow, gestures, a bystander,
    the search sweep and the battery failsafe; success is decided by 'igate audit' over the run."""
    from igate.demo.run import DemoOptions, run_demo

    cfg = resolve(config, set_)
    rc = run_demo(cfg, DemoOptions(headless=headless, seed=seed, speed=speed, out=out, classifier=classifier),
                  progress=_progress)
    raise typer.Exit(rc)


@app.command("emulator", context_settings={"allow_extra_args": True, "ignore_unknown_options": True})
def emulator(ctx: typer.Context) -> None:
    """Run the protocol-faithful Tello emulator in the foreground (Ctrl-C stops it).

    Options are those of 'python -m igate.emulator' (--ip, --command-port, --state-port,
    --video-port, --fps, --idr-interval-s, --battery-pct, --duration, --log-dir, --seed,
    --reply-loss, --state-loss, --video-burst); 'igate emulator -- --help' lists them.
    """
    from igate.emulator.__main__ import main as emu_main

    raise typer.Exit(emu_main(list(ctx.args)))
