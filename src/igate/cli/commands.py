"""Subcommands that wrap the system's parts.  Heavy imports happen inside each command."""

from __future__ import annotations

from typing import Annotated, Optional

import typer

from igate.cli.common import ConfigOpt, SetOpt, check_number, check_out_dir, check_out_file, resolve, writing
from igate.cli.main import app


def _progress(msg: str) -> None:
    typer.echo(f"igate: {msg}", err=True)


def _check_view(rerun: str | None, view_port: int, view_host: str) -> str | None:
    """--rerun / --view options checked before anything starts (one line each)."""
    import ipaddress
    from pathlib import Path

    if rerun is not None:
        p = Path(rerun)
        if p.suffix != ".rrd" or p.is_dir():
            raise typer.BadParameter(f"{rerun!r}: expected a PATH.rrd file", param_hint="'--rerun'")
        if not p.parent.is_dir():
            raise typer.BadParameter(f"{rerun!r}: the folder {str(p.parent)!r} does not exist", param_hint="'--rerun'")
    if not 1 <= view_port <= 65534:
        raise typer.BadParameter(f"{view_port}: expected a port in 1..65534", param_hint="'--view-port'")
    try:
        ipaddress.ip_address(view_host)
    except ValueError:
        raise typer.BadParameter(f"{view_host!r}: expected an IP address (127.0.0.1 by default)",
                                 param_hint="'--view-host'") from None
    return rerun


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
    rerun: Annotated[Optional[str], typer.Option("--rerun", help="also record the flight for Rerun into PATH.rrd (biometric data: face video, scores; the viewer extra)")] = None,
    view: Annotated[bool, typer.Option("--view", help="serve the flight live to Rerun's web viewer (viewing only; the viewer extra)")] = False,
    view_port: Annotated[int, typer.Option("--view-port", help="the web viewer's port (its gRPC server uses the next one)")] = 9090,
    view_host: Annotated[str, typer.Option("--view-host", help="bind the live view to this address (default loopback only; another address shows the flight's faces to the network)")] = "127.0.0.1",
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
                      protocol=protocol, trials=trials, rearm_step_pct=rearm_step,
                      rerun_path=_check_view(rerun, view_port, view_host), view=view, view_port=view_port,
                      view_host=view_host)
    if drone == "emulator":  # the CLI injects the emulator and its scene (runtime imports neither)
        from igate.demo.scene import start_fly_emulator

        opts.emulator_factory = start_fly_emulator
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


eval_app = typer.Typer(help="Offline evaluations: the gesture classifier, the face gate and hand binding.", no_args_is_help=True)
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
    blocks: Annotated[Optional[int], typer.Option("--blocks", help="split ONE session file into K contiguous per-class blocks: a blocked leave-one-session-out")] = None,
    nonvocab: Annotated[Optional[list[str]], typer.Option("--nonvocab", help="session file of hands that are not gestures (repeatable): report the false-command rate beside vocabulary acceptance")] = None,
    other_train: Annotated[Optional[list[str]], typer.Option("--other-train", help="session file of public non-vocabulary hands (OTHER) added to every SVM fold's training (repeatable; must be disjoint from --nonvocab)")] = None,
) -> None:
    """The paper's three protocols: within-session, leave-one-session-out/transfer, cued holds."""
    from igate.analysis.gesture_eval import run_gesture_eval

    from igate.gesture.features import FEATURE_VARIANTS

    cfg = resolve(config, set_)
    if variant not in (*FEATURE_VARIANTS, "compare"):
        raise typer.BadParameter(f"{variant!r}: expected compare or one of {', '.join(FEATURE_VARIANTS)}",
                                 param_hint="'--variant'")
    check_number("--blocks", blocks, lo=2, what="a number of blocks (at least 2)")
    check_out_dir("--out", out)
    res = run_gesture_eval(sessions or [], out_dir=out, variant=variant, seed=seed, hold_records=holds or [],
                           gesture_cfg=cfg.gesture, blocks=blocks, nonvocab=nonvocab or [],
                           other_train=other_train or [])
    intent = res.get("intent")
    if intent:
        for name in ("rule", "svm"):
            r = intent.get(name)
            if r:
                fc, ac = r["false_command"] or {}, r["acceptance"]
                acc = ac["rate"] if "rate" in ac else None
                if acc is None and isinstance(ac, dict):  # rule: per session
                    vals = [v for v in ac.values() if isinstance(v, dict) and v.get("rate") is not None]
                    acc = sum(v["rate"] * v["n"] for v in vals) / max(1, sum(v["n"] for v in vals)) if vals else None
                typer.echo(f"{name}: false-command rate {fc.get('rate', float('nan')):.4f} of {fc.get('n_frames', 0)} "
                           f"non-vocabulary hand frames; vocabulary acceptance "
                           f"{'n/a' if acc is None else f'{acc:.4f}'}; {r['us_per_reading_median']:.1f} us/reading")
                if name == "svm" and r.get("pattern_gate_per_fold") is not None:
                    typer.echo("svm finger-pattern gate per fold: " + "; ".join(r["pattern_gate_per_fold"]))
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
            from igate.analysis.faces.cache import describe_cache

            line = describe_cache(self.cache_dir)
            if line is not None:
                typer.echo(f"igate: {line}", err=True)
        return False


@eval_app.command("faces")
def eval_faces(
    positives: Annotated[Optional[list[str]], typer.Option("--positives", help="operator images: a folder, image files or a video (repeatable)")] = None,
    negatives: Annotated[Optional[list[str]], typer.Option("--negatives", help="impostor images: a folder, image files or a video (repeatable)")] = None,
    enrol_from: Annotated[Optional[str], typer.Option("--enrol-from", help="enrol on this folder/video (default: the head of the positives); photos without a usable face are named and skipped")] = None,
    leave_one_out: Annotated[Optional[str], typer.Option("--leave-one-out", help="a folder of identity folders: each image in turn is the genuine probe against a template of its identity's other images; every other identity's images are impostors (replaces --positives/--negatives)")] = None,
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
    from igate.analysis.faces.evaluate import evaluate_faces

    cfg = resolve(config, set_)
    check_number("--workers", workers, lo=1, what="a number of worker processes")
    check_number("--frame-step", frame_step, lo=1, what="a frame step")
    check_out_dir("--out", out)
    if leave_one_out is not None and (positives or negatives or enrol_from):
        raise typer.BadParameter("--leave-one-out replaces --positives, --negatives and --enrol-from; give one or the other")
    if leave_one_out is None and (not positives or not negatives):
        given = ", ".join(f"{o} {v!r}" for o, v in (
            ("--positives", positives), ("--negatives", negatives), ("--enrol-from", enrol_from),
            ("--background", background), ("--sweep", sweep), ("--run", run), ("--cache-dir", cache_dir),
            ("--workers", workers), ("--out", out if out != "eval-faces" else None),
            ("--frame-step", frame_step if frame_step != 1 else None)) if v)
        raise typer.BadParameter((f"{given}: " if given else "")
                                 + "give both --positives and --negatives (or --leave-one-out DIR)")
    with _says_what_the_cache_holds(cache_dir):
        if leave_one_out is not None:
            from igate.analysis.faces.loo import leave_one_out as run_loo

            rep = run_loo(leave_one_out, cfg=cfg, cache_dir=cache_dir, workers=workers)
        else:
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
    enrol_from: Annotated[Optional[str], typer.Option("--enrol-from", help="enrol on this folder/video; then every --operator image is a genuine probe (default: enrol on the head of the operator's images)")] = None,
    config: ConfigOpt = None,
    set_: SetOpt = None,
) -> None:
    """Choose the selected embedder's tau_on for a target FMR and report the FNMR there
    (and, with --sweep, the authorization envelope and the standoff calibration)."""
    import json

    from igate.analysis.faces.calibrate import calibrate_gate

    cfg = resolve(config, set_)
    check_number("--target-fmr", target_fmr, lo=0.0, hi=1.0, lo_open=True, what="a false-match rate")
    check_number("--frame-step", frame_step, lo=1, what="a frame step")
    with _says_what_the_cache_holds(cache_dir):
        cal, rep = calibrate_gate(operator, impostors, target_fmr=target_fmr, cfg=cfg, cache_dir=cache_dir,
                                  frame_step=frame_step, sweep=sweep, background=background or None,
                                  enrol_source=enrol_from)
    typer.echo(json.dumps(cal.to_dict(), indent=2))
    if cal.resolved:
        typer.echo("deploy with: " + " ".join(f"--set {s}" for s in cal.config_overrides(cfg.identity.embedder)))
    if rep.sweep is not None:
        typer.echo(json.dumps({"envelope_m": rep.sweep["envelope_m"], "standoff": rep.sweep["standoff"]}, indent=2))
    if not cal.resolved:
        # An unresolved calibration is not a result: its zero-false-match threshold would have
        # admitted up to 17.7% of impostors on a public 10-identity set (issue 19).
        typer.echo(f"igate: error: calibrate-gate: {cal.unresolved_reason()}", err=True)
        raise typer.Exit(1)


@app.command("enrol")
def enrol_cmd(
    source: Annotated[str, typer.Argument(help="webcam[:N], a video FILE, or a folder of photos (the drone path enrols at fly start-up)")],
    config: ConfigOpt = None,
    set_: SetOpt = None,
) -> None:
    """Try enrolment: collect identity.enrol_n accepted face crops and report their quality
    (frames seen, accepted, rejections by reason, least and mean crop-to-template cosine).
    The template is never saved."""
    from pathlib import Path

    from igate.clock import ManualClock, SYSTEM_CLOCK
    from igate.identity.embedder import EmbedderSpec
    from igate.identity.enrol import EnrolmentError, enrol
    from igate.perception.faces import FaceDetector
    from igate.runtime.fly import _parse_camera, iter_frames

    cfg = resolve(config, set_)
    ident = cfg.identity
    photos = Path(source).is_dir()
    if photos:
        from igate.analysis.faces.evaluate import collect_items

        import cv2

        paths = [it.path for it in collect_items(source)]
        if not paths:
            raise typer.BadParameter(f"{source!r}: no photos (.jpg, .png, ...) in this folder")
        clock = ManualClock(start_s=0.0)
        frames = (img for img in (cv2.imread(p) for p in paths) if img is not None)
        src = None
    else:
        kind, cam = _parse_camera(source)
        if kind == "drone":
            raise typer.BadParameter("enrolment from the drone happens in 'igate fly'; give webcam[:N], a FILE or a folder of photos")
        if kind == "webcam":
            from igate.camera.webcam import WebcamSource

            clock = SYSTEM_CLOCK
            src = WebcamSource(cam, clock=clock)
        else:
            from igate.camera.file import VideoFileSource

            clock = ManualClock(start_s=0.0)
            src = VideoFileSource(cam, clock=clock)
        src.start()
        frames = iter_frames(src, clock=clock, limit_s=ident.enrol_timeout_s)
    try:
        with FaceDetector.from_config(cfg.perception) as det:
            tpl = enrol(frames, det, EmbedderSpec.from_config(ident).build(), n=ident.enrol_n,
                        min_face_px=ident.enrol_min_face_px, min_score=ident.enrol_min_score,
                        min_sharpness=ident.enrol_min_sharpness, timeout_s=ident.enrol_timeout_s, clock=clock)
    except EnrolmentError as e:
        hint = (f"; a photo gives one crop each, so a folder needs identity.enrol_n = {ident.enrol_n} usable photos "
                f"(the paper's 20) -- lower it knowingly with --set identity.enrol_n=K" if photos else
                f"; lower identity.enrol_n (now {ident.enrol_n}, the paper's 20) knowingly with --set identity.enrol_n=K")
        raise EnrolmentError(f"{e}{hint}") from None
    finally:
        if src is not None:
            src.close()
    st = tpl.stats
    typer.echo(f"enrolled {ident.enrol_n} crops with {tpl.embedder_id} (dim {tpl.dim}); the template stays in memory only")
    if st is not None:
        rej = ", ".join(f"{k} {v}" for k, v in sorted(st.rejected.items())) or "none"
        typer.echo(f"quality: {st.frames_seen} frames seen, {st.accepted} accepted, rejected: {rej}; "
                   f"crop-to-template cosine min {st.min_sample_cosine:.3f}, mean {st.mean_sample_cosine:.3f} "
                   f"(the gate opens at tau_on {ident.thresholds()[0]:.2f})")


dataset_app = typer.Typer(help="Gesture datasets: import other projects' formats.", no_args_is_help=True)
app.add_typer(dataset_app, name="dataset")


@dataset_app.command("import")
def dataset_import(
    csv: Annotated[str, typer.Argument(help="a Kazuhito00/kinivi keypoint.csv (x, y only, wrist-relative, max-scaled, mirrored)")],
    out: Annotated[str, typer.Option(help="session file to write (.npz)")],
    labels: Annotated[Optional[str], typer.Option(help="label CSV (default: keypoint_classifier_label.csv beside the CSV)")] = None,
    session_id: Annotated[Optional[str], typer.Option("--session-id")] = None,
    label_map: Annotated[str, typer.Option("--label-map", help="preset (notbowen, kinivi, kazuhito00), NAME=GESTURE,... or a file of NAME,GESTURE lines; GESTURE may be OTHER (not a gesture) or IGNORE")] = "notbowen",
    mirrored_labels: Annotated[Optional[bool], typer.Option("--mirrored-labels/--camera-view-labels", help="LEFT/RIGHT labels name a mirrored (selfie) preview, or the camera's own view (default: the preset's documented convention; required for a custom map with LEFT/RIGHT)")] = None,
) -> None:
    """Import a kinivi keypoint.csv as a session (labels mapped to IGate's vocabulary; trains a 2-D model)."""
    from igate.gesture.dataset import save_session
    from igate.gesture.importers import import_kinivi_csv

    check_out_file("--out", out)
    sess = import_kinivi_csv(csv, label_names=labels, session_id=session_id, label_map=label_map,
                             mirrored_labels=mirrored_labels)
    with writing("--out", out):
        path = save_session(out, sess)
    m = sess.meta
    conv = {True: "mirrored preview (file Left = camera-view RIGHT)", False: "camera view", None: "no LEFT/RIGHT labels"}
    counts = ", ".join(f"{k} {v}" for k, v in sess.class_counts().items() if v)
    typer.echo(f"{path}: {len(sess.labels)} samples ({counts}); label map {m['label_map_source']}; "
               f"LEFT/RIGHT convention: {conv[m['mirrored_labels']]}"
               + (f"; ignored rows {m['ignored_rows']}" if m["ignored_rows"] else ""))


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
    rej = res.metadata.get("reject")
    if not rej:
        typer.echo("open-set reject: off (gesture.svm_reject = off or gesture.svm_reject_keep_quantile = 0)")
    elif rej.get("mode") == "auto":
        acc = ", ".join(f"{c} {v:.3f}" for c, v in rej["heldout_acceptance"].items())
        typer.echo(f"open-set reject: k_max < {rej['min_kernel']:.4g} reads OTHER; keep quantile {rej['keep_quantile']:g} "
                   f"chosen automatically (the strictest of {len(rej['candidates'])} candidates with every class >= "
                   f"{rej['min_class_acceptance']:.0%} accepted) on {rej['n_heldout_rows']} held-out vocabulary rows "
                   f"({rej['chosen_on']})")
        typer.echo(f"  held-out acceptance per class: {acc}"
                   + (f"; below {rej['min_class_acceptance']:.0%} with no reject (held to the reject's cost): "
                      + ", ".join(rej["below_target_without_reject"]) if rej["below_target_without_reject"] else "")
                   + ("" if rej["met"] else "; no candidate met the target: the loosest is used"))
    else:
        typer.echo(f"open-set reject: k_max < {rej['min_kernel']:.4g} reads OTHER (keeps {rej['keep_quantile']:.0%} of "
                   f"{rej['n_heldout_rows']} held-out vocabulary rows; chosen on {rej['chosen_on']})")
    from igate.gesture.train import describe_pattern_gate

    for line in describe_pattern_gate(res.metadata):
        typer.echo(line)
    if "OTHER" in res.class_counts:
        typer.echo(f"OTHER class: {res.class_counts['OTHER']} training rows of hands that are not gestures")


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
    from igate.clock import SYSTEM_CLOCK, ManualClock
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
        clock = ManualClock(start_s=0.0)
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
                                  cue_s=cfg.gesture.capture_cue_s,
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
    speed: Annotated[str, typer.Option(help="time scale shared by the emulator and the host: 0.5 = half speed "
                                            "(for a slow host), 2 = twice as fast; 0.1 to 4; auto = 1 unless the "
                                            "load average exceeds the CPU count, then 0.5 / 0.25 / 0.1")] = "auto",
    out: Annotated[Optional[str], typer.Option(help="runs directory (default run.runs_dir)")] = None,
    classifier: Annotated[str, typer.Option(help="rule, or svm (trained first on the bundled hand photos)")] = "rule",
    rerun: Annotated[Optional[str], typer.Option("--rerun", help="also record the demo flight for Rerun into PATH.rrd (biometric data: face video, scores)")] = None,
    view: Annotated[bool, typer.Option("--view", help="serve the demo flight live to Rerun's web viewer on 127.0.0.1")] = False,
    config: ConfigOpt = None,
    set_: SetOpt = None,
) -> None:
    """The whole system against the emulator, no hardware: enrol, follow, gestures, a bystander,
    the search sweep and the battery failsafe; success is decided by 'igate audit' over the run."""
    from igate.demo.run import DemoOptions, run_demo

    cfg = resolve(config, set_)
    rc = run_demo(cfg, DemoOptions(headless=headless, seed=seed, speed=speed, out=out, classifier=classifier,
                                   rerun_path=_check_view(rerun, 9090, "127.0.0.1"), view=view),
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


@app.command("view")
def view(
    run: Annotated[str, typer.Argument(help="a run directory")],
    out: Annotated[Optional[str], typer.Option(help="the .rrd to write (default: RUN/recording.rrd)")] = None,
    perception: Annotated[bool, typer.Option("--perception", help="re-run hands and face detection on the run's recorded video to log landmarks and face boxes (needs --record-video)")] = False,
) -> None:
    """Convert a run directory into a Rerun recording (.rrd): video, landmarks, faces, modes, RC, telemetry, trials.

    Open it with `rerun PATH.rrd` (the optional viewer extra: pip install -e ".[viewer]").
    The recording holds face video and similarity scores: biometric data, written because you asked.
    """
    from pathlib import Path

    from igate.viewer.export import export_run

    target = Path(out) if out is not None else Path(run) / "recording.rrd"
    typer.echo(f"igate: writing {target} -- it holds face video and similarity scores (biometric data)", err=True)
    res = export_run(run, target, perception=perception)
    typer.echo(f"{res.path}  ({res.video_samples} video samples, {res.rows.get('decisions', 0)} decisions, "
               f"{res.hand_frames} frames with hand landmarks, {res.face_frames} with faces)")


@eval_app.command("binding")
def eval_binding(
    photos: Annotated[list[str], typer.Argument(help="directories of real photos, each of one person with a face and a hand")],
    out: Annotated[str, typer.Option(help="output directory (JSON, Markdown, PNG)")] = "eval-binding",
    pairs: Annotated[int, typer.Option(help="ordered pairs of people composited (each at 10 distances + hand on face)", min=1)] = 40,
    triples: Annotated[int, typer.Option(help="three-person composites", min=0)] = 20,
    min_count: Annotated[int, typer.Option(help="minimum hands per bin (bystander and operator) for a bin to count", min=1)] = 20,
    no_pose: Annotated[bool, typer.Option("--no-pose", help="geometry only (no MediaPipe Pose): the ablation")] = False,
    seed: Annotated[int, typer.Option(help="composite sampling seed")] = 0,
    split: Annotated[int, typer.Option(help="0: the tuning set; k >= 1: a disjoint validation set (pairs k*PAIRS.."
                                            "(k+1)*PAIRS of the same shuffle, placement jittered); tune on 0, validate on 1",
                                       min=0)] = 0,
    config: ConfigOpt = None,
    set_: SetOpt = None,
) -> None:
    """Hand -> person binding on composites of real people side by side: bystander hands bound to
    the operator and the operator's own hands bound, per distance bin (table + plot)."""
    from pathlib import Path

    from igate.analysis.binding_eval import run_binding_eval

    cfg = resolve(config, set_)
    run_binding_eval([Path(p) for p in photos], out_dir=Path(out), cfg=cfg, max_pairs=pairs, triples=triples,
                     min_count=min_count, seed=seed, use_pose=not no_pose, split=split)
    typer.echo(f"{out}/binding_eval.md")
